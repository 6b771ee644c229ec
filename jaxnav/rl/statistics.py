"""Statistics of evaluated episodes: per-seed metrics, their spread across seeds, and intervals.

    per_seed = seed_metrics(per_episode, float(params.dt), plans)   # (S, E) arrays -> (S,) per metric
    table = {m: across_seeds(per_seed[m]) for m in METRICS}         # mean, std, 95% t-interval across seeds
    row = episode_summary(reference_episodes, float(params.dt), plans)  # (E,), no seeds: Wilson intervals

NumPy and scipy on the host, on the per-episode outcomes that `jaxnav.rl.rollouts` returns; `plans`
are `jaxnav.env.level_plans.plan_levels` of the episodes' levels, from which come SPL and the goal
rates among the episodes called solvable and the others (`PLANNING_METRICS`).
"""
from __future__ import annotations

import math

import jax
import numpy as np
from scipy import stats

METRICS = ("goal_rate", "collision_rate", "timeout_rate", "velocity", "time_to_goal", "path_length", "return")
# With `level_plans.plan_levels`'s figures: SPL (over the solvable episodes, S = 0 for a failure), the goal
# rate among the solvable episodes, and among the others (the lattice is conservative: an episode
# it calls closed may still be won, through a gap it over-closes).
PLANNING_METRICS = ("spl", "goal_rate_solvable", "goal_rate_unsolvable")
RATES = ("goal_rate", "collision_rate", "timeout_rate", "goal_rate_solvable", "goal_rate_unsolvable")
Z95 = float(stats.norm.ppf(0.975))  # the normal 97.5% quantile, 1.959963984540054


def seed_metrics(per_episode: dict, dt: float, plans: dict | None = None) -> dict:
    """Aggregate per-episode arrays (S, E) to per-seed metrics (S,).

    velocity, time_to_goal and path_length are means over the seed's successful episodes (NaN
    for a seed that never reached the goal); the rates and the return are over all episodes.
    With `plans` (`jaxnav.env.level_plans.plan_levels` of the E levels), also `PLANNING_METRICS`:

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
    ci95 = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n) if n > 1 else math.nan  # Student t, n - 1 dof
    return {"mean": float(v.mean()), "std": std, "ci95": ci95,
            "p10": float(np.percentile(v, 10)), "p90": float(np.percentile(v, 90)), "n": n}


def trailing_mean(values: np.ndarray, k: int) -> np.ndarray:
    """(K, seeds) -> each row the mean of the finite values among the last `k` rows up to it
    (fewer at the start; NaN where none is finite, e.g. a curve row in which no episode ended):
    the learning curves' smoothing."""
    values = np.asarray(values, np.float64)
    finite = np.isfinite(values)
    zero = np.zeros((1, values.shape[1]))
    c = np.cumsum(np.vstack([zero, np.where(finite, values, 0.0)]), axis=0)
    n = np.cumsum(np.vstack([zero, finite]), axis=0)
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - k, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (c[idx] - c[lo]) / (n[idx] - n[lo])


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson score 95% interval of a binomial proportion k / n -> (low, high): scipy's
    (`binomtest(k, n).proportion_ci(method="wilson")`, no continuity correction), exactly 0 at
    k = 0 and exactly 1 at k = n; (nan, nan) for n = 0, where scipy has no interval."""
    if n == 0:
        return math.nan, math.nan
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return (0.0 if k == 0 else float(ci.low)), (1.0 if k == n else float(ci.high))


def welch(a, b) -> tuple[float, float]:
    """B − A from two sets of per-seed values (n_a,), (n_b,) -> (mean of b − mean of a, the
    half-width of its 95% Welch interval: scipy's `ttest_ind(b, a, equal_var=False)
    .confidence_interval()`, the t quantile at Welch's degrees of freedom); half-width 0 when both
    sets are constant, NaN where a value is."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    diff = float(b.mean() - a.mean())
    if a.var() == 0 and b.var() == 0:
        return diff, 0.0
    ci = stats.ttest_ind(b, a, equal_var=False).confidence_interval(0.95)
    return diff, float((ci.high - ci.low) / 2)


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


def proven_avoidable(survived: dict) -> dict:
    """Which episodes some controller survived: `survived` maps each controller to (E,) bool (it
    reached the goal, or the time limit without a collision) -> {"episodes": (E,) bool, the union;
    "share": {mean, low, high (Wilson 95%), n, avoidable}; "proven_by": controller -> episodes it
    survived; "proven_only_by": controller -> episodes no other controller survived}."""
    names = list(survived)
    if not names:
        raise ValueError("proven_avoidable needs at least one controller")
    stack = np.stack([np.asarray(survived[c], bool) for c in names])  # (C, E)
    union = stack.any(axis=0)
    k, n = int(union.sum()), int(union.size)
    low, high = wilson(k, n)
    others = [np.delete(stack, i, axis=0).any(axis=0) for i in range(len(names))]
    return {"episodes": union, "share": {"mean": k / n if n else math.nan, "low": low, "high": high, "n": n,
                                         "avoidable": k},
            "proven_by": {c: int(stack[i].sum()) for i, c in enumerate(names)},
            "proven_only_by": {c: int((stack[i] & ~others[i]).sum()) for i, c in enumerate(names)}}


def rates_among(per_episode: dict, among) -> dict:
    """Goal and collision rates over the episodes of `among` (E,) bool, from per-episode arrays
    (E,) or (S, E) -> {"goal_rate", "collision_rate"}: with seeds, lists of S per-seed rates; without,
    {mean, low, high, n} with Wilson 95% intervals. NaN when no episode is counted."""
    among = np.asarray(among, bool)
    k = int(among.sum())
    out = {}
    for m in ("goal", "collision"):
        hits = np.sum(np.asarray(per_episode[m], bool) & among, axis=-1)
        if np.ndim(hits):
            out[f"{m}_rate"] = (hits / k if k else np.full(hits.shape, math.nan)).tolist()
        else:
            low, high = wilson(int(hits), k)
            out[f"{m}_rate"] = {"mean": int(hits) / k if k else math.nan, "low": low, "high": high, "n": k}
    return out


def solvable_share(plans: dict) -> dict:
    """The share of the levels called solvable -> {mean, low, high (Wilson 95%), solvable, n}: a
    property of the levels, the same for every policy evaluated on them."""
    solvable = np.asarray(plans["solvable"], bool)
    k, n = int(solvable.sum()), int(solvable.size)
    low, high = wilson(k, n)
    return {"mean": k / n if n else math.nan, "low": low, "high": high, "solvable": k, "n": n}
