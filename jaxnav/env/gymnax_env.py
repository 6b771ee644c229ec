"""The environment under gymnax 1.0's API (needs `pip install 'jaxnav[gymnax]'`).

`NavEnv` keeps the 5-tuple step of gymnax before 1.0, `(obs, state, reward, done, info)`, which
trainers written for that API (rejax, purejaxrl-style scripts) unpack. gymnax 1.0 changed the
contract: `step` returns `(obs, state, reward, terminated, truncated, info)` with
`info["final_observation"]` (the pre-reset observation), `step_env` returns `terminated` in place
of `done`, and truncation is the environment's `is_truncated(state, params)`. `GymnaxNavEnv` is
a subclass of gymnax's `Environment` around a `NavEnv`: it implements `step_env`, `reset_env`,
`is_truncated` and the optional methods, and inherits gymnax's own `reset`, so gymnax's wrappers
and trainers see exactly gymnax's contract. Its `step` is gymnax's, output for output, except
that the auto-reset is `jaxnav.env.autoreset.where_done`: under `vmap` only the environments that
finished sample a new map, where gymnax's base `step` resets every one and selects (tested equal):

    import gymnax, jaxnav.env.gymnax_env       # this import registers JaxNav-<scenario>-v<N>
    env, params = gymnax.make("JaxNav-training-v1")
    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

On the same keys the observations, states and rewards are the native env's, and
`terminated | truncated` is the native `done`. One difference, from gymnax's definition of
truncation (the time limit reached): a collision or goal on the last allowed step has both flags
set here, while the native `info["truncated"]` is then False.
"""
from __future__ import annotations

import functools
from typing import Any

import jax
from gymnax.environments import environment, spaces

from jaxnav.env import autoreset, scenarios
from jaxnav.env.navenv import EnvParams, EnvState, NavEnv


def gymnax_id(scenario: str) -> str:
    """"training-v1" -> "JaxNav-training-v1" (a bare name means the latest world)."""
    return f"JaxNav-{scenarios.full_name(scenario)}"


class GymnaxNavEnv(environment.Environment):
    """A jaxnav scenario as a gymnax 1.0 `Environment`; `default_params` are the scenario's.

    `GymnaxNavEnv("static3-v0", sensor_noise=0.0)` takes `jaxnav.make`'s arguments; `.nav` is
    the native `NavEnv` it steps."""

    def __init__(self, scenario: str = "training", env: NavEnv | None = None, **overrides):
        self.scenario = scenarios.full_name(scenario)
        self.nav, self._params = scenarios.make(self.scenario, env=env, **overrides)

    # Equal scenarios and sizes make equal environments, so gymnax's jitted `step` (self static)
    # compiles once per scenario and sizes, not once per instance.
    def _key(self):
        return (self.scenario, self.nav, self._params)

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other._key() == self._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        return f"GymnaxNavEnv({self.scenario!r}, {self.nav!r})"

    @property
    def name(self) -> str:
        return gymnax_id(self.scenario)

    @property
    def default_params(self) -> EnvParams:
        return self._params

    @property
    def num_actions(self) -> int:
        return self.nav.num_actions

    # ----------------------------------------------------------------- transitions
    def step_env(self, key: jax.Array, state: EnvState, action: jax.Array,
                 params: EnvParams) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict[str, Any]]:
        """NavEnv.step_env with `terminated` (goal or collision) in place of `done`."""
        obs, state, reward, _, info = self.nav.step_env(key, state, action, params)
        info = {k: v for k, v in info.items() if k != "truncated"}  # gymnax's step sets it
        return obs, state, reward, info["terminated"], info

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        return self.nav.reset_env(key, params)

    @functools.partial(jax.jit, static_argnames=("self",))
    def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams | None = None
             ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        """gymnax 1.0's `Environment.step` (its six outputs and info keys) with the auto-reset
        that resets only the finished environments under vmap."""
        params = self.default_params if params is None else params
        key_step, key_reset = jax.random.split(key)
        obs_st, state_st, reward, terminated, info = self.step_env(key_step, state, action, params)
        truncated = self.is_truncated(state_st, params)
        obs, state = autoreset.where_done(self.reset_env, terminated | truncated, key_reset, obs_st, state_st, params)
        info = {**info, "terminated": terminated, "truncated": truncated, "final_observation": obs_st}
        return obs, state, reward, terminated, truncated, info

    def is_truncated(self, state: EnvState, params: EnvParams) -> jax.Array:
        """The time limit reached (gymnax's meaning; also on a terminal last step)."""
        return state.time >= params.max_steps_in_episode

    def is_terminated(self, state: EnvState, params: EnvParams) -> jax.Array:
        return self.nav.is_terminated(state, params)

    def discount(self, state: EnvState, params: EnvParams) -> jax.Array:
        return self.nav.discount(state, params)

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: jax.Array | None = None) -> jax.Array:
        """The observation of `state` with the sensor noise of `key` (none when `key` is None)."""
        params = self.default_params if params is None else params
        if key is None:
            key, params = jax.random.PRNGKey(0), params.replace(sensor_noise=0.0)
        return self.nav.get_obs(key, state, params)

    # ----------------------------------------------------------------- spaces
    def action_space(self, params: EnvParams | None = None) -> spaces.Box:
        return _to_gymnax(self.nav.action_space(params))

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        return _to_gymnax(self.nav.observation_space(params))

    def state_space(self, params: EnvParams | None = None) -> spaces.Dict:
        own = self.nav.state_space(self.default_params if params is None else params)
        return spaces.Dict({k: _to_gymnax(v) for k, v in own.spaces.items()})


def _to_gymnax(box) -> spaces.Box:
    return spaces.Box(box.low, box.high, box.shape, box.dtype)


def register_all() -> list[str]:
    """Register every scenario of every world version with gymnax as `JaxNav-<scenario>-v<N>`
    (`gymnax.make(id, **overrides)` -> (GymnaxNavEnv, its params)); ids already there are kept.
    Returns the ids. Importing this module calls it."""
    import gymnax

    ids = []
    for name in scenarios.registered_envs:
        env_id = gymnax_id(name)
        if env_id not in gymnax.registered_envs:
            gymnax.register(env_id, lambda _name=name, **kw: GymnaxNavEnv(_name, **kw))
        ids.append(env_id)
    return ids


register_all()  # the one way the ids are registered: `import jaxnav.env.gymnax_env`

__all__ = ["GymnaxNavEnv", "gymnax_id", "register_all"]
