"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX.

With gymnax installed (`pip install 'jaxnav[gymnax]'`), every scenario of every world version is
registered with gymnax as `JaxNav-<scenario>-v<N>` (`jaxnav.gymnax_env`), so that after
`import jaxnav` `gymnax.make("JaxNav-training-v1")` works. The registration happens when gymnax
is imported, before or after jaxnav: `import jaxnav` itself does not import gymnax, whose import
takes seconds (seaborn, pandas) and starts JAX's backend, which would pin `train.py` to one CPU
device before it asks XLA for one device per core."""
from jaxnav import _import_hook, worlds
from jaxnav.env import EnvParams, EnvState, NavEnv
from jaxnav.scenarios import SCENARIOS, VERSIONS, full_name, make, scenario_names, scenario_params, stack_params

__all__ = ["EnvParams", "EnvState", "NavEnv", "SCENARIOS", "VERSIONS", "full_name", "make", "scenario_names",
           "scenario_params", "stack_params", "worlds"]


def _register_with_gymnax() -> None:
    import warnings

    try:
        from jaxnav import gymnax_env

        gymnax_env.register_all()
    except Exception as err:  # never break `import gymnax` itself
        warnings.warn(f"jaxnav: could not register its environments with gymnax: {err!r}")


_import_hook.after_import("gymnax", _register_with_gymnax)  # now, if gymnax is already imported
