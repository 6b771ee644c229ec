"""Running the Monte Carlo episodes of deterministic policies (SPEC §8), vmapped over episodes
and seeds, and of the map-aware reference on the same episodes.

The scenario keys (map, start, goal, sensor noise) of episode i are a function of the evaluation
seed and i alone, so every algorithm and every training seed meets the same episodes:

    keys = episode_keys(seed=0, num_episodes=3000)
    per_episode = evaluate(env, params, hp, stacked_params, keys)   # (S, E) per outcome
    reference = evaluate_reference(env, params, keys)               # (E,): not learned, no seeds

`rollouts` keeps every step of a batch of episodes; `stream_episodes` (under `evaluate` and
`evaluate_reference`) runs them through slots that refill as soon as an episode ends and keeps
only each episode's outcome (`episode_metrics`). Their metrics and intervals are in
`jaxnav.rl.statistics`.
"""
from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

from jaxnav.env import clairvoyant, level_plans, reference
from jaxnav.env.levels import Level, num_levels
from jaxnav.env.navenv import EnvParams, NavEnv
from jaxnav.rl import agents, distributed, peers, tao
from jaxnav.rl.distributed import on_each_device, seed_sharding
from jaxnav.rl.policies import policy_fn
from jaxnav.rl.training import Episode, run_episode


def episode_keys(seed: int, num_episodes: int) -> jax.Array:
    """(num_episodes, 2): the keys of the evaluation episodes; depend on `seed` only."""
    return jax.random.split(jax.random.PRNGKey(seed), num_episodes)


LEVEL_BATCH = 500  # levels sampled at a time (bounds memory: map sampling is the widest computation)


@functools.partial(jax.jit, static_argnames=("env",))
def episode_levels(env: NavEnv, params: EnvParams, keys: jax.Array) -> Level:
    """The levels (map, start, goal, reset noise) of the episodes of `keys` (E, 2) -> Level with
    a leading (E,) axis: each key's reset half, as `rollouts` and `evaluate` split it. One jitted
    program, which `evaluate` and `scripts/save_levels.py` both run, so that levels saved from a
    seed and the seed's own evaluation start from the same bits."""
    return jax.lax.map(lambda key: env.sample_level(jax.random.split(key)[0], params), keys,
                       batch_size=min(LEVEL_BATCH, keys.shape[0]))


def rollouts(env: NavEnv, params: EnvParams, policy, keys: jax.Array, history: int,
             levels: Level | None = None) -> Episode:
    """One episode per key with `policy` (a `tao.WindowPolicy` or `policy(window, key) -> action`)
    -> Episode with a leading (E,) axis.

    The key fixes the map, start, goal and the per-step keys (dynamic obstacles, sensor noise)
    whatever the policy does, so every policy meets the same episodes. With `levels` (E,),
    episode i starts from `levels[i]` instead of its key's reset, and its key drives the steps."""

    def one(key, level):
        k_reset, k_steps = jax.random.split(key)
        obs0, state = env.reset_env(k_reset, params) if level is None else env.reset_to_level(level, params)
        return run_episode(env, params, policy, k_steps, obs0, state, history, int(params.max_steps_in_episode))

    return jax.vmap(one)(keys, levels)


def episode_metrics(eps: Episode) -> dict:
    """Per-episode arrays (..., E): goal, collision, timeout, length (steps), path length, return."""
    return _outcomes(eps.goal, eps.collision, eps.length, eps.path_length, eps.ret)


def _outcomes(goal, collision, length, path_length, ret) -> dict:
    return {"goal": goal, "collision": collision, "timeout": ~goal & ~collision, "length": length,
            "path_length": path_length, "return": ret}


class Actor(NamedTuple):
    """A controller as the episode loops run it, one episode at a time (the loops vmap it):

    - `init(obs0 (obs_dim,), state, episode ()) -> memory`: what it carries through an episode
      (a pytree; e.g. the TAO window), from the reset observation, state and episode index;
    - `act(memory, state, key (2,), episode ()) -> (action (2,), memory)`;
    - `observe(memory, obs (obs_dim,)) -> memory`, after each step.

    A learned policy reads only its memory (`window_actor`); a reference reads the state, and with
    the episode index, what it was told of that episode beforehand (its plan, its forecast)."""

    init: Callable
    act: Callable
    observe: Callable


def window_actor(policy, history: int) -> Actor:
    """The actor of a policy on the window of its last `history` observations (`tao.WindowPolicy`
    or `policy(window, key) -> action`): its memory is the window of rows (`tao.init_window`)."""
    policy = tao.as_window_policy(policy)
    return Actor(init=lambda obs0, state, episode: tao.init_window(policy.row(obs0), history),
                 act=lambda window, state, key, episode: (policy.act(window, key), window),
                 observe=lambda window, obs: tao.push_window(window, policy.row(obs)))


def state_actor(act: Callable) -> Actor:
    """The memory-less actor of `act(state, key, episode) -> action`."""
    return Actor(init=lambda obs0, state, episode: (), act=lambda memory, state, key, episode: (
        act(state, key, episode), memory), observe=lambda memory, obs: memory)


def stream_episodes(env: NavEnv, params: EnvParams, policy, keys: jax.Array, history: int,
                    slots: int, levels: Level | None = None) -> dict:
    """The episodes of `keys` (E, 2), `slots` at a time, each slot starting the next episode as
    soon as its own ends -> per-episode metrics (see `episode_metrics`), arrays (E,). With
    `levels` (E,), episode i starts from `levels[i]` (`NavEnv.reset_to_level`) instead of its
    key's reset; the key still drives its steps. `policy` as in `rollouts`, or an `Actor`
    (`history` is then unused).

    Same episodes, key for key, as `rollouts` (tested), but a batch of episodes no longer waits
    for its slowest one: the loop runs about sum(lengths) / slots steps (plus one tail) instead
    of max_steps_in_episode per batch, and keeps no per-step buffers. Every episode's start (map sampling)
    is computed once up front, `slots` at a time; a slot that frees up gathers the next one.
    """
    S = min(slots, keys.shape[0])
    actor = policy if isinstance(policy, Actor) else window_actor(policy, history)
    return stream_actor(env, params, actor, keys, episode_starts(env, params, keys, S, levels), S)


def episode_starts(env: NavEnv, params: EnvParams, keys: jax.Array, batch: int, levels: Level | None = None):
    """(obs0, state) of every episode of `keys` (E, 2), `batch` at a time -> pytree with a leading (E,)
    axis: the reset of each key's first half (as `rollouts` splits it), or of `levels[i]` when given."""
    if levels is None:
        reset_keys = jax.vmap(jax.random.split)(keys)[:, 0]
        return jax.lax.map(lambda k: env.reset_env(k, params), reset_keys, batch_size=batch)
    return jax.lax.map(lambda lv: env.reset_to_level(lv, params), levels, batch_size=batch)


def stream_actor(env: NavEnv, params: EnvParams, actor: Actor, keys: jax.Array, starts, slots: int) -> dict:
    """The slot loop of `stream_episodes` for any `Actor`: episodes of `keys` (E, 2) from `starts`
    ((obs, state) of each, (E, ...), `episode_starts`), `slots` at a time, each slot starting the
    next episode as soon as its own ends -> per-episode metrics, arrays (E,). Each step splits the
    slot's chain key in three as `rollouts` does: the next chain key, the actor's, the step's."""
    E, S = keys.shape[0], slots
    split = jax.vmap(jax.random.split)(keys)  # (E, 2, 2): reset key, step-chain key (as `rollouts`)
    init, act, observe = jax.vmap(actor.init), jax.vmap(actor.act), jax.vmap(actor.observe)

    def start(idx):  # (S,) episode indices -> fresh slots
        episode = jnp.minimum(idx, E - 1)
        obs0, state = jax.tree.map(lambda a: a[episode], starts)
        return dict(state=state, memory=init(obs0, state, episode), key=split[episode, 1], idx=idx,
                    length=jnp.zeros(S, jnp.int32), ret=jnp.zeros(S), path=jnp.zeros(S))

    out = dict(goal=jnp.zeros(E + 1, bool), collision=jnp.zeros(E + 1, bool),
               length=jnp.zeros(E + 1, jnp.int32), path_length=jnp.zeros(E + 1), ret=jnp.zeros(E + 1))

    def step(carry):
        slot, out, next_idx = carry
        chain = jax.vmap(lambda k: jax.random.split(k, 3))(slot["key"])  # (S, 3, 2)
        action, memory = act(slot["memory"], slot["state"], chain[:, 1], jnp.minimum(slot["idx"], E - 1))
        obs, new, reward, done, info = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))(
            chain[:, 2], slot["state"], action, params)
        length, ret = slot["length"] + 1, slot["ret"] + reward
        path = slot["path"] + jnp.linalg.norm(new.pos - slot["state"].pos, axis=-1)
        ended = done & (slot["idx"] < E)
        dest = jnp.where(ended, slot["idx"], E)  # row E collects what is not an ended episode
        out = dict(goal=out["goal"].at[dest].set(info["goal"]),
                   collision=out["collision"].at[dest].set(info["collision"]),
                   length=out["length"].at[dest].set(length), path_length=out["path_length"].at[dest].set(path),
                   ret=out["ret"].at[dest].set(ret))
        # Each ended slot takes the next episode in order; past the last one it idles (idx = E).
        idx = jnp.where(ended, jnp.minimum(next_idx + jnp.cumsum(ended) - 1, E), slot["idx"])
        going = dict(state=new, memory=observe(memory, obs), key=chain[:, 0], idx=idx, length=length, ret=ret,
                     path=path)
        pick = lambda fresh, old: jnp.where(ended.reshape((S,) + (1,) * (old.ndim - 1)), fresh, old)
        return jax.tree.map(pick, start(idx), going), out, next_idx + jnp.sum(ended)

    carry = (start(jnp.arange(S)), out, jnp.int32(S))
    _, out, _ = jax.lax.while_loop(lambda c: jnp.any(c[0]["idx"] < E), step, carry)
    return _outcomes(*(out[k][:E] for k in ("goal", "collision", "length", "path_length", "ret")))


def window_length(hp: agents.HParams | peers.PeerSpec) -> int:
    """The observations a policy reads: a peer's `history`; ours `replay_history` (H for TAO-TD3
    and the stacked TD3, 1 for TD3 and SAC)."""
    return hp.history if isinstance(hp, peers.PeerSpec) else hp.replay_history


def evaluate(env: NavEnv, params: EnvParams, hp: agents.HParams | peers.PeerSpec, stacked: dict, keys: jax.Array,
             slots: int = 500, devices=None, keep: int | None = None, levels: Level | None = None) -> dict:
    """Every seed of `stacked` on the episodes of `keys` -> per-episode metrics, arrays (S, E).
    `hp`: the agent's settings, or a peer policy's `peers.PeerSpec` (`policies.load_policies`).

    With `levels` (a level set of E levels, `jaxnav.env.levels`), episode i starts from level i
    instead of the reset of key i, and key i drives its steps (dynamic obstacles, sensor noise).
    Without, the levels are `episode_levels(env, params, keys)`: one code path, so levels saved
    from `keys` (`scripts/save_levels.py`) give the numbers of `keys` alone, bit for bit.

    Vmapped over seeds, and the seeds are sharded over `devices` (default: all local ones, as
    in training); each seed runs its episodes through `slots` parallel slots (`stream_episodes`),
    which bounds memory and keeps every slot busy. The scenario is a traced argument: all five
    share one compiled program per (env sizes, hp, slots, E, keep). `keep` (memory ablation) lets
    the policy see only its last `keep` observations (`tao.forget_past`); None: all of them."""
    window = window_length(hp)
    if keep is not None and not 1 <= keep <= window:
        raise ValueError(f"keep must lie in [1, {window}] for {hp.algorithm}, got {keep!r}")
    if levels is None:
        levels = episode_levels(env, params, keys)
    elif num_levels(levels) != keys.shape[0]:
        raise ValueError(f"{num_levels(levels)} levels for {keys.shape[0]} episode keys; give one key per level")
    seeds = jax.tree.leaves(stacked)[0].shape[0]
    sharding = seed_sharding(seeds, devices)
    stacked = distributed.place(stacked, sharding)
    # Several processes (jax.distributed): the episodes are the same everywhere, the seeds split.
    params, keys, levels = distributed.replicate((params, keys, levels), sharding.mesh)
    # Acting (deterministic) reads none of the tunable settings: with them at their defaults, one
    # compiled program serves every configuration of a sweep (hp is a static argument).
    acting = hp if isinstance(hp, peers.PeerSpec) else hp.replace(
        **{name: getattr(agents.HParams(), name) for name in agents.TUNABLE})
    out = _evaluate(stacked, params, keys, levels, env, acting, slots, keep, sharding)
    return {k: np.asarray(v) for k, v in distributed.to_host(out).items()}


@functools.partial(jax.jit, static_argnames=("env", "hp", "slots", "keep", "sharding"))
def _evaluate(stacked, params, keys, levels, env, hp, slots, keep, sharding):
    def policy(p):
        # Rows depend on their own observation only, so the past is cut from rows as from observations.
        pi = policy_fn(hp, p)
        return pi if keep is None else pi._replace(act=lambda rows, key: pi.act(tao.forget_past(rows, keep), key))

    def seeds(stacked, params, keys, levels):
        return jax.vmap(lambda p: stream_episodes(env, params, policy(p), keys, hp.history, slots, levels))(stacked)
    same = PartitionSpec()  # every device meets every episode; each runs its own seeds
    return on_each_device(seeds, sharding, (sharding.spec, same, same, same))(stacked, params, keys, levels)


def evaluate_reference(env: NavEnv, params: EnvParams, keys: jax.Array, levels: Level | None = None,
                       slots: int = 500, plans: reference.Plan | None = None) -> dict:
    """The map-aware reference (`jaxnav.env.reference`) on the episodes of `keys` (E, 2) ->
    per-episode metrics, arrays (E,) (as `stream_episodes`), plus `margin` and `start_cost` of its
    plans. The same episodes as `evaluate`'s, key for key: level i (default `episode_levels` of
    the keys) and the step keys of key i (dynamic obstacles). Not a learned policy and no seeds."""
    levels, plans = _levels_and_plans(env, params, keys, levels, plans)
    out = _stream_reference(env, params, keys, levels, jax.tree.map(jnp.asarray, plans), min(slots, keys.shape[0]))
    out = {k: np.asarray(v) for k, v in out.items()}
    out.update(margin=np.asarray(plans.margin), start_cost=np.asarray(plans.start_cost))
    return out


@functools.partial(jax.jit, static_argnames=("env", "slots"))
def _stream_reference(env, params, keys, levels, plans, slots):
    """`stream_actor` for the reference: each slot acts on its state and reads its level's plan by index."""
    return stream_actor(env, params, reference_actor(params, plans), keys,
                        episode_starts(env, params, keys, slots, levels), slots)


def evaluate_clairvoyant(env: NavEnv, params: EnvParams, keys: jax.Array, levels: Level | None = None,
                         slots: int = 250, plans: reference.Plan | None = None) -> dict:
    """The clairvoyant reference (`jaxnav.env.clairvoyant`: the map-aware reference's plan and the
    moving obstacles' future) on the episodes of `keys` (E, 2) -> per-episode metrics, arrays (E,),
    as `evaluate_reference`: the same levels and step keys, so the same obstacle motion."""
    levels, plans = _levels_and_plans(env, params, keys, levels, plans)
    out = _stream_clairvoyant(env, params, keys, levels, jax.tree.map(jnp.asarray, plans), min(slots, keys.shape[0]),
                              int(params.max_steps_in_episode))
    return {k: np.asarray(v) for k, v in out.items()}


@functools.partial(jax.jit, static_argnames=("env", "slots", "steps"))
def _stream_clairvoyant(env, params, keys, levels, plans, slots, steps):
    """`stream_actor` for the clairvoyant: every episode's obstacle future (`steps` + HORIZON steps,
    steps = the time limit) is forecast up front; each slot reads its episode's by index."""
    starts = episode_starts(env, params, keys, slots, levels)
    actor = clairvoyant_actor(env, params, plans, keys, starts[1], steps)
    return stream_actor(env, params, actor, keys, starts, slots)


def evaluate_holding_still(env: NavEnv, params: EnvParams, keys: jax.Array, levels: Level | None = None,
                           slots: int = 500) -> dict:
    """A UAV that holds still (v = 0, ω = 0) on the episodes of `keys` (E, 2) -> per-episode
    metrics, arrays (E,): on static obstacles a timeout, among moving ones a collision exactly
    when an obstacle runs into it before the time limit."""
    if levels is None:
        levels = episode_levels(env, params, keys)
    return {k: np.asarray(v) for k, v in _stream_holding(env, params, keys, levels, min(slots, keys.shape[0])).items()}


@functools.partial(jax.jit, static_argnames=("env", "slots"))
def _stream_holding(env, params, keys, levels, slots):
    actor = state_actor(lambda state, key, episode: jnp.array([-1.0, 0.0]))
    return stream_actor(env, params, actor, keys, episode_starts(env, params, keys, slots, levels), slots)


def _levels_and_plans(env, params, keys, levels, plans):
    if levels is None:
        levels = episode_levels(env, params, keys)
    elif num_levels(levels) != keys.shape[0]:
        raise ValueError(f"{num_levels(levels)} levels for {keys.shape[0]} episode keys; give one key per level")
    return levels, level_plans.reference_plans(params, levels) if plans is None else plans


def reference_actor(params: EnvParams, plans: reference.Plan) -> Actor:
    """The map-aware reference's actor for a batch of episodes: episode i flies `plans` (a stack,
    leading (E,) axis; `level_plans.reference_plans` of the episodes' levels) at index i: the one
    `evaluate_reference` flies. Memory-less; reads the state."""
    return state_actor(lambda state, key, episode: reference.act(plans, state, params, index=episode))


def clairvoyant_actor(env: NavEnv, params: EnvParams, plans: reference.Plan, keys: jax.Array, states=None,
                      steps: int | None = None) -> Actor:
    """The clairvoyant reference's actor for the episodes of `keys` (E, 2), the one
    `evaluate_clairvoyant` flies: episode i flies `plans` (stack, (E,)) at index i,
    with its obstacles' future forecast up front from its reset state (`states`, an `EnvState`
    with a leading (E,) axis; default `episode_starts` of the keys) and its step chain
    (the second half of key i), over `steps` + `clairvoyant.HORIZON` steps (`steps` static,
    default the time limit): futures (E, steps + HORIZON, M, 2). Its memory is the kept
    sequence (HORIZON, 2); `act` reads the HORIZON rows of the future from the state's step count on."""
    T = int(params.max_steps_in_episode) if steps is None else steps
    H, E = clairvoyant.HORIZON, keys.shape[0]
    if states is None:
        states = episode_starts(env, params, keys, E)[1]
    chains = jax.vmap(jax.random.split)(keys)[:, 1]
    futures = jax.lax.map(lambda c: clairvoyant.forecast(env, params, c[0], c[1], T + H), (states, chains),
                          batch_size=min(E, 500))

    def act(memory, state, key, episode):
        future = jax.lax.dynamic_slice_in_dim(futures[episode], state.time, H)
        plan = jax.tree.map(lambda a: a[episode], plans)
        return clairvoyant.act(plan, state, future, memory, key, params)

    return Actor(init=lambda obs0, state, episode: clairvoyant.initial_memory(), act=act,
                          observe=lambda memory, obs: memory)
