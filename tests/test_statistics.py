"""`jaxnav.rl.statistics`: the t-interval across seeds, SPL and the goal rates among the solvable
episodes by hand, Wilson intervals, and the Wilson figures of the committed eval.json files."""
import glob
import json
import math
import os

import jax
import numpy as np
import pytest

from jaxnav.rl import statistics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_across_seeds_interval():
    s = statistics.across_seeds(np.array([0.8, 0.9, 1.0, np.nan]))
    assert s["n"] == 3 and abs(s["mean"] - 0.9) < 1e-12
    np.testing.assert_allclose(s["ci95"], 4.303 * 0.1 / math.sqrt(3), rtol=1e-4)
    # Textbook 97.5% t quantiles at 9 (ten seeds), 12 and 40 degrees of freedom, between and past
    # the rows such tables usually stop at.
    for n, t in ((10, 2.262), (13, 2.179), (41, 2.021)):
        v = np.arange(n, dtype=float)
        np.testing.assert_allclose(statistics.across_seeds(v)["ci95"], t * v.std(ddof=1) / math.sqrt(n), rtol=3e-4)
    assert math.isnan(statistics.across_seeds(np.array([0.5]))["ci95"])


PLANS = {"solvable": np.array([True, True, False, True]), "shortest": np.array([4.0, 5.0, np.inf, 2.0])}


def synthetic(goal, path):
    goal = np.asarray(goal, bool)
    collision = np.zeros_like(goal)
    return {"goal": goal, "collision": collision, "timeout": ~goal, "length": np.full(goal.shape, 10),
            "path_length": np.asarray(path, float), "return": np.zeros(goal.shape)}


def test_spl_and_the_solvable_only_goal_rate_by_hand():
    # Two seeds on four episodes; episode 2 is not solvable (ℓ̂ = inf), so it counts for neither.
    per_ep = synthetic([[1, 0, 1, 1], [0, 1, 0, 0]], [[5.0, 3.0, 6.0, 1.5], [2.0, 10.0, 1.0, 1.0]])
    m = statistics.seed_metrics(per_ep, 0.3, PLANS)
    # seed 0: 4/max(5, 4) + 0 + 2/max(1.5, 2) over 3 solvable episodes; seed 1: 5/max(10, 5) over 3
    np.testing.assert_allclose(m["spl"], [(0.8 + 0.0 + 1.0) / 3, 0.5 / 3])
    np.testing.assert_allclose(m["goal_rate_solvable"], [2 / 3, 1 / 3])
    np.testing.assert_allclose(m["goal_rate_unsolvable"], [1.0, 0.0])
    np.testing.assert_allclose(m["goal_rate"], [0.75, 0.25])  # the old metrics do not move
    assert set(statistics.seed_metrics(per_ep, 0.3)) == set(statistics.METRICS)  # without plans: as before
    closed = {"solvable": np.zeros(4, bool), "shortest": np.full(4, np.inf)}
    assert np.isnan(statistics.seed_metrics(per_ep, 0.3, closed)["spl"]).all()
    share = statistics.solvable_share(PLANS)
    assert share["mean"] == 0.75 and share["solvable"] == 3 and share["n"] == 4


def test_wilson_intervals_and_the_single_run_summary():
    np.testing.assert_allclose(statistics.wilson(16, 20), (0.5840, 0.9193), atol=1e-4)  # textbook values
    np.testing.assert_allclose(statistics.wilson(0, 20), (0.0, 3.8415 / 23.8415), atol=1e-4)
    assert statistics.wilson(20, 20)[1] == 1.0 and all(math.isnan(x) for x in statistics.wilson(0, 0))
    one = jax.tree.map(lambda x: x[0], synthetic([[1, 0, 1, 1]], [[5.0, 3.0, 6.0, 1.5]]))
    s = statistics.episode_summary(one, 0.3, PLANS)
    assert s["goal_rate"]["n"] == 4 and s["goal_rate_solvable"]["n"] == 3 and s["spl"]["n"] == 3
    np.testing.assert_allclose([s["goal_rate_solvable"]["low"], s["goal_rate_solvable"]["high"]],
                               statistics.wilson(2, 3))
    np.testing.assert_allclose(s["spl"]["mean"], 0.6)
    half = statistics.Z95 * np.std([0.8, 0.0, 1.0], ddof=1) / math.sqrt(3)
    np.testing.assert_allclose([s["spl"]["low"], s["spl"]["high"]], [0.6 - half, 0.6 + half])


@pytest.mark.skipif(not os.path.isdir(os.path.join(ROOT, "results")),
                    reason="needs the committed results/ (a git clone, not the sdist)")
def test_wilson_reproduces_every_committed_reference_interval():
    # The committed reference rows were written by the closed-form interval before scipy computed
    # it; each rate's low and high must come back from its mean and n alone (k = mean * n).
    checked = 0
    for path in sorted(glob.glob(os.path.join(ROOT, "results", "eval", "**", "eval.json"), recursive=True)):
        with open(path) as f:
            report = json.load(f)
        for scenario, ref in report.get("reference", {}).items():
            for m in statistics.RATES:
                s = ref["summary"][m]
                if s["n"] == 0:  # no such episodes (no closed level on v2): null in the file, nan here
                    assert s["mean"] is None and all(math.isnan(x) for x in statistics.wilson(0, 0))
                    continue
                low, high = statistics.wilson(round(s["mean"] * s["n"]), s["n"])
                where = f"{os.path.relpath(path, ROOT)} {scenario} {m}"
                assert abs(low - s["low"]) <= 1e-9 and abs(high - s["high"]) <= 1e-9, (where, low, high, s)
                checked += 1
    assert checked >= 60  # 3 files with a reference section, 5 scenarios each, up to 5 rates


@pytest.mark.skipif(not os.path.isdir(os.path.join(ROOT, "results")),
                    reason="needs the committed results/ (a git clone, not the sdist)")
def test_welch_is_scipys_and_reproduces_the_closed_form_on_the_committed_runs():
    def closed_form(a, b):  # how scripts/compare_runs.py computed it before scipy did
        va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
        dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
        from scipy import stats

        return float(b.mean() - a.mean()), float(stats.t.ppf(0.975, dof) * math.sqrt(va + vb))

    path = os.path.join(ROOT, "results", "eval", "v2", "eval.json")
    with open(path) as f:
        results = json.load(f)["results"]
    checked = 0
    for scenario, algos in results.items():
        for other in ("td3", "sac"):
            for m in ("goal_rate", "collision_rate", "spl"):
                a, b = (np.asarray(algos[x]["per_seed"][m], np.float64) for x in ("tao_td3", other))
                got, want = statistics.welch(a, b), closed_form(a, b)
                assert abs(got[0] - want[0]) <= 1e-12 and abs(got[1] - want[1]) <= 1e-9, (scenario, other, m, got, want)
                checked += 1
    assert checked == 5 * 2 * 3
    assert statistics.welch([0.5, 0.5], [0.7, 0.7]) == (pytest.approx(0.2), 0.0)  # constant: no spread


def test_proven_avoidable_is_the_union_of_survivals_and_rates_among_count_only_those_episodes():
    survived = {"clairvoyant": np.array([1, 1, 0, 0, 0, 1], bool), "still": np.array([0, 1, 1, 0, 0, 0], bool),
                "td3": np.array([0, 0, 0, 0, 0, 1], bool)}
    got = statistics.proven_avoidable(survived)
    np.testing.assert_array_equal(got["episodes"], [1, 1, 1, 0, 0, 1])
    assert got["share"]["avoidable"] == 4 and got["share"]["n"] == 6 and got["share"]["mean"] == 4 / 6
    assert (got["share"]["low"], got["share"]["high"]) == statistics.wilson(4, 6)
    assert got["proven_by"] == {"clairvoyant": 3, "still": 2, "td3": 1}
    assert got["proven_only_by"] == {"clairvoyant": 1, "still": 1, "td3": 0}  # td3's one is the clairvoyant's too
    # Per seed (S, E): goal and collision among the 4 avoidable episodes only.
    per = {"goal": np.array([[1, 0, 0, 1, 0, 1], [0, 0, 0, 0, 0, 0]], bool),
           "collision": np.array([[0, 1, 1, 0, 1, 0], [1, 1, 1, 1, 1, 1]], bool)}
    rates = statistics.rates_among(per, got["episodes"])
    assert rates == {"goal_rate": [0.5, 0.0], "collision_rate": [0.5, 1.0]}
    one = statistics.rates_among({k: v[0] for k, v in per.items()}, got["episodes"])  # no seeds: Wilson
    assert one["goal_rate"]["mean"] == 0.5 and one["goal_rate"]["n"] == 4
    assert (one["goal_rate"]["low"], one["goal_rate"]["high"]) == statistics.wilson(2, 4)
    assert np.isnan(statistics.rates_among(per, np.zeros(6, bool))["goal_rate"][0])
    with pytest.raises(ValueError, match="at least one controller"):
        statistics.proven_avoidable({})


def test_trailing_mean_equals_a_plain_loop():
    from jaxnav.rl.statistics import trailing_mean
    v = np.random.default_rng(0).random((9, 3))
    for k in (1, 2, 4, 20):
        want = np.stack([v[max(0, i + 1 - k):i + 1].mean(0) for i in range(len(v))])
        np.testing.assert_allclose(trailing_mean(v, k), want, rtol=1e-12)
    # a row in which no episode ended (NaN) leaves a gap, not the rest of the curve
    v[3, 0] = np.nan
    got = trailing_mean(v, 2)
    assert got[3, 0] == pytest.approx(v[2, 0]) and got[4, 0] == pytest.approx(v[4, 0])
    assert np.isfinite(got[5:, 0]).all() and np.isnan(trailing_mean(v[3:4], 1)[0, 0])
