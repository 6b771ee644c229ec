"""Train agents of another JAX library (rejax) on jaxnav, ten seeds at once, in checkpointed chunks:

    python scripts/peer_agents.py --agent ppo --env training-v2 --out RUNS/v2_peers/ppo   # or: jaxnav-peers ...

Run again with the same flags and folder to resume from the last checkpoint (every 2,621,440
environment steps per seed for ppo and ppo_window, 524,288 for ppo_tao, 131,072 for rejax's SAC
and TD3: `peer_training.RUNS`); the resumed run equals an uninterrupted one (tests/test_peers.py).
The folder gets config.json (every setting, and which differ from rejax's defaults and why),
curve.csv (the goal, collision and timeout rates of the training episodes per 2^19 steps and
seed, 2^15 for SAC and TD3), chunks.csv (wall-clock and steps/s per chunk) and policy_<steps>/ at
each budget of the ladder and at --steps: peer policy folders that `eval.py --policies` flies
with jaxnav alone. Needs rejax (`pip install -e '.[peers]'`). The
settings are `jaxnav.rl.peer_training`'s, fixed before any evaluation of these agents.
"""

from __future__ import annotations

import argparse
import sys

from jaxnav.rl import distributed

distributed.use_every_core()  # before any jax computation: one host device per core


def main(argv: list[str] | None = None) -> int:
    try:
        from jaxnav.rl import peer_training
    except ImportError as err:  # rejax, which only training a peer needs
        print(f"error: {err}; install the peers extra: pip install 'jaxnav[peers]'", file=sys.stderr)
        return 2
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="ppo", choices=list(peer_training.AGENTS))
    p.add_argument("--env", default="training-v2", help="training scenario, versioned (default: %(default)s)")
    p.add_argument("--seeds", type=int, default=10, help="seeds trained together (default: %(default)s)")
    p.add_argument("--steps", type=int, default=None,
                   help="environment steps per seed (default: the top of the agent's ladder, 52,428,800 for PPO "
                        "and 1,048,576 for rejax_sac and rejax_td3)")
    p.add_argument("--until", type=int, default=None,
                   help="stop once the run has this many steps per seed, a multiple of the chunk; run again with a "
                        "later --until (or none) to go on, to the same result (default: --steps)")
    p.add_argument("--out", required=True, help="run folder (resumed when it holds a checkpoint)")
    args = p.parse_args(argv)
    try:
        config = peer_training.run_config(args.agent, args.env, args.seeds, args.steps)
        peer_training.checked_until(config, args.until)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    peer_training.train(config, args.out, log=lambda msg: print(msg, flush=True), until=args.until)
    return 0
