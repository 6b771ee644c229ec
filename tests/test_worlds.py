"""World versions: v0 pinned bit for bit, v1's rules on many random maps, names, map statistics."""
import hashlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import point_in_polygon_ref, point_segment_distance_ref

import jaxnav
from jaxnav.env import mapstats, scenarios, worlds

# sha256 (first 16 hex digits) of 8 resets and 120 auto-reset steps of fixed actions per scenario,
# one compiled program per world with the scenario's params as its argument (`_digest`), under
# this suite's compiler settings (conftest.py: LLVM level 0, which rounds differently from the
# default level, so the digests are those of the same program compiled the same way). v0's were
# computed with the code that trained the committed v0 results (git 9b92290, before world
# versions, where the bare names were v0), v1's at git 567e123, before the environment drew
# through _jaxutil.threefry (the committed v1 runs were trained and evaluated on these maps); both
# commits and today's code give the same digests (checked 2026-12-17, when this program replaced
# one that compiled every scenario's steps on their own).
V0_DIGESTS = {
    "static1": "73248af37b2864d6",
    "training": "ce2d9195daa03b7e",
    "static2": "70399e9978e843ec",
    "static3": "c101c910eb4f7140",
    "dynamic": "ce711a1a33483ad5",
}
V1_DIGESTS = {
    "static1": "b25039ad6f2de571",
    "training": "2b1a6591a33274b4",
    "static2": "6b87bc0dbce8f9f6",
    "static3": "560a2890c06ef419",
    "dynamic": "213d24c8e4a9e850",
}
_PROGRAMS = {}


def _program(world: str):
    """The digest's program for one world: params -> every array hashed, (resets, steps)."""
    if world not in _PROGRAMS:
        env, _ = jaxnav.make(f"training-{world}")
        act = jnp.stack([jnp.sin(jnp.arange(8.0)), jnp.cos(jnp.arange(8.0))], -1)

        def run(params):
            obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(7), 8), params)

            def body(st, k):
                obs, st, r, d, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(jax.random.split(k, 8), st, act, params)
                return st, (obs, r, d)

            _, outs = jax.lax.scan(body, st, jax.random.split(jax.random.PRNGKey(3), 120))
            return (obs, st.pos, st.yaw, st.goal, st.centres, st.shapes[:, :, :10], st.num_vertices, st.active,
                    st.velocity, *outs)

        _PROGRAMS[world] = jax.jit(run)
    return _PROGRAMS[world]


def _digest(name: str) -> str:
    h = hashlib.sha256()
    for a in _program(scenarios.world_of(name))(jaxnav.make(name)[1]):
        h.update(np.asarray(a).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", list(V0_DIGESTS))
def test_v0_is_unchanged_bit_for_bit(scenario):
    assert _digest(f"{scenario}-v0") == V0_DIGESTS[scenario]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", list(V1_DIGESTS))
def test_v1_is_unchanged_bit_for_bit(scenario):
    assert _digest(f"{scenario}-v1") == V1_DIGESTS[scenario]


def test_names_carry_the_version_and_bare_means_latest():
    assert worlds.LATEST == "v2"
    assert scenarios.full_name("training") == "training-v2"
    assert scenarios.full_name("training", "v0") == "training-v0"
    assert scenarios.full_name("static3-v0", "v1") == "static3-v0"  # an explicit version wins
    assert scenarios.scenario_names("v0") == ["static1-v0", "training-v0", "static2-v0", "static3-v0", "dynamic-v0"]
    env0, p0 = jaxnav.make("training-v0")
    env1, p1 = jaxnav.make("training-v1")
    env2, p2 = jaxnav.make("training")
    assert (env0.world, env0.max_vertices, p0.clearance) == ("v0", 10, 1.0)
    assert (env1.world, env1.max_vertices, p1.clearance) == ("v1", 16, 0.3)
    assert (env2.world, env2.max_vertices, p2) == ("v2", 16, p1)  # v2: v1's settings, solvable maps
    assert p1.area_scale == worlds.V1_AREA_SCALE["training"]
    assert env1.default_params == p1 and env0.default_params == p0
    with pytest.raises(ValueError, match="unknown scenario 'training-v9'"):
        jaxnav.make("training-v9")
    with pytest.raises(ValueError, match="belongs to world v1, but env is world v0"):
        jaxnav.make("training-v1", env=env0)
    with pytest.raises(ValueError, match="world='v7' is unknown"):
        jaxnav.NavEnv(world="v7")


@pytest.fixture(scope="module")
def v1_maps():
    out = {}
    for name in scenarios.scenario_names("v1"):
        env, params = jaxnav.make(name)
        keys = jax.random.split(jax.random.PRNGKey(11), 400)
        _, st = jax.jit(jax.vmap(env.reset_env, in_axes=(0, None)))(keys, params)
        out[name] = (env, params, jax.tree.map(np.asarray, st))
    return out


@pytest.mark.slow
def test_v1_obstacles_lie_inside_the_map(v1_maps):
    for name, (env, params, st) in v1_maps.items():
        verts = st.centres[:, :, None, :] + st.shapes  # padding repeats vertex 0, so it is covered
        inside = (verts >= 0.0) & (verts <= params.map_size)
        assert np.all(inside.all(axis=(-1, -2)) | ~st.active), name


@pytest.mark.slow
def test_v1_start_and_goal_clear_by_the_footprint_only(v1_maps):
    near = 0
    for name, (env, params, st) in v1_maps.items():
        for i in range(0, st.pos.shape[0], 4):
            for j in np.flatnonzero(st.active[i]):
                poly = (st.centres[i, j] + st.shapes[i, j, : st.num_vertices[i, j]]).astype(np.float64)
                for p in (st.pos[i], st.goal[i]):
                    d = min(point_segment_distance_ref(p, poly[k], poly[(k + 1) % len(poly)]) for k in range(len(poly)))
                    assert not point_in_polygon_ref(p, poly) and d >= params.clearance - 1e-4, (name, i, j, d)
                    near += d < 1.0
    # v0 kept 1 m; v1 lets obstacles come much closer, so many do.
    assert near > 50


@pytest.mark.slow
def test_v1_fills_its_slots_and_uses_the_vertex_cap(v1_maps):
    for name, (env, params, st) in v1_maps.items():
        count = params.num_static + params.num_dynamic
        left_out = 1.0 - st.active[:, :count].mean()
        assert left_out < 0.002, (name, left_out)
        assert not st.active[:, count:].any()
        nv = st.num_vertices[:, :count]
        assert nv.min() == params.min_vertices == 8 and nv.max() == params.max_vertices == 16 == env.max_vertices


@pytest.mark.slow
def test_v1_covered_fraction_is_rho(v1_maps):
    """The calibration holds on maps it was not fitted on (other seed), at 10 cm raster."""
    for name, (env, params, st) in v1_maps.items():
        cov = mapstats.covered(jax.tree.map(lambda a: a[:150], st), params.map_size, 0.1)
        assert abs(cov.mean() - params.density) < 0.025, (name, cov.mean())


@pytest.mark.slow
def test_v1_is_far_less_convex_than_v0():
    figs = {}
    for version in ("v0", "v1"):
        env, params = jaxnav.make(f"training-{version}")
        _, st = jax.vmap(env.reset_env, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(5), 40), params)
        st = jax.tree.map(np.asarray, st)
        polys = [p for i in range(40) for p in mapstats.polygons(st, i)]
        figs[version] = (np.median([mapstats.solidity(p) for p in polys]),
                         np.median([mapstats.deepest_pocket(p) for p in polys]))
    assert figs["v1"][0] <= 0.70 < figs["v0"][0]
    assert figs["v1"][1] >= 0.8 > figs["v0"][1]


# ------------------------------------------------------------------ map statistics


def test_solidity_and_pocket_of_known_shapes():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    assert mapstats.solidity(square) == pytest.approx(1.0)
    assert mapstats.deepest_pocket(square) == pytest.approx(0.0, abs=1e-12)
    # A 4 x 4 square with a 2 x 3 notch cut from the middle of its top edge (a U).
    u = np.array([[0, 0], [4, 0], [4, 4], [3, 4], [3, 1], [1, 1], [1, 4], [0, 4]], float)
    assert mapstats.solidity(u) == pytest.approx((16 - 6) / 16)
    assert mapstats.deepest_pocket(u) == pytest.approx(3.0)
    # A triangle notch: the reflex vertex sits 1.5 below the hull edge.
    v = np.array([[0, 0], [4, 0], [4, 3], [2, 1.5], [0, 3]], float)
    assert mapstats.deepest_pocket(v) == pytest.approx(1.5)
    assert mapstats.solidity(v) == pytest.approx((12 - 3) / 12)
    hull = mapstats.convex_hull(u)
    assert mapstats.area(hull) == pytest.approx(16.0)


def test_occupancy_and_reachability_on_hand_built_maps():
    box = np.array([[2, 2], [4, 2], [4, 6], [2, 6]], float)
    occ = mapstats.occupancy([box, box + 1.0], 10.0, 0.05)  # overlapping boxes: union 8 + 8 - 3
    assert occ.mean() == pytest.approx(13.0 / 100.0, abs=2e-3)
    pytest.importorskip("shapely")  # exact reachability (more in tests/test_mapstats.py)
    wall = np.array([[4.9, 0], [5.1, 0], [5.1, 10], [4.9, 10]], float)
    assert not mapstats.reachable([wall], 10.0, 0.2, (2, 5), (8, 5), 0.5)
    assert mapstats.reachable([wall], 10.0, 0.2, (2, 5), (2, 8), 0.5)
    gap = [wall * [1, 0.45], wall * [1, 0.45] + [0, 5.5]]  # a 1 m gap at y in [4.5, 5.5]
    assert mapstats.reachable(gap, 10.0, 0.2, (2, 5), (8, 5), 0.5)
    assert not mapstats.reachable(gap, 10.0, 0.6, (2, 5), (8, 5), 0.5)  # the disk no longer fits
