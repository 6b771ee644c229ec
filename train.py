"""Train TAO-TD3, TD3 or SAC, all seeds at once:  python train.py --seeds 10

Every hyperparameter is a flag with the paper's value as its default (see --help).
A sweep trains a grid of continuous settings times the seeds in one program:
    python train.py --algo td3 --seeds 2 --sweep actor_lr=1e-4,3e-4 critic_lr=1e-4,3e-4
"""
import sys

from jaxnav.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
