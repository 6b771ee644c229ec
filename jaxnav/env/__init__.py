"""The environment side of jaxnav: what another JAX researcher imports. It knows nothing of RL.

    env, params = jaxnav.env.make("dynamic-v1")       # also jaxnav.make
    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, action, params)

Modules: `navenv` (`NavEnv`, `EnvParams`, `EnvState`, `Level`), `geometry` (polygons, exact ray
casting), `worlds` (how each world version makes obstacles), `scenarios` (Table I, `make`),
`levels` (level files), `planning` (reachability and shortest paths on a lattice), `reference`
(the map-aware planner-follower), `level_plans` (both for every level of a set, once), `autoreset`,
`spaces`, `mapstats` (NumPy float64 map statistics), `render` (matplotlib), `gymnax_env` (the
gymnax 1.0 API; needs gymnax)."""
from jaxnav.env import geometry, worlds
from jaxnav.env.navenv import EnvParams, EnvState, Level, NavEnv
from jaxnav.env.scenarios import (
                                  SCENARIOS,
                                  VERSIONS,
                                  full_name,
                                  make,
                                  registered_envs,
                                  scenario_names,
                                  scenario_params,
                                  stack_params,
)

__all__ = ["EnvParams", "EnvState", "Level", "NavEnv", "SCENARIOS", "VERSIONS", "full_name", "geometry", "make",
           "registered_envs", "scenario_names", "scenario_params", "stack_params", "worlds"]
