"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX."""
from jaxnav import worlds
from jaxnav.env import EnvParams, EnvState, NavEnv
from jaxnav.scenarios import SCENARIOS, VERSIONS, full_name, make, scenario_names, scenario_params, stack_params

__all__ = ["EnvParams", "EnvState", "NavEnv", "SCENARIOS", "VERSIONS", "full_name", "make", "scenario_names",
           "scenario_params", "stack_params", "worlds"]
