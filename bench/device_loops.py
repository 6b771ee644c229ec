"""Why training runs each device's seeds on their own (`distributed.on_each_device`): one chunk of
training episodes, jitted two ways over the same 2 devices, timed back to back.

    python bench/device_loops.py                      # TAO-TD3, 10 seeds, chunks of 10 episodes
    python bench/device_loops.py --algo td3 --repeats 5

* partitioned: `jit(vmap(train_chunk))` with the seed axis sharded, XLA's SPMD partitioner
  splitting one program (what `experiment.Run` did before): the vmapped episode loop's "is any
  seed still running?" is a cross-device reduction at every environment step.
* on each device: the same vmapped function inside `shard_map`, each device looping over its own
  seeds until they are done (what `experiment.Run` does).

Both start from the same state after two warm-up chunks (the replay holds transitions, so the
updates run). Prints the median seconds per chunk of each, whether the parameters agree bit for
bit, and the speed-up as its last line.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax
import numpy as np

from jaxnav.rl import distributed
from jaxnav.rl.experiment import Run, RunConfig
from jaxnav.timing import median_time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="tao_td3")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--chunk", type=int, default=10, help="episodes per timed chunk")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    run = Run(RunConfig(algorithm=args.algo, seeds=args.seeds, episodes=10_000, eval_every=args.chunk, eval_episodes=1))
    n, tr, hp = args.chunk, run.trainer, run.row_hp
    vmapped = lambda ts, hp: jax.vmap(tr.train_chunk, (0, None, 0))(ts, n, hp)
    ways = {
        "partitioned": jax.jit(vmapped),
        "on each device": jax.jit(distributed.on_each_device(vmapped, run.sharding)),
    }
    ts = run.initial_state()
    for _ in range(2):
        ts, _ = run.chunk(ts, n)
    ts = jax.block_until_ready(ts)
    print(f"{args.algo}, {args.seeds} seeds over {run.sharding.mesh.size} devices, chunks of {n} episodes, "
          f"median of {args.repeats}")
    seconds, results = {}, {}
    for name, fn in ways.items():
        seconds[name] = median_time(fn, ts, hp, repeats=args.repeats)  # from the same state every time
        results[name] = jax.device_get(fn(ts, hp)[0].agent.params)
        print(f"{name:>15}: {seconds[name]:6.2f} s per chunk", flush=True)
    same = all(np.array_equal(a, b) for a, b in zip(*(jax.tree.leaves(r) for r in results.values())))
    print(f"parameters after one chunk bit for bit equal: {same}")
    print(f"on each device / partitioned: {seconds['partitioned'] / seconds['on each device']:.2f}x faster")


if __name__ == "__main__":
    main()
