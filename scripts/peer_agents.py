"""Train agents of another JAX library (rejax) on jaxnav, ten seeds at once, in checkpointed chunks:

A thin wrapper of `jaxnav.cli.peer_agents` (also installed as `jaxnav-peers`), whose docstring is the
`--help` text.
"""
import sys

from jaxnav.cli.peer_agents import main

if __name__ == "__main__":
    sys.exit(main())
