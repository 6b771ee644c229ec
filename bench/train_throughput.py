"""Training throughput: time per episode (rollout and updates separately) for all seeds at once.

    python bench/train_throughput.py                    # 10 seeds, all three algorithms
    python bench/train_throughput.py --algos tao_td3 --seeds 10
    python bench/train_throughput.py --precisions float32 bfloat16   # the default: both, back to back
    python bench/train_throughput.py --worlds v1 v2 --precisions float32   # training-v1 beside training-v2

For each algorithm: the median time of one vmapped exploring episode (rollout, stopping when every
seed's episode has ended), of one episode's updates (10 critic + 5 actor, all seeds), the
projected wall-clock of the 10,000-episode run, and the matmul FLOP/s of the update (counted from
its jaxpr, loops included; see `matmul_flops`) against a float32 matmul peak measured in the same
process. Each precision (`HParams.precision`) is timed back to back in the same process; the last
line is the bfloat16 / float32 speed-up of the updates and of the rollout per step (the two
precisions' policies act differently, so their episodes differ in length). With `--worlds`, each
algorithm trains on `training-<world>` of each world back to back (default: `training`, the latest
world); the last lines are each world's episode time (rollout + updates) and rollout time per step
against the first world's: what a world's resets cost a training run.
"""
from __future__ import annotations

import argparse
import os

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav.rl import agents, distributed, networks, replay, training
from jaxnav.timing import median_time

# As train.py: one host device per core, seeds sharded over them. Compare with one device by
# running with XLA_FLAGS=--xla_force_host_platform_device_count=1.
distributed.use_every_core()


def matmul_peak(repeats: int) -> float:
    n = 2048
    a = jax.random.normal(jax.random.PRNGKey(0), (n, n))
    f = jax.jit(lambda a: a @ a)
    return 2 * n**3 / median_time(f, a, repeats=repeats)


def matmul_flops(fn, *args) -> float:
    """Multiply-add FLOPs (2·M·N·K per dot) of `fn(*args)`, read off its jaxpr with every `scan`
    body counted `length` times. XLA's own cost analysis counts a loop body once, which makes it
    useless here: the update is a scan of scans with an LSTM scan inside."""

    def count(jaxpr) -> float:
        total = 0.0
        for eqn in jaxpr.eqns:
            name = eqn.primitive.name
            if name == "dot_general":
                (lc, rc), (lb, rb) = eqn.params["dimension_numbers"]
                lhs, rhs = (v.aval.shape for v in eqn.invars)
                k = np.prod([lhs[i] for i in lc])
                batch = np.prod([lhs[i] for i in lb])
                m = np.prod([d for i, d in enumerate(lhs) if i not in lc and i not in lb])
                n = np.prod([d for i, d in enumerate(rhs) if i not in rc and i not in rb])
                total += 2.0 * batch * m * n * k
                continue
            inner = [v for v in eqn.params.values() if hasattr(v, "jaxpr") or hasattr(v, "eqns")]
            for branches in (eqn.params.get("branches") or ()):
                inner.append(branches)
            sub = [count(j.jaxpr if hasattr(j, "jaxpr") else j) for j in inner]
            if name == "cond":
                total += max(sub, default=0.0)
            elif name == "while":
                raise ValueError("matmul_flops: a while loop has no static trip count")
            else:
                total += (eqn.params["length"] if name == "scan" else 1) * sum(sub)
        return total

    return count(jax.make_jaxpr(fn)(*args).jaxpr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=list(agents.ALGORITHMS))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=10_000, help="for the projection")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warm-episodes", type=int, default=20, help="episodes run first to fill the replay")
    parser.add_argument("--precisions", nargs="+", default=["float32", "bfloat16"], choices=networks.PRECISIONS)
    parser.add_argument("--worlds", nargs="+", default=None, help="world versions, each on training-<world>")
    args = parser.parse_args()

    worlds = args.worlds or [None]
    envs = {w: jaxnav.make("training" if w is None else f"training-{w}") for w in worlds}
    peak = matmul_peak(args.repeats)
    sharding = distributed.seed_sharding(args.seeds)
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; "
          f"float32 matmul peak {peak / 1e9:.0f} GFLOP/s (one device); {args.seeds} seeds over "
          f"{sharding.mesh.size} device(s)")
    print(f"{'algo':>8} {'precision':>12} {'rollout s/ep':>13} {'update s/ep':>12} {'steps/ep':>9} "
          f"{'projected min':>14} "
          f"{'update GFLOP/s':>15} {'% of peak':>9}")
    times, per_world = {}, {}
    for algo, precision in [(a, p) for a in args.algos for p in args.precisions]:
        hp = agents.HParams(algorithm=algo, precision=precision)
        progs = {}
        for world in worlds:
            env, params = envs[world]
            tr = training.make_train(hp, env, params)
            ts = jax.jit(jax.vmap(tr.init))(
                jax.device_put(jax.random.split(jax.random.PRNGKey(0), args.seeds), sharding))
            chunk = jax.jit(jax.vmap(tr.train_chunk, in_axes=(0, None)), static_argnums=1)
            ts, _ = chunk(ts, args.warm_episodes)  # replay now holds enough for updates
            keys = jax.device_put(jax.random.split(jax.random.PRNGKey(1), args.seeds), sharding)
            # As `experiment.Run` runs them: each device its own seeds, no waiting for the others.
            each = lambda fn: jax.jit(distributed.on_each_device(jax.vmap(fn), sharding))
            roll = each(lambda p, k, tr=tr, params=params: tr.rollout(p, k, params, True))
            upd = each(lambda a, b, k: agents.update(a, b, k, hp))
            progs[world] = (roll, (ts.agent.params, keys), upd, (ts.agent, ts.replay, keys))
        # The worlds in turns, one repeat each round after round, so that a busy moment of the
        # shared CPU hits all alike.
        runs = {w: ([], []) for w in worlds}
        for _ in range(args.repeats):
            for w, (roll, roll_in, upd, upd_in) in progs.items():
                runs[w][0].append(median_time(roll, *roll_in, repeats=1))
                runs[w][1].append(median_time(upd, *upd_in, repeats=1))
        for world, (roll, roll_in, upd, upd_in) in progs.items():
            t_roll, t_upd = (float(np.median(x)) for x in runs[world])
            steps = float(jnp.max(roll(*roll_in).length))
            flops = matmul_flops(jax.vmap(lambda a, b, k: agents.update(a, b, k, hp)), *upd_in)
            projected = (t_roll + t_upd) * args.episodes / 60
            if world == worlds[0]:
                times[algo, precision] = (t_upd, t_roll / steps)  # rollouts compared per step: episodes differ
            per_world[algo, precision, world] = (t_roll + t_upd, t_roll / steps)
            label = precision if world is None else f"{precision} {world}"
            print(f"{algo:>8} {label:>12} {t_roll:>13.3f} {t_upd:>12.3f} {steps:>9.0f} {projected:>14.1f} "
                  f"{flops / t_upd / 1e9:>15.1f} {100 * flops / t_upd / peak:>8.1f}%", flush=True)
    for w in worlds[1:]:
        print(f"training-{w} / training-{worlds[0]} throughput "
              "(episode: rollout + updates; rollout per step): " + "; ".join(
            f"{a} {p} " + " ".join(f"{f / b:.2f}x" for f, b in zip(per_world[a, p, worlds[0]], per_world[a, p, w]))
            for a in args.algos for p in args.precisions))
    mem = replay.replay_nbytes(n_seeds=10)
    print(f"# replay memory, 10 TAO-TD3 seeds at capacity: {mem}")
    if {"float32", "bfloat16"} <= set(args.precisions):
        print("bfloat16 speed-up over float32 (updates, rollout per step): " + "; ".join(
            f"{a} " + " ".join(f"{f / b:.2f}x" for f, b in zip(times[a, "float32"], times[a, "bfloat16"]))
            for a in args.algos))


if __name__ == "__main__":
    main()
