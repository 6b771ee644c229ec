"""NavEnv: map sampling, sensing, dynamics, termination, vmapping and input checks.

The map checks run on world v1, whose placement rules they state (start and goal 3 m apart and
0.3 m clear, every obstacle placed); world v2 conditions v1's maps and has its own contract
(tests/test_world_v2.py)."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import point_in_polygon_ref, point_segment_distance_ref, polygon_area_ref

import jaxnav
from jaxnav.env import geometry
from jaxnav.env.navenv import EnvState, NavEnv

ENV = NavEnv(world="v1")


@functools.cache
def first_state():
    """`jaxnav.make("training")` and its state after one reset, by one compiled program: the input
    checks below need a state, and an eager reset dispatches (and compiles) hundreds of ops."""
    env, params = jaxnav.make("training")
    obs, st = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
    return env, params, obs, st


@pytest.fixture(scope="module")
def maps():
    """2,000 reset states of every scenario (one compiled reset serves all five)."""
    reset = jax.jit(jax.vmap(ENV.reset, in_axes=(0, None)))
    out = {}
    for i, name in enumerate(jaxnav.SCENARIOS):
        _, params = jaxnav.make(f"{name}-v1")
        obs, states = reset(jax.random.split(jax.random.PRNGKey(100 + i), 2000), params)
        out[name] = (params, jax.device_get(obs), jax.device_get(states))
    return out


def test_density_of_generated_maps_is_near_rho(maps):
    for name, (params, _, st) in maps.items():
        areas = np.array([[polygon_area_ref(st.shapes[m, j, : st.num_vertices[m, j]]) if st.active[m, j] else 0.0
                           for j in range(ENV.max_obstacles)] for m in range(200)])
        coverage = areas.sum(1) / params.map_size**2  # v1 scales areas up so that the union covers ρ
        assert abs(coverage.mean() - params.area_scale * params.density) < 0.03 * params.density, name
        count = params.num_static + params.num_dynamic
        # Obstacles with no clear placement are left out: that must be rare.
        assert (st.active.sum(1) == count).mean() > 0.998, name
        assert not np.any(st.active[:, count:])
        assert np.all(st.dynamic.sum(1) <= params.num_dynamic)


def test_start_and_goal_are_always_clear(maps):
    for name, (params, _, st) in maps.items():
        lo, hi = params.spawn_margin, params.map_size - params.spawn_margin
        assert np.all((st.pos >= lo) & (st.pos <= hi) & (st.goal >= lo) & (st.goal <= hi))
        assert np.all(np.linalg.norm(st.pos - st.goal, axis=1) >= params.min_start_goal_dist - 1e-5)
        for m in range(300):
            for j in np.flatnonzero(st.active[m]):
                verts = st.centres[m, j] + st.shapes[m, j, : st.num_vertices[m, j]]
                for p in (st.pos[m], st.goal[m]):
                    d = min(point_segment_distance_ref(p, verts[k], verts[(k + 1) % len(verts)])
                            for k in range(len(verts)))
                    assert d >= params.clearance - 1e-4 and not point_in_polygon_ref(p, verts), name


def test_reset_observations_in_unit_box(maps):
    for name, (_, obs, _) in maps.items():
        assert obs.shape == (2000, 23) and np.all(np.isfinite(obs))
        assert np.all((obs >= 0) & (obs <= 1)), name


@pytest.fixture(scope="module")
def rollout():
    """Random-action episodes with auto-reset on a stack of all five scenarios' params."""
    names = list(jaxnav.SCENARIOS)
    params = jaxnav.stack_params([jaxnav.make(n)[1] for n in names])  # (5,) leading axis

    def run(key):
        k0, k1 = jax.random.split(key)
        obs, st = jax.vmap(jax.vmap(ENV.reset, in_axes=(0, None)), in_axes=(0, 0))(
            jax.random.split(k0, (5, 32)), params)

        def body(st, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (5, 32, 2), minval=-1.0, maxval=1.0)
            step = jax.vmap(jax.vmap(ENV.step, in_axes=(0, 0, 0, None)), in_axes=(0, 0, 0, 0))
            obs, st, r, d, info = step(jax.random.split(ks, (5, 32)), st, a, params)
            return st, (obs, r, d, info, st.centres, st.velocity, st.dynamic)

        return jax.lax.scan(body, st, jax.random.split(k1, 400))[1]

    return names, params, jax.device_get(jax.jit(run)(jax.random.PRNGKey(0)))


@pytest.mark.slow
def test_observations_in_unit_box_and_finite_over_random_episodes(rollout):
    names, _, (obs, r, d, info, *_rest) = rollout
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
    assert np.all((obs >= 0) & (obs <= 1))
    assert np.all((info["final_observation"] >= 0) & (info["final_observation"] <= 1))
    for i, name in enumerate(names):
        assert d[:, i].sum() > 32, f"{name}: random episodes should end"
        # Rewards are ±R on terminal steps and bounded shaping otherwise.
        term = info["terminated"][:, i]
        assert np.all(np.isin(r[:, i][term], [100.0, -100.0]))
        assert np.all((r[:, i][~term] >= -1.0) & (r[:, i][~term] <= 0.5 + 1e-6))


@pytest.mark.slow
def test_dynamic_obstacles_stay_in_velocity_box_and_map(rollout):
    names, params, (*_, centres, velocity, dynamic) = rollout
    i = names.index("dynamic")
    assert dynamic[:, i].sum(-1).max() == 6
    assert np.all(np.abs(velocity[:, i]) <= params.dynamic_speed[i] + 1e-6)
    moving = dynamic[:, i]
    assert np.all((centres[:, i][moving] >= 0) & (centres[:, i][moving] <= params.map_size[i]))
    assert np.all(velocity[:, i][~moving] == 0)
    assert np.abs(velocity[:, i][moving]).mean() > 0.05
    for j in range(4):  # static scenarios never move
        assert np.all(velocity[:, j] == 0)


def empty_state(params, pos, yaw, goal, obstacles=()):
    """A hand-made state: `obstacles` is a list of (V_j, 2) absolute ccw vertex arrays."""
    M, V = ENV.max_obstacles, ENV.max_vertices
    centres = np.zeros((M, 2), np.float32)
    shapes = np.zeros((M, V, 2), np.float32)
    nv = np.full(M, 3, np.int32)
    active = np.zeros(M, bool)
    for j, verts in enumerate(obstacles):
        verts = np.asarray(verts, np.float32)
        centres[j] = verts.mean(0)
        shapes[j, : len(verts)] = verts - centres[j]
        shapes[j, len(verts):] = verts[0] - centres[j]
        nv[j], active[j] = len(verts), True
    return EnvState(pos=jnp.array(pos, jnp.float32), yaw=jnp.float32(yaw), goal=jnp.array(goal, jnp.float32),
                    centres=jnp.asarray(centres), shapes=jnp.asarray(shapes), num_vertices=jnp.asarray(nv),
                    active=jnp.asarray(active), dynamic=jnp.zeros(M, bool), velocity=jnp.zeros((M, 2)),
                    time=jnp.int32(0), prev_pos=jnp.array(pos, jnp.float32))


def drive(state, params, action, steps):
    """Step without reset; returns per-step (reward, terminated, truncated, goal, collision, obs)."""
    def body(st, k):
        obs, st, r, d, info = ENV.step_env(k, st, jnp.asarray(action, jnp.float32), params)
        return st, (r, info["terminated"], info["truncated"], info["goal"], info["collision"], obs)

    return jax.device_get(
        jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(jax.random.PRNGKey(0), steps)))(state)[1])


FULL_AHEAD = [1.0, 0.0]  # v = 0.5 m/s, ω = 0: 0.15 m per step


def first(x):
    return int(np.argmax(x)) + 1 if x.any() else None


def test_driving_into_a_wall_collides_at_the_right_step():
    params = jaxnav.make("training", num_static=0)[1]
    # x_k = 5.05 + 0.15 k; the disk leaves the map when x_k + 0.2 > 10, i.e. k = 32.
    r, term, trunc, goal, col, _ = drive(empty_state(params, [5.05, 5.0], 0.0, [1.5, 1.5]), params, FULL_AHEAD, 40)
    assert first(col) == 32 and first(term) == 32 and not goal.any()
    assert r[31] == -100.0 and np.all(r[:31] > -100.0)


def test_driving_into_an_obstacle_collides_at_the_right_step():
    params = jaxnav.make("training", num_static=0)[1]
    box = [[7.0, 4.0], [8.0, 4.0], [8.0, 6.0], [7.0, 6.0]]
    # Disk touches the face x = 7 when x_k >= 6.8: 1.05 + 0.15 k >= 6.8 -> k = 39 (x = 6.9).
    r, term, _, goal, col, _ = drive(empty_state(params, [1.05, 5.0], 0.0, [1.5, 8.5], [box]), params, FULL_AHEAD, 60)
    assert first(col) == 39 and r[38] == -100.0 and not goal.any()


def test_thin_spike_is_not_tunnelled_through():
    # A 1 cm-wide spike across the path and a tiny UAV: the disk test at the positions before
    # (x = 4.95) and after (x = 5.10) misses it; only the swept test can see the crossing.
    params = jaxnav.make("training", num_static=0, uav_radius=0.01)[1]
    spike = [[5.0, 3.0], [5.01, 3.0], [5.005, 7.0]]
    state = empty_state(params, [0.9, 5.0], 0.0, [1.5, 8.5], [spike])
    r, term, _, _, col, _ = drive(state, params, FULL_AHEAD, 40)
    k = first(col)  # x_k = 0.9 + 0.15 k crosses 5.0 between k = 27 (4.95) and k = 28 (5.10)
    assert k == 28
    verts = np.array(spike)
    for x in (0.9 + 0.15 * 27, 0.9 + 0.15 * 28):
        assert min(point_segment_distance_ref([x, 5.0], verts[i], verts[(i + 1) % 3]) for i in range(3)) > 0.04


def test_reaching_the_goal_ends_with_plus_R():
    params = jaxnav.make("training", num_static=0)[1]
    # |x_k - 8| <= 0.5 first at 5.05 + 0.15 k >= 7.5 -> k = 17.
    r, term, trunc, goal, col, obs = drive(empty_state(params, [5.05, 5.0], 0.0, [8.0, 5.0]), params, FULL_AHEAD, 25)
    assert first(goal) == 17 and first(term) == 17 and not col[:17].any()
    assert r[16] == 100.0 and not trunc.any()
    # Before the goal: reward = α v - β|ω| - λ max(1 - c, 0), and the goal is dead ahead.
    c = obs[:16, 3:].min(1) * params.max_range
    np.testing.assert_allclose(r[:16], 0.5 - 0.5 * np.maximum(1.0 - c, 0.0), atol=1e-5)
    np.testing.assert_allclose(obs[:16, 1], 1.0, atol=1e-5)  # (cos ψ + 1)/2 with ψ = 0
    np.testing.assert_allclose(obs[:16, 0], (8.0 - (5.05 + 0.15 * np.arange(1, 17))) / 10.0, atol=1e-5)


def test_truncation_at_300_steps_is_not_termination():
    params = jaxnav.make("training", num_static=0)[1]
    hover = [-1.0, 0.3]  # v = 0, turning on the spot
    state = empty_state(params, [5.0, 5.0], 0.0, [1.5, 1.5])
    r, term, trunc, goal, col, _ = drive(state, params, hover, 300)
    assert not term.any() and first(trunc) == 300 and trunc.sum() == 1
    np.testing.assert_allclose(r[:299], -0.5 * 0.3, atol=1e-5)  # -β|ω|, nothing within 1 m
    # With auto-reset the next state is a fresh episode and info keeps the old observation.
    st = state.replace(time=jnp.int32(299))
    obs, new, rew, done, info = jax.jit(ENV.step)(jax.random.PRNGKey(1), st, jnp.array(hover), params)
    assert bool(done) and bool(info["truncated"]) and not bool(info["terminated"])
    assert int(new.time) == 0 and float(info["discount"]) == 1.0
    assert not np.allclose(np.asarray(obs), np.asarray(info["final_observation"]))


def test_sensor_matches_user_ray_casting_on_obstacle_segments(maps):
    params, _, st = maps["static3"]
    params = params.replace(sensor_noise=0.0)
    idx = np.arange(64)
    states = jax.tree.map(lambda x: x[idx], st)
    scans = jax.vmap(ENV.scan, in_axes=(None, 0, None))(jax.random.PRNGKey(0), states, params)

    def user(s):
        segs, mask = ENV.obstacle_segments(s, params)
        return geometry.cast_rays(s.pos, ENV.beam_angles(s, params), segs, mask, params.max_range)

    np.testing.assert_allclose(scans, jax.vmap(user)(states), atol=1e-4)
    assert np.all(np.asarray(scans).min(1) < params.max_range)  # walls are seen


@pytest.mark.slow
def test_sensor_with_a_vertex_cap_below_the_walls_four():
    env = NavEnv(max_vertices=3, world="v0")
    params = env.default_params.replace(min_vertices=3, max_vertices=3, sensor_noise=0.0)
    _, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), 8), params)
    scans = jax.vmap(env.scan, in_axes=(None, 0, None))(jax.random.PRNGKey(0), st, params)

    def user(s):
        segs, mask = env.obstacle_segments(s, params)
        return geometry.cast_rays(s.pos, env.beam_angles(s, params), segs, mask, params.max_range)

    np.testing.assert_allclose(scans, jax.vmap(user)(st), atol=1e-4)


def test_sensor_noise_only_on_hits_and_zero_turns_it_off(maps):
    params, _, st = maps["training"]
    states = jax.tree.map(lambda x: x[:64], st)
    keys = jax.random.split(jax.random.PRNGKey(5), 64)
    clean = jax.vmap(ENV.scan, in_axes=(0, 0, None))(keys, states, params.replace(sensor_noise=0.0))
    noisy = jax.vmap(ENV.scan, in_axes=(0, 0, None))(keys, states, params)
    clean, noisy = np.asarray(clean), np.asarray(noisy)
    miss = clean == params.max_range
    assert miss.any() and np.all(noisy[miss] == params.max_range)
    delta = (noisy - clean)[~miss & (clean > 0.5) & (clean < 6.5)]
    assert abs(delta.std() - 0.08) < 0.005 and abs(delta.mean()) < 0.005


def test_vmapped_steps_equal_single_steps(maps):
    params, _, st = maps["dynamic"]
    states = jax.tree.map(lambda x: x[:6], st)
    keys = jax.random.split(jax.random.PRNGKey(9), 6)
    actions = jax.random.uniform(jax.random.PRNGKey(10), (6, 2), minval=-1, maxval=1)
    step = jax.jit(ENV.step)
    batched = jax.jit(jax.vmap(ENV.step, in_axes=(0, 0, 0, None)))(keys, states, actions, params)
    for i in range(6):
        single = step(keys[i], jax.tree.map(lambda x: x[i], states), actions[i], params)
        jax.tree.map(lambda b, s: np.testing.assert_allclose(b[i], s, atol=1e-6), batched, single)


def test_stacked_scenario_params_equal_each_scenario_alone():
    names = list(jaxnav.SCENARIOS)
    plist = [jaxnav.make(n)[1] for n in names]
    keys = jax.random.split(jax.random.PRNGKey(3), 5)
    obs, st = jax.jit(jax.vmap(ENV.reset))(keys, jaxnav.stack_params(plist))
    reset = jax.jit(ENV.reset)
    for i, p in enumerate(plist):
        o, s = reset(keys[i], p)
        np.testing.assert_allclose(obs[i], o, atol=1e-6)
        assert int(st.active[i].sum()) == p.num_static + p.num_dynamic


@pytest.mark.parametrize("overrides, needle", [
    ({"density": 1.5}, "density"), ({"density": 0.0}, "density"), ({"num_static": -1}, "num_static"),
    ({"num_static": 13}, "max_obstacles"), ({"num_dynamic": 7}, "max_obstacles"),
    ({"max_steps_in_episode": 0}, "max_steps_in_episode"),
    ({"sensor_noise": -0.1}, "sensor_noise"), ({"max_vertices": 17}, "max_vertices"), ({"max_range": 0.0}, "max_range"),
    ({"radius_min": 0.0}, "radius_min"), ({"radius_max": 0.5}, "radius_max"), ({"area_scale": -1.0}, "area_scale"),
    ({"max_range": float("inf")}, "max_range must be > 0 and finite"), ({"map_size": float("nan")}, "map_size"),
    ({"terminal_reward": float("nan")}, "terminal_reward must be finite"), ({"lam": float("inf")}, "lam"),
    ({"proximity_threshold": -1.0}, "proximity_threshold"),
    ({"clearance": 0.1}, r"clearance must be >= uav_radius \(0.2\)"),
    ({"spawn_margin": 0.1}, r"spawn_margin must be in \[uav_radius"),
    ({"irregularity": 0.76}, r"irregularity must be in \[0, 1 - 2/min_vertices\] = \[0, 0.750\]"),  # v1: 8 vertices
    ({"min_vertices": 4}, r"= \[0, 0.500\].*got 0.6"),  # the default irregularity needs 5 vertices
])
def test_invalid_settings_raise_a_clear_error(overrides, needle):
    with pytest.raises(ValueError, match=needle):
        jaxnav.make("training", **overrides)


def test_the_vertex_cap_is_the_worlds():
    with pytest.raises(ValueError, match=r"max_vertices <= 10 \(NavEnv.max_vertices\)"):
        jaxnav.make("training-v0", max_vertices=11)
    env, params = jaxnav.make("training-v0", env=NavEnv(world="v0", max_vertices=12), max_vertices=12)
    assert env.max_vertices == 12 and params.max_vertices == 12


def test_unknown_scenario_field_and_bad_action_shape():
    with pytest.raises(ValueError, match="unknown scenario"):
        jaxnav.make("mars")
    with pytest.raises(ValueError, match="unknown EnvParams field"):
        jaxnav.make("training", densty=0.2)
    with pytest.raises(ValueError, match="num_beams"):
        NavEnv(num_beams=181)
    env, params, obs, st = first_state()
    with pytest.raises(ValueError, match=r"action must have shape \(2,\)"):
        env.step(jax.random.PRNGKey(0), st, jnp.zeros(3), params)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(jax.random.PRNGKey(0), st, jnp.array([jnp.nan, 0.0]), params)


def test_spaces_describe_the_data():
    env, params, obs, st = first_state()
    assert env.observation_space(params).shape == obs.shape == (23,)
    assert bool(env.observation_space(params).contains(obs))
    a = env.action_space(params).sample(jax.random.PRNGKey(1))
    assert a.shape == (env.num_actions,) and bool(env.action_space(params).contains(a))


def _select_step(key, state, action, params):
    """Auto-reset written the naive way: reset every environment, then select (gymnax's way)."""
    k_step, k_reset = jax.random.split(key)
    obs, st, reward, done, _ = ENV.step_env(k_step, state, action, params)
    obs_re, st_re = ENV.reset_env(k_reset, params)
    st = jax.tree.map(lambda re, s: jax.lax.select(done, re, s), st_re, st)
    return jax.lax.select(done, obs_re, obs), st, reward, done


def _assert_same(got, want, exact: bool):
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        if exact or not jnp.issubdtype(w.dtype, jnp.floating):
            np.testing.assert_array_equal(g, w)
        else:  # a reset vmapped over fewer rows reduces in another order: float32 rounding only
            np.testing.assert_allclose(g, w, atol=2e-5, rtol=0)


@pytest.mark.slow
def test_vmapped_step_equals_resetting_every_environment(maps):
    params, _, st = maps["training"]
    B = 96
    states = jax.tree.map(lambda x: x[:B], st)
    # Many episodes about to time out, so that several reset chunks are needed.
    states = states.replace(time=jax.random.randint(jax.random.PRNGKey(1), (B,), 297, 300))
    keys = jax.random.split(jax.random.PRNGKey(2), B)
    actions = jax.random.uniform(jax.random.PRNGKey(3), (B, 2), minval=-1, maxval=1)
    want = jax.jit(jax.vmap(_select_step, in_axes=(0, 0, 0, None)))(keys, states, actions, params)
    got = jax.jit(jax.vmap(ENV.step, in_axes=(0, 0, 0, None)))(keys, states, actions, params)
    assert 8 < int(want[3].sum()) < B
    _assert_same(got[:4], want, exact=False)
    np.testing.assert_allclose(got[4]["final_observation"], jax.vmap(ENV.step_env, in_axes=(0, 0, 0, None))(
        jax.vmap(jax.random.split)(keys)[:, 0], states, actions, params)[0], atol=1e-5)
    # With one chunk as large as the batch the reset runs on the same rows' shapes: bit for bit.
    from jaxnav.env import autoreset

    def one_chunk(key, state, action, params):
        k_step, k_reset = jax.random.split(key)
        obs, st, reward, done, _ = ENV.step_env(k_step, state, action, params)
        return (*autoreset.where_done(ENV.reset_env, done, k_reset, obs, st, params, chunk=B), reward, done)

    _assert_same(jax.jit(jax.vmap(one_chunk, in_axes=(0, 0, 0, None)))(keys, states, actions, params), want, exact=True)
    # Unbatched (a cond), on a finished and an unfinished environment.
    for i in [int(np.argmax(want[3])), int(np.argmin(want[3]))]:
        one = lambda x: x[i]
        args = keys[i], jax.tree.map(one, states), actions[i], params
        _assert_same(jax.jit(ENV.step)(*args)[:4], jax.jit(_select_step)(*args), exact=True)


def test_where_done_rejects_a_bad_chunk():
    from jaxnav.env import autoreset

    env, params, obs, st = first_state()
    for chunk in [0, -2, 2.5]:
        with pytest.raises(ValueError, match="chunk must be an integer >= 1"):
            autoreset.where_done(env.reset_env, jnp.bool_(True), jax.random.PRNGKey(1), obs, st, params, chunk=chunk)


@pytest.mark.slow
def test_nested_vmap_over_scenarios_and_environments_inside_scan_equals_selecting():
    names = list(jaxnav.SCENARIOS)[:3]
    params = jaxnav.stack_params([jaxnav.make(n)[1].replace(max_steps_in_episode=6) for n in names])
    n = 16
    _, st = jax.vmap(jax.vmap(ENV.reset, in_axes=(0, None)), in_axes=(0, 0))(
        jax.random.split(jax.random.PRNGKey(0), (3, n)), params)

    def run(step):
        batched = jax.vmap(jax.vmap(step, in_axes=(0, 0, 0, None)), in_axes=(0, 0, 0, 0))

        def body(st, k):
            ka, ks = jax.random.split(k)
            a = jax.random.uniform(ka, (3, n, 2), minval=-1, maxval=1)
            out = batched(jax.random.split(ks, (3, n)), st, a, params)
            return out[1], (out[0], out[2], out[3], out[1].pos)

        return jax.jit(lambda k: jax.lax.scan(body, st, jax.random.split(k, 14)))(jax.random.PRNGKey(4))

    got, want = run(lambda *a: ENV.step(*a)[:4]), run(_select_step)
    assert int(want[1][2].sum()) > 3 * n  # every environment timed out at least once
    _assert_same(got, want, exact=False)


@pytest.mark.slow
def test_gradient_flows_through_the_kept_branch_only(maps):
    params, _, st = maps["training"]
    B = 32
    states = jax.tree.map(lambda x: x[:B], st).replace(time=jnp.full((B,), 298).at[::2].set(299))
    keys = jax.random.split(jax.random.PRNGKey(2), B)
    actions = jax.random.uniform(jax.random.PRNGKey(3), (B, 2), minval=-1, maxval=1)

    def loss(step, a):
        obs, st = jax.vmap(step, in_axes=(0, 0, 0, None))(keys, states, a, params)[:2]
        return obs.sum() + st.pos.sum()

    got = jax.grad(lambda a: loss(ENV.step, a))(actions)
    want = jax.grad(lambda a: loss(_select_step, a))(actions)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.all(np.asarray(got)[::2] == 0) and np.any(np.asarray(got)[1::2] != 0)


@pytest.mark.slow
def test_is_terminal_discount_and_state_space_agree_with_the_step():
    """gymnax's optional methods are functions of the state alone: they equal what the step that
    produced the state reported (goal, collision incl. the swept test, time limit)."""
    env, params = jaxnav.make("dynamic-v1", max_steps_in_episode=25)
    obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(20), 16), params)
    space = env.state_space(params)

    def body(s, k):
        ka, ks = jax.random.split(k)
        a = jax.random.uniform(ka, (16, 2), minval=-1.0, maxval=1.0)
        _, new, _, done, info = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))(jax.random.split(ks, 16), s, a, params)
        return new, (new, done, info["terminated"], info["truncated"], info["discount"])

    @jax.jit
    def methods(states):  # (N, ...) -> per state
        one = lambda s: (env.is_terminal(s, params), env.is_terminated(s, params), env.is_truncated(s, params),
                         env.discount(s, params), space.contains(s))
        return jax.vmap(one)(states)

    _, (states, done, term, trunc, disc) = jax.device_get(
        jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(jax.random.PRNGKey(21), 30)))(st))
    both = jax.tree.map(lambda a, b: np.concatenate([a, b.reshape((-1,) + b.shape[2:])]), st, states)  # reset + stepped
    terminal, terminated, truncated, discount, inside = (np.asarray(x) for x in methods(both))
    n = 16
    assert not terminal[:n].any() and np.all(discount[:n] == 1.0) and inside[:n].all()  # reset states
    assert term.any() and trunc.any()  # both kinds of ending occur (states go on past them: step_env)
    np.testing.assert_array_equal(terminal[n:], done.reshape(-1))
    np.testing.assert_array_equal(terminated[n:], term.reshape(-1))
    np.testing.assert_array_equal(truncated[n:], trunc.reshape(-1))
    np.testing.assert_array_equal(discount[n:], disc.reshape(-1))
    ended = np.cumsum(done, 0)
    assert inside[n:][((ended == 0) | ((ended == 1) & done)).reshape(-1)].all()  # every state up to its episode's end
    sample = space.sample(jax.random.PRNGKey(0))
    assert set(sample) == set(EnvState.__dataclass_fields__)
    for name, value in sample.items():
        assert value.shape == getattr(st, name).shape[1:] and value.dtype == getattr(st, name).dtype, name


@pytest.mark.parametrize("draw", [
    lambda k: jax.random.normal(k, (180,)),
    lambda k: jax.random.normal(k, (12, 2)),
    lambda k: jax.random.uniform(k, (16, 2, 2), minval=1.0, maxval=9.0),
    lambda k: jax.random.uniform(k, (), minval=-jnp.pi, maxval=jnp.pi),
    lambda k: jax.random.randint(k, (12,), 8, 17),
    lambda k: jax.random.bits(k, (3, 5)),
    lambda k: jax.random.key_data(jax.random.split(k, 5)),
    lambda k: jax.random.key_data(jax.random.fold_in(k, 11)),
])
def test_the_unrolled_threefry_draws_what_jax_random_draws(draw):
    # The environment draws through _jaxutil.threefry for speed; its maps and noise must be those
    # of jax.random on the same keys, or v0's committed results would stop being reproducible.
    from jaxnav._jaxutil import threefry

    keys = jax.random.split(jax.random.PRNGKey(2024), 300)
    ours = jax.jit(jax.vmap(lambda k: draw(threefry(k))))(keys)
    theirs = jax.vmap(lambda k: draw(jax.random.wrap_key_data(k)))(keys)
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(theirs))
    typed = jax.vmap(lambda k: draw(threefry(jax.random.wrap_key_data(k))))(keys)  # typed keys too
    np.testing.assert_array_equal(np.asarray(typed), np.asarray(theirs))


def test_the_unrolled_threefry_defers_to_jax_when_threefry_is_not_partitionable():
    # The unrolled hash counts as jax's partitionable threefry does; with that setting off, jax
    # draws other bits, and threefry(key) must hand the draw back to jax rather than diverge.
    from jaxnav._jaxutil import threefry

    keys = jax.random.split(jax.random.PRNGKey(5), 50)
    draw = jax.vmap(lambda k: jax.random.normal(k, (180,)))
    with jax.threefry_partitionable(False):
        ours = jax.vmap(lambda k: jax.random.normal(threefry(k), (180,)))(keys)
        theirs = draw(keys)
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(theirs))
    assert not np.array_equal(np.asarray(theirs), np.asarray(draw(keys)))  # the setting matters


# What docs/environment.md ("Wider vectors") tells users to pass for speed on AVX-512 CPUs.
WIDE_VECTORS = {"xla_cpu_prefer_vector_width": 512}


def _has_avx512() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return "avx512f" in f.read().split()
    except OSError:  # not Linux: run the test
        return True


@pytest.mark.slow
@pytest.mark.skipif(not _has_avx512(),
                    reason="the 512-bit option is for AVX-512 CPUs (docs/environment.md); this CPU has no AVX-512")
@pytest.mark.parametrize("scenario", ["training-v1", "dynamic-v0"])
def test_512_bit_vectors_leave_every_step_unchanged(scenario):
    # Compiled at LLVM's full optimisation (the suite's level 0 does not vectorise, so it could not
    # tell): 64 environments x 30 random-action steps with auto-resets, every observation, reward
    # and done compared bit for bit with and without 512-bit vectors.
    env, params = jaxnav.make(scenario)
    n = 64

    def rollout(key, params):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, n), params)

        def body(state, k):
            ka, ks = jax.random.split(k)
            action = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
            obs, state, reward, done, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(ks, n), state, action, params)
            return state, (obs, reward, done)

        return jax.lax.scan(body, state, jax.random.split(k1, 30))[1]

    full = {"xla_backend_optimization_level": 3}
    plain = jax.jit(rollout, compiler_options=full)(jax.random.PRNGKey(0), params)
    wide = jax.jit(rollout, compiler_options={**full, **WIDE_VECTORS})(jax.random.PRNGKey(0), params)
    assert int(jnp.sum(plain[2])) > 0  # some environments were reset on the way
    for a, b in zip(plain, wide):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_registered_ids_need_no_gymnax_and_the_name_carries_the_world():
    import subprocess
    import sys

    code = ("import sys, jaxnav; ids = jaxnav.registered_envs; assert 'gymnax' not in sys.modules; "
            "assert len(ids) == 5 * len(jaxnav.VERSIONS) and 'dynamic-v2' in ids and 'training-v0' in ids; "
            "assert all(jaxnav.make(i)[0].name == 'jaxnav-' + i.rsplit('-', 1)[1] for i in ids); "
            "assert jaxnav.make('static1-v2')[0] == jaxnav.make('dynamic-v2')[0]")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
