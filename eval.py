"""Monte Carlo evaluation of trained policies:  python eval.py --episodes 3000 --env dynamic

Every algorithm and seed meets the same episodes (keys from --seed alone). Writes
OUT/eval.json and OUT/eval.csv (per seed and across seeds) and prints a table like the paper's.
Each level is first planned on its static obstacles (jaxnav.env.planning): whether it is solvable
(conservative: a level called closed may be open), its shortest path ℓ̂, hence SPL and the goal
rate among the solvable episodes. A map-aware reference (jaxnav.env.reference: not learned, no
sensor, blind to moving obstacles) flies the same episodes as its own row (--no-reference: not).
`--levels FILE ...` evaluates on the maps of level files (scripts/save_levels.py, results/levels/)
instead, each file's scenario, with the per-step noise of --seed: a file saved with the same seed
gives the numbers of the seeded run.
"""
import sys

from jaxnav.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
