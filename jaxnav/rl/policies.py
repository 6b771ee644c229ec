"""Policy files and their names: what a run exports for acting, how it is loaded back, what it is
called in reports, which world it comes from and on which scenarios it is evaluated.

    save_policies(path, stacked, hp_overrides, "tao_td3")     # params.msgpack and policy.json
    hp, stacked, meta = load_policies(path)                      # stacked: a leading seed axis (S, ...)
    policy_name(meta)                                            # 'tao_td3', 'tao_td3 history=1'
    policy = policy_fn(hp, jax.tree.map(lambda x: x[0], stacked))  # seed 0, as episode loops act

`load_policies` also reads a peer policy folder (an agent of another library, `jaxnav.rl.peers`):
its `hp` is then a `peers.PeerSpec`, and `policy_fn` and the episode loops take either.
"""
from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
from flax import serialization

from jaxnav.env import scenarios
from jaxnav.rl import agents, peers, tao


def policy_params(params: dict, hp: agents.HParams) -> dict:
    """The part of an agent's parameters that acting needs: the actor, plus the critic's backbone
    when it is shared (SPEC §6). This is what runs export and `load_policies` loads."""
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


def load_policies(path: str) -> tuple[agents.HParams | peers.PeerSpec, dict, dict]:
    """-> (hp, stacked params with a leading seed axis, the policy.json contents); for a peer
    policy folder (`peers.is_peer_folder`) hp is its `peers.PeerSpec`."""
    if peers.is_peer_folder(path):
        return peers.load_policies(path)
    meta_path = os.path.join(path, "policy.json")
    params_path = os.path.join(path, "params.msgpack")
    if not (os.path.exists(meta_path) and os.path.exists(params_path)):
        raise FileNotFoundError(f"{path} is not a policy folder (needs policy.json and params.msgpack)")
    with open(meta_path) as f:
        meta = json.load(f)
    hp_fields = {k: tuple(v) if isinstance(v, list) else v for k, v in _recorded_settings(meta).items()}
    unknown = sorted(set(hp_fields) - {f.name for f in dataclasses.fields(agents.HParams)})
    if unknown:
        raise ValueError(f"{path}: policy.json has settings this version of HParams does not know: "
                         f"{', '.join(unknown)}")
    hp = agents.HParams(algorithm=meta["algorithm"], **hp_fields)
    with open(params_path, "rb") as f:
        params = serialization.msgpack_restore(f.read())
    shapes = jax.eval_shape(lambda: agents.init(jax.random.PRNGKey(0), hp)).params
    expected = jax.tree.structure(policy_params(shapes, hp))
    if jax.tree.structure(params) != expected:
        raise ValueError(f"{path}: the parameters do not match a {meta['algorithm']} policy with its settings")
    params = jax.tree.map(jnp.asarray, params)
    return hp, params, meta


def policy_name(meta: dict) -> str:
    """A policy folder's name in reports, from its policy.json (or a run's config.json): the
    algorithm, followed by the settings it was trained with (`hp`, and every recorded setting,
    `hparams`, where the file has them) where they differ from today's defaults,
    e.g. `tao_td3 history=1` or `td3 backbone=separate` (tuples joined by `-`:
    `feature_sizes=16-16`). Its first word is always the algorithm (`algorithm_of`). A peer policy
    is named by its algorithm, its training scenario where that is not `training`, its window
    where it reads one other than `peers.HISTORY` observations, and its environment steps per
    seed: `ppo steps=5242880`, `ppo env=dynamic-v2 steps=20971520`, `ppo_window history=8`."""
    if meta.get("format") == peers.FORMAT:
        env = meta.get("env", "training")
        where = [] if scenarios.split_name(env)[0] == "training" else [f"env={env}"]
        history = meta.get("history") or 1
        window = [f"history={history}"] if history not in (1, peers.HISTORY) else []
        return " ".join([meta["algorithm"], *where, *window,
                         *([f"steps={meta['env_steps']}"] if "env_steps" in meta else [])])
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


def policy_fn(hp: agents.HParams | peers.PeerSpec, params: dict) -> tao.WindowPolicy:
    """The deterministic policy of one seed's params, as episode loops run it (a peer's too)."""
    if isinstance(hp, peers.PeerSpec):
        return peers.policy_fn(hp, params)
    return agents.window_policy(params, False, hp)
