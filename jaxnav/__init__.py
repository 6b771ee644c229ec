"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX."""
from jaxnav.env import EnvParams, EnvState, NavEnv
from jaxnav.scenarios import SCENARIOS, make, scenario_params, stack_params

__all__ = ["EnvParams", "EnvState", "NavEnv", "SCENARIOS", "make", "scenario_params", "stack_params"]
