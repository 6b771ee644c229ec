"""An unmodified gymnax-based training library from PyPI (rejax) trains on the native env.

rejax unpacks the 5-tuple step of gymnax before 1.0, `(obs, state, reward, done, info)`, which is
what `NavEnv.step` returns, and reads `env_params.max_steps_in_episode` in its evaluation; it
takes the env object and params as they are (`TD3.create(env=env, env_params=params)`)."""
import jax
import numpy as np
import pytest

rejax = pytest.importorskip("rejax")

import jaxnav  # noqa: E402


@pytest.mark.slow
def test_rejax_td3_trains_a_few_thousand_steps_on_the_native_env():
    env, params = jaxnav.make("training-v1")
    steps = 4096
    algo = rejax.TD3.create(env=env, env_params=params, total_timesteps=steps, eval_freq=steps, num_envs=16,
                            buffer_size=steps, fill_buffer=512, batch_size=64, skip_initial_evaluation=True)
    # rejax's own evaluation (greedy episodes on fresh maps, each cut at the
    # env_params.max_steps_in_episode it reads itself), on 16 episodes instead of its default 128.
    algo = algo.replace(
        eval_callback=lambda a, ts, rng: rejax.evaluate.evaluate(a.make_act(ts), rng, a.env, a.env_params, 16))
    ts, (lengths, returns) = jax.jit(algo.train)(jax.random.PRNGKey(0))
    lengths, returns = np.asarray(lengths), np.asarray(returns)
    assert int(ts.global_step) == steps and int(ts.replay_buffer.num_entries) == steps
    assert lengths.shape == returns.shape == (1, 16) and np.isfinite(returns).all()
    assert (lengths >= 1).all() and (lengths <= params.max_steps_in_episode).all()
    leaves = jax.tree.leaves((ts.actor_ts.params, ts.critic_ts.params))
    assert all(np.isfinite(np.asarray(x)).all() for x in leaves)
    init = algo.init_state(jax.random.PRNGKey(0))
    assert any(not np.allclose(a, b)
               for a, b in zip(jax.tree.leaves(init.actor_ts.params), jax.tree.leaves(ts.actor_ts.params)))
    # The TD3 critic loss on the collected transitions, with rejax's own networks: finite.
    batch = ts.replay_buffer.sample(256, jax.random.PRNGKey(1))
    q = algo.vmap_critic(ts.critic_ts.params, batch.obs, batch.action)  # (2 critics, 256)
    next_a = algo.actor.apply(ts.actor_target_params, batch.next_obs)
    target = batch.reward + algo.gamma * (1 - batch.done) * algo.vmap_critic(
        ts.critic_target_params, batch.next_obs, next_a).min(0)
    loss = float(((q - target) ** 2).mean())
    assert np.isfinite(loss) and batch.obs.shape == (256, 23) and np.isin(np.asarray(batch.done), [0, 1]).all()
