"""Train agents of another JAX library (rejax) on jaxnav, ten seeds at once, in checkpointed chunks:

    python scripts/peer_agents.py --agent ppo --env training-v2 --out RUNS/v2_peers/ppo

Run again with the same flags and folder to resume from the last checkpoint (every 2.6M
environment steps per seed); the resumed run equals an uninterrupted one (tests/test_peers.py).
The folder gets config.json (every setting, and which differ from rejax's defaults and why),
curve.csv (the goal, collision and timeout rates of the training episodes per 2^19 steps and
seed), chunks.csv (wall-clock and steps/s per chunk) and policy_<steps>/ at each budget of the
ladder: peer policy folders that `eval.py --policies` flies with jaxnav alone. Needs rejax
(`pip install -e '.[peers]'`). The settings are `jaxnav.rl.peer_training`'s, fixed before any
evaluation of these agents.
"""
from __future__ import annotations

import argparse
import sys

from jaxnav.rl import distributed

distributed.use_every_core()  # before any jax computation

from jaxnav.rl import peer_training  # noqa: E402  (after the device count is set)


def main(argv: list[str] | None = None) -> int:
    defaults = peer_training.PeerConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default=defaults.agent, choices=list(peer_training.AGENTS))
    p.add_argument("--env", default=defaults.env, help="training scenario, versioned (default: %(default)s)")
    p.add_argument("--seeds", type=int, default=defaults.seeds, help="seeds trained together (default: %(default)s)")
    p.add_argument("--steps", type=int, default=defaults.total_steps,
                   help="environment steps per seed (default: %(default)s, the top of the ladder)")
    p.add_argument("--until", type=int, default=None,
                   help="stop once the run has this many steps per seed, a multiple of the 2.6M-step chunk; run "
                        "again with a later --until (or none) to go on, to the same result (default: --steps)")
    p.add_argument("--out", required=True, help="run folder (resumed when it holds a checkpoint)")
    args = p.parse_args(argv)
    try:
        budgets = tuple(b for b in defaults.budgets if b <= args.steps) or (args.steps,)
        config = peer_training.PeerConfig(agent=args.agent, env=args.env, seeds=args.seeds, total_steps=args.steps,
                                          budgets=budgets)
        peer_training.checked_until(config, args.until)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    peer_training.train(config, args.out, log=lambda msg: print(msg, flush=True), until=args.until)
    return 0


if __name__ == "__main__":
    sys.exit(main())
