"""Evaluating policies on one scenario as eval.py reports it: its levels planned, every seed of each
policy on the same Monte Carlo episodes, and the map-aware reference on them too.

    loaded = {"tao_td3": policies.load_policies("results/policies/v2/tao_td3")}
    result = evaluate_scenario("dynamic-v2", loaded, seed=0, episodes=3000)
    result["results"]["tao_td3"]["summary"]["goal_rate"]   # mean, std, ci95, p10, p90, n across seeds

The pieces are `jaxnav.rl.rollouts` (the episodes), `jaxnav.rl.statistics` (metrics and
intervals), `jaxnav.env.level_plans` (what each level allows) and `jaxnav.rl.policies` (policy
files); `jaxnav.cli.evaluate` (eval.py) puts the scenarios' results into eval.json and eval.csv.
"""
from __future__ import annotations

import time

import numpy as np

from jaxnav.env import clairvoyant as clairvoyant_reference
from jaxnav.env import level_plans, planning, scenarios
from jaxnav.env import reference as map_aware  # `reference` is evaluate_scenario's switch
from jaxnav.env.levels import Level, num_levels
from jaxnav.rl import rollouts, statistics

INTERVALS = "Wilson 95% for rates, normal 95% of the mean over episodes otherwise; no seeds"  # the reference's


AVOIDABLE = ("an episode is proven avoidable when some controller flown on it survives it (reaches the goal, or "
             "the time limit without a collision): the clairvoyant reference, the map-aware reference, holding "
             "still, or any seed of any policy evaluated with it; otherwise it is not proven (it may still be)")


def evaluate_scenario(name: str, loaded: dict, *, seed: int, episodes: int | None = None, levels: Level | None = None,
                      reference: bool = True, clairvoyant: bool = False) -> dict:
    """Every policy of `loaded` ({report name: (hp, stacked params (S, ...), policy.json)}, as
    `policies.load_policies` gives them) on the episodes of scenario `name` (a versioned name,
    e.g. `dynamic-v2`) -> the scenario's parts of eval.json, with no printing:

    - planning: `solvable_share` (Wilson 95%), `shortest_path_median` (m; None if no level is
      solvable), `seconds`, `method`;
    - results: per report name, `per_seed` (metric -> S values), `summary` (metric ->
      `statistics.across_seeds`) and `seconds`, for `statistics.METRICS + PLANNING_METRICS`;
    - reference (only with `reference`): the map-aware reference's `statistics.episode_summary`
      on the same episodes, with its settings and `fallback_plans`;
    - with `clairvoyant`, on a scenario with moving obstacles only: `clairvoyant` (the clairvoyant
      reference's summary, settings and seconds), `holding_still` (a UAV that never moves) and
      `avoidable` (`ceiling`'s: the proven-avoidable share and every controller's rates among
      those episodes).

    Episode i's keys are `rollouts.episode_keys(seed, episodes)[i]`. With `levels` (E levels of
    the scenario), episode i starts from level i instead, its steps still driven by key i of
    `seed`, and `episodes` is E (None or E)."""
    env, env_params = scenarios.make(name)
    if levels is None:
        if episodes is None:
            raise ValueError("evaluate_scenario needs episodes, or levels")
        keys = rollouts.episode_keys(seed, episodes)
        # The levels evaluate() would draw from the keys: the same program, the same bits.
        levels = rollouts.episode_levels(env, env_params, keys)
    else:
        if episodes is not None and episodes != num_levels(levels):
            raise ValueError(f"{episodes} episodes asked for, but the level set holds {num_levels(levels)} levels")
        keys = rollouts.episode_keys(seed, num_levels(levels))
    dt = float(env_params.dt)
    metrics = statistics.METRICS + statistics.PLANNING_METRICS

    t0 = time.time()
    plans = level_plans.plan_levels(env_params, levels)
    share = statistics.solvable_share(plans)
    finite = plans["shortest"][plans["solvable"]]
    out = {"planning": {
        "solvable_share": share, "seconds": time.time() - t0,
        "shortest_path_median": float(np.median(finite)) if finite.size else None,
        "method": "jaxnav.env.planning.reachable and shortest_path_length on the static obstacles "
                  f"({planning.NODES}-node lattice; conservative)"}, "results": {}}
    flown = {}  # report name -> per-episode arrays (S, E), for the proven-avoidable union
    for policy, (hp, params, _) in loaded.items():
        t0 = time.time()
        per_episode = flown[policy] = rollouts.evaluate(env, env_params, hp, params, keys, levels=levels)
        per_seed = statistics.seed_metrics(per_episode, dt, plans)
        out["results"][policy] = {"per_seed": {m: per_seed[m].tolist() for m in metrics},
                                  "summary": {m: statistics.across_seeds(per_seed[m]) for m in metrics},
                                  "seconds": time.time() - t0}
    ceiling = clairvoyant and int(env_params.num_dynamic) > 0
    if reference or ceiling:
        t0 = time.time()
        ref_plans = level_plans.reference_plans(env_params, levels)
        ref = rollouts.evaluate_reference(env, env_params, keys, levels=levels, plans=ref_plans)
    if reference:
        out["reference"] = {
            "name": map_aware.NAME, "summary": statistics.episode_summary(ref, dt, plans), "seconds": time.time() - t0,
            "blind_to_dynamic_obstacles": int(env_params.num_dynamic) > 0, "margin": map_aware.MARGIN,
            "fallback_plans": int(np.sum(ref["margin"] < map_aware.MARGIN)), "intervals": INTERVALS}
    if ceiling:
        out.update(_ceiling(env, env_params, keys, levels, ref_plans, plans, flown, ref))
    return out


def _ceiling(env, env_params, keys, levels, ref_plans, plans, flown: dict, ref: dict) -> dict:
    """The clairvoyant reference and holding still on the episodes, and what all controllers prove
    avoidable (`AVOIDABLE`) -> {clairvoyant, holding_still, avoidable}. `flown`: each policy's
    per-episode arrays (S, E); `ref`: the map-aware reference's (E,)."""
    dt = float(env_params.dt)
    t0 = time.time()
    clair = rollouts.evaluate_clairvoyant(env, env_params, keys, levels=levels, plans=ref_plans)
    clair_seconds, t0 = time.time() - t0, time.time()
    still = rollouts.evaluate_holding_still(env, env_params, keys, levels=levels)
    still_seconds = time.time() - t0
    survived = {"clairvoyant": ~clair["collision"], "reference": ~ref["collision"],
                "holding_still": ~still["collision"],
                **{policy: np.any(~per["collision"], axis=0) for policy, per in flown.items()}}
    avoidable = statistics.proven_avoidable(survived)
    among = {"clairvoyant": statistics.rates_among(clair, avoidable["episodes"]),
             "reference": statistics.rates_among(ref, avoidable["episodes"])}
    for policy, per in flown.items():
        per_seed = statistics.rates_among(per, avoidable["episodes"])
        among[policy] = {"per_seed": per_seed, "summary": {m: statistics.across_seeds(v) for m, v in per_seed.items()}}
    settings = {s: getattr(clairvoyant_reference, s) for s in ("HORIZON", "SAMPLES", "BLOCKS", "TURNS", "SAFETY",
                                                                "RISK", "RISK_RANGE", "PERTURB")}
    return {
        "clairvoyant": {"name": clairvoyant_reference.NAME, "summary": statistics.episode_summary(clair, dt, plans),
                        "seconds": clair_seconds, "settings": settings, "intervals": INTERVALS},
        "holding_still": {"summary": statistics.episode_summary(still, dt, plans), "seconds": still_seconds,
                          "intervals": INTERVALS},
        "avoidable": {"share": avoidable["share"], "proven_by": avoidable["proven_by"],
                      "proven_only_by": avoidable["proven_only_by"], "method": AVOIDABLE, "among": among},
    }
