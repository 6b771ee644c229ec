"""Environment throughput: steps per second with random actions inside a jitted `lax.scan`.

    python bench/env_throughput.py                  # all scenarios, 1/64/1024/4096 envs
    python bench/env_throughput.py --quick          # training only, 64 and 1024 envs
    python bench/env_throughput.py --vs-jaxnav      # also JaxMARL's JaxNav, same process, same way
    python bench/env_throughput.py --chunks         # auto-reset chunk sizes at 1024 envs
    python bench/env_throughput.py --devices 2      # also the batch split over 2 host devices
    python bench/env_throughput.py --vector-width 512   # also vmap(step) compiled for 512-bit vectors
    python bench/env_throughput.py --worlds v1 v2   # vmap(step) on training of each world, back to back
    python bench/env_throughput.py --pool 10000     # training-v2 resetting from a pool of levels, vs training-v1

Every rollout keeps what a consumer reads from a step, the observation, the reward and `done`
(it sums them into its output), so XLA cannot delete the sensor or the reward as dead code. For
each batch size it times three ways of stepping:
* `vmap(step)`: `jax.vmap(env.step)`, the call every consumer makes (auto-reset resets only the
  environments that finished, `jaxnav.env.autoreset`);
* `select`: the same step with auto-reset written the naive way (gymnax's), which under vmap
  samples a new map for every environment on every step: what `vmap(step)` would cost without
  `jaxnav.env.autoreset`;
* `step_env`: the step without any reset, the ceiling.
It also times map sampling alone (resets per second). Figures are medians of `--repeats` runs
after compilation; one compiled program serves all five scenarios (params are arguments).
`--devices D` runs D host devices (one per core) and splits the batch over them with `shard_map`,
each device stepping its own `vmap(step)`. `--vector-width 512` adds `vmap(step)` compiled with
`compiler_options={"xla_cpu_prefer_vector_width": 512}` (XLA's CPU backend emits 256-bit vectors by
default; on AVX-512 CPUs the wider ones give the same results, tests/test_env.py).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

if "--devices" in sys.argv:  # host devices must be set before jax starts
    n = sys.argv[sys.argv.index("--devices") + 1]
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={n}"

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

import jaxnav
from jaxnav.env import autoreset
from jaxnav.timing import local_rollout, median_time


def select_step(env: jaxnav.NavEnv):
    """`env.step` with the auto-reset written as gymnax writes it: reset, then select."""

    def step(key, state, action, params):
        k_step, k_reset = jax.random.split(key)
        obs, st, reward, done, info = env.step_env(k_step, state, action, params)
        obs_re, st_re = env.reset_env(k_reset, params)
        st = jax.tree.map(lambda re, s: jax.lax.select(done, re, s), st_re, st)
        return jax.lax.select(done, obs_re, obs), st, reward, done, info

    return step


def make_rollout(env: jaxnav.NavEnv, step, n: int, steps: int, devices: int = 1, compiler_options=None,
                 env_reset=None):
    """The jitted rollout; with several devices each runs n / devices envs (`shard_map`)."""
    if devices == 1:
        return jax.jit(local_rollout(env, step, n, steps, env_reset), compiler_options=compiler_options)
    mesh = Mesh(np.array(jax.devices()[:devices]), ("env",))
    inner = local_rollout(env, step, n // devices, steps)
    # check_vma=False: a reset state's counters are constants, which shard_map's loop-carry type
    # check would otherwise ask to mark as varying by hand.
    spread = jax.shard_map(lambda k, p: inner(k[0], p)[None], mesh=mesh, check_vma=False,
                           in_specs=(PartitionSpec("env"), PartitionSpec()), out_specs=PartitionSpec("env"))
    return jax.jit(lambda key, params: spread(jax.random.split(key, devices), params).sum())


def make_resets(env: jaxnav.NavEnv, n: int):
    return jax.jit(
        lambda key, params: jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)[0].sum())


def compare_worlds(args) -> int:
    """`--worlds`: vmap(step) steps/s and resets/s on `training-<world>`, the worlds timed in turns
    (one repeat each, round after round) so that a busy moment of the shared CPU hits all alike."""
    envs = [1024] if args.envs == [1, 64, 1024, 4096] else args.envs
    print(f"# jax {jax.__version__}, {os.cpu_count()} cpus, {platform.processor() or platform.machine()}; "
          f"training of worlds {', '.join(args.worlds)}; medians of {args.repeats} turns of {args.steps} steps")
    for n in envs:
        progs = {}
        for w in args.worlds:
            env, params = jaxnav.make(f"training-{w}")
            progs[w] = (make_rollout(env, env.step, n, args.steps), make_resets(env, n), params)
        times = {w: ([], []) for w in args.worlds}
        key = jax.random.PRNGKey(0)
        for _ in range(args.repeats):
            for w, (roll, resets, params) in progs.items():
                times[w][0].append(median_time(roll, key, params, repeats=1))
                times[w][1].append(median_time(resets, key, params, repeats=1))
        base = None
        for w in args.worlds:
            sps = n * args.steps / float(np.median(times[w][0]))
            rps = n / float(np.median(times[w][1]))
            base = base or (sps, rps)
            print(f"training-{w} {n:>5} envs: vmap(step) {sps:>10,.0f} steps/s ({sps / base[0]:.2f}x), "
                  f"resets {rps:>9,.0f}/s ({rps / base[1]:.2f}x)", flush=True)
    return 0


def compare_pool(args) -> int:
    """`--pool N`: vmap(step) on training-v2 with its auto-reset drawing from a pool of N levels
    (`jaxnav.env.wrappers.LevelPool`), beside training-v1 and plain training-v2, timed in turns."""
    from jaxnav.env.wrappers import LevelPool, sample_pool

    envs = [1024] if args.envs == [1, 64, 1024, 4096] else args.envs
    v1, p1 = jaxnav.make("training-v1")
    v2, p2 = jaxnav.make("training-v2")
    pooled = LevelPool(v2)
    t0 = time.perf_counter()
    pool = jax.block_until_ready(sample_pool(v2, jax.random.PRNGKey(1), args.pool, p2))
    made = time.perf_counter() - t0
    print(f"# jax {jax.__version__}, {os.cpu_count()} cpus, {platform.processor() or platform.machine()}; a pool of "
          f"{args.pool:,} training-v2 levels made in {made:.0f} s (compilation included); medians of {args.repeats} "
          f"turns of {args.steps} steps")
    for n in envs:
        progs = {"training-v1": (make_rollout(v1, v1.step, n, args.steps, env_reset=v1.reset), p1),
                 "training-v2": (make_rollout(v2, v2.step, n, args.steps, env_reset=v2.reset), p2),
                 f"training-v2, pool of {args.pool:,}": (make_rollout(v2, pooled.step, n, args.steps,
                                                                        env_reset=pooled.reset), pool)}
        times = {name: [] for name in progs}
        key = jax.random.PRNGKey(0)
        for _ in range(args.repeats):
            for name, (roll, params) in progs.items():
                times[name].append(median_time(roll, key, params, repeats=1))
        base = n * args.steps / float(np.median(times["training-v1"]))
        for name in progs:
            sps = n * args.steps / float(np.median(times[name]))
            print(f"{name:>28} {n:>5} envs: vmap(step) {sps:>10,.0f} steps/s ({sps / base:.2f}x training-v1)",
                  flush=True)
    return 0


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


def cast_seconds(env, n: int, repeats: int) -> dict:
    """Ray casting alone on `training` maps, 180 beams, three ways -> seconds per batch of n."""
    from jaxnav.env import geometry

    params = jaxnav.make("training")[1]
    _, states = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), n), params)
    local, mask, angles = jax.vmap(env.beam_frame, in_axes=(0, None))(states, params)
    rings, num_vertices, count = jax.vmap(env.sensor_rings, in_axes=(0, None))(states, params)
    o, R = jnp.zeros(2), params.max_range
    ways = {
        "broadcast": lambda s, m, r, v, c: broadcast_cast_rays(o, angles[0], s, m, R),
        "cast_rays": lambda s, m, r, v, c: geometry.cast_rays(o, angles[0], s, m, R),
        "cast_rays_rings": lambda s, m, r, v, c: geometry.cast_rays_rings(o, angles[0], r, v, R, c),
    }
    out = {}
    for name, fn in ways.items():
        f = jax.jit(lambda *a: jax.vmap(fn)(*a).sum())
        out[name] = median_time(f, local, mask, rings, num_vertices, count, repeats=repeats)
    out["edges"] = (local.shape[1], int(mask.sum(1).max()), int(count.max()) * rings.shape[2])
    return out


def jaxmarl_jaxnav_steps_per_second(n: int, steps: int, repeats: int) -> float:
    """JaxMARL's JaxNav, one agent, its defaults (lidar ray-marched over an occupancy grid),
    keeping its observation, reward and done like ours."""
    from jaxmarl import make as jm_make

    env = jm_make("jaxnav", num_agents=1)

    def rollout(key):
        k0, k1 = jax.random.split(key)
        _, state = jax.vmap(env.reset)(jax.random.split(k0, n))

        def body(carry, k):
            state, total = carry
            ka, ks = jax.random.split(k)
            acts = jax.random.uniform(ka, (n, 2), minval=-1.0, maxval=1.0)
            obs, state, rew, dones, _ = jax.vmap(env.step)(jax.random.split(ks, n), state,
                                                           {a: acts for a in env.agents})
            kept = sum(obs[a].sum() + rew[a].sum() for a in env.agents) + dones["__all__"].sum()
            return (state, total + kept), None

        return jax.lax.scan(body, (state, jnp.float32(0.0)), jax.random.split(k1, steps))[0][1]

    return n * steps / median_time(jax.jit(rollout), jax.random.PRNGKey(0), repeats=repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--scenarios", nargs="+", default=list(jaxnav.SCENARIOS))
    parser.add_argument("--steps", type=int, default=100, help="steps per timed scan")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="training only, 64 and 1024 envs")
    parser.add_argument("--vs-jaxnav", action="store_true",
                        help="also time JaxMARL's JaxNav (pip install -e '.[bench]')")
    parser.add_argument("--chunks", action="store_true", help="time auto-reset chunk fractions at 1024 envs, training")
    parser.add_argument("--devices", type=int, default=1, help="also time the batch split over this many host devices")
    parser.add_argument("--vector-width", type=int, default=0,
                        help="also time vmap(step) compiled for this vector width "
                        "in bits (CPU: xla_cpu_prefer_vector_width; 512 on AVX-512 CPUs)")
    parser.add_argument("--worlds", nargs="+", default=None, help="only compare vmap(step) and resets on `training` "
                        "of these world versions at --envs (default 1024), timed in turns, "
                        "with each one's ratio to the first")
    parser.add_argument("--pool", type=int, default=0, help="only compare vmap(step) on training-v2 resetting from a "
                        "pool of this many levels with training-v1 and plain training-v2 at --envs (default 1024)")
    args = parser.parse_args()
    if args.pool:
        return compare_pool(args)
    if args.worlds:
        return compare_worlds(args)
    if args.quick:
        args.envs, args.scenarios = [64, 1024], ["training"]

    env = jaxnav.NavEnv()
    print(f"# jax {jax.__version__} on {jax.devices()[0].device_kind}, {os.cpu_count()} cpus, "
          f"{platform.processor() or platform.machine()}; world {env.world}")
    print(f"# medians of {args.repeats} runs of {args.steps} steps after compilation; "
          "observation, reward and done kept")
    if args.chunks:
        n, params = 1024, jaxnav.make("training")[1]
        for frac in [1 / 8, 1 / 16, 1 / 32, 1 / 64, 1 / 128]:
            autoreset.CHUNK_FRACTION = frac  # read when the step is traced; a fresh rollout retraces
            t = median_time(make_rollout(env, env.step, n, args.steps), jax.random.PRNGKey(0), params,
                            repeats=args.repeats)
            print(f"chunk 1/{round(1 / frac):<4} ({max(1, round(n * frac)):>3} resets per iteration): "
                  f"{n * args.steps / t:>10,.0f} steps/s", flush=True)
        return
    ways = {"vmap(step)": env.step, "select": select_step(env), "step_env": env.step_env}
    head = f"{'scenario':>9} {'envs':>5} " + " ".join(f"{w + '/s':>13}" for w in ways) + f" {'resets/s':>10}"
    if args.devices > 1:
        head += f" {f'vmap(step) x{args.devices} dev/s':>22}"
    wide = {"xla_cpu_prefer_vector_width": args.vector_width} if args.vector_width else None
    if wide:
        head += f" {f'vmap(step) {args.vector_width}-bit/s':>20}"
    print(head)
    results = {}
    for n in args.envs:
        progs = {w: make_rollout(env, step, n, args.steps) for w, step in ways.items()}
        resets = make_resets(env, n)
        spread = (make_rollout(env, env.step, n, args.steps, args.devices)
                  if args.devices > 1 and n % args.devices == 0 else None)
        widened = make_rollout(env, env.step, n, args.steps, compiler_options=wide) if wide else None
        for name in args.scenarios:
            params = jaxnav.make(name)[1]
            key = jax.random.PRNGKey(0)
            # Above 1,024 envs the naive select (every env resets every step) only costs minutes.
            sps = {w: n * args.steps / median_time(p, key, params, repeats=args.repeats) if w != "select" or n <= 1024
                   else float("nan") for w, p in progs.items()}
            results[(name, n)] = sps["vmap(step)"]
            line = f"{name:>9} {n:>5} " + " ".join(f"{sps[w]:>13,.0f}" for w in ways)
            line += f" {n / median_time(resets, key, params, repeats=args.repeats):>10,.0f}"
            if spread is not None:
                line += f" {n * args.steps / median_time(spread, key, params, repeats=args.repeats):>22,.0f}"
            elif args.devices > 1:
                line += f" {'':>22}"
            if widened is not None:
                results[(name, n, "wide")] = n * args.steps / median_time(widened, key, params, repeats=args.repeats)
                line += f" {results[(name, n, 'wide')]:>20,.0f}"
            print(line, flush=True)
    cast = cast_seconds(env, 1024, args.repeats)
    E, live, visited = cast["edges"]
    print(f"ray casting alone, 1024 envs x 180 beams on training ({E} edge slots, at most {live} real, "
          f"{visited} visited by the ring loop): " + ", ".join(
              f"{w} {cast[w] * 1e3:.2f} ms" for w in ["broadcast", "cast_rays", "cast_rays_rings"]) +
          f" ({cast['cast_rays'] / cast['cast_rays_rings']:.1f}x over cast_rays, "
          f"{cast['broadcast'] / cast['cast_rays_rings']:.1f}x over broadcast)", flush=True)
    if args.vs_jaxnav:
        try:
            import jaxmarl  # noqa: F401
        except ImportError:
            print("# --vs-jaxnav: jaxmarl is not installed (pip install -e '.[bench]')")
            return
        theirs = {n: jaxmarl_jaxnav_steps_per_second(n, args.steps, args.repeats) for n in [64, 1024]}
        for n, sps in theirs.items():
            print(f"JaxMARL JaxNav, 1 agent, {n:>5} envs: {sps:>10,.0f} steps/s", flush=True)
        best = max(theirs, key=theirs.get)
        for n in [n for n in args.envs if ("training", n) in results]:
            print(f"jaxnav training vmap(step) at {n} envs / JaxNav at its best batch ({best}): "
                  f"{results[('training', n)] / theirs[best]:.1f}x" + (
                      f" ({results[('training', n, 'wide')] / theirs[best]:.1f}x with {args.vector_width}-bit vectors)"
                      if ("training", n, "wide") in results else ""), flush=True)


if __name__ == "__main__":
    main()
