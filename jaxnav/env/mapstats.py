"""Geometry of generated maps, measured independently of the environment's JAX code.

NumPy float64 throughout, and the rasteriser is matplotlib's point-in-path test, so these figures
check `jaxnav.env.worlds` rather than repeat it. Used by `scripts/world_stats.py` to fix and report
the world settings (solidity, pockets, covered fraction, reachability).

A polygon here is `(n, 2)` float64, its ring without padding.
"""
from __future__ import annotations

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


def polygons(states, i: int) -> list[np.ndarray]:
    """The active obstacles of map i of a batch of `EnvState`s (NumPy arrays) as float64 rings,
    padding dropped."""
    out = []
    for j in np.flatnonzero(states.active[i]):
        n = int(states.num_vertices[i, j])
        out.append(np.asarray(states.centres[i, j], np.float64) + np.asarray(states.shapes[i, j, :n], np.float64))
    return out


def covered(states, map_size: float, cell: float = 0.05) -> np.ndarray:
    """(num_maps,) covered fraction of each map of a batch of `EnvState`s (union inside the map)."""
    return np.array([occupancy(polygons(states, i), map_size, cell).mean() for i in range(states.pos.shape[0])])


def reachable(occ: np.ndarray, map_size: float, radius: float, start, goal) -> bool:
    """Can a disk of `radius` move from `start` to `goal` through the free cells of `occ`?
    Conservative to one cell: the disk's centre may use a cell whose centre is more than
    `radius` from every occupied cell centre and from the walls (4-connected flood fill)."""
    n = occ.shape[0]
    cell = map_size / n
    k = int(np.ceil(radius / cell))
    blocked = np.zeros_like(occ)
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            if (dx * dx + dy * dy) * cell * cell > radius * radius:
                continue
            shifted = np.zeros_like(occ)
            ys, yd = slice(max(dy, 0), n + min(dy, 0)), slice(max(-dy, 0), n + min(-dy, 0))
            xs, xd = slice(max(dx, 0), n + min(dx, 0)), slice(max(-dx, 0), n + min(-dx, 0))
            shifted[yd, xd] = occ[ys, xs]
            blocked |= shifted
    centres = (np.arange(n) + 0.5) * cell
    near_wall = (centres < radius) | (centres > map_size - radius)
    blocked |= near_wall[:, None] | near_wall[None, :]
    free = ~blocked
    cell_of = lambda p: (min(int(p[1] / cell), n - 1), min(int(p[0] / cell), n - 1))
    s, g = cell_of(start), cell_of(goal)
    if not (free[s] and free[g]):
        return False
    reached = np.zeros_like(free)
    reached[s] = True
    while True:
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= free
        if grown[g]:
            return True
        if (grown == reached).all():
            return False
        reached = grown
