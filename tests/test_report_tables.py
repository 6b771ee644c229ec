"""scripts/report_tables.py: the report's numbers come from the committed files, and the bold
'best' mark appears only where the intervals really separate."""
import csv
import json
import os

import in_process
import numpy as np
import pytest

from jaxnav.rl.statistics import METRICS, across_seeds


def _run(*args):
    return in_process.run("scripts/report_tables.py", *args).stdout


def _row(text, heading, scenario):
    block = text.split(f"**{heading}**")[1]
    return next(line for line in block.splitlines() if line.startswith(f"| {scenario} |"))


def test_monte_carlo_best_only_where_intervals_separate(tmp_path):
    seeds = np.arange(10) / 1000
    goal = {"tao_td3": {"a": 0.95 + seeds, "b": 0.90 + seeds}, "td3": {"a": 0.85 + seeds, "b": 0.90 + seeds[::-1]}}
    results = {}
    for env in ("a", "b"):
        results[env] = {}
        for algo in goal:
            summary = {m: across_seeds(0.5 + seeds) for m in METRICS}
            summary["goal_rate"] = across_seeds(goal[algo][env])
            results[env][algo] = {"summary": summary}
    report = {"episodes": 30, "seed": 0, "results": results,
              "latency_ms": {"tao_td3": {"batch1": 0.125, "batch1024_per_action": 0.002}}}
    path = tmp_path / "eval.json"
    path.write_text(json.dumps(report))
    text = _run("--eval", str(path))
    assert _row(text, "goal_rate", "a") == f"| a | **{np.mean(goal['tao_td3']['a']):.3f} ± " \
        f"{across_seeds(goal['tao_td3']['a'])['ci95']:.3f}** | {np.mean(goal['td3']['a']):.3f} ± " \
        f"{across_seeds(goal['td3']['a'])['ci95']:.3f} |"
    assert "**" not in _row(text, "goal_rate", "b")  # equal means: no winner
    assert "**" not in _row(text, "collision_rate", "a")  # identical values: no winner
    assert "| tao_td3 | 0.125 | 2.00 |" in text


def test_end_of_training_averages_the_last_evaluations(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"algorithm": "td3"}))
    with open(run / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["episode", "seed", "goal_rate", "collision_rate", "timeout_rate"])
        w.writeheader()
        for episode in (100, 200, 300):
            for seed in range(3):
                g = 0.0 if episode == 100 else 0.5 + 0.1 * seed + episode / 10000
                w.writerow({"episode": episode, "seed": seed, "goal_rate": g, "collision_rate": 1 - g,
                            "timeout_rate": 0.0})
    text = _run("--runs", str(run), "--last", "2")
    per_seed = np.array([0.5 + 0.1 * s + 0.025 for s in range(3)])
    expected = across_seeds(per_seed)
    line = next(line for line in text.splitlines() if line.startswith("| td3 |"))
    assert line.startswith(f"| td3 | 200–300 | {expected['mean']:.3f} ± {expected['ci95']:.3f} |")

    first = np.mean([0.0] * 3 + [0.5 + 0.1 * s + 0.02 for s in range(3)])
    last = np.mean([0.5 + 0.1 * s + 0.03 for s in range(3)])
    text = _run("--runs", str(run), "--block", "200")
    assert f"| 1–200 | {first:.3f} / {1 - first:.3f} |" in text
    assert f"| 201–400 | {last:.3f} / {1 - last:.3f} (to 300) |" in text


def test_trend_is_the_per_seed_slope_over_the_last_episodes(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"algorithm": "td3"}))
    slopes = np.array([0.02, 0.04, 0.09])  # per 1,000 episodes; flat before episode 1,000
    with open(run / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["episode", "seed", "goal_rate", "collision_rate", "timeout_rate"])
        w.writeheader()
        for episode in range(100, 3001, 100):
            for seed, k in enumerate(slopes):
                g = 0.3 + k * max(episode - 1000, 0) / 1000 + (0.01 if episode % 200 else -0.01)
                c = 0.1 + 0.005 * episode / 1000  # the same slope for every seed, exactly
                w.writerow({"episode": episode, "seed": seed, "goal_rate": g, "collision_rate": c,
                            "timeout_rate": 1 - g - c})
    text = _run("--runs", str(run), "--trend", "2000")
    row = next(line for line in text.split("Still learning?")[1].splitlines() if line.startswith("| td3 |"))
    # the line through the seed means: slope mean(slopes), residuals the alternating ±0.01
    x = np.arange(1100, 3001, 100) / 1000
    y = 0.3 + slopes.mean() * (x - 1) + np.where(np.arange(1100, 3001, 100) % 200, 0.01, -0.01)
    design = np.stack([x, np.ones_like(x)], 1)
    (b, a), res = np.linalg.lstsq(design, y, rcond=None)[:2]
    assert abs(b - slopes.mean()) < 0.002
    from scipy import stats
    half = stats.t.ppf(0.975, len(x) - 2) * np.sqrt(res[0] / (len(x) - 2) / np.sum((x - x.mean()) ** 2))
    assert 0.001 < half < 0.05
    assert row == f"| td3 | 1100–3000 | {b:.3f} ± {half:.3f} | 0.005 ± 0.000 |", row


def test_wall_clock_per_uninterrupted_stretch(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"algorithm": "sac"}))
    (run / "metrics.csv").write_text("episode,seed,goal_rate,collision_rate,timeout_rate\n100,0,1,0,0\n")
    (run / "stdout.log").write_text(
        "sac: 10 seeds x 10000 episodes on training -> r\n"
        "episode    100/10000    0.50 ep/s  ETA   330.0 min  eval goal 0.1\n"
        "episode    200/10000    1.00 ep/s  ETA   163.3 min  eval goal 0.2\n"
        "sac: 10 seeds x 10000 episodes on training -> r, seeds sharded over 2 devices (resuming at episode 200)\n"
        "episode    300/10000    2.00 ep/s  ETA    80.8 min  eval goal 0.3\n")
    text = _run("--runs", str(run))
    assert "| run | 0–200 | 3.3 | 1 |" in text  # 200 episodes at 1 ep/s
    assert "| run | 200–300 | 0.8 | 2 |" in text
    assert "| run | **total** | **4.2** | |" in text
    assert "| sac | fewer than 3 | – | – |" in text  # one evaluation: no slope


def test_runs_of_one_algorithm_are_told_apart_by_their_folders(tmp_path):
    for world in ("v1", "v2"):  # the same algorithm and folder name in two worlds
        run = tmp_path / world / "sac"
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"algorithm": "sac"}))
        (run / "metrics.csv").write_text("episode,seed,goal_rate,collision_rate,timeout_rate\n100,0,1,0,0\n")
        (run / "stdout.log").write_text("sac: 1 seeds x 100 episodes on training -> r\n"
                                        "episode    100/100    1.00 ep/s  ETA     0.0 min  eval goal 1.0\n")
    text = _run("--runs", str(tmp_path / "v1" / "sac"), str(tmp_path / "v2" / "sac"))
    assert "| episodes | v1/sac goal / collision | v2/sac goal / collision |" in text
    assert "| v1/sac | **total** | **1.7** | |" in text and "| v2/sac | 0–100 | 1.7 | 1 |" in text
    assert not any(line.startswith("| sac |") for line in text.splitlines())


def test_the_paper_figure_only_beside_the_papers_algorithm(tmp_path):
    # A backbone or precision is ours to choose; a window of one is a variant the paper never ran.
    for name, hp in (("tao_td3", {}), ("tao_td3_separate", {"backbone": "separate"}), ("tao_td3_h1", {"history": 1})):
        run = tmp_path / name
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"algorithm": "tao_td3", "hp": hp}))
        (run / "metrics.csv").write_text("episode,seed,goal_rate,collision_rate,timeout_rate\n100,0,1,0,0\n")
    text = _run("--runs", *(str(tmp_path / n) for n in ("tao_td3", "tao_td3_separate", "tao_td3_h1")))
    end = {line.split(" | ")[0][2:]: line.split(" | ")[-1] for line in text.split("\n\n")[1].splitlines()[2:]}
    assert end == {"tao_td3": "≈ 0.92 / ≈ 0.04 |", "tao_td3_separate": "≈ 0.92 / ≈ 0.04 |", "tao_td3_h1": "– |"}


def test_several_eval_files_side_by_side(tmp_path):
    seeds = np.arange(10) / 1000

    def write(folder, algos, goal, episodes=30):
        summary = {m: across_seeds(0.5 + seeds) for m in METRICS}
        summary["goal_rate"] = across_seeds(goal + seeds)
        report = {"episodes": episodes, "seed": 0,
                  "results": {"a": {algo: {"summary": summary} for algo in algos}},
                  "latency_ms": {algo: {"batch1": 0.125, "batch1024_per_action": 0.002} for algo in algos}}
        (tmp_path / folder).mkdir()
        path = tmp_path / folder / "eval.json"
        path.write_text(json.dumps(report))
        return str(path)

    main = write("eval", ["tao_td3", "td3"], 0.80)
    separate = write("separate", ["tao_td3"], 0.90)
    text = _run("--eval", main, separate)
    header = next(line for line in text.split("**goal_rate**")[1].splitlines() if line.startswith("| scenario"))
    assert header == "| scenario | tao_td3 | td3 | tao_td3 [separate] |"
    # the second file's tao_td3 is its own column, and wins where its interval clears the others
    assert _row(text, "goal_rate", "a").endswith(
        f"| **{np.mean(0.90 + seeds):.3f} ± {across_seeds(0.90 + seeds)['ci95']:.3f}** |")
    assert "| tao_td3 [separate] | 0.125 | 2.00 |" in text

    # names with settings (eval.py's `tao_td3 history=1`) are columns too, after their algorithm's
    variants = write("variants", ["td3_stacked", "tao_td3 history=1", "td3"], 0.7)
    header = next(line for line in _run("--eval", variants).split("**goal_rate**")[1].splitlines()
                  if line.startswith("| scenario"))
    assert header == "| scenario | tao_td3 history=1 | td3 | td3_stacked |"
    plot = tmp_path / "variants.png"
    in_process.run("scripts/plot_eval.py", variants, "--out", plot)
    assert plot.stat().st_size > 10_000

    other = write("other", ["sac"], 0.5, episodes=60)
    out = in_process.run("scripts/report_tables.py", "--eval", main, other, check=False)
    assert out.returncode != 0 and "60 episodes" in out.stderr


def test_a_report_from_before_world_versions_lines_up_with_a_versioned_one(tmp_path):
    def write(folder, algo, names):
        summary = {m: across_seeds(0.5 + np.arange(3) / 100) for m in METRICS}
        (tmp_path / folder).mkdir()
        path = tmp_path / folder / "eval.json"
        path.write_text(json.dumps({"episodes": 30, "seed": 0,
                                    "results": {n: {algo: {"summary": summary}} for n in names}}))
        return str(path)

    old = write("old", "tao_td3", ["static1", "training"])  # bare names: v0, written before versions
    new = write("new", "td3", ["static1-v0", "training-v0"])
    text = _run("--eval", old, new)
    for name in ["static1-v0", "training-v0"]:
        assert "–" not in _row(text, "goal_rate", name)  # both columns filled on the same rows
    assert "| static1 |" not in text
    assert "| static1 |" in _run("--eval", old)  # alone, a report keeps its own names


def _compare(*args, check=True):
    return in_process.run("scripts/compare_runs.py", *args, check=check)


def _welch_reference(a, b):
    """B − A and the half-width of scipy's Welch 95% interval (an independent computation)."""
    from scipy import stats
    ci = stats.ttest_ind(b, a, equal_var=False).confidence_interval(0.95)
    return (ci.high + ci.low) / 2, (ci.high - ci.low) / 2


@pytest.mark.slow
def test_compare_runs_gives_welch_intervals_for_runs_and_for_monte_carlo_files(tmp_path):
    rng = np.random.default_rng(0)
    rates = {name: {m: rng.uniform(0.0, 0.3 if m != "goal_rate" else 1.0, (10, 4)) for m in
                    ("goal_rate", "collision_rate", "timeout_rate")} for name in ("a", "b")}
    for name in ("a", "b"):  # two runs: 10 seeds, evaluations at episodes 100..400
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(json.dumps({"algorithm": "td3", "hp": {}}))
        with open(tmp_path / name / "metrics.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["episode", "seed", *rates[name]])
            w.writeheader()
            for e in range(4):
                for s in range(10):
                    w.writerow({"episode": 100 * (e + 1), "seed": s, **{m: v[s, e] for m, v in rates[name].items()}})
    text = _compare(str(tmp_path / "a"), str(tmp_path / "b"), "--upto", "300", "--last", "2").stdout
    assert "episodes 200..300" in text
    for m in rates["a"]:  # per seed, the mean of the evaluations at 200 and 300
        d, h = _welch_reference(rates["a"][m][:, 1:3].mean(1), rates["b"][m][:, 1:3].mean(1))
        assert next(line for line in text.splitlines() if line.startswith(f"| {m} |")).endswith(
            f"| {d:+.3f} ± {h:.3f} |")
    # Blocks: every pair of evaluations, as far as both runs got (c stopped after episode 200).
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "config.json").write_text((tmp_path / "b" / "config.json").read_text())
    (tmp_path / "c" / "metrics.csv").write_text(
        "".join((tmp_path / "b" / "metrics.csv").read_text().splitlines(True)[:21]))
    for other, spans in (("b", [(100, 200), (300, 400)]), ("c", [(100, 200)])):
        text = _compare(str(tmp_path / "a"), str(tmp_path / other), "--upto", "1000", "--last", "2", "--blocks").stdout
        assert f"up to episode {spans[-1][1]}" in text
        rows = [line for line in text.splitlines() if line.startswith("| 1") or line.startswith("| 3")]
        assert len(rows) == 3 * len(spans)
        for i, (first, last) in enumerate(spans):
            for m in rates["a"]:
                d, h = _welch_reference(rates["a"][m][:, 2 * i:2 * i + 2].mean(1),
                                        rates["b"][m][:, 2 * i:2 * i + 2].mean(1))
                assert next(line for line in rows if line.startswith(f"| {first}..{last} | {m} |")).endswith(
                    f"| {d:+.3f} ± {h:.3f} |")

    def write(name, results, episodes=3000):  # eval.json as eval.py writes it (the parts read)
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"episodes": episodes, "seed": 0, "results": {
            env: {algo: {"per_seed": {m: list(v) for m, v in per_seed.items()}} for algo, per_seed in per_algo.items()}
            for env, per_algo in results.items()}}))
        return str(path)

    per_seed = {k: {m: v[:, i] for m, v in rates[k].items()} for k, i in (("a", 0), ("b", 1))}
    # A report from before world versions (bare names, several algorithms) against a versioned one.
    old = write("old", {"training": {"tao_td3": per_seed["a"], "sac": per_seed["b"]},
                        "static1": {"sac": per_seed["b"]}})
    new = write("new", {"training-v0": {"sac": per_seed["b"]}, "training-v1": {"sac": per_seed["a"]}})
    text = _compare(f"{old}:tao_td3", new).stdout
    assert "training-v1" not in text and "static1" not in text  # only the scenarios both hold
    for m in per_seed["a"]:
        d, h = _welch_reference(per_seed["a"][m], per_seed["b"][m])
        assert next(line for line in text.splitlines() if line.startswith(f"| training-v0 | {m} |")).endswith(
            f"| {d:+.3f} ± {h:.3f} |")
    same = [line for line in _compare(f"{old}:sac", new).stdout.splitlines() if line.startswith("| training-v0 |")]
    assert len(same) == 3 and all("| +0.000 ± " in line for line in same)  # the same per-seed rates
    # One against several: a B − A column each, the same figures as the pairs
    text = _compare(f"{old}:tao_td3", new, f"{old}:sac").stdout
    assert "| sac [new] − A (Welch 95%) | sac [old] − A (Welch 95%) |" in text
    for m in per_seed["a"]:
        d, h = _welch_reference(per_seed["a"][m], per_seed["b"][m])
        line = next(line for line in text.splitlines() if line.startswith(f"| training-v0 | {m} |"))
        assert line.endswith(f"| {d:+.3f} ± {h:.3f} | {d:+.3f} ± {h:.3f} |"), line

    for args, message in [((old, new), "holds sac, tao_td3: name one as"),
                          ((f"{old}:td3", new), "has no 'td3'"),
                          ((f"{old}:sac", write("longer", {"training-v0": {"sac": per_seed["b"]}}, episodes=1000)),
                           "episodes 3000 against 1000"),
                          ((f"{old}:sac", str(tmp_path / "a")), "not one of each"),
                          ((f"{old}:sac", new, "--upto", "300"), "--upto is for run folders"),
                          ((str(tmp_path / "a"), str(tmp_path / "b")), "--upto is required"),
                          ((str(tmp_path / "a"), str(tmp_path / "b"), str(tmp_path / "c"), "--upto", "200"),
                           "two at a time")]:
        out = _compare(*args, check=False)
        assert out.returncode != 0 and message in out.stderr, (args, out.stderr)


def _planned_report(tmp_path, folder="planned"):
    """An eval.json as eval.py writes it since levels are planned (the parts the scripts read)."""
    seeds = np.arange(10) / 1000
    from jaxnav.rl.statistics import PLANNING_METRICS
    results, reference, planning = {}, {}, {}
    for env, dynamic in (("static1-v1", False), ("dynamic-v1", True)):
        summary = {m: across_seeds(0.5 + seeds) for m in METRICS + PLANNING_METRICS}
        results[env] = {"td3": {"summary": summary,
                                "per_seed": {m: list(0.5 + seeds) for m in METRICS + PLANNING_METRICS}}}
        reference[env] = {"name": "reference (map-aware, not learned)", "blind_to_dynamic_obstacles": dynamic,
                          "summary": {m: {"mean": 0.9, "low": 0.85, "high": 0.94, "n": 100}
                                      for m in METRICS + PLANNING_METRICS}}
        planning[env] = {"solvable_share": {"mean": 0.75, "low": 0.66, "high": 0.82, "solvable": 75, "n": 100},
                         "seconds": 12.0, "shortest_path_median": 6.25}
    (tmp_path / folder).mkdir()
    path = tmp_path / folder / "eval.json"
    path.write_text(json.dumps({"episodes": 100, "seed": 0, "results": results, "reference": reference,
                                "planning": planning}))
    return str(path)


def test_spl_the_solvable_share_and_the_reference_column(tmp_path):
    text = _run("--eval", _planned_report(tmp_path))
    assert "not a learned policy" in text and "blind to the moving obstacles" in text and "conservative" in text
    header = next(line for line in text.split("**spl**")[1].splitlines() if line.startswith("| scenario"))
    assert header == "| scenario | td3 | reference (map-aware, not learned) |"
    assert _row(text, "goal_rate_solvable", "static1-v1").endswith("| 0.900 [0.850, 0.940] |")  # Wilson, as written
    assert _row(text, "goal_rate_solvable", "dynamic-v1").endswith("| 0.900 [0.850, 0.940] † |")  # blind there
    assert _row(text, "spl", "static1-v1").endswith("| 0.900 ± 0.040 |")  # a mean: its normal half-width
    assert "**" not in _row(text, "goal_rate", "static1-v1")  # the reference is never marked best
    assert "| static1-v1 | 0.750 [0.660, 0.820] | 100 | 6.25 | 12 |" in text


def test_an_old_report_beside_a_planned_one_and_compare_runs_on_spl(tmp_path):
    seeds = np.arange(10) / 1000
    old = tmp_path / "old"
    old.mkdir()
    (old / "eval.json").write_text(json.dumps({"episodes": 100, "seed": 0, "results": {"static1-v1": {"sac": {
        "summary": {m: across_seeds(0.5 + seeds) for m in METRICS},
        "per_seed": {m: list(0.5 + seeds) for m in METRICS}}}}}))
    planned = _planned_report(tmp_path)
    text = _run("--eval", str(old / "eval.json"), planned)
    header = next(line for line in text.split("**spl**")[1].splitlines() if line.startswith("| scenario"))
    assert header == "| scenario | td3 | reference (map-aware, not learned) |"  # sac has no SPL: not a column
    assert "| scenario | sac | td3 | reference (map-aware, not learned) |" in text.split("**goal_rate**")[1]
    assert "**spl**" not in _run("--eval", str(old / "eval.json"))  # an old file alone: the old tables
    rows = _compare(f"{planned}:td3", planned).stdout.splitlines()
    assert any(r.startswith("| static1-v1 | spl |") for r in rows)
    assert any(r.startswith("| static1-v1 | goal_rate_solvable |") for r in rows)
    rows = _compare(f"{planned}:td3", str(old / "eval.json")).stdout.splitlines()
    assert not any("| spl |" in r for r in rows) and any("| goal_rate |" in r for r in rows)


def test_plot_eval_draws_old_and_planned_reports(tmp_path):
    out = tmp_path / "planned.png"
    in_process.run("scripts/plot_eval.py", _planned_report(tmp_path), "--out", out)
    assert out.stat().st_size > 10_000
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"episodes": 30, "seed": 0, "results": {"a": {"td3": {"summary": {
        m: across_seeds(0.5 + np.arange(3) / 100) for m in METRICS}}}}}))
    in_process.run("scripts/plot_eval.py", old, "--out", tmp_path / "old.png")


def test_memory_ablation_reprints_a_file_with_the_paired_change(tmp_path):
    # Seeds that differ a lot from one another but move together under the cut: the paired
    # interval sees only the per-seed change, the two rows' intervals see the spread of seeds.
    full = {"goal_rate": [0.5, 0.7, 0.9], "collision_rate": [0.3, 0.2, 0.1], "timeout_rate": [0.2, 0.1, 0.0],
            "velocity": [0.40, 0.41, float("nan")]}
    cut = {"goal_rate": [0.45, 0.66, 0.84], "collision_rate": [0.32, 0.23, 0.12], "timeout_rate": [0.23, 0.11, 0.04],
           "velocity": [0.39, 0.40, 0.42]}
    path = tmp_path / "ablation.json"
    path.write_text(json.dumps({"policies": "P", "episodes": 30, "seed": 0, "results": {"dynamic-v2": {
        "20": full, "1": cut, "paired": {"goal_only_with_full": 0.1, "goal_only_with_least": 0.02}}}}))
    out = in_process.run("scripts/memory_ablation.py", "--from", path).stdout
    lines = out.splitlines()
    change = {m: across_seeds(np.subtract(cut[m], full[m])) for m in full}
    assert f"| dynamic-v2 | 20 | {np.mean(full['goal_rate']):.3f} ± {across_seeds(full['goal_rate'])['ci95']:.3f} |" \
        in "\n".join(lines)
    paired = next(line for line in lines if "1 − 20, paired" in line)
    assert paired == "| dynamic-v2 | 1 − 20, paired | " + " | ".join(
        f"{change[m]['mean']:+.3f} ± {change[m]['ci95']:.3f}" for m in full) + " |"
    assert change["goal_rate"]["ci95"] < across_seeds(full["goal_rate"])["ci95"] / 5  # why the pairing matters
    assert change["velocity"]["n"] == 2  # a seed with no success has no velocity to compare
    assert "| dynamic-v2 | won only with 20 / only with 1 | 0.100 / 0.020 of episodes | | | |" in lines


def test_wall_minutes_follow_the_progress_lines_across_a_resume(tmp_path):
    log = tmp_path / "stdout.log"
    log.write_text("td3: 2 seeds x 400 episodes on training-v2 (world v2) -> RUNS/x (--resume: no checkpoint yet, "
                   "starting at episode 0)\n"
                   "episode    100/400    1.00 ep/s  ETA   5.0 min  eval goal 0.1\n"
                   "episode    200/400    2.00 ep/s  ETA   1.7 min  eval goal 0.2\n"
                   "episode    300/400    2.00 ep/s  ETA   0.8 min  eval goal 0.2\n"  # lost at the stop
                   "td3: 2 seeds x 400 episodes on training-v2 (world v2) -> RUNS/x (resuming at episode 200)\n"
                   "episode    300/400    0.50 ep/s  ETA   3.3 min  eval goal 0.3\n"
                   "episode    400/400    1.00 ep/s  ETA   0.0 min  eval goal 0.4\n")
    minutes = in_process.load("scripts/plot_convergence.py").wall_minutes(str(log))
    # 100 s, then 100 s (200 episodes at 2/s), then from 200 s: 200 s and 200 s
    assert minutes == pytest.approx({100: 100 / 60, 200: 100 / 60, 300: 300 / 60, 400: 300 / 60})


@pytest.mark.skipif(not os.path.isdir(os.path.join(os.path.dirname(os.path.dirname(__file__)), "results", "runs")),
                    reason="needs the committed runs")
def test_convergence_figure_and_cost_table_from_the_committed_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    table = tmp_path / "cost.md"
    in_process.run("scripts/plot_convergence.py", "--ours", "results/runs/v2/tao_td3", "--peers",
                   "results/runs/v2_peers/ppo-training-v2", "--evals", "results/eval/v2", "results/eval/v2_ppo",
                   "--out", tmp_path / "c.png", "--table", table)
    assert (tmp_path / "c.png").stat().st_size > 10_000
    rows = {line.split(" | ")[0][2:]: line for line in table.read_text().splitlines() if line.startswith("| ")}
    assert "| 174 min |" in rows["tao_td3"]  # REPORT's provenance: 152.5 + 21.2 min
    assert "0.841 ± 0.039" in rows["tao_td3"] and "at 5.2M" in rows["ppo"] and "at 21.0M" in rows["ppo"]
    assert in_process.run("scripts/plot_convergence.py", "--out", tmp_path / "x.png", check=False).returncode == 2
    # Each peer gets its Monte Carlo markers on a dynamic-v2 figure, wherever it trained (one trained
    # on dynamic-v2 has its policies named `ppo env=dynamic-v2 steps=N` in eval.json).
    in_process.run("scripts/plot_convergence.py", "--peers", "results/runs/v2_peers/ppo-training-v2",
                   "results/runs/v2_peers/ppo-dynamic-v2", "--evals", "results/eval/v2_ppo",
                   "results/eval/v2_ppo_dynamic", "--scenario", "dynamic-v2", "--out", tmp_path / "d.png",
                   "--table", table)
    rows = {line.split(" | ")[0][2:]: line for line in table.read_text().splitlines() if line.startswith("| ")}
    assert "0.542 ± " in rows["ppo (dynamic-v2)"] and "0.590 ± " in rows["ppo (dynamic-v2)"]
    assert "0.543 ± " in rows["ppo"] and "0.557 ± " in rows["ppo"]
    for bad, why in [(["--evals", "results/eval/v2_ppo", "results/eval/v2_ppo"], "is in both"),  # markers twice
                     (["--evals", "results/eval/v2_ppo", "--scenario", "dynamic-v1"], "no evaluation of dynamic-v1"),
                     (["--evals", "results/eval/v2_ppo", "--scenario", "windy"], "unknown scenario"),
                     (["--ours", "results/runs/sweep_td3_lr"], "is a sweep of 2 settings")]:
        out = in_process.run("scripts/plot_convergence.py", "--peers", "results/runs/v2_peers/ppo-training-v2", *bad,
                             "--out", tmp_path / "e.png", check=False)
        assert out.returncode == 2 and why in out.stderr, (bad, out.stderr[-500:])


def test_compare_runs_refuses_evaluations_of_other_level_files_and_a_sweep_folder(tmp_path):
    report = {"episodes": 10, "seed": 0, "results": {"training-v2": {"td3": {"per_seed": {
        m: [0.5, 0.6] for m in ("goal_rate", "collision_rate", "timeout_rate")}}}}}
    (tmp_path / "a.json").write_text(json.dumps({**report, "levels": {"training-v2": "one.npz"}}))
    (tmp_path / "b.json").write_text(json.dumps({**report, "levels": {"training-v2": "other.npz"}}))
    out = _compare(str(tmp_path / "a.json"), str(tmp_path / "b.json"), check=False)
    assert out.returncode != 0 and "differ: levels" in out.stderr
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sweep = os.path.join(root, "results", "runs", "sweep_td3_lr")
    if os.path.isdir(sweep):
        out = _compare(sweep, sweep, "--upto", "100", check=False)
        assert out.returncode != 0 and "is a sweep of 2 settings" in out.stderr


def window_peer(path, history=3):
    """A ppo_window policy folder with random weights for world v2's observation."""
    import jax
    import jax.numpy as jnp

    import jaxnav
    from jaxnav.rl import peers

    env, params = jaxnav.make("training-v2")
    d = env.observation_space(params).shape[0]
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    actor = {"params": {"features": {"Dense_0": {"kernel": 0.1 * jax.random.normal(k1, (history * d, 8)),
                                                 "bias": jnp.zeros(8)}},
                        "action_mean": {"kernel": jax.random.normal(k2, (8, 2)), "bias": jnp.zeros(2)},
                        "action_log_std": jnp.zeros(2)}}
    spec = peers.PeerSpec("ppo_window", "gaussian_mlp", (8,), "swish", history, True)
    stacked = {"actor": actor, "obs_mean": jnp.full((history, d), 0.5), "obs_var": jnp.ones((history, d))}
    peers.save_policies(str(path), spec, jax.tree.map(lambda x: jnp.stack([x, x]), stacked), {"env": "training-v2"})
    return path


def test_memory_ablation_takes_a_peer_window_policy_and_bounds_keep_by_its_window(tmp_path):
    out = in_process.run("scripts/memory_ablation.py", "--policies", window_peer(tmp_path / "p"), "--keep", "4", "1",
                         check=False)
    assert out.returncode == 1 and "--keep must lie in [1, 3] (got [4])" in out.stderr
    # every scenario is named before any is flown (a typo after the first used to lose its results)
    out = in_process.run("scripts/memory_ablation.py", "--policies", tmp_path / "p", "--keep", "3", "1", "--env",
                         "training", "windy", check=False)
    assert out.returncode == 1 and "--env: unknown scenario 'windy'" in out.stderr


def test_census_checks_its_settings_before_flying_and_peer_budget_folders_name_their_steps(tmp_path):
    import shutil

    from jaxnav.rl import policies
    for flag, value, why in [("--history", "0", "history must be an integer >= 1"),
                             ("--radius", "-1", "radius must be >= 0")]:
        out = in_process.run("scripts/census.py", "--policies", window_peer(tmp_path / "p"), "--algos", "ppo_window",
                             "--env", "training-v2", "--episodes", "2", flag, value, "--out", tmp_path / "c.json",
                             check=False)
        assert out.returncode == 2 and why in out.stderr and not (tmp_path / "c.json").exists()
    meta = json.loads((tmp_path / "p" / "policy.json").read_text())
    assert policies.policy_name(meta) == "ppo_window history=3"  # a window other than the default H = 20
    run = tmp_path / "run"
    shutil.copytree(tmp_path / "p", run / "policy_64")
    (run / "policy_64" / "policy.json").write_text(json.dumps({**meta, "env_steps": 64}))
    shutil.copytree(run / "policy_64", run / "policy_old")  # renamed: no longer says its budget
    out = in_process.run("eval.py", "--policies", run, "--algos", "ppo_window", "--episodes", "2", "--no-reference",
                         "--out", tmp_path / "e", check=False)
    assert out.returncode != 0 and "policy_old holds the policy at 64 steps" in out.stderr


@pytest.mark.slow
def test_memory_ablation_cuts_a_peer_window_policy(tmp_path):
    out = in_process.run("scripts/memory_ablation.py", "--policies", window_peer(tmp_path / "p"), "--env",
                         "training-v2", "--keep", "3", "1", "--episodes", "4", "--out", tmp_path / "a.json").stdout
    assert "ppo_window trained with H = 3" in out and "| training-v2 | 1 − 3, paired |" in out
    result = json.loads((tmp_path / "a.json").read_text())["results"]["training-v2"]
    assert sorted(result) == ["1", "3", "paired"] and len(result["3"]["goal_rate"]) == 2  # two seeds
