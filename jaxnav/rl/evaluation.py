"""Monte Carlo evaluation of deterministic policies (SPEC §8), vmapped over episodes and seeds.

The scenario keys (map, start, goal, sensor noise) of episode i are a function of the evaluation
seed and i alone, so every algorithm and every training seed meets the same episodes:

    episodes = evaluate(env, params, hp, stacked_params, episode_keys(seed=0, num_episodes=3000))
    per_seed = seed_metrics(episodes, float(params.dt))           # (S,) per metric
    table = {m: across_seeds(per_seed[m]) for m in METRICS}        # mean, std, 95% interval across seeds

Whether each episode could be won at all is a property of its level, computed once per level off
the step path (`jaxnav.env.level_plans.plan_levels`: `planning.reachable` and `planning.shortest_path_length`); with
it, `seed_metrics` adds SPL and the goal rates among the episodes called solvable and the others
(`PLANNING_METRICS`). `evaluate_reference` flies the map-aware reference (`jaxnav.env.reference`)
on the same episodes; `episode_summary` gives its rates with Wilson intervals.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import os

import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec
import numpy as np
from flax import serialization

from jaxnav.env import level_plans, reference, scenarios
from jaxnav.rl import agents, distributed, tao
from jaxnav.env.navenv import EnvParams, NavEnv
from jaxnav.env.levels import Level, num_levels
from jaxnav.rl.training import Episode, on_each_device, run_episode, seed_sharding

METRICS = ("goal_rate", "collision_rate", "timeout_rate", "velocity", "time_to_goal", "path_length", "return")
# With `level_plans.plan_levels`'s figures: SPL (over the solvable episodes, S = 0 for a failure), the goal
# rate among the solvable episodes, and among the others (the lattice is conservative: an episode
# it calls closed may still be won, through a gap it over-closes).
PLANNING_METRICS = ("spl", "goal_rate_solvable", "goal_rate_unsolvable")
RATES = ("goal_rate", "collision_rate", "timeout_rate", "goal_rate_solvable", "goal_rate_unsolvable")
Z95 = 1.959963984540054  # the normal 97.5% quantile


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


def seed_metrics(per_episode: dict, dt: float, plans: dict | None = None) -> dict:
    """Aggregate per-episode arrays (S, E) to per-seed metrics (S,).

    velocity, time_to_goal and path_length are means over the seed's successful episodes (NaN
    for a seed that never reached the goal); the rates and the return are over all episodes.
    With `plans` (`level_plans.plan_levels` of the E levels), also `PLANNING_METRICS`:

    - spl: the mean over the solvable episodes i of S_i · ℓ̂_i / max(ℓ_i, ℓ̂_i), S_i = 1 when the
      goal was reached and 0 otherwise, ℓ_i the path flown, ℓ̂_i the shortest path's length
      (Anderson et al. 2018, with the lattice's ℓ̂ ≥ ℓ* for ℓ*);
    - goal_rate_solvable, goal_rate_unsolvable: the goal rate among the solvable episodes and
      among the others (NaN where there are none)."""
    goal = np.asarray(per_episode["goal"], bool)
    length = np.asarray(per_episode["length"], np.float64)
    path = np.asarray(per_episode["path_length"], np.float64)
    n_goal = goal.sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        over_goal = lambda x: np.where(n_goal > 0, (x * goal).sum(-1) / n_goal, np.nan)
        out = {
            "goal_rate": goal.mean(-1),
            "collision_rate": np.asarray(per_episode["collision"], bool).mean(-1),
            "timeout_rate": np.asarray(per_episode["timeout"], bool).mean(-1),
            "velocity": over_goal(path / np.maximum(length * dt, 1e-9)),
            "time_to_goal": over_goal(length * dt),
            "path_length": over_goal(path),
            "return": np.asarray(per_episode["return"], np.float64).mean(-1),
        }
        if plans is not None:
            solvable = np.broadcast_to(np.asarray(plans["solvable"], bool), goal.shape)
            short = np.where(solvable, np.asarray(plans["shortest"], np.float64), 0.0)
            n_s, n_u = solvable.sum(-1), (~solvable).sum(-1)
            credit = np.where(goal & solvable, short / np.maximum(np.maximum(path, short), 1e-9), 0.0)
            out["spl"] = np.where(n_s > 0, credit.sum(-1) / n_s, np.nan)
            out["goal_rate_solvable"] = np.where(n_s > 0, (goal & solvable).sum(-1) / n_s, np.nan)
            out["goal_rate_unsolvable"] = np.where(n_u > 0, (goal & ~solvable).sum(-1) / n_u, np.nan)
        return out


def across_seeds(values: np.ndarray) -> dict:
    """Mean, std (ddof 1), 95% t-interval half-width, 10th/90th percentiles over seeds (NaNs
    dropped)."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return {"mean": math.nan, "std": math.nan, "ci95": math.nan, "p10": math.nan, "p90": math.nan, "n": 0}
    std = float(v.std(ddof=1)) if n > 1 else 0.0
    from scipy import stats  # noqa: PLC0415  (comes with jax; imported here to keep `import jaxnav` light)

    ci95 = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n) if n > 1 else math.nan  # Student t, n - 1 dof
    return {"mean": float(v.mean()), "std": std, "ci95": ci95,
            "p10": float(np.percentile(v, 10)), "p90": float(np.percentile(v, 90)), "n": n}


def wilson(k, n, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n -> (low, high); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def episode_summary(per_episode: dict, dt: float, plans: dict | None = None) -> dict:
    """Metrics of one set of episodes (arrays (E,); e.g. the reference's, which has no seeds), each
    as {mean, low, high, n}: the rates with Wilson 95% intervals (n: the episodes counted), the
    other metrics (SPL, velocity, time to goal, path length, return) with normal 95% intervals of
    the mean over episodes (n: the episodes averaged)."""
    one = jax.tree.map(lambda x: np.asarray(x)[None], per_episode)
    means = {m: float(v[0]) for m, v in seed_metrics(one, dt, plans).items()}
    goal = np.asarray(per_episode["goal"], bool)
    length = np.asarray(per_episode["length"], np.float64)
    path = np.asarray(per_episode["path_length"], np.float64)
    solvable = np.ones_like(goal) if plans is None else np.asarray(plans["solvable"], bool)
    short = np.where(solvable, np.asarray(plans["shortest"], np.float64), 0.0) if plans is not None else None
    counted = {"goal_rate": (goal, None), "collision_rate": (np.asarray(per_episode["collision"], bool), None),
               "timeout_rate": (np.asarray(per_episode["timeout"], bool), None),
               "goal_rate_solvable": (goal, solvable), "goal_rate_unsolvable": (goal, ~solvable)}
    with np.errstate(invalid="ignore", divide="ignore"):
        samples = {"velocity": (path / np.maximum(length * dt, 1e-9))[goal], "time_to_goal": (length * dt)[goal],
                   "path_length": path[goal], "return": np.asarray(per_episode["return"], np.float64)}
        if plans is not None:
            samples["spl"] = np.where(goal, short / np.maximum(np.maximum(path, short), 1e-9), 0.0)[solvable]
    out = {}
    for m, mean in means.items():
        if m in counted:
            hit, among = counted[m]
            among = np.ones_like(hit) if among is None else among
            k, n = int((hit & among).sum()), int(among.sum())
            low, high = wilson(k, n)
        else:
            x = samples[m]
            n = len(x)
            half = Z95 * float(x.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
            low, high = mean - half, mean + half
        out[m] = {"mean": mean, "low": low, "high": high, "n": n}
    return out


# ---------------------------------------------------------------- levels: solvable, ℓ̂, plans


def solvable_share(plans: dict) -> dict:
    """The share of the levels called solvable -> {mean, low, high (Wilson 95%), solvable, n}: a
    property of the levels, the same for every policy evaluated on them."""
    solvable = np.asarray(plans["solvable"], bool)
    k, n = int(solvable.sum()), int(solvable.size)
    low, high = wilson(k, n)
    return {"mean": k / n if n else math.nan, "low": low, "high": high, "solvable": k, "n": n}


def evaluate_reference(env: NavEnv, params: EnvParams, keys: jax.Array, levels: Level | None = None,
                       slots: int = 500, plans: reference.Plan | None = None) -> dict:
    """The map-aware reference (`jaxnav.env.reference`) on the episodes of `keys` (E, 2) ->
    per-episode metrics, arrays (E,) (as `stream_episodes`), plus `margin` and `start_cost` of its
    plans. The same episodes as `evaluate`'s, key for key: level i (default `episode_levels` of
    the keys) and the step keys of key i (dynamic obstacles). Not a learned policy and no seeds."""
    if levels is None:
        levels = episode_levels(env, params, keys)
    elif num_levels(levels) != keys.shape[0]:
        raise ValueError(f"{num_levels(levels)} levels for {keys.shape[0]} episode keys; give one key per level")
    plans = level_plans.reference_plans(params, levels) if plans is None else plans
    out = _stream_reference(env, params, keys, levels, jax.tree.map(jnp.asarray, plans), min(slots, keys.shape[0]))
    out = {k: np.asarray(v) for k, v in out.items()}
    out.update(margin=np.asarray(plans.margin), start_cost=np.asarray(plans.start_cost))
    return out


@functools.partial(jax.jit, static_argnames=("env", "slots"))
def _stream_reference(env, params, keys, levels, plans, slots):
    """`stream_episodes` for the reference: each slot acts on its state and reads its level's
    plan by index."""
    E = keys.shape[0]
    starts = jax.lax.map(lambda lv: env.reset_to_level(lv, params), levels, batch_size=slots)
    act = jax.vmap(lambda state, i: reference.act(plans, state, params, index=i))
    return _stream_slots(env, params, keys, starts, slots, lambda obs0: {},
                         lambda slot, keys: act(slot["state"], jnp.minimum(slot["idx"], E - 1)),
                         lambda slot, obs: {})


def _stream_slots(env, params, keys, starts, slots: int, memory, act, remember) -> dict:
    """The slot loop of `stream_episodes` for any actor: episodes of `keys` (E, 2) from `starts`
    ((obs, state) of each, (E, ...)), `slots` at a time, each slot starting the next episode as
    soon as its own ends -> per-episode metrics, arrays (E,).
    memory(obs0 (S, obs_dim)) -> what a slot carries besides its state (a dict, (S, ...));
    act(slot, keys (S, 2)) -> actions (S, 2), slot holding state, idx and memory's fields;
    remember(slot, obs (S, obs_dim)) -> those fields after a step."""
    E, S = keys.shape[0], slots
    split = jax.vmap(jax.random.split)(keys)  # (E, 2, 2): reset key, step-chain key (as `rollouts`)

    def start(idx):  # (S,) episode indices -> fresh slots
        obs0, state = jax.tree.map(lambda a: a[jnp.minimum(idx, E - 1)], starts)
        return dict(state=state, **memory(obs0), key=split[jnp.minimum(idx, E - 1), 1], idx=idx,
                    length=jnp.zeros(S, jnp.int32), ret=jnp.zeros(S), path=jnp.zeros(S))

    out = dict(goal=jnp.zeros(E + 1, bool), collision=jnp.zeros(E + 1, bool),
               length=jnp.zeros(E + 1, jnp.int32), path_length=jnp.zeros(E + 1), ret=jnp.zeros(E + 1))

    def step(carry):
        slot, out, next_idx = carry
        chain = jax.vmap(lambda k: jax.random.split(k, 3))(slot["key"])  # (S, 3, 2)
        action = act(slot, chain[:, 1])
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
        going = dict(state=new, **remember(slot, obs), key=chain[:, 0], idx=idx, length=length, ret=ret, path=path)
        pick = lambda fresh, old: jnp.where(ended.reshape((S,) + (1,) * (old.ndim - 1)), fresh, old)
        return jax.tree.map(pick, start(idx), going), out, next_idx + jnp.sum(ended)

    carry = (start(jnp.arange(S)), out, jnp.int32(S))
    _, out, _ = jax.lax.while_loop(lambda c: jnp.any(c[0]["idx"] < E), step, carry)
    return _outcomes(*(out[k][:E] for k in ("goal", "collision", "length", "path_length", "ret")))


# ---------------------------------------------------------------- trained policies


def policy_params(params: dict, hp: agents.HParams) -> dict:
    """The part of an agent's parameters that acting needs: the actor, plus the critic's backbone
    when it is shared (SPEC §6). This is what runs export and `eval.py` loads."""
    out = {"actor": params["actor"], "critic": {}}
    if hp.backbone == "shared":
        out["critic"] = {"backbone": params["critic"]["backbone"]}
    return out


def save_policies(path: str, stacked: dict, hp_overrides: dict, algorithm: str, meta: dict | None = None) -> None:
    """Write stacked (S, ...) policy params and what rebuilds the networks: the settings given
    (`hp`, which name the policy) and every resolved setting (`hparams`), so that the file still
    rebuilds the same networks and window if a default of `HParams` changes later (a TAO-TD3
    window length would otherwise change silently: the LSTM takes any H)."""
    full = dataclasses.asdict(agents.HParams(algorithm=algorithm, **hp_overrides))
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "params.msgpack"), "wb") as f:
        f.write(serialization.msgpack_serialize(jax.device_get(stacked)))
    with open(os.path.join(path, "policy.json"), "w") as f:
        json.dump({"algorithm": algorithm, "hp": hp_overrides, "hparams": full, **(meta or {})}, f, indent=2)


def _recorded_settings(meta: dict) -> dict:
    """The settings a policy.json (or a run's config.json) records, the algorithm aside: every
    resolved one (`hparams`) where the file has them, with the given ones (`hp`) over them; files
    written before 2026-12-22 have only `hp`, the rest being the defaults of today's code."""
    return {k: v for k, v in {**(meta.get("hparams") or {}), **(meta.get("hp") or {})}.items() if k != "algorithm"}


def load_policies(path: str) -> tuple[agents.HParams, dict, dict]:
    """-> (hp, stacked params with a leading seed axis, the policy.json contents)."""
    meta_path = os.path.join(path, "policy.json")
    params_path = os.path.join(path, "params.msgpack")
    if not (os.path.exists(meta_path) and os.path.exists(params_path)):
        raise FileNotFoundError(f"{path} is not a policy folder (needs policy.json and params.msgpack)")
    with open(meta_path) as f:
        meta = json.load(f)
    hp_fields = {k: tuple(v) if isinstance(v, list) else v for k, v in _recorded_settings(meta).items()}
    unknown = sorted(set(hp_fields) - {f.name for f in dataclasses.fields(agents.HParams)})
    if unknown:
        raise ValueError(f"{path}: policy.json has settings this version of HParams does not know: {', '.join(unknown)}")
    hp = agents.HParams(algorithm=meta["algorithm"], **hp_fields)
    with open(params_path, "rb") as f:
        params = serialization.msgpack_restore(f.read())
    expected = jax.tree.structure(policy_params(jax.eval_shape(lambda: agents.init(jax.random.PRNGKey(0), hp)).params, hp))
    if jax.tree.structure(params) != expected:
        raise ValueError(f"{path}: the parameters do not match a {meta['algorithm']} policy with its settings")
    params = jax.tree.map(jnp.asarray, params)
    return hp, params, meta


def policy_name(meta: dict) -> str:
    """A policy folder's name in reports, from its policy.json (or a run's config.json): the
    algorithm, followed by the settings it was trained with (`hp`, and every recorded setting,
    `hparams`, where the file has them) where they differ from today's defaults,
    e.g. `tao_td3 history=1` or `td3 backbone=separate` (tuples joined by `-`:
    `feature_sizes=16-16`). Its first word is always the algorithm (`algorithm_of`)."""
    default = agents.HParams()
    as_set = lambda v: tuple(v) if isinstance(v, list) else v
    changed = {k: v for k, v in _recorded_settings(meta).items() if as_set(v) != getattr(default, k, object())}
    show = lambda v: "-".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v)
    return " ".join([meta["algorithm"], ",".join(f"{k}={show(v)}" for k, v in sorted(changed.items()))]).strip()


def algorithm_of(name: str) -> str:
    """The algorithm of a report name (`policy_name`'s, or a sweep configuration's `ALGO LABEL`)."""
    return name.split(" ", 1)[0]


def policy_world(meta: dict) -> str:
    """The world version a policy was trained on, from its policy.json (`world`, else the version
    of its `env`; policies from before world versions name a bare scenario and are v0)."""
    if "world" in meta:
        return meta["world"]
    return scenarios.split_name(meta.get("env", "training"))[1] or "v0"


def scenarios_for(names: list[str], meta: dict) -> list[str]:
    """The versioned scenarios on which to evaluate a policy: a bare name means the policy's own
    world version, `all` its five scenarios, `all-vN` the five of world vN."""
    out = []
    for name in names:
        base, version = scenarios.split_name(name)
        if base == "all":
            out += scenarios.scenario_names(version or policy_world(meta))
        else:
            out.append(scenarios.full_name(name, policy_world(meta)))
    return list(dict.fromkeys(out))


def policy_fn(hp: agents.HParams, params: dict) -> tao.WindowPolicy:
    """The deterministic policy of one seed's params, as episode loops run it."""
    return agents.window_policy(params, False, hp)


def stream_episodes(env: NavEnv, params: EnvParams, policy, keys: jax.Array, history: int,
                    slots: int, levels: Level | None = None) -> dict:
    """The episodes of `keys` (E, 2), `slots` at a time, each slot starting the next episode as
    soon as its own ends -> per-episode metrics (see `episode_metrics`), arrays (E,). With
    `levels` (E,), episode i starts from `levels[i]` (`NavEnv.reset_to_level`) instead of its
    key's reset; the key still drives its steps. `policy` as in `rollouts`.

    Same episodes, key for key, as `rollouts` (tested), but a batch of episodes no longer waits
    for its slowest one: the loop runs about sum(lengths) / slots steps (plus one tail) instead
    of max_steps_in_episode per batch, and keeps no per-step buffers. Every episode's start (map sampling)
    is computed once up front, `slots` at a time; a slot that frees up gathers the next one.
    """
    E = keys.shape[0]
    S = min(slots, E)
    policy = tao.as_window_policy(policy)
    if levels is None:
        reset_keys = jax.vmap(jax.random.split)(keys)[:, 0]  # as `rollouts`: the key's first half resets
        starts = jax.lax.map(lambda k: env.reset_env(k, params), reset_keys, batch_size=S)  # (E, ...)
    else:
        starts = jax.lax.map(lambda lv: env.reset_to_level(lv, params), levels, batch_size=S)
    rows = jax.vmap(policy.row)
    return _stream_slots(
        env, params, keys, starts, S,
        lambda obs0: dict(window=jax.vmap(lambda r: tao.init_window(r, history))(rows(obs0))),
        lambda slot, keys: jax.vmap(policy.act)(slot["window"], keys),
        lambda slot, obs: dict(window=jax.vmap(tao.push_window)(slot["window"], rows(obs))))


def evaluate(env: NavEnv, params: EnvParams, hp: agents.HParams, stacked: dict, keys: jax.Array,
             slots: int = 500, devices=None, keep: int | None = None, levels: Level | None = None) -> dict:
    """Every seed of `stacked` on the episodes of `keys` -> per-episode metrics, arrays (S, E).

    With `levels` (a level set of E levels, `jaxnav.env.levels`), episode i starts from level i
    instead of the reset of key i, and key i drives its steps (dynamic obstacles, sensor noise).
    Without, the levels are `episode_levels(env, params, keys)`: one code path, so levels saved
    from `keys` (`scripts/save_levels.py`) give the numbers of `keys` alone, bit for bit.

    Vmapped over seeds, and the seeds are sharded over `devices` (default: all local ones, as
    in training); each seed runs its episodes through `slots` parallel slots (`stream_episodes`),
    which bounds memory and keeps every slot busy. The scenario is a traced argument: all five
    share one compiled program per (env sizes, hp, slots, E, keep). `keep` (memory ablation) lets
    the policy see only its last `keep` observations (`tao.forget_past`); None: all of them."""
    if keep is not None and not 1 <= keep <= hp.replay_history:
        raise ValueError(f"keep must lie in [1, {hp.replay_history}] for {hp.algorithm}, got {keep!r}")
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
    acting = hp.replace(**{name: getattr(agents.HParams(), name) for name in agents.TUNABLE})
    out = _evaluate(stacked, params, keys, levels, env, acting, slots, keep, sharding)
    return {k: np.asarray(v) for k, v in distributed.to_host(out).items()}


@functools.partial(jax.jit, static_argnames=("env", "hp", "slots", "keep", "sharding"))
def _evaluate(stacked, params, keys, levels, env, hp, slots, keep, sharding):
    def policy(p):
        pi = policy_fn(hp, p)  # rows depend on their own observation only, so the past is cut from rows as from observations
        return pi if keep is None else pi._replace(act=lambda rows, key: pi.act(tao.forget_past(rows, keep), key))

    def seeds(stacked, params, keys, levels):
        return jax.vmap(lambda p: stream_episodes(env, params, policy(p), keys, hp.history, slots, levels))(stacked)
    same = PartitionSpec()  # every device meets every episode; each runs its own seeds
    return on_each_device(seeds, sharding, (sharding.spec, same, same, same))(stacked, params, keys, levels)
