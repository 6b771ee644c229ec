"""Environment throughput: steps per second with random actions inside a jitted `lax.scan`.

    python bench/env_throughput.py                 # all scenarios, 1/64/1024/4096 envs
    python bench/env_throughput.py --quick         # training only, 64 and 1024 envs
    python bench/env_throughput.py --vs-jaxnav     # also JaxMARL's JaxNav, same process

For each batch size it times two ways of stepping:
* `vmap(step)`: gymnax's convention, every environment computes a reset on every step;
* `step_batch`: the same results, resetting only the environments whose episode ended.
It also times map sampling alone (resets per second). Figures are medians of `--repeats` runs
after compilation; one compiled program serves all five scenarios (params are arguments).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxnav  # noqa: E402
from timing import median_time  # noqa: E402  (bench/ is on sys.path when run as a script)


def make_rollout(env: jaxnav.NavEnv, n: int, steps: int, batched: bool):
    def rollout(key, params):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, n), params)

        def body(state, k):
            ka, ks = jax.random.split(k)
            actions = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
            keys = jax.random.split(ks, n)
            if batched:
                _, state, reward, done, _ = env.step_batch(keys, state, actions, params)
            else:
                _, state, reward, done, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state, actions, params)
            return state, done.sum()

        state, dones = jax.lax.scan(body, state, jax.random.split(k1, steps))
        return dones.sum()

    return jax.jit(rollout)


def make_resets(env: jaxnav.NavEnv, n: int):
    return jax.jit(lambda key, params: jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)[0].sum())


def broadcast_cast_rays(origin, angles, segments, mask, max_range):
    """The plain way: every (beam, edge) pair as one broadcast (N, E) array, then a min. Only
    here to measure what `geometry.cast_rays`' loop over edges buys."""
    d = jnp.stack([jnp.cos(angles), jnp.sin(angles)], -1)
    a = segments[:, 0] - origin
    e = segments[:, 1] - segments[:, 0]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    safe = jnp.where(den == 0, 1.0, den)
    t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / safe
    u = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / safe
    ok = (den != 0) & (t >= 0) & (u >= 0) & (u <= 1) & mask[None]
    return jnp.min(jnp.where(ok, t, max_range), axis=1)


def cast_pairs_per_second(env, n: int, repeats: int) -> dict:
    """Ray casting alone on `training` maps: (beam, edge) pairs per second, both ways."""
    from jaxnav import geometry

    params = jaxnav.make("training")[1]
    _, states = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), n), params)
    segs, mask = jax.vmap(env.obstacle_segments, in_axes=(0, None))(states, params)
    angles = jax.vmap(env.beam_angles, in_axes=(0, None))(states, params)
    pairs = n * env.num_beams * segs.shape[1]
    out = {}
    for name, fn in [("broadcast", broadcast_cast_rays), ("cast_rays", geometry.cast_rays)]:
        f = jax.jit(jax.vmap(lambda o, a, s, m: fn(o, a, s, m, params.max_range)))
        out[name] = pairs / median_time(f, states.pos, angles, segs, mask, repeats=repeats)
    return out


def jaxmarl_jaxnav_steps_per_second(n: int, steps: int, repeats: int) -> float:
    """JaxMARL's JaxNav, one agent, its defaults (lidar ray-marched over an occupancy grid)."""
    from jaxmarl import make as jm_make

    env = jm_make("jaxnav", num_agents=1)

    def rollout(key):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(env.reset)(jax.random.split(k0, n))

        def body(state, k):
            ka, ks = jax.random.split(k)
            acts = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
            actions = {a: acts for a in env.agents}
            _, state, _, dones, _ = jax.vmap(env.step)(jax.random.split(ks, n), state, actions)
            return state, dones["__all__"].sum()

        return jax.lax.scan(body, state, jax.random.split(k1, steps))[1].sum()

    return n * steps / median_time(jax.jit(rollout), jax.random.PRNGKey(0), repeats=repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--scenarios", nargs="+", default=list(jaxnav.SCENARIOS))
    parser.add_argument("--steps", type=int, default=100, help="steps per timed scan")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="training only, 64 and 1024 envs")
    parser.add_argument("--vs-jaxnav", action="store_true", help="also time JaxMARL's JaxNav (pip install jaxmarl)")
    args = parser.parse_args()
    if args.quick:
        args.envs, args.scenarios = [64, 1024], ["training"]

    env = jaxnav.NavEnv()
    print(f"# jax {jax.__version__} on {jax.devices()[0].device_kind}, {os.cpu_count()} cpus, {platform.processor() or platform.machine()}")
    print(f"# medians of {args.repeats} runs of {args.steps} steps after compilation")
    print(f"{'scenario':>9} {'envs':>5} {'vmap(step)/s':>13} {'step_batch/s':>13} {'resets/s':>10}")
    results = {}
    for n in args.envs:
        plain, batched, resets = make_rollout(env, n, args.steps, False), make_rollout(env, n, args.steps, True), make_resets(env, n)
        for name in args.scenarios:
            params = jaxnav.make(name)[1]
            key = jax.random.PRNGKey(0)
            t_plain = median_time(plain, key, params, repeats=args.repeats)
            t_batch = median_time(batched, key, params, repeats=args.repeats)
            t_reset = median_time(resets, key, params, repeats=args.repeats)
            sps_plain, sps_batch = n * args.steps / t_plain, n * args.steps / t_batch
            results[(name, n)] = sps_batch
            print(f"{name:>9} {n:>5} {sps_plain:>13,.0f} {sps_batch:>13,.0f} {n / t_reset:>10,.0f}", flush=True)
    cast = cast_pairs_per_second(env, 1024, args.repeats)
    print(f"ray casting alone, 1024 envs x 180 beams x 124 edges: broadcast {cast['broadcast'] / 1e9:.2f} G pairs/s, "
          f"cast_rays {cast['cast_rays'] / 1e9:.2f} G pairs/s ({cast['cast_rays'] / cast['broadcast']:.1f}x)", flush=True)
    if args.vs_jaxnav:
        try:
            import jaxmarl  # noqa: F401
        except ImportError:
            print("# --vs-jaxnav: jaxmarl is not installed (pip install -e '.[bench]')")
            return
        for n in [n for n in args.envs if n in (64, 1024)]:
            theirs = jaxmarl_jaxnav_steps_per_second(n, args.steps, args.repeats)
            ours = results.get(("training", n))
            line = f"JaxMARL JaxNav, 1 agent, {n:>5} envs: {theirs:>10,.0f} steps/s"
            if ours:
                line += f"   jaxnav training step_batch / JaxNav = {ours / theirs:.1f}x"
            print(line, flush=True)


if __name__ == "__main__":
    main()
