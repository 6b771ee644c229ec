"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX.

Two sides: `jaxnav.env`, the environment (geometry, worlds, scenarios, levels; no RL), and
`jaxnav.rl`, the agents, training and evaluation built on it. The environment's entry points are
also here (`jaxnav.make`, `jaxnav.NavEnv`, `jaxnav.registered_envs`, ...); every module has one
import path, under `jaxnav.env` or `jaxnav.rl`.

With gymnax installed (`pip install 'jaxnav[gymnax]'`), `import jaxnav.env.gymnax_env` registers
every scenario of every world version with gymnax as `JaxNav-<scenario>-v<N>`, so that
`gymnax.make("JaxNav-training-v2")` works. `import jaxnav` itself does not import gymnax, whose
import takes seconds (seaborn, pandas) and starts JAX's backend, which would pin `train.py` to
one CPU device before it asks XLA for one device per core."""
from jaxnav._version import __version__
from jaxnav.env import (
                        SCENARIOS,
                        VERSIONS,
                        EnvParams,
                        EnvState,
                        Level,
                        NavEnv,
                        full_name,
                        make,
                        registered_envs,
                        scenario_names,
                        scenario_params,
                        stack_params,
                        worlds,
)

__all__ = ["EnvParams", "EnvState", "Level", "NavEnv", "SCENARIOS", "VERSIONS", "__version__", "full_name", "make",
           "registered_envs", "scenario_names", "scenario_params", "stack_params", "worlds"]
