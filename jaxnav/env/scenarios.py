"""The five benchmark scenarios of the paper's Table I in each world version, and `make`.

A scenario name carries its world version, `training-v0` or `training-v1` (`jaxnav.env.worlds`); a
bare name (`training`) means the latest version. Within a version the five scenarios differ only
in `EnvParams` values, so one compiled `step` serves all of them and a stack of their params
vmaps (`stack_params`).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.env import worlds
from jaxnav.env.navenv import EnvParams, NavEnv

# name: (static obstacles, dynamic obstacles, density ρ)   -- Table I
SCENARIOS: dict[str, tuple[int, int, float]] = {
    "static1": (7, 0, 0.20),
    "training": (8, 0, 0.25),
    "static2": (10, 0, 0.30),
    "static3": (12, 0, 0.35),
    "dynamic": (6, 6, 0.20),
}
VERSIONS = tuple(worlds.WORLDS)


def split_name(name: str) -> tuple[str, str | None]:
    """"training-v1" -> ("training", "v1"); a bare "training" -> ("training", None)."""
    base, sep, version = name.rpartition("-")
    if sep and version in worlds.WORLDS:
        return base, version
    return name, None


def full_name(name: str, default_version: str = worlds.LATEST) -> str:
    """The versioned name: "training" -> "training-v1" (or `default_version`); checks both parts."""
    base, version = split_name(name)
    if base not in SCENARIOS:
        names = [f"{s}[-{'|-'.join(VERSIONS)}]" for s in SCENARIOS]
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(names)}")
    if default_version not in worlds.WORLDS:
        raise ValueError(f"world version {default_version!r} is unknown; allowed: {', '.join(VERSIONS)}")
    return f"{base}-{version or default_version}"


def scenario_names(version: str = worlds.LATEST) -> list[str]:
    """The five Table I scenarios of one world version, e.g. ["static1-v1", ..., "dynamic-v1"]."""
    return [full_name(s, version) for s in SCENARIOS]


# Every name `make` takes with its version, world by world: what gymnax knows as `JaxNav-<name>`
# once `jaxnav.env.gymnax_env` is imported, listed here without importing gymnax.
registered_envs: tuple[str, ...] = tuple(name for version in VERSIONS for name in scenario_names(version))


def world_of(name: str) -> str:
    """The world version a (possibly bare) scenario name means: "training" -> the latest."""
    return split_name(full_name(name))[1]


def scenario_params(name: str, **overrides) -> EnvParams:
    """The EnvParams of a Table I scenario in its world version, with optional field overrides."""
    base, version = split_name(full_name(name))
    num_static, num_dynamic, density = SCENARIOS[base]
    known = set(EnvParams.__dataclass_fields__)
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown EnvParams field(s) {unknown}; valid fields: {sorted(known)}")
    world = worlds.WORLDS[version]
    fields = {"num_static": num_static, "num_dynamic": num_dynamic, "density": density, **world.params}
    if base in world.area_scale:
        fields["area_scale"] = world.area_scale[base]
    return EnvParams(**{**fields, **overrides})


def make(name: str = "training", env: NavEnv | None = None, **overrides) -> tuple[NavEnv, EnvParams]:
    """`env, params = make("dynamic-v1", sensor_noise=0.0)`: the environment of the scenario's world
    and its checked params. A bare name means the latest world version."""
    version = world_of(name)
    if env is None:
        env = NavEnv(world=version)
    elif env.world != version:
        raise ValueError(f"scenario {full_name(name)!r} belongs to world {version}, but env is world {env.world}")
    return env, env.check_params(scenario_params(name, **overrides))


def stack_params(params: list[EnvParams]) -> EnvParams:
    """Stack several EnvParams along a leading axis, for `jax.vmap(env.step, in_axes=(0, 0, 0, 0))`."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)
