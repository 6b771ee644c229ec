"""Save the levels of a seeded evaluation as a level file:

    python scripts/save_levels.py --env static3-v1 --episodes 3000 --seed 0 --out results/levels/static3-v1.npz

Level i is the map, start, goal, heading and reset-observation noise of evaluation episode i of
`--seed` (`rollouts.episode_levels(env, params, rollouts.episode_keys(seed, n))`, the reset
half of each episode key, as `rollouts.rollouts` splits it). `python eval.py --levels FILE
--seed SEED` evaluates on exactly those maps, with the per-step noise of its own --seed, and
gives the numbers of `python eval.py --env SCENARIO --episodes N --seed SEED` when the seeds agree.
"""
from __future__ import annotations

import argparse
import os
import sys

import jaxnav
from jaxnav.env import levels, scenarios
from jaxnav.rl import rollouts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", required=True, help="scenario; a bare name means the latest world (training = training-v1)")
    p.add_argument("--episodes", type=int, default=3000, help="levels to save: evaluation episodes 0 .. N-1")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed, as eval.py --seed")
    p.add_argument("--out", required=True, help="output .npz")
    args = p.parse_args(argv)
    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        name = scenarios.full_name(args.env)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    env, params = jaxnav.make(name)
    keys = rollouts.episode_keys(args.seed, args.episodes)
    lv = rollouts.episode_levels(env, params, keys)  # the program evaluate runs on these keys
    command = (f"python scripts/save_levels.py --env {name} --episodes {args.episodes} --seed {args.seed} "
               f"--out {args.out}")
    levels.save(args.out, lv, levels.meta_for(env, name, seed=args.seed, episodes=args.episodes, command=command))
    print(f"wrote {args.out}: {args.episodes} levels of {name} (seed {args.seed}), "
          f"{os.path.getsize(args.out) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
