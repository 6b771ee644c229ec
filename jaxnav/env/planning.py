"""Planning on a level's static obstacles: which nodes a UAV disk may use, whether the goal can be
reached at all, and how far it is. Jittable and vmappable; knows nothing of RL.

**Solvable**, defined: some point within `goal_radius` of the goal is connected to the start inside
the set of UAV centres whose clearance to every static obstacle and to the walls exceeds
`uav_radius`. Everything here stays on the safe side of that: a map called reachable is solvable,
and a path length is the length of a real path, never shorter than the shortest one.

**The lattice.** `nodes` × `nodes` points at the cell centres of a square raster over the map,
node (i, j) at (x_j, y_i) = ((j + ½)h, (i + ½)h), h = L/nodes (10 cm on the 10 m map with `NODES`).
A node is **free** when its exact distance to every static obstacle edge and to the walls exceeds
`uav_radius + margin`, with `margin` = h/√2 by default (nodes deep inside an obstacle are free
too, but sealed off: see `free_words`). Then
the segment between two free 8-neighbours is clear (each of its points lies within h/√2 of an end,
and clearance is 1-Lipschitz), and so is a knight's move (2, 1) whose two middle nodes are also
free (each of its points lies within 0.56h of one of its four nodes). So every lattice path is a
path of the disk, and a lattice that connects start and goal proves the map solvable. The start
joins the lattice at every free node nearer than `c_s + margin - uav_radius`, c_s its exact
clearance (the same Lipschitz argument on the joining segment).

**Over-closing.** A gap is passed on the lattice only when it is wider than about the disk's
diameter plus 2h/√2 (14 cm with `NODES`), so a map whose only way runs through a gap barely wider
than the disk is called closed. v1's maps often are. Of the maps the exact check
(`jaxnav.env.mapstats.reachable`) calls open, the lattice calls open 96-100% on every v0 scenario
but only 72% (static3) to 98% (dynamic) on v1's at 100 nodes, 64-96% at 64 (1,000 maps each,
`python scripts/planning_check.py`, `results/planning_check.md`); on 400 other `training-v1` maps
it was 86.7% at 100 nodes, 90.3% at 128 and 92.5% at 256, and most of the maps it missed close
when the disk grows by 2-5 cm. It never called a closed map open.

**Cost.** The free raster is built row by row: each (row, edge) pair gives the interval of the
row within reach of the edge (a capsule's cross-section), written as bit masks of 32 columns per
word. That is O(rows × edges) work instead of O(rows × columns × edges) for every node's distance
to every edge. The flood fill then runs on the packed words (32 nodes per operation).

**Path length** (`goal_distance_field`, `shortest_path_length`): shortest distances (Bellman-Ford's
fixed point, reached by Gauss-Seidel row sweeps) over the 16-neighbour lattice (axis, diagonal and
knight's moves), from the free nodes inside the goal disk.
Known error: ℓ̂ ≥ ℓ* always (a real path); on a straight line in open space the 16-neighbour metric
exceeds the Euclidean length by at most 2.7% (at the angle between two move directions), plus at
most about h at each end where the path joins the lattice; near obstacles the lattice may detour
by the over-closing margin. `tests/test_planning.py` checks known-answer maps.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.env import geometry

NODES = 100  # lattice nodes per axis: h = 10 cm on the 10 m map
EPS = 1e-4  # m added to every clearance threshold, so float32 rounding cannot open a closed gap
_FULL = np.uint32(0xFFFFFFFF)  # numpy, not jnp: a jnp constant here would start the XLA backend at import


def spacing(params, nodes: int = NODES) -> float | jax.Array:
    """The lattice spacing h = L / nodes, m."""
    return params.map_size / nodes


def node_coords(params, nodes: int = NODES) -> jax.Array:
    """(nodes,) the x of the lattice's columns (equally the y of its rows): (j + ½)·h."""
    return (jnp.arange(nodes, dtype=jnp.float32) + 0.5) * spacing(params, nodes)


def _static_rings(level):
    """Absolute vertices of the static obstacles (M, V, 2) and which slots are static obstacles (M,)."""
    return level.centres[:, None, :] + level.shapes, level.active & ~level.dynamic


def clearance(level, params, points: jax.Array) -> jax.Array:
    """Exact distance from each point (P, 2) to the nearest static obstacle edge or wall, and
    negative (minus that distance) inside an obstacle -> (P,)."""
    verts, static = _static_rings(level)
    dist, inside = jax.vmap(geometry.polygon_clearance, in_axes=(None, 0))(points, verts)  # (M, P)
    dist = jnp.where(static[:, None], dist, jnp.inf)
    inside = jnp.any(static[:, None] & inside, axis=0)
    L = params.map_size
    walls = jnp.minimum(jnp.min(points, axis=-1), jnp.min(L - points, axis=-1))
    c = jnp.minimum(jnp.min(dist, axis=0), walls)
    return jnp.where(inside | (walls < 0), -jnp.abs(c), c)


# ---------------------------------------------------------------- bit masks of lattice rows


def words(nodes: int) -> int:
    """Words (32 nodes each) per packed lattice row."""
    return -(-nodes // 32)


def _span_mask(lo, hi, nodes: int):
    """Bit masks (..., W) uint32 of the columns j with lo <= j <= hi (int arrays (...))."""
    W = words(nodes)
    base = 32 * jnp.arange(W)
    a = jnp.clip(lo[..., None] - base, 0, 32)  # first bit in each word (32: none)
    b = jnp.clip(hi[..., None] - base, -1, 31)  # last bit in each word (-1: none)
    from_a = jnp.where(a < 32, _FULL << jnp.minimum(a, 31).astype(jnp.uint32), jnp.uint32(0))
    upto_b = jnp.where(b >= 0, _FULL >> (31 - jnp.maximum(b, 0)).astype(jnp.uint32), jnp.uint32(0))
    return from_a & upto_b


def pack(mask: jax.Array) -> jax.Array:
    """(nodes, nodes) bool -> (nodes, W) uint32: bit b of word k of row i is column 32k + b."""
    n = mask.shape[-1]
    W = words(n)
    bits = jnp.pad(mask, [(0, 0)] * (mask.ndim - 1) + [(0, 32 * W - n)]).reshape(mask.shape[:-1] + (W, 32))
    return jnp.sum(bits.astype(jnp.uint32) << jnp.arange(32, dtype=jnp.uint32), axis=-1, dtype=jnp.uint32)


def unpack(words: jax.Array, nodes: int) -> jax.Array:
    """(..., W) uint32 -> (..., nodes) bool, the inverse of `pack`."""
    bits = (words[..., None] >> jnp.arange(32, dtype=jnp.uint32)) & 1
    return bits.reshape(words.shape[:-1] + (-1,))[..., :nodes].astype(bool)


def _capsule_rows(p, q, y, R):
    """The x-interval of row y within distance R of segment p -> q: lo, hi (hi < lo: empty).
    p, q (..., 2), y (rows,) -> (..., rows). The capsule is convex, so the union of the cross
    sections of its two end disks and its middle rectangle is one interval."""
    px, py, qx, qy = p[..., 0:1], p[..., 1:2], q[..., 0:1], q[..., 1:2]
    inf = jnp.float32(jnp.inf)

    def disk(cx, cy):
        d2 = R * R - (y - cy) ** 2
        w = jnp.sqrt(jnp.maximum(d2, 0.0))
        return jnp.where(d2 >= 0, cx - w, inf), jnp.where(d2 >= 0, cx + w, -inf)

    def solve(a, lo, hi):  # {u : lo <= a·u <= hi}
        safe = jnp.where(a == 0, 1.0, a)
        u0, u1 = lo / safe, hi / safe
        whole = (lo <= 0) & (hi >= 0)
        return (jnp.where(a > 0, u0, jnp.where(a < 0, u1, jnp.where(whole, -inf, inf))),
                jnp.where(a > 0, u1, jnp.where(a < 0, u0, jnp.where(whole, inf, -inf))))

    ex, ey = qx - px, qy - py
    len2 = ex * ex + ey * ey
    dy = y - py
    # u = x - px: along the segment 0 <= e·(u, dy) <= |e|², across it |e × (u, dy)| <= R|e|.
    s_lo, s_hi = solve(ex, -ey * dy, len2 - ey * dy)
    rl = R * jnp.sqrt(len2)
    t_lo, t_hi = solve(-ey, -ex * dy - rl, -ex * dy + rl)
    rect = len2 > 0
    r_lo = jnp.where(rect, px + jnp.maximum(s_lo, t_lo), inf)
    r_hi = jnp.where(rect, px + jnp.minimum(s_hi, t_hi), -inf)
    r_hi = jnp.where(r_hi >= r_lo, r_hi, -inf)
    a_lo, a_hi = disk(px, py)
    b_lo, b_hi = disk(qx, qy)
    return jnp.minimum(jnp.minimum(a_lo, b_lo), r_lo), jnp.maximum(jnp.maximum(a_hi, b_hi), r_hi)


def free_words(level, params, margin=None, nodes: int = NODES) -> jax.Array:
    """The free lattice nodes, packed -> (nodes, W) uint32 (`pack`'s layout): farther than
    `uav_radius + margin` from every static obstacle edge and from the walls. `margin` defaults
    to h/√2, which makes every 8-neighbour move between free nodes clear.

    Nodes deep inside an obstacle (farther than that from its boundary) count as free too: the
    blocked band along the boundary seals them off, since a move between free nodes cannot cross
    an edge, so no lattice path from a start outside the obstacles reaches them. Skipping the
    interior test halves the work of a reset in world v2."""
    h = spacing(params, nodes)
    margin = h / math.sqrt(2.0) if margin is None else margin
    R = params.uav_radius + margin + EPS
    y = node_coords(params, nodes)
    verts, static = _static_rings(level)
    nxt = jnp.roll(verts, -1, axis=1)
    col = lambda x: x / h - 0.5  # x -> fractional column index
    # Columns within R of an edge: ceil(col(lo)) .. floor(col(hi)).
    lo, hi = _capsule_rows(verts, nxt, y, R)  # (M, V, rows)
    big = jnp.float32(4 * nodes)
    j_lo = jnp.ceil(jnp.clip(col(lo), -big, big)).astype(jnp.int32)
    j_hi = jnp.floor(jnp.clip(col(hi), -big, big)).astype(jnp.int32)
    j_hi = jnp.where(static[:, None, None], j_hi, -1)  # no columns for an empty slot or a moving obstacle
    near = _span_mask(j_lo, j_hi, nodes)  # (M, V, rows, W)
    blocked = jax.lax.reduce(near, jnp.uint32(0), jax.lax.bitwise_or, (0, 1))  # (rows, W)
    # Walls: columns and rows whose coordinate is within R of an edge of the map.
    L = params.map_size
    ok = (y > R) & (y < L - R)
    idx = jnp.arange(nodes)
    wall_cols = _span_mask(jnp.min(jnp.where(ok, idx, nodes)), jnp.max(jnp.where(ok, idx, -1)), nodes)
    return jnp.where(ok[:, None], wall_cols & ~blocked, jnp.uint32(0))


def free_nodes(level, params, margin=None, nodes: int = NODES) -> jax.Array:
    """`free_words` unpacked -> (nodes, nodes) bool, row i at y_i, column j at x_j."""
    return unpack(free_words(level, params, margin, nodes), nodes)


def _start_join(level, params, margin, nodes: int, start=None) -> jax.Array:
    """The nodes a start (default `level.start`) joins the lattice at -> (nodes, nodes) bool
    (before the free test)."""
    h = spacing(params, nodes)
    margin = h / math.sqrt(2.0) if margin is None else margin
    start = level.start if start is None else start
    c_s = clearance(level, params, start[None])[0]
    xy = node_coords(params, nodes)
    d = jnp.sqrt((xy[None, :] - start[0]) ** 2 + (xy[:, None] - start[1]) ** 2)
    return d < c_s + margin - params.uav_radius - EPS


def _goal_nodes(level, params, nodes: int) -> jax.Array:
    """Nodes within goal_radius of the goal -> (nodes, nodes) bool."""
    xy = node_coords(params, nodes)
    d2 = (xy[None, :] - level.goal[0]) ** 2 + (xy[:, None] - level.goal[1]) ** 2
    return d2 <= params.goal_radius**2


def _dilate(x: jax.Array) -> jax.Array:
    """8-neighbour dilation of packed rows (rows, W)."""
    up = (x << 1) | jnp.pad(x[:, :-1] >> 31, ((0, 0), (1, 0)))  # towards higher columns
    down = (x >> 1) | jnp.pad(x[:, 1:] << 31, ((0, 0), (0, 1)))
    row = x | up | down
    return row | jnp.pad(row[:-1], ((1, 0), (0, 0))) | jnp.pad(row[1:], ((0, 1), (0, 0)))


def _bit_reverse(x: jax.Array) -> jax.Array:
    """Each uint32 word's bits in reverse order."""
    for k, m in ((1, 0x55555555), (2, 0x33333333), (4, 0x0F0F0F0F), (8, 0x00FF00FF)):
        m = jnp.uint32(m)
        x = ((x >> k) & m) | ((x & m) << k)
    return (x >> 16) | (x << 16)


def _runs_up(s: jax.Array, f: jax.Array) -> jax.Array:
    """Within each word, the bits of `f` in a run of ones of `f` at or above a bit of `s` (s ⊆ f):
    adding s to f carries through the run above each seed, flipping it."""
    return f & (((f + s) ^ f) | s)


def _fill_rows(x: jax.Array, free: jax.Array) -> jax.Array:
    """Grow x (rows, W) along the runs of `free` within each row's words, both ways."""
    x = _runs_up(x, free)
    return _bit_reverse(_runs_up(_bit_reverse(x), _bit_reverse(free)))


def _fill_columns(x: jax.Array, free: jax.Array) -> jax.Array:
    """Grow x (rows, W) along the vertical runs of `free`, both ways: the recurrence
    r_i = (r_{i-1} & free_i) | x_i is an associative scan over rows."""
    def op(a, b):  # (A, B) then (A', B'): r -> (r & A & A') | (B & A') | B'
        return a[0] & b[0], (a[1] & b[0]) | b[1]

    up = jax.lax.associative_scan(op, (free, x))[1]
    return jax.lax.associative_scan(op, (free, up), reverse=True)[1]


def flood_fill(free: jax.Array, seed: jax.Array, stop: jax.Array | None = None) -> jax.Array:
    """The free nodes 8-connected to `seed` -> packed (rows, W). free, seed, stop: packed (rows, W);
    with `stop`, the fill may end as soon as it meets a node of `stop` (then it is partial).

    Each round grows the set by one 8-neighbour step, then along whole vertical runs of free
    nodes (a scan over rows) and whole horizontal runs within each word (carry tricks), so the
    rounds needed grow with the number of turns of the way, not its length in nodes."""
    stop = jnp.zeros_like(free) if stop is None else stop

    def cond(c):
        x, changed = c
        return changed & ~jnp.any(x & stop)

    def body(c):
        x, _ = c
        y = _fill_rows(_fill_columns(_dilate(x) & free, free), free)
        return y, jnp.any(y != x)

    return jax.lax.while_loop(cond, body, (seed & free, jnp.bool_(True)))[0]


def start_regions(level, params, starts: jax.Array, nodes: int = NODES) -> jax.Array:
    """For each of the points `starts` (S, 2), the free nodes 8-connected to its joining nodes,
    packed -> (S, nodes, W): every node of it is the end of a real path of the disk from there.
    The free raster is built once for all of them."""
    free = free_words(level, params, None, nodes)
    seeds = jax.vmap(lambda p: pack(_start_join(level, params, None, nodes, p)))(starts)
    return jax.vmap(flood_fill, in_axes=(None, 0))(free, seeds)


def node_reached(region: jax.Array, points: jax.Array, params, nodes: int = NODES) -> jax.Array:
    """Whether the node nearest each point (P, 2) is in `region` (packed) -> (P,) bool. The nearest
    node lies within h/√2 of the point, so for a goal a reached nearest node proves the goal disk
    reachable when h/√2 <= goal_radius."""
    ij = jnp.clip(jnp.floor(points / spacing(params, nodes)).astype(jnp.int32), 0, nodes - 1)
    word = region[ij[:, 1], ij[:, 0] // 32]
    return ((word >> (ij[:, 0] % 32).astype(jnp.uint32)) & 1).astype(bool)


def reachable(level, params, nodes: int = NODES) -> jax.Array:
    """Whether the lattice proves the level solvable: a free node within goal_radius of the goal
    is 8-connected to the start's nodes -> () bool. Never True for an unsolvable level."""
    free = free_words(level, params, None, nodes)
    goal = pack(_goal_nodes(level, params, nodes)) & free
    fill = flood_fill(free, pack(_start_join(level, params, None, nodes)), goal)
    return jnp.any(fill & goal)


# ---------------------------------------------------------------- geodesic distances

# The 16 moves (di, dj) and the middle nodes a knight's move needs free.
_AXIS_DIAG = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]
_KNIGHT = [(a * s, b * t) for a, b in ((1, 2), (2, 1)) for s in (-1, 1) for t in (-1, 1)]


def _shift(x, di: int, dj: int, fill):
    """y[i, j] = x[i + di, j + dj], `fill` outside."""
    n = x.shape[0]
    x = jnp.pad(x, ((abs(di), abs(di)), (abs(dj), abs(dj))), constant_values=fill)
    return x[abs(di) + di: abs(di) + di + n, abs(dj) + dj: abs(dj) + dj + x.shape[1] - 2 * abs(dj)]


def _moves(free: jax.Array, h):
    """[(di, dj, length, allowed (n, n) bool)] of the 16 moves from each node to node (i+di, j+dj)."""
    out = []
    for di, dj in _AXIS_DIAG + _KNIGHT:
        ok = free & _shift(free, di, dj, False)
        if abs(di) + abs(dj) == 3:  # a knight's move: the two nodes it passes between
            si, sj = (di // 2, dj) if abs(di) == 2 else (di, dj // 2)
            mi, mj = (di // 2, 0) if abs(di) == 2 else (0, dj // 2)
            ok = ok & _shift(free, mi, mj, False) & _shift(free, si, sj, False)
        out.append((di, dj, h * math.hypot(di, dj), ok))
    return out


def _row_pass(d: jax.Array, cost: jax.Array) -> jax.Array:
    """a_j = min(d_j, a_{j-1} + cost_j) along the last axis (cost_j of the move from j to j-1, inf
    where it is not allowed): a whole row in one associative scan of (min, +) affine maps."""

    def chain(x, y):
        (c1, d1), (c2, d2) = x, y
        return c1 + c2, jnp.minimum(d2, d1 + c2)

    return jax.lax.associative_scan(chain, (cost, d), axis=-1)[1]


def _relax(free: jax.Array, sources: jax.Array, h) -> jax.Array:
    """Shortest lattice distances from `sources` over the 16 moves -> (n, n), inf unreached.

    Gauss-Seidel row sweeps: down the rows, each row first pulls from the two rows before it
    (already final in this sweep), then along itself both ways (`_row_pass`); then the same up
    the rows; repeated until a sweep pair changes nothing. The fixed point is Bellman-Ford's;
    a sweep pair carries a path across the whole map, so a few pairs converge where plain
    relaxation needs one step per node of the path: 10-13x faster on v1's maps at 100 nodes
    (2026-12-22, AMD EPYC), the same distances to float32 rounding."""
    inf = jnp.float32(jnp.inf)
    cost = {(di, dj): jnp.where(ok, w, inf).astype(jnp.float32) for di, dj, w, ok in _moves(free, h)}
    n = free.shape[0]

    def sweep(d, up: bool):
        order = (lambda x: x[::-1]) if up else (lambda x: x)
        pulls = [m for m in cost if (m[0] > 0 if up else m[0] < 0)]  # from rows swept before

        def row(done, x):
            before1, before2 = done
            r, c = x
            for di, dj in pulls:
                src = before1 if abs(di) == 1 else before2
                r = jnp.minimum(r, _shift(src[None], 0, dj, inf)[0] + c[di, dj])
            r = _row_pass(r, c[0, -1])
            r = _row_pass(r[::-1], c[0, 1][::-1])[::-1]
            return (r, before1), r

        costs = {m: order(cost[m]) for m in pulls + [(0, -1), (0, 1)]}
        _, out = jax.lax.scan(row, (jnp.full(n, inf), jnp.full(n, inf)), (order(d), costs))
        return order(out)

    def body(c):
        d, _ = c
        e = sweep(sweep(d, False), True)
        return e, jnp.any(e < d)

    d0 = jnp.where(sources & free, 0.0, inf).astype(jnp.float32)
    return jax.lax.while_loop(lambda c: c[1], body, (d0, jnp.bool_(True)))[0]


def goal_distance_field(level, params, margin=None, nodes: int = NODES) -> jax.Array:
    """Geodesic distance (m) from each node to the goal disk along the 16-neighbour lattice of
    nodes free at `margin` (default h/√2; a larger one keeps paths farther from obstacles)
    -> (nodes, nodes) float32, row i at y_i, column j at x_j; inf where not connected."""
    h = spacing(params, nodes)
    if margin is not None:
        margin = jnp.maximum(margin, h / math.sqrt(2.0))  # below h/√2 a lattice move could touch
    free = free_nodes(level, params, margin, nodes)
    return _relax(free, _goal_nodes(level, params, nodes), h)


def shortest_path_length(level, params, nodes: int = NODES) -> jax.Array:
    """ℓ̂, the length of the shortest lattice path from the start to the goal disk -> () float32,
    inf when `reachable` is False. ℓ̂ ≥ ℓ* (see the module docstring for the error bound)."""
    field = goal_distance_field(level, params, None, nodes)
    xy = node_coords(params, nodes)
    d = jnp.sqrt((xy[None, :] - level.start[0]) ** 2 + (xy[:, None] - level.start[1]) ** 2)
    join = _start_join(level, params, None, nodes)
    return jnp.min(jnp.where(join, d + field, jnp.inf))
