"""Levels: sample them with the world's own sampler, save and load a level file, start episodes
from it, and train-style stepping that resets from a pool of levels instead of a fresh map.

    python docs/examples/levels_and_pool.py --levels 1000 --out levels.npz
"""
import argparse

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav.env import levels
from jaxnav.env.wrappers import LevelPool, PoolParams, sample_pool


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="training-v2")
    p.add_argument("--levels", type=int, default=1000)
    p.add_argument("--envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--out", default="levels.npz")
    args = p.parse_args(argv)

    env, params = jaxnav.make(args.env)
    # A pool drawn by the world's own sampler (for v2, every level solvable), saved as a level file.
    pool = sample_pool(env, jax.random.PRNGKey(0), args.levels, params)
    levels.save(args.out, pool.levels, levels.meta_for(env, args.env, note="docs/examples/levels_and_pool.py"))
    loaded, meta = levels.load(args.out, env=env, scenario=args.env)
    same = all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(pool.levels), jax.tree.leaves(loaded)))
    print(f"saved and loaded {levels.num_levels(loaded)} levels of {meta['scenario']}: identical {same}")

    # One episode from a chosen level.
    obs, state = env.reset_to_level(levels.take(loaded, 3), params)
    print(f"level 3: start {np.round(np.asarray(state.pos), 2)}, goal {np.round(np.asarray(state.goal), 2)}, "
          f"{int(state.active.sum())} obstacles")

    # Auto-reset from the pool: no map is planned during the rollout.
    pooled = LevelPool(env)
    pool_params = PoolParams(params, loaded)
    step = jax.vmap(pooled.step, in_axes=(0, 0, 0, None))

    @jax.jit
    def rollout(key):
        _, state = jax.vmap(pooled.reset, in_axes=(0, None))(jax.random.split(key, args.envs), pool_params)

        def body(state, k):
            action = jnp.tile(jnp.array([0.4, 0.3]), (args.envs, 1))
            _, state, reward, done, _ = step(jax.random.split(k, args.envs), state, action, pool_params)
            return state, done.sum()

        return jax.lax.scan(body, state, jax.random.split(key, args.steps))[1].sum()

    print(f"{int(rollout(jax.random.PRNGKey(1)))} episodes ended and were reset from the pool "
          f"in {args.envs} x {args.steps} steps")


if __name__ == "__main__":
    main()
