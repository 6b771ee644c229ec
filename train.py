"""Train TAO-TD3, TD3 or SAC, all seeds at once:  python train.py --seeds 10

A thin wrapper of `jaxnav.cli.train` (also installed as `jaxnav-train`), whose docstring is the
`--help` text.
"""
import sys

from jaxnav.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
