"""SAC gradient steps: twin critics, tanh-Gaussian actor, learned temperature.

* Critic: ``y = r + gamma (1 - terminated) (min_j Q'_j(o', a') - alpha log pi(a'|o'))`` with
  ``a' ~ pi(.|o')`` from the *online* actor (SAC keeps no actor target).
* Actor: minimise ``mean(alpha log pi(a|o) - min_j Q_j(o, a))``, ``a`` reparameterised.
* Temperature: minimise ``-mean(log_alpha * (log pi(a|o) + target_entropy))``, target entropy
  ``-2``, plain Adam with lr 1e-4 on ``log_alpha``.

Schedule (ours, to keep Table III's common schedule): the actor and the temperature are
updated on every ``policy_delay``-th critic step (5 of 10 per episode), and the target critic
is soft-updated after each actor update, as for TD3.
"""

from __future__ import annotations

from typing import Tuple

import jax
import jax.numpy as jnp

from jaxnav.rl import networks
from jaxnav.rl.agents import common
from jaxnav.rl.agents.common import AgentState, HParams


def _sample_policy(actor_params, critic_params, window, key, hp, critic_h=None):
    h_a = common.actor_features(actor_params, critic_params, window, hp, critic_h)
    mean, log_std = common.actor_head(actor_params, h_a, hp)
    return networks.sample_tanh_gaussian(key, mean, log_std)


def sac_target(params: dict, target_params: dict, batch: dict, key: jax.Array, hp: HParams) -> jax.Array:
    """Soft clipped double-Q target ``(B,)``."""
    nxt = batch["next_obs"]
    a_next, logp_next = _sample_policy(params["actor"], params["critic"], nxt, key, hp)
    h_t = common.critic_features(target_params["critic"], nxt, hp)
    q1, q2 = common.q_values(target_params["critic"], h_t, a_next, hp)
    alpha = jnp.exp(params["log_alpha"])
    soft_q = jnp.minimum(q1, q2) - alpha * logp_next
    return jax.lax.stop_gradient(batch["reward"] + hp.gamma * (1.0 - batch["terminated"]) * soft_q)


def critic_step(
    state: AgentState, batch: dict, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """One critic gradient step."""
    y = sac_target(state.params, state.target_params, batch, key, hp)
    return common.critic_regression_step(state, batch, y, hp)


def actor_step(
    state: AgentState, batch: dict, key: jax.Array, hp: HParams
) -> Tuple[AgentState, dict]:
    """Actor and temperature steps, then the soft update of the target critic."""
    critic = state.params["critic"]
    h_c = common.critic_features(critic, batch["obs"], hp)
    alpha = jnp.exp(state.params["log_alpha"])

    def loss_fn(actor_params):
        action, logp = _sample_policy(actor_params, critic, batch["obs"], key, hp, h_c)
        q1, q2 = common.q_values(critic, h_c, action, hp)
        return jnp.mean(alpha * logp - jnp.minimum(q1, q2)), logp

    (loss, logp), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params["actor"])
    actor, opt = common.apply_grads(
        common.actor_tx(hp), grads, state.actor_opt_state, state.params["actor"]
    )

    excess = jax.lax.stop_gradient(logp + hp.target_entropy_value)
    alpha_loss_fn = lambda log_alpha: -jnp.mean(log_alpha * excess)
    alpha_loss, alpha_grad = jax.value_and_grad(alpha_loss_fn)(state.params["log_alpha"])
    log_alpha, alpha_opt = common.apply_grads(
        common.alpha_tx(hp), alpha_grad, state.alpha_opt_state, state.params["log_alpha"]
    )

    params = {**state.params, "actor": actor, "log_alpha": log_alpha}
    state = state.replace(
        params=params,
        target_params={
            "critic": common.soft_update(state.target_params["critic"], critic, hp.tau)
        },
        actor_opt_state=opt,
        alpha_opt_state=alpha_opt,
        actor_steps=state.actor_steps + 1,
    )
    return state, {
        "actor_loss": loss,
        "alpha_loss": alpha_loss,
        "alpha": jnp.exp(log_alpha),
        "entropy": -jnp.mean(logp),
    }


def act(params: dict, rows: jax.Array, key: jax.Array, explore, hp: HParams) -> jax.Array:
    """Action ``(A,)`` for one window of rows ``(H, row_dim)``: a policy sample when ``explore``,
    else the deterministic ``tanh(mean)``."""
    mean, log_std = common.policy_on_rows(params, rows[None], hp)
    sampled, _ = networks.sample_tanh_gaussian(key, mean[0], log_std[0])
    return jnp.where(explore, sampled, jnp.tanh(mean[0]))
