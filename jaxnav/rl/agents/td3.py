"""TD3 and TAO-TD3 gradient steps (eqs. 8-9). Feed-forward vs LSTM is the backbone only.

* Critic: ``y = r + gamma (1 - terminated) min_j Q'_j(O'_{k+1}, clip(pi'(O'_{k+1}) + eps, -1, 1))``,
  ``eps = clip(N(0, 0.2), -0.5, 0.5)`` in the ``[-1, 1]`` action space; loss
  ``mean (Q_1 - y)^2 + mean (Q_2 - y)^2``. (Eq. (8) of the paper prints ``O~_k`` inside the
  target Q; we use the next window, as TD3 does.)
* Actor: maximise ``Q_1(O_k, pi(O_k))`` (eq. 9), then soft-update all targets with ``tau``.
"""

from __future__ import annotations

from typing import Tuple

import jax
import jax.numpy as jnp

from jaxnav.rl.agents import common
from jaxnav.rl.agents.common import AgentState, HParams


def td3_target(target_params: dict, batch: dict, key: jax.Array, hp: HParams) -> jax.Array:
    """Clipped double-Q target ``(B,)`` with target policy smoothing."""
    nxt = batch["next_obs"]
    h_c = common.critic_features(target_params["critic"], nxt, hp)
    h_a = common.actor_features(target_params["actor"], target_params["critic"], nxt, hp, h_c)
    a_next = common.actor_head(target_params["actor"], h_a, hp)
    noise = jnp.clip(
        hp.target_noise_std * jax.random.normal(key, a_next.shape, a_next.dtype),
        -hp.target_noise_clip,
        hp.target_noise_clip,
    )
    a_next = jnp.clip(a_next + noise, -1.0, 1.0)
    q1, q2 = common.q_values(target_params["critic"], h_c, a_next, hp)
    bootstrap = hp.gamma * (1.0 - batch["terminated"]) * jnp.minimum(q1, q2)
    return jax.lax.stop_gradient(batch["reward"] + bootstrap)


def critic_step(
    state: AgentState, batch: dict, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """One critic gradient step on ``batch`` (see ``jaxnav.rl.replay.gather`` for its keys)."""
    y = td3_target(state.target_params, batch, key, hp)
    return common.critic_regression_step(state, batch, y, hp)


def actor_step(
    state: AgentState, batch: dict, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """One actor gradient step (maximise Q_1), then the soft update of every target."""
    del key  # deterministic actor
    critic = state.params["critic"]
    h_c = common.critic_features(critic, batch["obs"], hp)

    def loss_fn(actor_params):
        h_a = common.actor_features(actor_params, critic, batch["obs"], hp, h_c)
        action = common.actor_head(actor_params, h_a, hp)
        q1, _ = common.q_values(critic, h_c, action, hp)
        return -jnp.mean(q1)

    loss, grads = jax.value_and_grad(loss_fn)(state.params["actor"])
    actor, opt = common.apply_grads(
        common.actor_tx(hp), grads, state.actor_opt_state, state.params["actor"]
    )
    params = {**state.params, "actor": actor}
    target = {
        "critic": common.soft_update(state.target_params["critic"], params["critic"], hp.tau),
        "actor": common.soft_update(state.target_params["actor"], actor, hp.tau),
    }
    state = state.replace(
        params=params,
        target_params=target,
        actor_opt_state=opt,
        actor_steps=state.actor_steps + 1,
    )
    return state, {"actor_loss": loss}


def act(params: dict, rows: jax.Array, key: jax.Array, explore, hp: HParams) -> jax.Array:
    """Action ``(A,)`` in ``[-1, 1]`` for one window of rows ``(H, row_dim)`` (``common.window_row``
    of each observation): ``pi(O)``, plus Gaussian noise ``clip(N(0, 0.15), -0.5, 0.5)`` and a
    clip to ``[-1, 1]`` when ``explore``."""
    a = common.policy_on_rows(params, rows[None], hp)[0]
    noise = jnp.clip(
        hp.exploration_std * jax.random.normal(key, a.shape, a.dtype),
        -hp.exploration_clip,
        hp.exploration_clip,
    )
    return jnp.where(explore, jnp.clip(a + noise, -1.0, 1.0), a)
