"""A random policy on jaxnav, jitted and vmapped, and a GIF of its first episode.

    python docs/examples/random_rollout.py --envs 64 --steps 300 --gif episode.gif
"""
import argparse

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")  # a file, not a window
import jaxnav  # noqa: E402
from jaxnav.env import render  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="training-v2")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--gif", default="episode.gif")
    args = p.parse_args(argv)

    env, params = jaxnav.make(args.env)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))  # auto-resets the environments that finished

    @jax.jit
    def rollout(key):
        k_reset, k_steps = jax.random.split(key)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, args.envs), params)

        def body(state, key):
            k_act, k_env = jax.random.split(key)
            action = jax.random.uniform(k_act, (args.envs, 2), minval=-1.0, maxval=1.0)
            obs, new, reward, done, info = step(jax.random.split(k_env, args.envs), state, action, params)
            return new, (state, reward, done, info["goal"])

        return jax.lax.scan(body, state, jax.random.split(k_steps, args.steps))[1]

    states, reward, done, goal = rollout(jax.random.PRNGKey(0))
    print(f"{int(done.sum())} episodes ended in {args.envs} x {args.steps} steps, {int(goal.sum())} at the goal; "
          f"mean reward {float(reward.mean()):.3f}")
    # The first environment's states up to the end of its first episode (the state before each step).
    first = jax.tree.map(lambda x: x[:, 0], states)
    end = int(jnp.argmax(done[:, 0])) if bool(done[:, 0].any()) else args.steps - 1
    frames = render.animate(args.gif, env, jax.tree.map(lambda x: x[: end + 1], first), params,
                            title=lambda t: f"{args.env}, random actions, step {t}", max_frames=60)
    print(f"wrote {args.gif} ({frames} frames)")


if __name__ == "__main__":
    main()
