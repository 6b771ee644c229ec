"""The env-side wrappers: TAO's window for any agent, episode totals in the state, and resets
from a pool of levels; each under vmap with auto-reset, as a trainer steps them."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.env.wrappers import (
    EpisodeStatistics,
    LevelPool,
    ObservationWindow,
    PoolParams,
    _sample_levels,
    init_window,
    push_window,
    sample_pool,
)
from jaxnav.rl import tao

ENV, PARAMS = jaxnav.make("training-v2")
N = 4


def run(env, params, steps, key=jax.random.PRNGKey(0), action=(0.6, 0.0)):
    """`steps` vmapped auto-resetting steps of N envs with a fixed action -> every output, stacked."""
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, N), params)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(state, k):
        obs, state, reward, done, info = step(jax.random.split(k, N), state,
                                              jnp.broadcast_to(jnp.array(action), (N, 2)), params)
        return state, (obs, state, reward, done, info)

    last, out = jax.lax.scan(body, state, jax.random.split(key, steps))
    return obs, last, out


def test_the_tao_module_gives_the_env_sides_window_functions():
    assert tao.init_window is init_window and tao.push_window is push_window


@pytest.mark.slow
def test_the_window_pads_at_reset_and_restarts_where_an_episode_ends():
    H = 5
    wrapped = ObservationWindow(ENV, H)
    assert wrapped.observation_space(PARAMS).shape == (H, ENV.obs_dim) and wrapped == ObservationWindow(ENV, H)
    assert hash(wrapped) == hash(ObservationWindow(ENV, H)) and wrapped != ObservationWindow(ENV, H + 1)
    obs0, _, (window, _, _, done, info) = jax.jit(lambda: run(wrapped, PARAMS, 120))()
    _, _, (plain, _, _, plain_done, plain_info) = jax.jit(lambda: run(ENV, PARAMS, 120))()
    np.testing.assert_array_equal(done, plain_done)  # the wrapper changes nothing the env does
    assert bool(done.any()), "no episode ended in 120 steps: the test would not see a restart"
    np.testing.assert_array_equal(obs0, np.broadcast_to(obs0[:, :1], obs0.shape))  # H copies of o_0
    for e in range(N):  # rebuilt from the plain observations the way TAO-TD3's loop does
        w = init_window(obs0[e, -1], H)
        for t in range(120):
            # the pre-reset observation is the ended episode's last window, as the observation is a window
            np.testing.assert_array_equal(info["final_observation"][t, e],
                                          push_window(w, plain_info["final_observation"][t, e]))
            w = tao.reset_window_where(plain_done[t, e], w, plain[t, e])
            np.testing.assert_array_equal(window[t, e], w)
    assert info["final_observation"].shape == window.shape


@pytest.mark.slow
def test_episode_statistics_count_what_the_steps_report():
    counted = EpisodeStatistics(ENV)
    _, last, (_, states, reward, done, info) = jax.jit(lambda: run(counted, PARAMS, 150))()
    totals = jax.device_get(last.totals)
    done, goal, collision = (np.asarray(x) for x in (done, info["goal"], info["collision"]))
    reward = np.asarray(reward)
    returns = np.zeros(N)  # each ended episode's return and length, summed from the rewards
    want_return, want_length = np.zeros(N), np.zeros(N, np.int64)
    steps = np.zeros(N, np.int64)
    for t in range(150):
        returns += reward[t]
        steps += 1
        want_return += np.where(done[t], returns, 0.0)
        want_length += np.where(done[t], steps, 0)
        returns, steps = np.where(done[t], 0.0, returns), np.where(done[t], 0, steps)
    np.testing.assert_allclose(totals.return_sum, want_return, rtol=1e-5)
    np.testing.assert_array_equal(totals.length_sum, want_length)
    np.testing.assert_array_equal(np.asarray(states.episode_length[-1]), steps)
    np.testing.assert_array_equal(totals.episodes, done.sum(0))
    np.testing.assert_array_equal(totals.goals, (done & goal).sum(0))
    np.testing.assert_array_equal(totals.collisions, (done & collision).sum(0))
    np.testing.assert_array_equal(totals.timeouts, (done & ~goal & ~collision).sum(0))
    assert int(totals.episodes.sum()) > 0


@pytest.mark.slow
def test_a_pool_resets_from_its_levels_only_and_one_program_serves_any_pool():
    pool = sample_pool(ENV, jax.random.PRNGKey(5), 3, PARAMS)
    other = sample_pool(ENV, jax.random.PRNGKey(6), 3, PARAMS)
    pooled = LevelPool(ENV)
    with pytest.raises(ValueError, match="sample_pool"):
        pooled.default_params
    roll = jax.jit(lambda p: run(pooled, p, 150))
    for pp in (pool, other):
        _, _, (_, state, _, done, _) = roll(pp)
        assert bool(np.asarray(done).any())
        starts = np.asarray(state.pos)[np.asarray(state.time) == 0]  # every state right after a reset
        goals = np.asarray(state.goal)
        known = np.asarray(pp.levels.goal)
        assert all(any(np.allclose(g, k) for k in known) for g in goals.reshape(-1, 2)), "a goal outside the pool"
        assert all(any(np.allclose(s, k) for k in np.asarray(pp.levels.start)) for s in starts)
    assert roll._cache_size() == 1  # the pool is traced: a new buffer of the same size compiles nothing


def test_a_pool_wraps_the_env_itself_and_wrappers_do_not_forward_what_would_bypass_them():
    with pytest.raises(ValueError, match=r"ObservationWindow\(LevelPool\(env\), 20\)"):
        LevelPool(ObservationWindow(ENV, 3))  # its resets would skip the window
    windowed = ObservationWindow(LevelPool(ENV), 3)
    assert windowed.observation_space(sample_pool(ENV, jax.random.PRNGKey(0), 2, PARAMS)).shape == (3, ENV.obs_dim)
    for name in ("step_env", "reset_env", "reset_to_level"):
        with pytest.raises(AttributeError, match="would bypass the wrapper"):
            getattr(EpisodeStatistics(ENV), name)
    assert ObservationWindow(ENV, 3).obs_dim == ENV.obs_dim  # the rest is forwarded


def test_a_pool_needs_a_positive_size():
    with pytest.raises(ValueError, match="size must be an integer >= 1"):
        sample_pool(ENV, jax.random.PRNGKey(0), 0, PARAMS)
    assert isinstance(sample_pool(ENV, jax.random.PRNGKey(0), 3, PARAMS), PoolParams)
    compiled = _sample_levels._cache_size()
    sample_pool(ENV, jax.random.PRNGKey(1), 3, PARAMS)  # another pool of the same size: the same program
    assert _sample_levels._cache_size() == compiled


@pytest.mark.slow
def test_rejax_ppo_trains_on_the_window():
    rejax = pytest.importorskip("rejax")
    env = ObservationWindow(ENV, 4)
    algo = rejax.PPO.create(env=env, env_params=PARAMS, num_envs=8, num_steps=16, num_epochs=1, num_minibatches=2,
                            total_timesteps=256, eval_freq=256, skip_initial_evaluation=True,
                            normalize_observations=True)
    algo = algo.replace(eval_callback=lambda a, ts, rng: ts.last_obs.shape)
    ts, _ = jax.jit(algo.train)(jax.random.PRNGKey(0))
    assert int(ts.global_step) == 256 and ts.last_obs.shape == (8, 4, ENV.obs_dim)
    assert ts.actor_ts.params["params"]["features"]["Dense_0"]["kernel"].shape[0] == 4 * ENV.obs_dim
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(ts.actor_ts.params))
