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

# The window's definition lives on the environment side, where `ObservationWindow` gives it to any
# agent; TAO-TD3, its replay buffer and the episode loops use these same functions.
from jaxnav.env.wrappers import init_window, push_window, reset_window_where

__all__ = ["init_window", "push_window", "reset_window_where", "forget_past", "WindowPolicy", "as_window_policy"]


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
