"""The training loop: episodes, replay and updates in one jitted program, all seeds under vmap.

    trainer = make_train(hp, env, env_params)
    ts = jax.vmap(trainer.init)(seed_keys)                       # TrainState per seed
    ts, log = jax.jit(jax.vmap(trainer.train_chunk, (0, None)), static_argnums=1)(ts, 100)
    metrics = jax.jit(jax.vmap(trainer.evaluate))(ts.agent.params, eval_keys)

Sweeps: `init`, `train_episode` and `train_chunk` also take an `HParams` whose tunable leaves are
traced, so settings vmap beside the seeds (one row per setting and seed):

    hps = agents.stack_hparams([hp.replace(actor_lr=lr) for lr in lrs for _ in range(seeds)])
    ts = jax.vmap(trainer.init)(keys, hps)
    ts, log = jax.jit(jax.vmap(trainer.train_chunk, (0, None, 0)), static_argnums=1)(ts, 100, hps)

Per seed, the paper's schedule (SPEC §7): run one exploring episode (stopping as soon as it ends,
not after 300 steps), append it to the replay, then 10 critic and 5 actor updates; repeat.
`train_chunk` is a `lax.scan` over many such episodes; under `vmap` the step loop of an episode
runs until every seed's episode has ended.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from jaxnav.env.navenv import EnvParams, NavEnv
from jaxnav.rl import agents, replay, tao


@struct.dataclass
class TrainState:
    agent: agents.AgentState
    replay: replay.ReplayState
    key: jax.Array  # (2,) uint32
    episode: jax.Array  # () int32, episodes completed


class Episode(NamedTuple):
    """One padded episode. T = max_steps."""

    obs: jax.Array  # (T + 1, obs_dim): o_0 .. o_length (final, pre-reset), then padding
    actions: jax.Array  # (T, 2)
    rewards: jax.Array  # (T,)
    terminated: jax.Array  # (T,) bool, bootstrap cut (goal or collision)
    length: jax.Array  # () int32 transitions
    ret: jax.Array  # () episodic return
    goal: jax.Array  # () bool
    collision: jax.Array  # () bool
    path_length: jax.Array  # () m flown; the mean forward speed is path_length / (length · ΔT)


def run_episode(env: NavEnv, params: EnvParams, policy, key, obs0, state, history: int, max_steps: int) -> Episode:
    """Run one episode from (obs0, state) until it ends, acting on the TAO window.

    `policy`: a `tao.WindowPolicy` (its window holds rows, e.g. `agents.window_policy`), or a
    plain policy(window (history, obs_dim), key) -> action (2,). `max_steps` (static, = params.max_steps_in_episode)
    sizes the padded buffers. A `while_loop`, so an episode that ends after 40 steps costs 40
    (under vmap: until the last episode of the batch ends).
    """
    T = max_steps
    policy = tao.as_window_policy(policy)
    ep = Episode(
        obs=jnp.zeros((T + 1, env.obs_dim)).at[0].set(obs0),
        actions=jnp.zeros((T, 2)),
        rewards=jnp.zeros(T),
        terminated=jnp.zeros(T, bool),
        length=jnp.int32(0),
        ret=jnp.float32(0.0),
        goal=jnp.bool_(False),
        collision=jnp.bool_(False),
        path_length=jnp.float32(0.0),
    )

    def body(carry):
        ep, state, window, key, _ = carry
        key, k_act, k_step = jax.random.split(key, 3)
        action = policy.act(window, k_act)
        obs, new, reward, done, info = env.step_env(k_step, state, action, params)
        t = ep.length
        ep = ep._replace(
            obs=ep.obs.at[t + 1].set(obs),
            actions=ep.actions.at[t].set(action),
            rewards=ep.rewards.at[t].set(reward),
            terminated=ep.terminated.at[t].set(info["terminated"]),
            length=t + 1,
            ret=ep.ret + reward,
            goal=info["goal"],
            collision=info["collision"],
            path_length=ep.path_length + jnp.linalg.norm(new.pos - state.pos),
        )
        return ep, new, tao.push_window(window, policy.row(obs)), key, done

    carry = (ep, state, tao.init_window(policy.row(obs0), history), key, jnp.bool_(False))
    return jax.lax.while_loop(lambda c: ~c[-1], body, carry)[0]


class Trainer(NamedTuple):
    """The pure functions of `make_train`; `hp` (optional) overrides its hyperparameters, traced."""

    init: Callable[..., TrainState]  # (key, hp=None) -> TrainState
    rollout: Callable[..., Episode]  # (agent_params, key, env_params, explore, hp=None) -> Episode
    train_episode: Callable[..., tuple]  # (ts, hp=None) -> (ts, log of one episode)
    train_chunk: Callable[..., tuple]  # (ts, num_episodes, hp=None) -> (ts, log (num_episodes,))
    evaluate: Callable[..., dict]  # (agent_params, key) -> goal, collision, timeout rates and return


def make_train(
    hp: agents.HParams,
    env: NavEnv,
    env_params: EnvParams,
    eval_params: EnvParams | None = None,
    eval_episodes: int = 30,
) -> Trainer:
    """Pure per-seed functions for training `hp` on `env_params` (vmap them over seeds).

    `init`, `train_episode` and `train_chunk` take an optional `hp` of the same static fields
    (its tunable settings possibly traced, e.g. one row of `agents.stack_hparams`); without it
    they train the `hp` given here."""
    base_hp = hp
    eval_params = env_params if eval_params is None else eval_params
    T = int(env_params.max_steps_in_episode)
    if T != hp.max_episode_steps:
        raise ValueError(f"env max_steps_in_episode ({T}) must equal hp.max_episode_steps ({hp.max_episode_steps})")
    H = hp.history
    static = jax.tree.structure(base_hp)

    def settings(hp):
        if hp is None:
            return base_hp
        if jax.tree.structure(hp) != static:
            raise ValueError("make_train: the hp passed in differs from make_train's hp in a static field "
                             f"(only {', '.join(agents.TUNABLE)} may differ)")
        return hp

    def rollout(agent_params, key, params: EnvParams, explore: bool, hp=None) -> Episode:
        """One episode of this agent from a fresh map; stops when it ends."""
        hp = settings(hp)
        k_reset, k_loop = jax.random.split(key)
        obs0, state = env.reset_env(k_reset, params)
        return run_episode(env, params, agents.window_policy(agent_params, explore, hp), k_loop, obs0, state, H, T)

    def init(key, hp=None) -> TrainState:
        hp = settings(hp)
        k_agent, k_train = jax.random.split(key)
        return TrainState(
            agent=agents.init(k_agent, hp),
            replay=agents.init_replay(hp),
            key=k_train,
            episode=jnp.int32(0),
        )

    def train_episode(ts: TrainState, hp=None):
        hp = settings(hp)
        key, k_roll, k_update = jax.random.split(ts.key, 3)
        ep = rollout(ts.agent.params, k_roll, env_params, True, hp)
        buf = replay.add_episode(ts.replay, ep.obs, ep.actions, ep.rewards, ep.terminated, ep.length)
        agent, losses = agents.maybe_update(ts.agent, buf, k_update, hp)
        log = {"return": ep.ret, "length": ep.length, "goal": ep.goal, "collision": ep.collision, **losses}
        return TrainState(agent=agent, replay=buf, key=key, episode=ts.episode + 1), log

    def train_chunk(ts: TrainState, num_episodes: int, hp=None):
        """`num_episodes` (static) episodes with their updates -> ts, per-episode log (num_episodes,)."""
        hp = settings(hp)
        return jax.lax.scan(lambda ts, _: train_episode(ts, hp), ts, None, length=num_episodes)

    def evaluate(agent_params, key) -> dict:
        """Deterministic policy on `eval_episodes` random maps -> goal/collision/timeout rates, return."""
        eps = jax.vmap(lambda k: rollout(agent_params, k, eval_params, False))(jax.random.split(key, eval_episodes))
        timeout = ~eps.goal & ~eps.collision
        return {
            "goal_rate": eps.goal.mean(),
            "collision_rate": eps.collision.mean(),
            "timeout_rate": timeout.mean(),
            "return": eps.ret.mean(),
        }

    return Trainer(init, rollout, train_episode, train_chunk, evaluate)
