"""`jaxnav.env.planning`: the conservative lattice on maps whose answer is known, against the exact
check (`mapstats.reachable`, shapely) on a random sample, and under jit and vmap.

The full comparison (thousands of maps per scenario) is `scripts/planning_check.py`, its output
`results/planning_check.md`.
"""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env import levels, mapstats, planning

ENV = jaxnav.NavEnv(world="v1")
P = ENV.default_params  # 10 m map, uav_radius 0.2, goal_radius 0.5
H = planning.spacing(P)


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def level(polys, start, goal):
    return levels.from_polygons(polys, start, goal, ENV.max_obstacles, ENV.max_vertices)


def wall(gap, thick=0.2):
    """A wall across the map at x = 5 with one gap of `gap` m centred at y = 5."""
    a, b = 5.0 - thick / 2, 5.0 + thick / 2
    return [rect(a, 0.0, b, 5.0 - gap / 2), rect(a, 5.0 + gap / 2, b, 10.0)]


def u_trap():
    """A U around (5, 5), 0.4 m thick, its mouth at the top (y = 7), open between x = 3.4 and 6.6."""
    return np.array([[3.0, 3.0], [7.0, 3.0], [7.0, 7.0], [6.6, 7.0], [6.6, 3.4], [3.4, 3.4], [3.4, 7.0],
                     [3.0, 7.0]], np.float64)


reachable = jax.jit(lambda lv: planning.reachable(lv, P))
path_length = jax.jit(lambda lv: planning.shortest_path_length(lv, P))


def exact(polys, start, goal):
    return mapstats.reachable(polys, 10.0, float(P.uav_radius), np.array(start), np.array(goal),
                              float(P.goal_radius))


def test_pack_unpack_round_trip():
    mask = np.random.default_rng(0).random((planning.NODES, planning.NODES)) < 0.5
    words = planning.pack(jnp.asarray(mask))
    assert words.shape == (planning.NODES, -(-planning.NODES // 32)) and words.dtype == jnp.uint32
    np.testing.assert_array_equal(np.asarray(planning.unpack(words, planning.NODES)), mask)


def test_clearance_against_float64():
    lv = level([u_trap(), rect(1, 1, 2, 2)], (8.0, 8.0), (1.0, 9.0))
    pts = np.random.default_rng(1).uniform(0, 10, (400, 2))
    got = np.asarray(planning.clearance(lv, P, jnp.asarray(pts, jnp.float32)))
    shapely = pytest.importorskip("shapely")
    polys = [shapely.Polygon(u_trap()), shapely.Polygon(rect(1, 1, 2, 2))]
    for p, c in zip(pts, got):
        pt = shapely.Point(p)
        d = min([poly.exterior.distance(pt) for poly in polys] + [p[0], p[1], 10 - p[0], 10 - p[1]])
        inside = any(poly.contains(pt) for poly in polys)
        assert c == pytest.approx(-d if inside else d, abs=1e-5)


def test_free_nodes_are_clear_by_the_margin():
    """Every free node is at least r + h/√2 from every edge and wall; every node clear by a little
    more than that is free (inside an obstacle too: sealed off, see `free_words`)."""
    lv = level([u_trap(), rect(1, 1, 2, 2)] + wall(0.8)[:1], (8.0, 8.0), (1.0, 9.0))
    free = np.asarray(planning.free_nodes(lv, P))
    xy = np.asarray(planning.node_coords(P))
    pts = np.stack(np.meshgrid(xy, xy), -1).reshape(-1, 2)  # row i at y_i, column j at x_j
    c = np.asarray(planning.clearance(lv, P, jnp.asarray(pts))).reshape(free.shape)
    need = float(P.uav_radius) + H / math.sqrt(2)
    assert np.all(np.abs(c[free]) > need)
    assert np.all(free[np.abs(c) > need + 1e-3])


def test_empty_map_is_the_straight_line():
    for start, goal in [((2.0, 5.0), (8.0, 5.0)), ((1.5, 1.5), (8.5, 7.0)), ((1.2, 8.8), (8.3, 1.1))]:
        lv = level([], start, goal)
        assert bool(reachable(lv))
        exact_len = math.dist(start, goal) - float(P.goal_radius)
        got = float(path_length(lv))
        # Never shorter than the real path; at most 2.7% longer (16 move directions) plus a node
        # spacing at each end.
        assert exact_len - 1e-4 <= got <= 1.027 * exact_len + 2 * H, (start, goal, got, exact_len)


@pytest.mark.parametrize("gap, expected", [
    (0.0, False), (0.39, False), (0.4, False),  # at most the disk's diameter: closed
    (0.7, True), (1.0, True),  # wider than the disk by more than the lattice's margin: open
])
def test_wall_with_one_gap(gap, expected):
    lv = level(wall(gap), (2.0, 5.0), (8.0, 5.0))
    assert exact(wall(gap), (2.0, 5.0), (8.0, 5.0)) is (gap > 0.4)
    assert bool(reachable(lv)) is expected
    if expected:
        assert 5.5 - 1e-4 <= float(path_length(lv)) <= 5.5 + 2 * H + 0.05
    else:
        assert float(path_length(lv)) == math.inf


def exact_length(polys, start, goal, extra=0.0):
    """ℓ* by the float64 visibility graph, for the disk grown by `extra`."""
    return mapstats.shortest_path_length(polys, 10.0, float(P.uav_radius) + extra, np.array(start), np.array(goal),
                                         float(P.goal_radius))


def check_bound(polys, start, goal):
    """The module's stated bound: ℓ*(r) <= ℓ̂ <= 1.027·ℓ*(r + √2·h) + 2h."""
    got = float(path_length(level(polys, start, goal)))
    lo, hi = exact_length(polys, start, goal), exact_length(polys, start, goal, math.sqrt(2) * H)
    assert lo - 1e-4 <= got <= 1.027 * hi + 2 * H, (got, lo, hi)
    return got, lo


def test_wall_path_goes_through_the_gap():
    """Start and goal off the gap's axis: the path bends at the gap's corners."""
    got, lo = check_bound(wall(1.2), (2.0, 1.0), (8.0, 3.0))
    assert lo > math.dist((2, 1), (8, 3)) - float(P.goal_radius) + 0.5  # the bend is real


def test_u_trap():
    """From the bottom of the U the way out is over its top and round its side."""
    poly = u_trap()
    start, goal = (5.0, 4.0), (5.0, 1.5)  # inside the U; the goal right below it
    assert exact([poly], start, goal)
    assert bool(reachable(level([poly], start, goal)))
    got, lo = check_bound([poly], start, goal)
    assert lo > 10.0  # against 2.0 for the straight line through the U's floor
    closed = [poly, rect(3.4, 6.6, 6.6, 7.0)]  # a lid: the inside is sealed
    assert not exact(closed, start, goal)
    assert not bool(reachable(level(closed, start, goal)))


def test_goal_inside_obstacle_or_start_boxed_in():
    box = rect(7.0, 4.0, 9.0, 6.0)
    assert not bool(reachable(level([box], (2.0, 5.0), (8.0, 5.0))))  # the goal disk is inside the box
    ring = [rect(1.0, 4.0, 3.0, 4.3), rect(1.0, 5.7, 3.0, 6.0), rect(1.0, 4.0, 1.3, 6.0), rect(2.7, 4.0, 3.0, 6.0)]
    assert not bool(reachable(level(ring, (2.0, 5.0), (8.0, 5.0))))


def test_dynamic_obstacles_are_ignored():
    lv = level(wall(0.0), (2.0, 5.0), (8.0, 5.0))
    assert not bool(reachable(lv))
    assert bool(reachable(lv.replace(dynamic=lv.active)))


def sample(name, n, seed):
    env, params = jaxnav.make(name)
    lvs = jax.jit(jax.vmap(env.sample_level, in_axes=(0, None)))(jax.random.split(jax.random.key(seed), n), params)
    return env, params, lvs


@pytest.mark.parametrize("name", ["training-v1", "static3-v1"])
def test_never_open_when_exact_closed(name):
    """On random maps the lattice never calls open a map the exact check calls closed, and it
    calls open most of those the exact check calls open: 79% of training-v1's and 72% of
    static3-v1's at NODES on 1,000 maps (scripts/planning_check.py); 86% and 77% on this fixed
    sample of 120, against the floor of 75%."""
    pytest.importorskip("shapely")
    env, params, lvs = sample(name, 120, 7)
    got = np.asarray(jax.jit(jax.vmap(lambda lv: planning.reachable(lv, params)))(lvs))
    lv_np = jax.tree.map(np.asarray, lvs.replace(noise_key=jnp.zeros(len(got))))
    truth = np.array([exact(mapstats.polygons(lv_np, i, static_only=True), lv_np.start[i], lv_np.goal[i])
                      for i in range(len(got))])
    assert not np.any(got & ~truth)
    assert truth.sum() >= 30 and got.sum() >= 0.75 * truth.sum()


def test_vmap_equals_single():
    env, params, lvs = sample("static2-v1", 6, 3)
    batched = jax.jit(jax.vmap(lambda lv: planning.shortest_path_length(lv, params)))(lvs)
    single = [float(jax.jit(lambda lv: planning.shortest_path_length(lv, params))(jax.tree.map(lambda x: x[i], lvs)))
              for i in range(6)]
    np.testing.assert_array_equal(np.asarray(batched), np.array(single, np.float32))
    reach = np.asarray(jax.jit(jax.vmap(lambda lv: planning.reachable(lv, params)))(lvs))
    np.testing.assert_array_equal(reach, np.isfinite(np.asarray(batched)))


def naive_fill(free, seed):
    """8-connected component by breadth-first search over unpacked nodes."""
    n = free.shape[0]
    out = seed & free
    todo = list(zip(*np.nonzero(out)))
    while todo:
        i, j = todo.pop()
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if 0 <= a < n and 0 <= b < n and free[a, b] and not out[a, b]:
                    out[a, b] = True
                    todo.append((a, b))
    return out


def test_flood_fill_against_breadth_first_search():
    rng = np.random.default_rng(5)
    fill = jax.jit(planning.flood_fill)
    for density in (0.3, 0.45, 0.55):
        free = rng.random((planning.NODES, planning.NODES)) > density
        seed = np.zeros_like(free)
        seed[rng.integers(0, planning.NODES, 3), rng.integers(0, planning.NODES, 3)] = True
        got = planning.unpack(fill(planning.pack(jnp.asarray(free)), planning.pack(jnp.asarray(seed))), planning.NODES)
        np.testing.assert_array_equal(np.asarray(got), naive_fill(free, seed))


def dijkstra(free, sources, h):
    """Float64 Dijkstra over the 16 moves of `planning._moves` (a knight's move needs its two
    middle nodes free), distances from `sources` -> (n, n), inf unreached."""
    import heapq

    n = free.shape[0]
    moves = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]
    moves += [(a * s, b * t) for a, b in ((1, 2), (2, 1)) for s in (-1, 1) for t in (-1, 1)]
    dist = np.full((n, n), np.inf)
    heap = [(0.0, i, j) for i, j in zip(*np.nonzero(sources & free))]
    for _, i, j in heap:
        dist[i, j] = 0.0
    heapq.heapify(heap)
    ok = lambda a, b: 0 <= a < n and 0 <= b < n and free[a, b]
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for di, dj in moves:
            a, b = i + di, j + dj
            if not ok(a, b):
                continue
            if abs(di) + abs(dj) == 3:  # the two nodes between: the moves are symmetric
                mi, mj = (i + di // 2, j) if abs(di) == 2 else (i, j + dj // 2)
                si, sj = (i + di // 2, j + dj) if abs(di) == 2 else (i + di, j + dj // 2)
                if not (ok(mi, mj) and ok(si, sj)):
                    continue
            nd = d + h * math.hypot(di, dj)
            if nd < dist[a, b]:
                dist[a, b] = nd
                heapq.heappush(heap, (nd, a, b))
    return dist


def test_distance_sweeps_equal_dijkstra_on_random_lattices():
    # Row sweeps reach Bellman-Ford's fixed point: mazes whose shortest paths turn back and
    # forth many times, against an independent float64 Dijkstra.
    rng = np.random.default_rng(11)
    n, h = 48, 0.1
    relax = jax.jit(lambda f, s: planning._relax(f, s, h))
    for density in (0.0, 0.2, 0.35, 0.45):
        free = rng.random((n, n)) > density
        free[:, 10] = free[:, 30] = False  # two walls with a door at opposite ends: a serpentine
        free[n - 3:, 10] = free[:3, 30] = True
        sources = np.zeros((n, n), bool)
        sources[rng.integers(0, n), rng.integers(0, 5)] = True
        want = dijkstra(free, sources, h)
        got = np.asarray(relax(jnp.asarray(free), jnp.asarray(sources)), np.float64)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=2e-6, atol=1e-5)
