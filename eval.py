"""Monte Carlo evaluation of trained policies:  python eval.py --episodes 3000 --env dynamic

A thin wrapper of `jaxnav.cli.evaluate` (also installed as `jaxnav-eval`), whose docstring is
the `--help` text.
"""
import sys

from jaxnav.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
