"""Geometry of generated maps, measured independently of the environment's JAX code.

NumPy float64 throughout, and the rasteriser is matplotlib's point-in-path test, so these figures
check `jaxnav.env.worlds` rather than repeat it. Used by `scripts/world_stats.py` to fix and report
the world settings (solidity, pockets, covered fraction, reachability).

Everything here is NumPy and matplotlib except `reachable` and `shortest_path_length`, which import
shapely (the `mapstats` extra: `pip install 'jaxnav[mapstats]'`) when called, so `import jaxnav`
never needs it.

A polygon here is `(n, 2)` float64, its ring without padding.
"""
from __future__ import annotations

import datetime
import os
import platform
import subprocess

import numpy as np
from matplotlib.path import Path


def hull_indices(points: np.ndarray) -> np.ndarray:
    """(n, 2) -> indices of the convex hull's vertices, counter-clockwise (Andrew's monotone
    chain; collinear points dropped)."""
    pts = np.asarray(points, np.float64)
    order = sorted(range(len(pts)), key=lambda i: (pts[i, 0], pts[i, 1]))
    if len(order) <= 2:
        return np.array(order)

    def turn(o, a, b):
        return (pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1]) - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0])

    def half(seq):
        out = []
        for i in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], i) <= 0:
                out.pop()
            out.append(i)
        return out

    lower, upper = half(order), half(order[::-1])
    return np.array(lower[:-1] + upper[:-1])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(n, 2) -> the hull's vertices (h, 2), counter-clockwise."""
    return np.asarray(points, np.float64)[hull_indices(points)]


def area(poly: np.ndarray) -> float:
    """Shoelace area, positive for a counter-clockwise ring."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def solidity(poly: np.ndarray) -> float:
    """Area over convex-hull area: 1 for a convex polygon, small for a spiky one."""
    return abs(area(poly)) / abs(area(convex_hull(poly)))


def deepest_pocket(poly: np.ndarray) -> float:
    """How deep the polygon's deepest pocket is, m (0 for a convex polygon). Every edge of the
    convex hull that is not an edge of the polygon closes a pocket: the stretch of the ring
    between the edge's two ends. The pocket's depth is the largest distance from that stretch to
    the closing edge (reached at a vertex, since distance to a segment is convex)."""
    poly = np.asarray(poly, np.float64)
    n = len(poly)
    hull = sorted(hull_indices(poly))  # the ring is counter-clockwise, so its hull vertices keep ring order
    deepest = 0.0
    for a, b in zip(hull, hull[1:] + [hull[0] + n]):
        chain = poly[np.arange(a, b + 1) % n]
        p, q = chain[0], chain[-1]
        e = q - p
        t = np.clip((chain - p) @ e / max(e @ e, 1e-300), 0.0, 1.0)
        deepest = max(deepest, float(np.linalg.norm(chain - (p + t[:, None] * e), axis=1).max()))
    return deepest


def grid_centres(map_size: float, cell: float) -> np.ndarray:
    """Cell centres of a square raster over [0, map_size]² -> (n*n, 2), row-major in y."""
    n = int(round(map_size / cell))
    c = (np.arange(n) + 0.5) * (map_size / n)
    xx, yy = np.meshgrid(c, c)
    return np.stack([xx.ravel(), yy.ravel()], -1)


def occupancy(polys: list[np.ndarray], map_size: float, cell: float = 0.05) -> np.ndarray:
    """(n, n) bool raster of the union of `polys` inside the map (cell centres tested)."""
    n = int(round(map_size / cell))
    pts = grid_centres(map_size, cell)
    occ = np.zeros(len(pts), bool)
    for poly in polys:
        lo, hi = poly.min(0), poly.max(0)
        near = np.all((pts >= lo) & (pts <= hi), axis=1)
        if near.any():
            occ[near] |= Path(poly).contains_points(pts[near])
    return occ.reshape(n, n)


def polygons(states, i: int, static_only: bool = False) -> list[np.ndarray]:
    """The active obstacles of map i of a batch of `EnvState`s (NumPy arrays) as float64 rings,
    padding dropped; with `static_only`, the dynamic obstacles (`states.dynamic`) dropped too."""
    out = []
    keep = np.asarray(states.active[i], bool)
    if static_only:
        keep = keep & ~np.asarray(states.dynamic[i], bool)
    for j in np.flatnonzero(keep):
        n = int(states.num_vertices[i, j])
        out.append(np.asarray(states.centres[i, j], np.float64) + np.asarray(states.shapes[i, j, :n], np.float64))
    return out


def covered(states, map_size: float, cell: float = 0.05) -> np.ndarray:
    """(num_maps,) covered fraction of each map of a batch of `EnvState`s (union inside the map)."""
    return np.array([occupancy(polygons(states, i), map_size, cell).mean() for i in range(states.pos.shape[0])])


QUAD_SEGS = 32  # buffer segments per quarter circle in `reachable`


def buffer_excess(radius: float, quad_segs: int = QUAD_SEGS) -> float:
    """How far `reachable`'s grown obstacles may reach past the exact offset by `radius`, m."""
    return radius * (1.0 / np.cos(np.pi / (2 * quad_segs)) - 1.0)


def reachable(polys: list[np.ndarray], map_size: float, radius: float, start, goal, goal_radius: float,
              quad_segs: int = QUAD_SEGS) -> bool:
    """Can a disk of `radius` move from `start` to within `goal_radius` of `goal` among `polys`?
    Exact geometry (shapely >= 2.0, imported here, so only this function needs it), no raster.

    The free set of the disk's centre is the open square (radius, map_size - radius)² minus the
    union of the polygons grown by `radius` (their closed offsets): a centre exactly `radius` from
    an obstacle or a wall touches it, and the environment counts touching as a collision. The map
    is solvable iff the connected component of the free set that holds `start` has a point within
    `goal_radius` of `goal` (the environment's goal test is `|pos - goal| <= goal_radius`), i.e.
    iff that component's distance to `goal` is below `goal_radius` (a nearest point of its closure
    at a positive distance lies on its boundary, which is not free). A `start` that is not free
    is not solvable. Parts of a MultiPolygon that touch at a point are separate components, so a
    gap exactly 2·radius wide is closed.

    Tolerance, towards "closed" only: GEOS approximates each round join of a buffer by chords whose
    ends lie on the circle, so its buffer is inscribed in the true offset, slightly smaller. The
    chords span at most 1.5 quanta of π/(2·quad_segs) each (GEOS rounds the number of chords), so
    buffering by radius / cos(π/(2·quad_segs)) puts every chord at least `radius` from the
    polygon: the grown obstacles contain the exact offset and exceed it by at most
    radius·(1/cos(π/(2·quad_segs)) - 1), 0.24 mm for a 0.2 m disk at quad_segs = 32. A map called
    open is open; a map called closed is open at most through a gap less than 0.5 mm wider than
    the disk. (GEOS also fills concavities shallower than 1% of the buffer distance before
    buffering, which again only grows the obstacles.)"""
    shapely = _shapely()
    home = _home_component(polys, map_size, radius, start, quad_segs)
    return home is not None and bool(
        shapely.distance(home, shapely.points(float(goal[0]), float(goal[1]))) < goal_radius)


def _shapely():
    """shapely, or an error that names the extra that installs it."""
    try:
        import shapely
    except ImportError:
        raise ImportError("jaxnav.env.mapstats.reachable and shortest_path_length need shapely >= 2.0: "
                          "pip install 'jaxnav[mapstats]'") from None
    return shapely


def _home_component(polys, map_size: float, radius: float, start, quad_segs: int):
    """The connected component of the disk centre's free set (see `reachable`) that holds
    `start`, a shapely Polygon, or None when `start` is not free."""
    shapely = _shapely()

    grown = radius + buffer_excess(radius, quad_segs)
    free = shapely.box(radius, radius, map_size - radius, map_size - radius)
    if polys:
        rings = np.array([shapely.polygons(np.asarray(p, np.float64)) for p in polys])
        bad = ~shapely.is_valid(rings)  # a generated star polygon is simple; repair anything else
        if bad.any():
            rings[bad] = shapely.make_valid(rings[bad])
        free = shapely.difference(free, shapely.union_all(shapely.buffer(rings, grown, quad_segs=quad_segs)))
    parts = shapely.get_parts(free)
    home = parts[shapely.contains_xy(parts, float(start[0]), float(start[1]))] if len(parts) else parts
    return home[0] if len(home) else None  # interiors are disjoint: at most one holds start


def shortest_path_length(polys: list[np.ndarray], map_size: float, radius: float, start, goal,
                         goal_radius: float, quad_segs: int = 8) -> float:
    """The length of the shortest path of a disk of `radius` from `start` to within `goal_radius`
    of `goal` among `polys`, float64, inf when `reachable` is False. A visibility graph on the
    vertices of the free component that holds `start` (the free set as in `reachable`, its round
    joins by `quad_segs` chords per quarter circle): a shortest path in a polygonal domain bends
    only at its reflex vertices, and its last leg runs straight to the goal disk. O(n²) segment
    tests for n vertices: meant for hand-built maps and samples, not for thousands of maps.

    The chords make the grown obstacles at most radius·(1/cos(π/(2·quad_segs)) - 1) wider than
    the exact offset (2 mm at 0.2 m and 8 segments), which lengthens a path round a corner by
    less than that per corner."""
    shapely = _shapely()
    home = _home_component(polys, map_size, radius, start, quad_segs)
    g = np.asarray(goal, np.float64)
    if home is None or shapely.distance(home, shapely.points(*g)) >= goal_radius:
        return float("inf")
    rings = [home.exterior] + list(home.interiors)
    verts = np.concatenate([np.asarray(r.coords)[:-1] for r in rings])
    pts = np.concatenate([np.asarray(start, np.float64)[None], verts])  # node 0 is the start
    n = len(pts)
    region = home.buffer(1e-9)  # a leg along the boundary counts as inside
    shapely.prepare(region)
    i, j = np.triu_indices(n, 1)
    lines = shapely.linestrings(np.stack([pts[i], pts[j]], 1))
    seen = shapely.covers(region, lines)
    dist = np.full((n, n), np.inf)
    d = np.linalg.norm(pts[i] - pts[j], axis=1)
    dist[i[seen], j[seen]] = dist[j[seen], i[seen]] = d[seen]
    # Last legs: straight from a node towards the goal, ending on the goal disk.
    to_g = np.linalg.norm(pts - g, axis=1)
    end = np.where(to_g[:, None] > goal_radius, g + (pts - g) * (goal_radius / np.maximum(to_g, 1e-12))[:, None], pts)
    last = (to_g <= goal_radius) | shapely.covers(region, shapely.linestrings(np.stack([pts, end], 1)))
    leg = np.where(last, np.maximum(to_g - goal_radius, 0.0), np.inf)
    # Dijkstra from the start over the dense graph.
    best, done = np.full(n, np.inf), np.zeros(n, bool)
    best[0] = 0.0
    for _ in range(n):
        k = int(np.argmin(np.where(done, np.inf, best)))
        if not np.isfinite(best[k]):
            break
        done[k] = True
        best = np.minimum(best, best[k] + dist[k])
    return float(np.min(best + leg))


# The repository (a checkout with jaxnav installed editable): `provenance` asks git about it.
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def provenance() -> str:
    """Date, commit (marked when the code differs from it) and CPU model of this run."""
    git = lambda *a: subprocess.run(["git", *a], cwd=_ROOT, capture_output=True, text=True).stdout.strip()
    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    if git("status", "--porcelain", "--untracked-files=no", "--", "jaxnav", "scripts"):
        commit += " with uncommitted changes"
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{datetime.date.today().isoformat()}, commit {commit}, CPU {cpu}"
