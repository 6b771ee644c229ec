"""The five benchmark scenarios of the paper's Table I, and `make`.

They differ only in `EnvParams` values, so one compiled `step` serves all of them and a stack of
their params vmaps (`stack_params`).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.env import EnvParams, NavEnv

# name: (static obstacles, dynamic obstacles, density ρ)   -- Table I
SCENARIOS: dict[str, tuple[int, int, float]] = {
    "static1": (7, 0, 0.20),
    "training": (8, 0, 0.25),
    "static2": (10, 0, 0.30),
    "static3": (12, 0, 0.35),
    "dynamic": (6, 6, 0.20),
}


def scenario_params(name: str, **overrides) -> EnvParams:
    """The EnvParams of a Table I scenario, with optional field overrides."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}")
    num_static, num_dynamic, density = SCENARIOS[name]
    known = set(EnvParams.__dataclass_fields__)
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown EnvParams field(s) {unknown}; valid fields: {sorted(known)}")
    fields = {"num_static": num_static, "num_dynamic": num_dynamic, "density": density, **overrides}
    return EnvParams(**fields)


def make(name: str = "training", env: NavEnv | None = None, **overrides) -> tuple[NavEnv, EnvParams]:
    """`env, params = make("dynamic", sensor_noise=0.0)`: the environment and checked params."""
    env = NavEnv() if env is None else env
    return env, env.check_params(scenario_params(name, **overrides))


def stack_params(params: list[EnvParams]) -> EnvParams:
    """Stack several EnvParams along a leading axis, for `jax.vmap(env.step, in_axes=(0, 0, 0, 0))`."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)
