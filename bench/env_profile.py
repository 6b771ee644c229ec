"""Where a batched step's time goes: its parts timed alone, milliseconds per batch.

    python bench/env_profile.py                     # training, 1,024 environments
    python bench/env_profile.py --env static3 --envs 4096

Each part runs `--steps` times inside one jitted `lax.scan` on fixed reset states (the heading or
position nudged per iteration so that nothing is loop-invariant) and its output is summed, so
that XLA keeps all of it. Medians of `--repeats` runs after compilation.
"""
from __future__ import annotations

import argparse
import resource
import time

import jax

import jaxnav
from jaxnav._jaxutil import threefry  # the environment's draws
from jaxnav.env import worlds
from jaxnav.timing import local_rollout, median_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="training")
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    env, params = jaxnav.make(args.env)
    B, T = args.envs, args.steps
    _, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), B), params)

    def per_batch(fn):
        def f(key):
            return jax.lax.scan(lambda acc, k: (acc + fn(k), None), 0.0, jax.random.split(key, T))[0]
        return median_time(jax.jit(f), jax.random.PRNGKey(1), repeats=args.repeats) / T * 1e3

    def turned(k):
        return st.replace(yaw=st.yaw + jax.random.uniform(k))

    quiet = params.replace(sensor_noise=0.0)
    parts = {
        "sensor: ring casting": lambda k: jax.vmap(env.scan, in_axes=(None, 0, None))(k, turned(k), quiet).sum(),
        "sensor: noise draws": lambda k: jax.vmap(lambda kk: jax.random.normal(threefry(kk), (env.num_beams,)))(
            jax.random.split(k, B)).sum(),
        "same, jax.random's rolled hash": lambda k: jax.vmap(lambda kk: jax.random.normal(kk, (env.num_beams,)))(
            jax.random.split(k, B)).sum(),
        "collision tests": lambda k: jax.vmap(env._collides, in_axes=(0, 0, None))(
            st.prev_pos, st.replace(pos=st.pos + 0.1 * jax.random.uniform(k)), params).sum(),
        "resets: polygons and areas": lambda k: jax.vmap(
            lambda kk: worlds._areas_shapes(kk, params, env.max_obstacles, env.max_vertices)[2])(
            jax.random.split(k, B)).sum(),
        "resets: sample_level": lambda k: jax.vmap(lambda kk: env.sample_level(kk, params).centres)(
            jax.random.split(k, B)).sum(),
        "resets of the whole batch": lambda k: jax.vmap(env.reset_env, in_axes=(0, None))(
            jax.random.split(k, B), params)[0].sum(),
    }
    print(f"# {args.env} ({env.world}), {B} environments, ms per batch (medians of {args.repeats} x {T})")
    for name, step in [("vmap(step), random actions", env.step), ("vmap(step_env), random actions", env.step_env)]:
        roll = jax.jit(local_rollout(env, step, B, T))
        jax.block_until_ready(roll(jax.random.PRNGKey(2), params))  # compiled before the CPU clock starts
        cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        t = median_time(roll, jax.random.PRNGKey(2), params, repeats=args.repeats)
        cpu1, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter() - wall0
        cores = (cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime) / wall  # XLA's thread pool
        print(f"{name:>32}: {t / T * 1e3:7.2f}   ({B * T / t:,.0f} steps/s, {cores:.1f} cores busy)", flush=True)
    for name, fn in parts.items():
        ms = per_batch(fn)
        extra = f"   ({ms / B * 1e3:.1f} µs per reset)" if name.startswith("resets") else ""
        print(f"{name:>32}: {ms:7.2f}{extra}", flush=True)


if __name__ == "__main__":
    main()
