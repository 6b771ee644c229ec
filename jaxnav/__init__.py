"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX.

Two sides: `jaxnav.env`, the environment (geometry, worlds, scenarios, levels; no RL), and
`jaxnav.rl`, the agents, training and evaluation built on it. The environment's entry points are
also here (`jaxnav.make`, `jaxnav.NavEnv`, ...), and every module keeps its older flat name:
`from jaxnav import geometry, agents` or `import jaxnav.levels` give the modules of `jaxnav.env`
and `jaxnav.rl` themselves (`_import_hook.alias`), imported only when asked for.

With gymnax installed (`pip install 'jaxnav[gymnax]'`), every scenario of every world version is
registered with gymnax as `JaxNav-<scenario>-v<N>` (`jaxnav.env.gymnax_env`), so that after
`import jaxnav` `gymnax.make("JaxNav-training-v1")` works. The registration happens when gymnax
is imported, before or after jaxnav: `import jaxnav` itself does not import gymnax, whose import
takes seconds (seaborn, pandas) and starts JAX's backend, which would pin `train.py` to one CPU
device before it asks XLA for one device per core."""
from jaxnav import _import_hook
from jaxnav._version import __version__
from jaxnav.env import (SCENARIOS, VERSIONS, EnvParams, EnvState, Level, NavEnv, full_name, make, registered_envs,
                        scenario_names, scenario_params, stack_params, worlds)

__all__ = ["EnvParams", "EnvState", "Level", "NavEnv", "SCENARIOS", "VERSIONS", "__version__", "full_name", "make",
           "registered_envs", "scenario_names", "scenario_params", "stack_params", "worlds"]

# The flat names of before the env/rl split, for code written against them.
_FLAT = {**{m: "jaxnav.env." + m for m in ("autoreset", "geometry", "gymnax_env", "levels", "mapstats", "render",
                                           "scenarios", "spaces", "worlds")},
         "env": "jaxnav.env",
         **{m: "jaxnav.rl." + m for m in ("agents", "census", "distributed", "evaluation", "experiment", "networks",
                                          "replay", "tao", "training")}}
_import_hook.alias({f"jaxnav.{old}": new for old, new in _FLAT.items() if old != "env"})


def __getattr__(name: str):
    """`jaxnav.levels` and the other flat names, imported on first use."""
    if name in _FLAT:
        import importlib

        return importlib.import_module(_FLAT[name])
    raise AttributeError(f"module 'jaxnav' has no attribute {name!r}")


def _register_with_gymnax() -> None:
    import sys
    import warnings

    own = sys.modules.get("jaxnav.env.gymnax_env")
    if own is not None and not hasattr(own, "register_all"):
        return  # gymnax_env's own `import gymnax` got us here; it registers once it is loaded
    try:
        from jaxnav.env import gymnax_env

        gymnax_env.register_all()
    except Exception as err:  # never break `import gymnax` itself
        warnings.warn(f"jaxnav: could not register its environments with gymnax: {err!r}")


_import_hook.after_import("gymnax", _register_with_gymnax)  # now, if gymnax is already imported
