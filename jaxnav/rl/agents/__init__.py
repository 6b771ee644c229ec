"""TAO-TD3, TD3 and SAC (and the stacked-window TD3): pure, jittable, vmappable agent functions.

Public API (``hp`` is an ``HParams``: closed over or static, its settings are constants; its
``TUNABLE`` continuous settings are pytree leaves, so ``stack_hparams`` of several settings vmaps
them beside the seeds, e.g. ``jax.vmap(update, (0, 0, 0, 0))(states, bufs, keys, stacked)``)::

    hp = HParams(algorithm="tao_td3")            # or "td3", "sac", "td3_stacked"; paper defaults
    state = init(key, hp)                         # AgentState; jax.vmap(init, (0, None))(keys, hp)
    buf = init_replay(hp)                         # jaxnav.rl.replay.ReplayState
    buf = jaxnav.rl.replay.add_episode(buf, obs, actions, rewards, terminated, length)
    ok = can_update(buf, hp)                      # buffer holds one mini-batch
    state, metrics = update(state, buf, key, hp)  # one episode of updates (10 critic, 5 actor)
    state, metrics = maybe_update(state, buf, key, hp)   # update gated by can_update
    a = act(state.params, window, key, explore, hp)      # window (H, obs_dim) -> (2,) in [-1, 1]
    pi = window_policy(state.params, explore, hp)        # the same, acting step by step (tao.WindowPolicy)

Feed-forward agents read the last row of any window, the stacked TD3 the whole window
flattened; ``hp.replay_history`` (1 for TD3 and SAC, ``history`` for TAO-TD3 and the stacked TD3)
is the window length their updates sample from the replay.
"""

from __future__ import annotations

from typing import Tuple

import jax
import jax.numpy as jnp

from jaxnav.rl import replay, tao
from jaxnav.rl.agents import common, sac, td3
from jaxnav.rl.agents.common import (
    ALGORITHMS,
    BACKBONES,
    PAPER_ALGORITHMS,
    TUNABLE,
    TUNABLE_BY_ALGORITHM,
    AgentState,
    HParams,
    stack_hparams,
)

__all__ = [
    "ALGORITHMS", "BACKBONES", "PAPER_ALGORITHMS", "TUNABLE", "TUNABLE_BY_ALGORITHM", "AgentState", "HParams",
    "stack_hparams", "init", "init_replay", "update",
    "maybe_update", "can_update", "act", "window_policy", "empty_metrics", "common", "td3", "sac",
]


def _algo(hp: HParams):
    return sac if hp.is_sac else td3


def init(key: jax.Array, hp: HParams) -> AgentState:
    """Fresh agent: online and target networks, optimiser states, step counters."""
    return common.init_state(key, hp)


def init_replay(hp: HParams) -> replay.ReplayState:
    """Empty replay sized by ``hp`` (capacity, obs/action dims, extra slots)."""
    return replay.init(hp.replay_capacity, hp.obs_dim, hp.action_dim, hp.replay_extra_slots)


def can_update(replay_state: replay.ReplayState, hp: HParams) -> jax.Array:
    """Scalar bool: the buffer holds at least one mini-batch (updates may begin)."""
    return replay.can_sample(replay_state, hp.batch_size, hp.replay_history)


def update(
    state: AgentState, replay_state: replay.ReplayState, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """One episode's worth of updates: ``actor_updates`` rounds of ``policy_delay`` critic
    steps followed by one actor step (paper: 5 x (critic, critic + actor)); each critic step
    samples its own mini-batch, the actor step reuses the last one. TD3 soft-updates all
    targets after each actor step; SAC its target critic.

    Args:
      state: agent.
      replay_state: buffer; must hold one mini-batch (see ``can_update``/``maybe_update``).
      key: PRNG key.
      hp: hyperparameters.

    Returns:
      ``(state, metrics)``; metrics are scalars averaged over the episode's steps:
      ``critic_loss``, ``q_mean``, ``target_mean``, ``actor_loss`` (SAC also ``alpha_loss``,
      ``alpha``, ``entropy``).
    """
    algo = _algo(hp)
    hist = hp.replay_history
    n_valid = replay.num_valid(replay_state, hist)

    def critic(carry, key):
        state, _ = carry
        k_batch, k_step = jax.random.split(key)
        batch = replay.sample(replay_state, k_batch, hp.batch_size, hist, n_valid)
        state, metrics = algo.critic_step(state, batch, k_step, hp)
        return (state, batch), metrics

    # The last critic batch of each round is carried out of the scan for the actor step, so
    # the compiled graph holds a single critic step and a single actor step.
    batch_shapes = jax.eval_shape(
        lambda: replay.sample(replay_state, key, hp.batch_size, hist, n_valid))
    no_batch = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), batch_shapes)

    def round_(state, key):
        k_critic, k_actor = jax.random.split(key)
        (state, batch), critic_m = jax.lax.scan(
            critic, (state, no_batch), jax.random.split(k_critic, hp.policy_delay))
        state, actor_m = algo.actor_step(state, batch, k_actor, hp)
        return state, {**jax.tree_util.tree_map(jnp.mean, critic_m), **actor_m}

    state, metrics = jax.lax.scan(round_, state, jax.random.split(key, hp.actor_updates))
    return state, jax.tree_util.tree_map(jnp.mean, metrics)


def empty_metrics(hp: HParams) -> dict:
    """Zero metrics with the structure ``update`` returns (for gated updates)."""
    shapes = jax.eval_shape(
        lambda k: update(init(k, hp), init_replay(hp), k, hp)[1], jax.random.PRNGKey(0)
    )
    return jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)


def maybe_update(
    state: AgentState, replay_state: replay.ReplayState, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """``update`` if ``can_update`` else ``(state, empty_metrics)``, under ``lax.cond``
    (under ``vmap`` both branches run and are selected per seed)."""
    zeros = empty_metrics(hp)
    return jax.lax.cond(
        can_update(replay_state, hp),
        lambda s: update(s, replay_state, key, hp),
        lambda s: (s, zeros),
        state,
    )


def act(params: dict, window: jax.Array, key: jax.Array, explore, hp: HParams) -> jax.Array:
    """Action ``(action_dim,)`` in ``[-1, 1]`` for one window ``(H, obs_dim)``.

    ``explore`` (Python or traced bool): TD3/TAO-TD3 add ``clip(N(0, 0.15), -0.5, 0.5)`` then
    clip to ``[-1, 1]``; SAC samples its policy. Otherwise the deterministic action (SAC:
    ``tanh(mean)``). TD3 and SAC use the last row of the window, the stacked TD3 all of it. ``jax.vmap`` it for
    batches of windows. Acting step by step, ``window_policy`` gives the same actions for less.
    """
    rows = jax.vmap(lambda obs: common.window_row(params, obs, hp))(window)
    return _algo(hp).act(params, rows, key, explore, hp)


def window_policy(params: dict, explore, hp: HParams) -> tao.WindowPolicy:
    """``act`` for episode loops (``tao.WindowPolicy``): each observation's share of the network
    up to the LSTM's input projection is computed once, when it arrives, and an action runs only
    the recurrence and the head on the window of those rows. The actions equal ``act``'s on the
    window of observations (in float32 bit for bit, tested)."""
    return tao.WindowPolicy(row=lambda obs: common.window_row(params, obs, hp),
                            act=lambda rows, key: _algo(hp).act(params, rows, key, explore, hp))
