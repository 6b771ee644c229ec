"""Temporally-Augmented Observation (TAO), eq. (6) of the paper.

The TAO is a FIFO window of the last ``H`` observations, oldest row first. At reset it holds
``H`` copies of the initial observation ``o_0``; every new observation is appended as the last
row and the oldest row is dropped, so after ``k`` pushes the window is

    [o_max(0, k-H+1), ..., o_k]      (rows before the episode start are copies of o_0).

Both functions are pure and shape-static, so they jit, vmap (over seeds or parallel
environments) and scan. The replay buffer (``jaxnav.rl.replay``) rebuilds exactly these windows
from single stored observations.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp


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


def forget_past(window: jax.Array, keep: int) -> jax.Array:
    """The window as if the episode had started ``keep`` steps ago: the last ``keep`` rows, the
    older ones replaced by copies of the oldest kept (the reset padding of eq. 6). ``keep = H`` is
    the window itself; ``keep = 1`` is ``init_window`` of the present observation.

    Args:
      window: ``(H, obs_dim)``, oldest row first.
      keep: observations kept, ``1 <= keep <= H`` (static).

    Returns:
      ``(H, obs_dim)``.
    """
    h = window.shape[0]
    if not 1 <= keep <= h:
        raise ValueError(f"keep must lie in [1, {h}], got {keep!r}")
    return window[jnp.maximum(jnp.arange(h), h - keep)]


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


class WindowPolicy(NamedTuple):
    """A policy as episode loops run it: ``row(obs (obs_dim,)) -> (row_dim,)`` turns each
    observation, once, into its row of the window, and ``act(rows (H, row_dim), key) -> action``
    reads the window of rows (built by ``init_window`` / ``push_window`` like the TAO itself).

    Rows must depend on their own observation only, so that a window of rows is the window of
    observations mapped row by row (and ``forget_past`` applies to either). With ``row`` the
    identity, ``act`` is a policy on the TAO itself; an agent's rows hold what its network
    computes per observation before the recurrence (``jaxnav.rl.agents.window_policy``)."""

    row: Callable
    act: Callable


def as_window_policy(policy) -> WindowPolicy:
    """A ``WindowPolicy`` as is; a plain ``policy(window (H, obs_dim), key) -> action`` as the
    window policy whose rows are the observations."""
    if isinstance(policy, WindowPolicy):
        return policy
    return WindowPolicy(row=lambda obs: obs, act=policy)
