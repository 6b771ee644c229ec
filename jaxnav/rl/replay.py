"""Replay buffer of TAO transitions (eq. 7) that stores single observations.

A transition of eq. (7) is ``<O~_k, u_k, r_k, O~_{k+1}>`` with two ``(H, obs_dim)`` windows.
Storing both windows costs ``2 H`` observations per transition. This buffer stores every
observation once and rebuilds both windows at sample time.

Storage layout
--------------
* **Slot ring** ``obs``: ``(S, obs_dim)`` with ``S = capacity + extra_slots``. An episode of
  length ``L`` writes ``L + 1`` consecutive slots (wrapping around): ``o_0 .. o_{L-1}`` (one
  per transition) followed by its final observation ``o_L`` (the terminal or truncation
  observation, i.e. the pre-reset observation). The final slot is never sampled as a
  transition; it only serves as the newest row of the last transition's next window.
* **Transition ring** (``capacity`` entries, FIFO over transitions): for each transition the
  absolute slot number ``slot`` of its ``o_k``, its step ``k`` inside the episode, ``action``,
  ``reward`` and ``terminated``.

The window of a transition with slot ``p`` and step ``k`` is the slots
``p + max(j - (H-1), -k)`` for ``j = 0..H-1`` (copies of ``o_0`` before the episode start,
exactly as ``jaxnav.rl.tao``'s live window). Its next window is the window of ``(p + 1, k + 1)``,
which for the last transition of an episode ends with the stored final observation.

Validity
--------
A transition can be sampled when (a) it is among the newest ``capacity`` transitions and (b)
every slot its two windows read is still in the slot ring, i.e. its oldest row
``p - min(k, H-1)`` is not older than ``s_count - S``. The valid transitions are always the
newest ``n`` ones (both conditions are monotone in age), so sampling draws ages uniformly in
``[0, num_valid)``. Condition (b) never binds, and the buffer behaves exactly like a FIFO of
``capacity`` transitions, while the newest ``capacity`` transitions span at most
``extra_slots - (H - 1)`` episodes (with the default ``extra_slots = capacity // 4`` that is
mean episode length >= ~4). With shorter episodes the buffer degrades gracefully: fewer
transitions are valid, but every sample is still exact.

Memory at full capacity (``replay_nbytes``; float32, ``capacity=50_000``, ``obs_dim=23``,
``action_dim=2``, ``H=20``, ten seeds): this layout 68.0 MB (62,500 slots x 92 B + 50,000 x
21 B per seed) vs 1,846.5 MB for the naive buffer with both windows (3,693 B per transition):
27.2x smaller. Even ``extra_slots = capacity + H - 1`` (exact for any episode lengths, down to
one step each) would be 102.5 MB, 18.0x smaller.

All functions are pure on the ``ReplayState`` pytree, jit and vmap over seeds. Absolute
counters are int32 (fine up to 2**31 stored slots).
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class ReplayState:
    """Pytree state. ``S = obs.shape[0]`` slots, ``C = action.shape[0]`` transitions."""

    obs: jax.Array  # (S, obs_dim) float32: slot ring of single observations
    slot: jax.Array  # (C,) int32: absolute slot number of the transition's o_k
    step: jax.Array  # (C,) int32: k, step of the transition inside its episode
    action: jax.Array  # (C, action_dim) float32
    reward: jax.Array  # (C,) float32
    terminated: jax.Array  # (C,) bool: goal/collision (bootstrap cut); False on truncation
    t_count: jax.Array  # () int32: transitions ever added
    s_count: jax.Array  # () int32: slots ever written

    @property
    def capacity(self) -> int:
        return self.action.shape[-2]

    @property
    def num_slots(self) -> int:
        return self.obs.shape[-2]


def default_extra_slots(capacity: int) -> int:
    """Default number of slots beyond ``capacity`` (ours): ``max(capacity // 4, 64)``."""
    return max(capacity // 4, 64)


def init(
    capacity: int = 50_000,
    obs_dim: int = 23,
    action_dim: int = 2,
    extra_slots: Optional[int] = None,
    dtype=jnp.float32,
) -> ReplayState:
    """Empty buffer.

    Args:
      capacity: ``C``, maximum number of transitions (paper: 5e4).
      obs_dim: observation size (23).
      action_dim: action size (2).
      extra_slots: slots beyond ``C`` for episode-final observations and the ``H-1``
        predecessors of the oldest transitions; default ``default_extra_slots(C)``.
      dtype: observation/action/reward dtype.

    Returns:
      ``ReplayState`` with ``S = C + extra_slots`` observation slots.
    """
    for name, val in (("capacity", capacity), ("obs_dim", obs_dim), ("action_dim", action_dim)):
        if not isinstance(val, (int, np.integer)) or val < 1:
            raise ValueError(f"replay {name} must be an int >= 1, got {val!r}")
    if extra_slots is None:
        extra_slots = default_extra_slots(capacity)
    if not isinstance(extra_slots, (int, np.integer)) or extra_slots < 1:
        raise ValueError(f"replay extra_slots must be an int >= 1, got {extra_slots!r}")
    s = int(capacity) + int(extra_slots)
    return ReplayState(
        obs=jnp.zeros((s, obs_dim), dtype),
        slot=jnp.zeros((capacity,), jnp.int32),
        step=jnp.zeros((capacity,), jnp.int32),
        action=jnp.zeros((capacity, action_dim), dtype),
        reward=jnp.zeros((capacity,), dtype),
        terminated=jnp.zeros((capacity,), jnp.bool_),
        t_count=jnp.zeros((), jnp.int32),
        s_count=jnp.zeros((), jnp.int32),
    )


def add_episode(
    state: ReplayState,
    obs: jax.Array,
    actions: jax.Array,
    rewards: jax.Array,
    terminated: jax.Array,
    length: jax.Array,
) -> ReplayState:
    """Append one whole episode from a padded trajectory (two scatters, no step loop).

    Args:
      state: buffer.
      obs: ``(T_max + 1, obs_dim)``; ``obs[k]`` is ``o_k`` for ``k <= length``, ``obs[length]``
        the episode's final (terminal or truncation, pre-reset) observation. Rows after
        ``length`` are ignored.
      actions: ``(T_max, action_dim)``; ``actions[k]`` is ``u_k`` for ``k < length``.
      rewards: ``(T_max,)``.
      terminated: ``(T_max,)`` bool or 0/1; true only where the bootstrap is cut (goal,
        collision). A 300-step timeout is ``False``.
      length: scalar int in ``[1, T_max]``, the number of transitions. A concrete value
        outside raises; a traced one cannot, and is clipped into ``[0, T_max]`` (the trainer's
        lengths are in range by construction).

    Returns:
      New state with the ``length`` transitions appended (oldest evicted past ``capacity``).
    """
    t_max = actions.shape[0]
    if obs.shape[0] != t_max + 1:
        raise ValueError(f"obs must have T_max+1={t_max + 1} rows, got {obs.shape}")
    c, s = state.capacity, state.num_slots
    if not isinstance(length, jax.core.Tracer) and not 1 <= int(length) <= t_max:  # traced: checked where made
        raise ValueError(f"length must be in [1, {t_max}] (T_max, the rows of actions), got {int(length)}")
    length = jnp.clip(jnp.asarray(length, jnp.int32), 0, t_max)

    # Slots: o_0 .. o_L. Only the newest S slots of a (very long) episode can survive; masking
    # the rest keeps the scatter free of duplicate indices.
    i = jnp.arange(t_max + 1, dtype=jnp.int32)
    slot_ok = (i <= length) & (i >= length + 1 - s)
    slot_abs = state.s_count + i
    slot_idx = jnp.where(slot_ok, slot_abs % s, s)  # index s is out of range -> dropped
    new_obs = state.obs.at[slot_idx].set(obs.astype(state.obs.dtype), mode="drop")

    # Transitions 0 .. L-1, only the newest C of them.
    k = jnp.arange(t_max, dtype=jnp.int32)
    tr_ok = (k < length) & (k >= length - c)
    tr_idx = jnp.where(tr_ok, (state.t_count + k) % c, c)
    put = lambda buf, val: buf.at[tr_idx].set(val.astype(buf.dtype), mode="drop")
    return state.replace(
        obs=new_obs,
        slot=put(state.slot, slot_abs[:t_max]),
        step=put(state.step, k),
        action=put(state.action, actions),
        reward=put(state.reward, rewards),
        terminated=put(state.terminated, jnp.asarray(terminated).astype(jnp.bool_)),
        t_count=state.t_count + length,
        s_count=state.s_count + length + 1,
    )


def _index_of_age(state: ReplayState, ages: jax.Array) -> jax.Array:
    """Transition-ring index of the transition of age ``ages`` (0 = newest)."""
    return (state.t_count - 1 - ages) % state.capacity


def num_valid(state: ReplayState, history: int) -> jax.Array:
    """Number of sampleable transitions for windows of length ``history`` (int32 scalar).

    They are exactly the newest ``num_valid`` transitions.
    """
    _check_history(history)
    ages = jnp.arange(state.capacity, dtype=jnp.int32)
    idx = _index_of_age(state, ages)
    oldest_row = state.slot[idx] - jnp.minimum(state.step[idx], history - 1)
    ok = (ages < state.t_count) & (oldest_row >= state.s_count - state.num_slots)
    return jnp.sum(ok.astype(jnp.int32))


def can_sample(state: ReplayState, batch_size: int, history: int) -> jax.Array:
    """Whether the buffer holds at least one mini-batch (scalar bool)."""
    return num_valid(state, history) >= batch_size


def sample_ages(
    state: ReplayState, key: jax.Array, batch_size: int, history: int, n_valid=None
) -> jax.Array:
    """Uniform ages (with replacement) in ``[0, num_valid)``, shape ``(batch_size,)`` int32.

    ``n_valid`` may be passed to reuse a ``num_valid`` computed once for several batches.
    """
    if n_valid is None:
        n_valid = num_valid(state, history)
    return jax.random.randint(key, (batch_size,), 0, jnp.maximum(n_valid, 1), jnp.int32)


def _windows(state: ReplayState, slot: jax.Array, step: jax.Array, history: int) -> jax.Array:
    offs = jnp.arange(history, dtype=jnp.int32) - (history - 1)  # -(H-1) .. 0
    rows = slot[:, None] + jnp.maximum(offs[None, :], -step[:, None])
    return state.obs[rows % state.num_slots]


def gather(state: ReplayState, ages: jax.Array, history: int) -> dict:
    """Rebuild the transitions of the given ages (0 = newest).

    Args:
      state: buffer.
      ages: ``(B,)`` int, each in ``[0, num_valid(state, history))``.
      history: window length ``H`` (static).

    Returns:
      dict with ``obs`` ``(B, H, obs_dim)``, ``action`` ``(B, action_dim)``, ``reward``
      ``(B,)``, ``next_obs`` ``(B, H, obs_dim)``, ``terminated`` ``(B,)`` float32 (1.0 = cut
      the bootstrap).
    """
    _check_history(history)
    idx = _index_of_age(state, jnp.asarray(ages, jnp.int32))
    slot, step = state.slot[idx], state.step[idx]
    return {
        "obs": _windows(state, slot, step, history),
        "action": state.action[idx],
        "reward": state.reward[idx],
        "next_obs": _windows(state, slot + 1, step + 1, history),
        "terminated": state.terminated[idx].astype(state.reward.dtype),
    }


def sample(state: ReplayState, key: jax.Array, batch_size: int, history: int, n_valid=None) -> dict:
    """Uniform mini-batch of ``batch_size`` transitions; see ``gather`` for the keys."""
    return gather(state, sample_ages(state, key, batch_size, history, n_valid), history)


def _check_history(history) -> None:
    if not isinstance(history, (int, np.integer)) or history < 1:
        raise ValueError(f"history must be an int >= 1, got {history!r}")


def nbytes(state: ReplayState) -> int:
    """Bytes held by a (possibly vmapped) state's arrays."""
    return int(sum(x.size * x.dtype.itemsize for x in jax.tree_util.tree_leaves(state)))


def naive_nbytes(capacity: int, obs_dim: int, action_dim: int, history: int) -> int:
    """Bytes of a naive float32 buffer storing both (H, obs_dim) windows per transition,
    plus float32 action and reward and a bool terminated flag."""
    per = 2 * history * obs_dim * 4 + action_dim * 4 + 4 + 1
    return capacity * per


def replay_nbytes(
    capacity: int = 50_000,
    obs_dim: int = 23,
    action_dim: int = 2,
    history: int = 20,
    extra_slots: Optional[int] = None,
    n_seeds: int = 10,
) -> dict:
    """Memory at full capacity for ``n_seeds`` buffers, this layout vs the naive one.

    Computed from shapes only (``jax.eval_shape``), nothing is allocated.

    Returns:
      dict with ``ours``, ``naive`` (bytes, all seeds together) and ``ratio`` (naive / ours).
    """
    shapes = jax.eval_shape(lambda: init(capacity, obs_dim, action_dim, extra_slots))
    ours = n_seeds * sum(
        int(np.prod(x.shape)) * x.dtype.itemsize for x in jax.tree_util.tree_leaves(shapes)
    )
    naive = n_seeds * naive_nbytes(capacity, obs_dim, action_dim, history)
    return {"ours": ours, "naive": naive, "ratio": naive / ours}
