"""Wrappers that give any gymnax-style agent what jaxnav's own agents have: the observation
window of the paper's TAO (eq. 6), and counts of how training episodes end.

    env, params = jaxnav.make("training-v2")
    env = EpisodeStatistics(ObservationWindow(env, history=20))   # obs (20, obs_dim)
    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, action, params)

Each wrapper keeps the wrapped env's interface (`reset`, `step`, `action_space`,
`observation_space`, `default_params`, and the rest forwarded), its state is a pytree that holds
the wrapped state, and equal wrappers of equal envs are equal and hash alike, so a wrapped env is
a static `jit` argument as `NavEnv` is. The window functions here are the ones TAO-TD3 and the
replay buffer use (`jaxnav.rl.tao` re-exports them): one definition of the window.
"""
from __future__ import annotations

import functools
from typing import Any, NoReturn

import jax
import jax.numpy as jnp
from flax import struct

from jaxnav.env import autoreset
from jaxnav.env.spaces import Box


def init_window(obs: jax.Array, history: int) -> jax.Array:
    """Window at episode step 0: ``history`` copies of ``obs``.

    Args:
      obs: ``(obs_dim,)`` initial observation ``o_0``.
      history: static window length ``H >= 1``.

    Returns:
      ``(H, obs_dim)`` window, same dtype as ``obs``.
    """
    if not isinstance(history, int) or history < 1:
        raise ValueError(f"history must be an int >= 1, got {history!r}")
    obs = jnp.asarray(obs)
    return jnp.broadcast_to(obs[None, :], (history,) + obs.shape)


def push_window(window: jax.Array, obs: jax.Array) -> jax.Array:
    """FIFO push: drop the oldest (first) row, append ``obs`` as the newest (last) row.

    Args:
      window: ``(H, obs_dim)`` current window, oldest row first.
      obs: ``(obs_dim,)`` new observation.

    Returns:
      ``(H, obs_dim)`` new window.
    """
    obs = jnp.asarray(obs, dtype=window.dtype)
    return jnp.concatenate([window[1:], obs[None, :]], axis=0)


def reset_window_where(done: jax.Array, window: jax.Array, obs: jax.Array) -> jax.Array:
    """Auto-reset helper: ``init_window(obs)`` where ``done`` else ``push_window(window, obs)``.

    Use it after an auto-resetting env step, where ``obs`` is already the first observation
    of the next episode when ``done`` is true.

    Args:
      done: scalar bool.
      window: ``(H, obs_dim)``.
      obs: ``(obs_dim,)``.

    Returns:
      ``(H, obs_dim)``.
    """
    fresh = init_window(obs, window.shape[0]).astype(window.dtype)
    return jnp.where(done, fresh, push_window(window, obs))


# The wrapped env's entry points that skip its auto-reset or its reset: not forwarded, since a
# wrapper defines only reset and step, and what reached them through it would go unwrapped.
_BYPASSING = ("step_env", "reset_env", "reset_to_level")


class _Wrapper:
    """Forwards what it does not define to the wrapped env; equal when the wrapped envs and the
    wrapper's own settings are equal."""

    def __init__(self, env):
        self._env = env

    def _settings(self) -> tuple:
        return ()

    @property
    def env(self) -> Any:
        """The wrapped environment."""
        return self._env

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "_env":
            raise AttributeError(name)
        if name in _BYPASSING:
            raise AttributeError(f"{type(self).__name__} has no {name}: the wrapped env's would bypass the wrapper; "
                                 f"use reset and step, and wrap LevelPool(env) in the other wrappers, not inside them")
        return getattr(self._env, name)

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other._env == self._env and other._settings() == self._settings()

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._env, self._settings()))

    def __repr__(self) -> str:
        settings = "".join(f", {s}" for s in self._settings())
        return f"{type(self).__name__}({self._env!r}{settings})"

    @property
    def default_params(self) -> Any:
        return self._env.default_params

    def action_space(self, params=None) -> Box:
        return self._env.action_space(params)


@struct.dataclass
class WindowState:
    """`ObservationWindow`'s state: the wrapped env's state and the window, (H, obs_dim)."""

    env_state: Any
    window: jax.Array


class ObservationWindow(_Wrapper):
    """The last `history` observations as the observation, oldest row first: (H, obs_dim), padded
    at reset with copies of the first observation, exactly TAO-TD3's window (eq. 6). With an
    auto-resetting env (`NavEnv.step`) the window restarts where an episode ended, so it never
    mixes two episodes. Memory without recurrence for any agent: an MLP that flattens its input
    (rejax's does) reads the stacked window."""

    def __init__(self, env, history: int = 20):
        if not isinstance(history, int) or history < 1:
            raise ValueError(f"history must be an integer >= 1, got {history!r}")
        super().__init__(env)
        self.history = history

    def _settings(self) -> tuple:
        return (self.history,)

    def observation_space(self, params=None) -> Box:
        inner = self._env.observation_space(params)
        return Box(inner.low, inner.high, (self.history,) + tuple(inner.shape), inner.dtype)

    def reset(self, key: jax.Array, params=None) -> tuple[jax.Array, WindowState]:
        """key -> window (H, obs_dim), state."""
        obs, state = self._env.reset(key, params)
        window = init_window(obs, self.history)
        return window, WindowState(state, window)

    def step(self, key, state: WindowState, action, params=None
             ) -> tuple[jax.Array, WindowState, jax.Array, jax.Array, dict[str, Any]]:
        """One auto-resetting step -> window (H, obs_dim), state, reward, done, info; where the
        wrapped env gives the pre-reset observation (`info["final_observation"]`), it becomes the
        ended episode's last window, (H, obs_dim) like the observation."""
        obs, env_state, reward, done, info = self._env.step(key, state.env_state, action, params)
        window = reset_window_where(done, state.window, obs)
        if "final_observation" in info:
            info = {**info, "final_observation": push_window(state.window, info["final_observation"])}
        return window, WindowState(env_state, window), reward, done, info


@struct.dataclass
class Statistics:
    """Running totals over the episodes that ended since reset (all () arrays): `episodes`,
    `goals`, `collisions`, `timeouts`, `return_sum` and `length_sum` (steps)."""

    episodes: jax.Array
    goals: jax.Array
    collisions: jax.Array
    timeouts: jax.Array
    return_sum: jax.Array
    length_sum: jax.Array

    @classmethod
    def zeros(cls) -> "Statistics":
        return cls(*(jnp.zeros((), dt) for dt in (jnp.int32,) * 4 + (jnp.float32, jnp.int32)))


@struct.dataclass
class StatisticsState:
    """`EpisodeStatistics`' state: the wrapped state, the running episode's return and length,
    and the totals (`Statistics`)."""

    env_state: Any
    episode_return: jax.Array
    episode_length: jax.Array
    totals: Statistics


class EpisodeStatistics(_Wrapper):
    """Counts how the episodes end, inside the state, as gymnax's LogWrapper does, so that a
    trainer that never sees `info` (rejax's PPO) still yields a learning curve of goal rate: read
    `state.totals` (summed over a vmapped batch) at two times and take the difference. Needs the
    wrapped env's `info["goal"]` and `info["collision"]`; changes nothing the agent sees."""

    def observation_space(self, params=None) -> Box:
        return self._env.observation_space(params)

    def reset(self, key: jax.Array, params=None) -> tuple[jax.Array, StatisticsState]:
        obs, state = self._env.reset(key, params)
        return obs, StatisticsState(state, jnp.zeros(()), jnp.zeros((), jnp.int32), Statistics.zeros())

    def step(self, key, state: StatisticsState, action, params=None
             ) -> tuple[jax.Array, StatisticsState, jax.Array, jax.Array, dict[str, Any]]:
        obs, env_state, reward, done, info = self._env.step(key, state.env_state, action, params)
        ret, length = state.episode_return + reward, state.episode_length + 1
        t, d = state.totals, done.astype(jnp.int32)
        goal, collision = info["goal"].astype(jnp.int32), info["collision"].astype(jnp.int32)
        totals = Statistics(episodes=t.episodes + d, goals=t.goals + d * goal, collisions=t.collisions + d * collision,
                            timeouts=t.timeouts + d * (1 - goal) * (1 - collision),
                            return_sum=t.return_sum + jnp.where(done, ret, 0.0),
                            length_sum=t.length_sum + d * length)
        new = StatisticsState(env_state, jnp.where(done, 0.0, ret), jnp.where(done, 0, length), totals)
        return obs, new, reward, done, info


@struct.dataclass
class PoolParams:
    """`LevelPool`'s params: the scenario's `EnvParams` and the pool, a `Level` with a leading
    (N,) axis. Both are traced, so one compiled program serves any pool of the same size, and a
    UED method can pass a new buffer of levels at every call."""

    env_params: Any
    levels: Any


class LevelPool(_Wrapper):
    """Auto-reset from a pool of levels instead of planning a fresh map at every reset.

    A reset (`reset`, and the auto-reset inside `step`) draws one level uniformly from
    `params.levels` and starts from it with fresh sensor noise (the level's map, start, goal,
    heading and obstacle velocities; `NavEnv.reset_to_level`). The pool is made once by the
    world's own sampler (`sample_pool`) or is any level set (`jaxnav.env.levels.load`, a UED
    buffer). What it changes: training meets an empirical distribution of N maps rather than the
    world's, so a policy may overfit a small pool; see docs/environment.md for the size we
    recommend. The wrapped env's own behaviour, and `NavEnv` without this wrapper, are unchanged.
    It wraps the `NavEnv` itself; the other wrappers go outside it: `ObservationWindow(LevelPool(env))`."""

    def __init__(self, env):
        if isinstance(env, _Wrapper):
            raise ValueError(f"LevelPool wraps the NavEnv itself, got {env!r}: put the other wrappers outside it, "
                             "e.g. ObservationWindow(LevelPool(env), 20)")
        super().__init__(env)

    @property
    def default_params(self) -> NoReturn:
        raise ValueError("LevelPool has no default params: build them with sample_pool(env, key, size, params) "
                         "or PoolParams(env_params, levels)")

    def observation_space(self, params: PoolParams | None = None) -> Box:
        return self._env.observation_space(None if params is None else params.env_params)

    def action_space(self, params: PoolParams | None = None) -> Box:
        return self._env.action_space(None if params is None else params.env_params)

    def reset(self, key: jax.Array, params: PoolParams) -> tuple[jax.Array, Any]:
        """key -> obs (obs_dim,), state: a uniformly drawn level of the pool, fresh noise."""
        k_pick, k_noise = jax.random.split(key)
        size = jax.tree.leaves(params.levels)[0].shape[0]
        level = jax.tree.map(lambda x: x[jax.random.randint(k_pick, (), 0, size)], params.levels)
        return self._env.reset_to_level(level.replace(noise_key=k_noise), params.env_params)

    def step(self, key, state, action, params: PoolParams
             ) -> tuple[jax.Array, Any, jax.Array, jax.Array, dict[str, Any]]:
        """`NavEnv.step` with its auto-reset drawing from the pool (only the finished envs reset,
        `jaxnav.env.autoreset.where_done`) -> obs, state, reward, done, info."""
        key_step, key_reset = jax.random.split(key)
        obs_st, state_st, reward, done, info = self._env.step_env(key_step, state, action, params.env_params)
        obs, state = autoreset.where_done(self.reset, done, key_reset, obs_st, state_st, params)
        info["final_observation"] = obs_st
        return obs, state, reward, done, info


def sample_pool(env, key: jax.Array, size: int, params=None, batch: int = 500) -> PoolParams:
    """A pool of `size` levels drawn by the world's own sampler (`env.sample_level`), `batch` at
    a time (map sampling is the widest computation) -> PoolParams for `LevelPool(env)`."""
    if not isinstance(size, int) or size < 1:
        raise ValueError(f"size must be an integer >= 1, got {size!r}")
    params = env.default_params if params is None else params
    return PoolParams(params, _sample_levels(env, jax.random.split(key, size), params, min(batch, size)))


@functools.partial(jax.jit, static_argnames=("env", "batch"))
def _sample_levels(env, keys: jax.Array, params, batch: int):
    """(size,) keys -> `size` levels; one program per env, pool size and batch, shared by every call."""
    return jax.lax.map(lambda k: env.sample_level(k, params), keys, batch_size=batch)
