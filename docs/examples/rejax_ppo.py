"""An unmodified rejax PPO on the native jaxnav env, then its goal rate on fresh maps.

    pip install rejax
    python docs/examples/rejax_ppo.py --steps 5000000      # about 3 minutes on 2 CPU cores

rejax takes `jaxnav.make`'s env and params as they are: `NavEnv.step` returns the 5-tuple
(obs, state, reward, done, info) that rejax unpacks. Flown here with the mean action, as jaxnav
evaluates every agent.
"""
import argparse

import jax
import jax.numpy as jnp
import rejax

import jaxnav


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="training-v2")
    p.add_argument("--steps", type=int, default=5_000_000, help="environment steps of training")
    p.add_argument("--episodes", type=int, default=256, help="evaluation episodes")
    args = p.parse_args(argv)

    env, params = jaxnav.make(args.env)
    envs, rollout = 256, 128
    algo = rejax.PPO.create(env=env, env_params=params, total_timesteps=args.steps, eval_freq=args.steps,
                            num_envs=envs, num_steps=rollout, num_epochs=4, num_minibatches=8, learning_rate=3e-4,
                            normalize_observations=True, skip_initial_evaluation=True)
    ts, _ = jax.jit(algo.train)(jax.random.PRNGKey(0))

    def mean_action(obs):
        obs = algo.normalize_obs(ts.obs_rms_state, obs)
        return jnp.clip(algo.actor.apply(ts.actor_ts.params, obs[None], method="_action_dist").mean()[0], -1, 1)

    @jax.jit
    def goal_rate(key):
        keys = jax.random.split(key, args.episodes)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

        def body(carry, k):
            obs, state, over, goal = carry
            obs, state, _, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k, args.episodes), state, jax.vmap(mean_action)(obs), params)
            return (obs, state, over | done, goal | (info["goal"] & ~over)), None

        start = (obs, state, jnp.zeros(args.episodes, bool), jnp.zeros(args.episodes, bool))
        over, goal = jax.lax.scan(body, start, jax.random.split(key, params.max_steps_in_episode))[0][2:]
        return goal.mean(), over.mean()

    goal, over = goal_rate(jax.random.PRNGKey(1))
    print(f"rejax PPO, {int(ts.global_step):,} steps on {args.env}: goal rate {float(goal):.3f} "
          f"on {args.episodes} fresh episodes ({float(over):.3f} ended within the time limit)")


if __name__ == "__main__":
    main()
