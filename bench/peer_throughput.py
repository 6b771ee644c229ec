"""Training throughput of the peer agents (scripts/peer_agents.py's programs): environment steps
per second for all seeds at once, and the wall-clock that each budget of the agent's ladder would take.

    python bench/peer_throughput.py                          # ppo, ppo_window, ppo_tao; 10 seeds
    python bench/peer_throughput.py --agents ppo_tao --updates 2 --repeats 3
    python bench/peer_throughput.py --agents rejax_sac rejax_td3 --updates 1024 --repeats 3

Each agent's program is `peer_training.Runner`'s chunk, as the runs use it, with `--updates`
rejax updates (PPO: 256 envs x 128 steps each; SAC and TD3: one step of 16 envs, an even number
for TD3, whose iteration is two) per seed instead of a run's chunk (`peer_training.RUNS`: 80
for ppo and ppo_window, 16 for ppo_tao, 8,192 for SAC and TD3); the first call
(compilation) is not timed, then the median of `--repeats` calls, each from the same initial state
(for SAC and TD3, the state once their replay is filled, when their updates begin).
A chunk returns the train state and the episode totals, so XLA keeps all of its work. Needs rejax
(`pip install -e '.[peers]'`).
"""
from __future__ import annotations

import argparse
import os

from jaxnav.rl import distributed

distributed.use_every_core()  # as scripts/peer_agents.py: one host device per core

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxnav.env.mapstats import provenance  # noqa: E402
from jaxnav.rl import peer_training  # noqa: E402
from jaxnav.timing import median_time  # noqa: E402


def steps_per_second(agent: str, env: str, seeds: int, updates: int, repeats: int) -> tuple[float, float]:
    """-> (median seconds of one chunk, environment steps per second for all seeds)."""
    settings = peer_training.SETTINGS[agent]
    steps = settings.get("num_envs", 1) * settings.get("num_steps", 1) * updates  # TD3: updates must be even
    config = peer_training.PeerConfig(agent=agent, env=env, seeds=seeds, total_steps=steps, log_every=steps,
                                      chunk_logs=1, budgets=(steps,))
    runner = peer_training.Runner(config)
    ts = runner.init()
    # Off-policy agents (rejax_sac, rejax_td3) take no gradient step until their replay holds
    # `fill_buffer` transitions: time the chunks after that, as most of a run is.
    fill = getattr(runner.algo, "fill_buffer", 0)
    while fill and int(np.asarray(ts.global_step).min()) <= fill:
        ts = runner.chunk(ts)[0]
    seconds = median_time(runner.chunk, ts, repeats=repeats)
    return seconds, steps * seeds / seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", nargs="+", default=["ppo", "ppo_window", "ppo_tao"], choices=list(peer_training.AGENTS))
    p.add_argument("--env", default="training-v2")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--updates", type=int, default=4,
                   help="rejax iterations per timed chunk: PPO's are 256 envs x 128 steps, SAC's and TD3's one step of "
                        "16 envs, so give those about 1000 (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    for name in ("seeds", "updates", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if "rejax_td3" in args.agents and args.updates % 2:  # one TD3 iteration is policy_delay (2) env steps
        p.error(f"--updates must be even for rejax_td3, whose iteration is two steps of its envs, got {args.updates}")
    print(f"{provenance()}, {os.cpu_count()} cores, {jax.device_count()} host devices, jax {jax.__version__}; "
          f"{args.seeds} seeds on {args.env}, {args.updates} updates a chunk, median of {args.repeats}")
    base = None
    for agent in args.agents:
        seconds, rate = steps_per_second(agent, args.env, args.seeds, args.updates, args.repeats)
        base = base or rate
        ladder = peer_training.PeerConfig.for_agent(agent).budgets
        budgets = ", ".join(f"{b / 1e6:.1f}M: {b * args.seeds / rate / 3600:.1f} h" for b in ladder)
        print(f"{agent:<11} {seconds:8.2f} s a chunk  {rate:9,.0f} steps/s ({base / rate:5.1f}x the first's time)  "
              f"projected for {args.seeds} seeds: {budgets}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
