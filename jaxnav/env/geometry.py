"""Planar geometry for the navigation world: polygons, distances, crossings, ray casting.

Pure float32 functions of arrays; nothing here knows about RL. Every function works on a single
instance and is meant to be `jax.vmap`-ed by the caller.

Conventions
-----------
* A segment is a `(2, 2)` array `[[x0, y0], [x1, y1]]`; a set of segments is `(E, 2, 2)` with a
  boolean `mask (E,)` saying which ones exist.
* A polygon is `vertices (V, 2)` with `num_vertices` (an int, `3 <= n <= V`): the first `n`
  rows are its ring in counter-clockwise order and rows `n..V-1` repeat vertex 0. With that
  padding, edge i is simply vertex i -> vertex (i + 1) mod V (padded edges have zero length),
  so no gather is needed on the hot path.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav._jaxutil import threefry, varying_like

# Below this |cross|, a segment's supporting line is treated as passing through the ray origin.
_COLLINEAR_EPS = 1e-12


def polygon_edges(vertices: jax.Array, num_vertices: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Edges of a padded polygon ring.

    vertices (V, 2), num_vertices () int -> segments (V, 2, 2), mask (V,).
    Edge i joins vertex i to vertex i+1 (vertex 0 for the last real one); padded edges are masked.
    """
    segments = jnp.stack([vertices, jnp.roll(vertices, -1, axis=0)], axis=1)
    return segments, jnp.arange(vertices.shape[0]) < num_vertices


def polygon_area(vertices: jax.Array, num_vertices: jax.Array) -> jax.Array:
    """Signed shoelace area of a padded polygon (positive when counter-clockwise). -> ()"""
    seg, mask = polygon_edges(vertices, num_vertices)
    cross = seg[:, 0, 0] * seg[:, 1, 1] - seg[:, 0, 1] * seg[:, 1, 0]
    return 0.5 * jnp.sum(jnp.where(mask, cross, 0.0))


def star_polygon(
    key: jax.Array,
    area: jax.Array,
    num_vertices: jax.Array,
    max_vertices: int,
    irregularity: float | jax.Array = 0.5,
    spikiness: float | jax.Array = 0.4,
    radius_min: float | jax.Array = 0.2,
    radius_max: float | jax.Array = 2.0,
) -> jax.Array:
    """A random polygon, star-shaped about the origin, scaled to an exact area.

    Vertices sit at sorted random angles (gaps drawn from `[1 - irregularity, 1 + irregularity]`
    before normalising to 2π) with radii `1 + spikiness * N(0, 1)` clipped to
    `[radius_min, radius_max]` (relative to the unit radius, before scaling); the ring is
    then scaled about the origin to `area`. A low floor and a high spikiness give deep pockets
    between the spikes (world v1). Star-shaped about the origin means simple, so the
    shoelace area is the true area.

    key, area (), num_vertices () int, max_vertices static -> vertices (max_vertices, 2);
    padding rows repeat vertex 0.
    """
    k_gap, k_rad, k_rot = jax.random.split(threefry(key), 3)
    idx = jnp.arange(max_vertices)
    live = idx < num_vertices
    gaps = 1.0 + irregularity * jax.random.uniform(k_gap, (max_vertices,), minval=-1.0, maxval=1.0)
    gaps = jnp.where(live, gaps, 0.0)
    # Angle of vertex i is the sum of the gaps before it, so the ring is sorted by construction.
    angles = (jnp.cumsum(gaps) - gaps) * (2.0 * jnp.pi / jnp.sum(gaps))
    angles = angles + jax.random.uniform(k_rot, (), minval=0.0, maxval=2.0 * jnp.pi)
    radii = jnp.clip(1.0 + spikiness * jax.random.normal(k_rad, (max_vertices,)), radius_min, radius_max)
    verts = radii[:, None] * jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)
    verts = jnp.where(live[:, None], verts, verts[0])
    scale = jnp.sqrt(area / polygon_area(verts, num_vertices))
    return verts * scale


def polygon_clearance(points: jax.Array, vertices: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Distance from each point to a padded polygon's boundary, and whether it is inside.

    points (P, 2), vertices (V, 2) padded with vertex 0 -> distance (P,), inside (P,) bool
    (even-odd rule; a point on the boundary has distance 0).
    The loop over the V edges is unrolled so that XLA fuses it into one elementwise pass over the
    points instead of materialising (P, V) intermediates.
    """
    x, y = points[:, 0], points[:, 1]
    nxt = jnp.roll(vertices, -1, axis=0)
    best = jnp.full(x.shape, jnp.inf, vertices.dtype)
    inside = jnp.zeros(x.shape, bool)
    for e in range(vertices.shape[0]):
        ax, ay = vertices[e, 0], vertices[e, 1]
        ex, ey = nxt[e, 0] - ax, nxt[e, 1] - ay
        len2 = ex * ex + ey * ey
        dx, dy = x - ax, y - ay
        t = jnp.clip((dx * ex + dy * ey) / jnp.where(len2 > 0, len2, 1.0), 0.0, 1.0)
        rx, ry = dx - t * ex, dy - t * ey
        best = jnp.minimum(best, rx * rx + ry * ry)
        straddles = (ay > y) != (nxt[e, 1] > y)
        # x of the edge at the point's height; straddling edges have ey != 0.
        x_at = ax + (y - ay) * ex / jnp.where(straddles, ey, 1.0)
        inside = inside ^ (straddles & (x < x_at))
    return jnp.sqrt(best), inside


def _cross(u: jax.Array, v: jax.Array) -> jax.Array:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segments_cross(p0: jax.Array, p1: jax.Array, segments: jax.Array) -> jax.Array:
    """Does segment p0->p1 (2,), (2,) meet each of `segments` (E, 2, 2)? Touching and collinear
    overlap count as meeting. -> (E,) bool. Division-free, hence NaN-free."""
    q0, q1 = segments[:, 0], segments[:, 1]
    d = p1 - p0
    e = q1 - q0
    o1 = _cross(d, q0 - p0)
    o2 = _cross(d, q1 - p0)
    o3 = _cross(e, p0 - q0)
    o4 = _cross(e, p1 - q0)
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    # All four orientations zero: all four points are collinear (this also covers zero-length
    # segments on the other's line); then they meet iff their bounding boxes overlap.
    collinear = (o1 == 0) & (o2 == 0) & (o3 == 0) & (o4 == 0)
    lo_p, hi_p = jnp.minimum(p0, p1), jnp.maximum(p0, p1)
    lo_q, hi_q = jnp.minimum(q0, q1), jnp.maximum(q0, q1)
    boxes = jnp.all((lo_p <= hi_q) & (lo_q <= hi_p), axis=-1)
    return jnp.where(collinear, boxes, proper)


def cast_rays(
    origin: jax.Array,
    angles: jax.Array,
    segments: jax.Array,
    mask: jax.Array,
    max_range: float | jax.Array,
    unroll: int = 8,
) -> jax.Array:
    """Exact distance along each ray to the first unmasked segment.

    origin (2,), angles (N,), segments (E, 2, 2), mask (E,), max_range () -> (N,) in [0, max_range];
    `max_range` where a ray hits nothing within range.

    With the segment's ends `P, Q` relative to the origin and `w(X) = cross(d, X)` for the ray
    direction `d`, a ray meets the segment iff `w(P) w(Q) <= 0`, at inverse distance
    `(w(Q) - w(P)) / cross(P, Q)` (positive iff in front). Working with inverse distances turns the
    per-(ray, segment) work into four multiply-adds and a compare, with no division, and the
    nearest hit is the largest inverse distance. The loop runs over segments with the rays as the
    vector lane, which XLA's CPU backend vectorises far better than a broadcast (N, E) reduction
    (about 6x here, see bench/env_throughput.py).

    Degenerate geometry, all NaN-free:
    * a ray parallel to a segment misses it;
    * a ray through a vertex hits at the vertex;
    * an origin on a segment gives 0 for every ray (the ray starts on the obstacle);
    * a segment whose line passes through the origin (so a ray can only run along it) is grazed,
      not hit. Inside a closed ring (every obstacle and the map walls) that ray still hits the
      neighbouring edge at the shared vertex, which is the exact answer.
    """
    c, s = jnp.cos(angles), jnp.sin(angles)
    rel = segments - origin
    px, py, qx, qy = rel[:, 0, 0], rel[:, 0, 1], rel[:, 1, 0], rel[:, 1, 1]
    on_segment, inv_cpq = _edge_terms(px, py, qx, qy, mask)
    touching = jnp.any(on_segment)

    def body(best, seg):
        x0, y0, x1, y1, inv = seg
        w0 = c * y0 - s * x0
        w1 = c * y1 - s * x1
        return jnp.maximum(best, jnp.where(w0 * w1 <= 0, (w1 - w0) * inv, 0.0)), None

    best, _ = jax.lax.scan(body, jnp.zeros_like(c), (px, py, qx, qy, inv_cpq), unroll=unroll)
    return _distances(best, touching, max_range)


def cast_rays_rings(
    origin: jax.Array,
    angles: jax.Array,
    rings: jax.Array,
    num_vertices: jax.Array,
    max_range: float | jax.Array,
    num_rings: jax.Array | None = None,
) -> jax.Array:
    """`cast_rays` on closed polygon rings: the same distances in about half the work.

    origin (2,), angles (N,), rings (R, V, 2) padded polygons (this module's convention; winding
    either way), num_vertices (R,) int (0: the ring is absent), max_range (), num_rings () int or
    None -> (N,) in [0, max_range].

    Equal to `cast_rays` on the rings' edges (`polygon_edges`): every (ray, edge) term is the same
    arithmetic and the nearest hit is a max, which does not round (the compiler may still contract
    a product into a multiply-add differently in the two loops: a few float32 ulps at most; the
    environment's v0 digests are unchanged, tests/test_worlds.py). It is faster for two
    reasons. Consecutive edges of a ring share a vertex, so the side of the ray each vertex lies on,
    `w(X)`, is computed once per vertex instead of twice. And only the first `num_rings` rings are
    visited (the rest must be absent): a loop whose length is a traced value, so under `vmap` it
    runs to the batch's largest count, which for a map with fewer obstacles than slots skips the
    empty slots (the environment's obstacles fill the first slots).
    """
    count = rings.shape[0] if num_rings is None else jnp.minimum(num_rings, rings.shape[0])
    return _cast_rings(origin, angles, rings, num_vertices, max_range, count)


@jax.custom_jvp
def _cast_rings(origin, angles, rings, num_vertices, max_range, count):
    c, s = jnp.cos(angles), jnp.sin(angles)
    rel = rings - origin
    nxt = jnp.roll(rel, -1, axis=1)
    px, py, qx, qy = rel[..., 0], rel[..., 1], nxt[..., 0], nxt[..., 1]
    mask = jnp.arange(rings.shape[1]) < num_vertices[:, None]
    on_segment, inv_cpq = _edge_terms(px, py, qx, qy, mask)
    V = rings.shape[1]

    def ring(i, best):
        x, y, inv = px[i], py[i], inv_cpq[i]
        w = [c * y[v] - s * x[v] for v in range(V)]
        for v in range(V):
            w0, w1 = w[v], w[(v + 1) % V]
            best = jnp.maximum(best, jnp.where(w0 * w1 <= 0, (w1 - w0) * inv[v], 0.0))
        return best

    best = jax.lax.fori_loop(0, count, ring, varying_like(jnp.zeros_like(c), c, inv_cpq))
    return _distances(best, jnp.any(on_segment), max_range)


@_cast_rings.defjvp
def _cast_rings_jvp(primals, tangents):
    # A loop of traced length has no reverse mode; the derivative is that of the same loop over
    # every ring (a scan: absent rings add nothing), so gradients flow as through `cast_rays`.
    origin, angles, rings, num_vertices, max_range, _ = primals
    full = lambda o, a, r, m: _cast_rings.fun(o, a, r, num_vertices, m, rings.shape[0])
    t_origin, t_angles, t_rings, _, t_range, _ = tangents
    _, t_out = jax.jvp(full, (origin, angles, rings, max_range), (t_origin, t_angles, t_rings, t_range))
    return _cast_rings(*primals), t_out


def _edge_terms(px, py, qx, qy, mask):
    """Per-edge terms of the casters, for edges P -> Q relative to the ray origin (any shape) ->
    on_segment (the origin lies on the edge), 1/cross(P, Q) (0 where masked or the edge's line
    passes through the origin, so that such an edge is never hit)."""
    cpq = px * qy - py * qx
    through = jnp.abs(cpq) <= _COLLINEAR_EPS * (px * px + py * py + qx * qx + qy * qy)
    on_segment = mask & through & (px * qx + py * qy <= 0)
    return on_segment, jnp.where(mask & ~through, 1.0 / jnp.where(through, 1.0, cpq), 0.0)


def _distances(best, touching, max_range):
    """Largest inverse distance per ray -> distance. The comparison stays in inverse space so that
    a miss returns max_range exactly, never 1/(1/max_range)."""
    in_range = best * max_range > 1.0
    dist = jnp.where(in_range, 1.0 / jnp.where(in_range, best, 1.0), max_range)
    return jnp.where(touching, 0.0, jnp.minimum(dist, max_range))


def nearest_segment(
    origin: jax.Array,
    angles: jax.Array,
    segments: jax.Array,
    mask: jax.Array,
    max_range: float | jax.Array,
) -> jax.Array:
    """Which segment each ray hits first: the index whose distance `cast_rays` reads.

    origin (2,), angles (N,), segments (E, 2, 2), mask (E,), max_range () -> (N,) int32, -1 where
    `cast_rays` reads `max_range` (nothing hit within range).

    The same arithmetic as `cast_rays` (inverse distances, the same degenerate cases), laid out as a
    plain (N, E) array and reduced with an argmax instead of a running max, so the hit/miss decision
    is `cast_rays`' and the named segment lies at `cast_rays`' distance. Equal float32 inverse
    distances go to the lowest index; a ray through a vertex shared by two edges may name either
    (their distances agree to float32 rounding). An origin on an unmasked segment, where
    `cast_rays` reads 0 on every ray, names the first such segment on every ray. Slower than
    `cast_rays` (see its docstring); meant for analysis, not the step.
    """
    c, s = jnp.cos(angles)[:, None], jnp.sin(angles)[:, None]
    rel = segments - origin
    px, py, qx, qy = rel[:, 0, 0], rel[:, 0, 1], rel[:, 1, 0], rel[:, 1, 1]
    on_segment, inv_cpq = _edge_terms(px, py, qx, qy, mask)
    w0 = c * py - s * px  # (N, E)
    w1 = c * qy - s * qx
    inv = jnp.where(w0 * w1 <= 0, (w1 - w0) * inv_cpq, 0.0)
    best = jnp.max(inv, axis=1)
    hit = jnp.maximum(best, 0.0) * max_range > 1.0  # cast_rays' running max starts at 0
    idx = jnp.where(hit, jnp.argmax(inv, axis=1), -1)
    return jnp.where(jnp.any(on_segment), jnp.argmax(on_segment), idx).astype(jnp.int32)
