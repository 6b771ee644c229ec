"""World v2: v1's obstacles, and a start and goal joined inside the free region of the conservative
lattice, so every map is solvable among its static obstacles.

Checked on 10,000 maps per scenario with the conservative test (`planning.reachable` on v2's own
lattice), on a sample with the exact check (`mapstats.reachable`, shapely), and against v1 on the
same keys (the obstacles are v1's).
"""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env import geometry, mapstats, planning, worlds

SCENARIOS = ["static1", "training", "static2", "static3", "dynamic"]


@functools.cache
def samplers(env):
    """The jitted level samplers of a world's env, (batched, single): one program each for all
    five scenarios, which differ only in their params (traced)."""
    return jax.jit(jax.vmap(env.sample_level, in_axes=(0, None))), jax.jit(env.sample_level)


def levels(name, n, seed, chunk=2_000):
    env, params = jaxnav.make(name)
    keys = jax.random.split(jax.random.key(seed), n)
    parts = [samplers(env)[0](keys[i:i + chunk], params) for i in range(0, n, chunk)]
    return env, params, jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


def min_clearance(lv, points):
    """Distance from points (P, 2) to the nearest active obstacle (all of them, moving ones too),
    negative inside -> (P,)."""
    rel = points[None] - lv.centres[:, None]
    dist, inside = jax.vmap(geometry.polygon_clearance)(rel, lv.shapes)
    d = jnp.where(inside, -dist, dist)
    return jnp.min(jnp.where(lv.active[:, None], d, jnp.inf), axis=0)


# One program for every scenario: params are an argument, not a constant closed over.
_reachable = jax.jit(jax.vmap(lambda lv, params: planning.reachable(lv, params, worlds.V2_NODES), in_axes=(0, None)))
_start_and_goal_clearance = jax.jit(jax.vmap(lambda lv: min_clearance(lv, jnp.stack([lv.start, lv.goal]))))


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_map_is_solvable(name):
    env, params, lvs = levels(f"{name}-v2", 10_000, 0)
    assert all(bool(jnp.all(_reachable(jax.tree.map(lambda x: x[i:i + 2_000], lvs), params)))
               for i in range(0, 10_000, 2_000))
    # Start and goal keep v1's rules, except on the maps that fall back to the farthest node.
    goal, start = np.asarray(lvs.goal), np.asarray(lvs.start)
    lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
    assert np.all((goal >= lo) & (goal <= hi)) and np.all((start >= lo) & (start <= hi))
    node = goal / planning.spacing(params, worlds.V2_NODES) - 0.5
    on_node = np.all(np.abs(node - np.round(node)) < 1e-3, axis=1)  # the goal fell back to a lattice node
    assert on_node.mean() <= 0.35, on_node.mean()  # static3, the densest: 26% of maps
    dist = np.linalg.norm(goal - start, axis=1)
    assert np.mean(dist < params.min_start_goal_dist - 1e-5) <= 0.08  # static3: 6.3%
    clear = np.asarray(_start_and_goal_clearance(lvs))
    assert np.all(clear[:, 0] >= params.clearance - 1e-5)
    assert np.all(clear[~on_node, 1] >= params.clearance - 1e-5)
    if name != "dynamic":  # a node's clearance holds for the static obstacles only
        assert np.all(clear[on_node, 1] >= params.uav_radius + planning.spacing(params, worlds.V2_NODES) / 2**0.5)


@pytest.mark.parametrize("name", ["training", "static3"])
def test_exact_check_agrees_on_a_sample(name):
    """The exact check (no raster) calls every sampled v2 map open."""
    pytest.importorskip("shapely")
    env, params, lvs = levels(f"{name}-v2", 150, 1)
    lv = jax.tree.map(np.asarray, lvs.replace(noise_key=jnp.zeros(150)))
    for i in range(150):
        polys = mapstats.polygons(lv, i, static_only=True)
        assert mapstats.reachable(polys, float(params.map_size), float(params.uav_radius), lv.start[i], lv.goal[i],
                                  float(params.goal_radius)), i


def test_obstacles_are_v1s():
    """The same key gives v1's obstacles; only start and goal may differ (v1's maps are the law
    that v2 conditions)."""
    _, params, v2 = levels("static2-v2", 400, 2)
    _, _, v1 = levels("static2-v1", 400, 2)
    np.testing.assert_array_equal(np.asarray(v2.centres), np.asarray(v1.centres))
    np.testing.assert_array_equal(np.asarray(v2.shapes), np.asarray(v1.shapes))
    dropped = ~np.asarray(v2.active).any(1) & np.asarray(v1.active).any(1)  # the boxed-in fallback
    np.testing.assert_array_equal(np.asarray(v2.active)[~dropped], np.asarray(v1.active)[~dropped])
    assert dropped.mean() < 0.01
    same = (np.all(np.asarray(v2.start) == np.asarray(v1.start), axis=1)
            & np.all(np.asarray(v2.goal) == np.asarray(v1.goal), axis=1))
    def joined(lv):  # v1's goal's nearest node in its start's region: v2's first choice
        region = planning.start_regions(lv, params, lv.start[None], worlds.V2_NODES)[0]
        return planning.node_reached(region, lv.goal[None], params, worlds.V2_NODES)[0]

    v1_open = np.asarray(jax.jit(jax.vmap(joined))(v1))
    assert np.all(same[v1_open])  # a v1 map whose start and goal are joined is kept as it is
    assert same.mean() < 0.95


def test_batched_equals_single():
    env, params, lvs = levels("training-v2", 4, 3)
    for i in range(4):
        one = samplers(env)[1](jax.random.split(jax.random.key(3), 4)[i], params)
        np.testing.assert_array_equal(np.asarray(one.goal), np.asarray(lvs.goal[i]))
        np.testing.assert_array_equal(np.asarray(one.start), np.asarray(lvs.start[i]))


def test_fallback_goal_on_packed_rows_equals_the_plain_count_over_every_node():
    # `_region_goal` counts on popcounts of packed rows; the plain way unpacks every node,
    # takes a cumulative count and an argmax. Same draws, bit for bit, on random regions.
    params = jaxnav.make("static3-v2")[1]
    n = worlds.V2_NODES
    xy = np.asarray(planning.node_coords(params, n), np.float32)
    nodes = np.stack(np.broadcast_arrays(xy[None, :], xy[:, None]), -1).reshape(-1, 2)
    lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
    inside = np.all((nodes >= lo) & (nodes <= hi), axis=-1)
    rng = np.random.default_rng(0)
    fn = jax.jit(lambda r, s, k: worlds._region_goal(r, s, k, params))
    for trial in range(40):
        density = [0.0, 0.002, 0.02, 0.3, 1.0][trial % 5]  # empty, a few nodes, sparse, dense, full
        masks = rng.random((2, n, n)) < density
        starts = rng.uniform(lo, hi, (2, 2)).astype(np.float32)
        key = jax.random.key(trial)
        has_node, node_of, drawn, farthest, any_home = jax.device_get(
            fn(planning.pack(jnp.asarray(masks)), starts, key))
        home = masks.reshape(2, -1) & inside
        d2 = np.asarray(jnp.sum((jnp.asarray(nodes)[None] - jnp.asarray(starts)[:, None]) ** 2, axis=-1))
        count = np.cumsum(home & (d2 >= np.float32(params.min_start_goal_dist) ** 2), axis=1)
        assert list(has_node) == list(count[:, -1] > 0)
        assert bool(any_home) == bool(home[0].any())
        if count[:, -1].any():
            i = int(np.argmax(count[:, -1] > 0))
            assert node_of == i
            pick = int(np.floor(float(jax.random.uniform(key)) * count[i, -1]))
            np.testing.assert_array_equal(drawn, nodes[np.argmax(count[i] > pick)])
        if home[0].any():
            np.testing.assert_array_equal(farthest, nodes[np.argmax(np.where(home[0], d2[0], -1.0))])
