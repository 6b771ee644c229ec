"""The report's tables, as markdown, from committed outputs:

    python scripts/report_tables.py --eval results/eval/eval.json --runs results/runs/td3 results/runs/sac

* end of training (SPEC §9): per run, the goal, collision and timeout rates of the last `--last`
  in-training evaluations (30 `training` maps each, every seed), mean across seeds ± the 95%
  interval of the per-seed means, beside the paper's values;
* Monte Carlo: one table per metric, scenarios by algorithm, mean across seeds ± 95% interval,
  with the best algorithm of each scenario in bold where its interval does not overlap the rest;
* the in-training evaluations in blocks of `--block` episodes, every run side by side. An
  evaluation's 30 maps depend only on its episode number, so all runs meet the same maps and the
  columns compare like with like (map-to-map difficulty moves every seed together);
* still learning? per run, the least-squares slope of the goal and collision rates (means across
  seeds) over its evaluations in the last `--trend` episodes, per 1,000 episodes, ± its 95%
  interval from the residuals (clear of 0: the curve was still moving when training stopped);
* wall-clock of each run, segment by segment, from the progress lines of its `stdout.log` (the
  output of train.py, copied beside the run's logs) where there is one;
* latency per action (in files of eval.py's former --latency; bench/latency.py times it now), beside
  the paper's A100 figures.

From files written since the levels are planned (older files simply lack these): SPL and the goal
rates among the episodes called solvable and unsolvable become tables like the other metrics, a
table gives each scenario's share of solvable episodes (a property of the levels, with its Wilson
interval), and the map-aware reference is a last column of every table it has a value for, with
Wilson intervals for its rates; it is never marked best (it is not a learned policy).

Several `--eval` files (all of the same episodes) become columns of the same tables; an algorithm
met again is labelled with its file's folder, e.g. `tao_td3 [separate]`.
"""
from __future__ import annotations

import argparse
import json
import os
import re

import numpy as np

from jaxnav.env.scenarios import full_name, split_name
from jaxnav.rl.agents import ALGORITHMS
from jaxnav.rl.policies import algorithm_of
from jaxnav.rl.reporting import last_evaluations, run_rows
from jaxnav.rl.statistics import METRICS, PLANNING_METRICS, RATES, across_seeds

PAPER_LATENCY = {"tao_td3": "≈ 30 ms (≈ 100× TD3)", "td3": "≈ 0.3 ms", "sac": "≈ 0.3 ms"}
PAPER_END = {"tao_td3": "≈ 0.92 / ≈ 0.04", "td3": "≈ 0.89 / –", "sac": "≈ 0.89 / –"}
# Settings a run may change and still be the paper's algorithm (how it is built, not what it is);
# any other (`--history 1`, a learning rate) makes it a variant the paper has no figure for.
OURS_TO_CHOOSE = {"backbone", "precision"}
LOWER_IS_BETTER = {"collision_rate", "timeout_rate", "time_to_goal", "path_length"}
NO_BEST = {"path_length", "goal_rate_unsolvable"}  # shorter is not better when it comes with fewer successes
HEADINGS = {"velocity": " (over successful episodes)", "time_to_goal": " (over successful episodes)",
            "path_length": " (over successful episodes)",
            "spl": " (success weighted by path length, over the solvable episodes; S = 0 for a failure)",
            "goal_rate_solvable": " (among the solvable episodes)",
            "goal_rate_unsolvable": " (among the episodes the lattice calls closed)"}
SOLVABLE_NOTE = ("Solvable: `planning.reachable` on the level's static obstacles, a conservative lattice test "
                 "(True proves the level solvable; a level it calls closed may be open through a gap it "
                 "over-closes, so the solvable share is a lower bound).")
REFERENCE_NOTE = ("The reference is not a learned policy: it knows the static map, plans on it and follows "
                  "the plan under the agents' limits, with no sensor; on dynamic-* it is blind to the moving "
                  "obstacles. One run, no seeds: Wilson 95% intervals for rates, normal 95% otherwise.")


def end_of_training(rows: list[dict], last: int) -> dict:
    episodes, per_seed = last_evaluations(rows, last)
    out = {metric: across_seeds(v) for metric, v in per_seed.items()}
    out["episodes"] = (episodes[0], episodes[-1])
    return out


def paper_end(run: str, algo: str) -> str:
    """The paper's end-of-training goal / collision for the run's algorithm, '–' for a variant."""
    with open(os.path.join(run, "config.json")) as f:
        changed = set(json.load(f).get("hp") or {})
    return PAPER_END.get(algo, "–") if changed <= OURS_TO_CHOOSE else "–"


def run_labels(runs: dict[str, tuple[str, list[dict]]], by_folder: bool = False) -> list[str]:
    """Names that tell the runs apart: the algorithm where each is met once (unless `by_folder`),
    else the run folder's name (two TAO-TD3 backbones: `tao_td3`, `tao_td3_separate`), else as
    many of its last folders as it takes (`v1/sac`, `v2/sac`)."""
    parts = [os.path.normpath(run).split(os.sep) for run in runs]
    names = None if by_folder else [algo for algo, _ in runs.values()]
    for depth in range(1, max(map(len, parts)) + 1):
        if names is not None and len(set(names)) == len(names):
            break
        names = ["/".join(p[-depth:]) for p in parts]
    return names


def trend(rows: list[dict], span: int) -> dict | None:
    """{metric: {"mean": slope, "ci95": half-width, "n": evaluations}} of the least-squares line
    through the across-seed means of the evaluations in the last `span` episodes, per 1,000
    episodes, with "episodes": (first, last) evaluation used; None for fewer than 3 there.

    The interval comes from the line's residuals (t quantile, n - 2 degrees of freedom), not from
    the spread of per-seed slopes: every seed meets the same 30 maps at an evaluation, so a hard
    draw of maps moves all seeds (and all runs) together, and only the residuals see that noise.
    It treats the evaluations as independent (the maps are; a slowly drifting policy makes the
    interval a little narrow)."""
    last = max(int(r["episode"]) for r in rows)
    inside = [r for r in rows if int(r["episode"]) > last - span]
    episodes = sorted({int(r["episode"]) for r in inside})
    if len(episodes) < 3:
        return None
    from scipy import stats  # noqa: PLC0415  (scipy comes with jax)
    x = np.array(episodes) / 1000.0
    out = {"episodes": (episodes[0], episodes[-1])}
    for metric in ("goal_rate", "collision_rate"):
        y = np.array([np.mean([float(r[metric]) for r in inside if int(r["episode"]) == e]) for e in episodes])
        slope, intercept = np.polyfit(x, y, 1)
        residual = y - (slope * x + intercept)
        se = np.sqrt(residual @ residual / (len(x) - 2) / np.sum((x - x.mean()) ** 2))
        out[metric] = {"mean": float(slope), "ci95": float(stats.t.ppf(0.975, len(x) - 2) * se), "n": len(x)}
    return out


def blocks(rows: list[dict], size: int) -> dict[int, tuple[float, float, int]]:
    """{block end: (goal rate, collision rate, last episode in the block)}, averaged over seeds and
    the evaluations in (end - size, end]."""
    out = {}
    for end in sorted({-(-int(r["episode"]) // size) * size for r in rows}):
        inside = [r for r in rows if end - size < int(r["episode"]) <= end]
        out[end] = (*(float(np.mean([float(r[m]) for r in inside])) for m in ("goal_rate", "collision_rate")),
                    max(int(r["episode"]) for r in inside))
    return out


def wall_clock(log: str) -> list[tuple[int, int, float, str]]:
    """(first episode, last episode, minutes, devices) of each uninterrupted stretch of a train.py
    output. A progress line's ep/s is the rate since that stretch started, compilation included."""
    segments = []
    with open(log) as f:
        for line in f:
            if " seeds x " in line and " episodes on " in line:
                start = re.search(r"resuming at episode (\d+)", line)
                devices = re.search(r"sharded over (\d+) devices", line)
                segments.append([int(start.group(1)) if start else 0, None, None,
                                 devices.group(1) if devices else "1"])
            progress = re.match(r"episode\s+(\d+)/\d+\s+([\d.]+) ep/s", line)
            if progress and segments:
                segments[-1][1], segments[-1][2] = int(progress.group(1)), float(progress.group(2))
    return [(a, b, (b - a) / rate / 60, d) for a, b, rate, d in segments if b is not None]


def fmt(s: dict, digits: int = 3) -> str:
    if s["n"] == 0:
        return "–"
    ci = "" if s.get("ci95") is None or not np.isfinite(s["ci95"]) else f" ± {s['ci95']:.{digits}f}"
    return f"{s['mean']:.{digits}f}{ci}"


def fmt_interval(s: dict | None, digits: int = 3) -> str:
    """A value with a [low, high] interval (eval.py's reference, the solvable share)."""
    if s is None or s.get("mean") is None or s.get("n", 1) == 0:
        return "–"
    if s.get("low") is None or s.get("high") is None:
        return f"{s['mean']:.{digits}f}"
    return f"{s['mean']:.{digits}f} [{s['low']:.{digits}f}, {s['high']:.{digits}f}]"


def fmt_reference(s: dict | None, metric: str, digits: int = 3) -> str:
    if s is None or s.get("mean") is None or metric in RATES:
        return fmt_interval(s, digits)
    half = None if s.get("high") is None else s["high"] - s["mean"]
    return f"{s['mean']:.{digits}f}" + ("" if half is None or not np.isfinite(half) else f" ± {half:.{digits}f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--eval", nargs="*", default=[], help="eval.json files written by eval.py, side by side "
                    "(an algorithm found in several is labelled with its file's folder)")
    ap.add_argument("--runs", nargs="*", default=[], help="run folders (metrics.csv, config.json)")
    ap.add_argument("--last", type=int, default=5, help="in-training evaluations averaged for 'end of training'")
    ap.add_argument("--block", type=int, default=1000, help="episodes per block of the side-by-side table")
    ap.add_argument("--trend", type=int, default=2000, help="last episodes of each run whose slope is fitted")
    args = ap.parse_args()
    if args.last < 1 or args.block < 1 or args.trend < 1:
        ap.error(f"--last, --block and --trend must be >= 1, got {args.last}, {args.block} and {args.trend}")

    if args.runs:
        print(f"### End of training (last {args.last} evaluations, 30 maps each)\n")
        print("| algorithm | episodes | goal | collision | timeout | paper goal / collision |")
        print("|---|---|---|---|---|---|")
        try:
            runs = {run: run_rows(run) for run in args.runs}  # (algorithm, metrics rows), read once
        except ValueError as err:
            raise SystemExit(f"error: {err}") from None
        names = run_labels(runs)
        for name, (run, (algo, rows)) in zip(names, runs.items()):
            r = end_of_training(rows, args.last)
            print(f"| {name} | {r['episodes'][0]}–{r['episodes'][1]} | {fmt(r['goal_rate'])} | "
                  f"{fmt(r['collision_rate'])} | {fmt(r['timeout_rate'])} | {paper_end(run, algo)} |")
        print()
        print(f"### In-training evaluations, blocks of {args.block} episodes (same maps for every run)\n")
        table = [blocks(rows, args.block) for _, rows in runs.values()]
        print("| episodes | " + " | ".join(f"{n} goal / collision" for n in names) + " |")
        print("|---|" + "---|" * len(names))
        for end in sorted(set().union(*table)):
            cells = [f"{t[end][0]:.3f} / {t[end][1]:.3f}" + ("" if t[end][2] == end else f" (to {t[end][2]})")
                     if end in t else "–" for t in table]
            print(f"| {end - args.block + 1}–{end} | " + " | ".join(cells) + " |")
        print()
        print(f"### Still learning? Slope over the last {args.trend} episodes (per 1,000 episodes, of the "
              "means across seeds, ± 95% interval from the line's residuals)\n")
        print("| algorithm | evaluations | goal rate slope | collision rate slope |")
        print("|---|---|---|---|")
        for name, (_, rows) in zip(names, runs.values()):
            t = trend(rows, args.trend)
            print(f"| {name} | fewer than 3 | – | – |" if t is None else
                  f"| {name} | {t['episodes'][0]}–{t['episodes'][1]} | {fmt(t['goal_rate'], 3)} | "
                  f"{fmt(t['collision_rate'], 3)} |")
        print()
        logs = {run: os.path.join(run, "stdout.log") for run in args.runs}
        logs = {run: wall_clock(log) for run, log in logs.items() if os.path.exists(log)}
        logs = {run: segments for run, segments in logs.items() if segments}
        folders = run_labels(runs, by_folder=True)
        if logs:
            print("### Wall-clock (from each run's stdout.log)\n")
            print("| run | episodes | minutes | XLA devices |")
            print("|---|---|---|---|")
            for run, segments in logs.items():
                name = folders[list(runs).index(run)]
                for a, b, minutes, devices in segments:
                    print(f"| {name} | {a}–{b} | {minutes:.1f} | {devices} |")
                total = sum(m for _, _, m, _ in segments)
                print(f"| {name} | **total** | **{total:.1f}** | |")
            print()
    if args.eval:
        reports = []
        for path in args.eval:
            with open(path) as f:
                reports.append((path, json.load(f)))
        first = reports[0][1]
        for path, report in reports[1:]:  # columns side by side must have met the same episodes
            if (report["episodes"], report["seed"]) != (first["episodes"], first["seed"]):
                raise SystemExit(f"--eval: {path} has {report['episodes']} episodes of evaluation seed "
                                 f"{report['seed']}, {args.eval[0]} has {first['episodes']} of seed {first['seed']}")
        if len({any(split_name(e)[1] for e in r["results"]) for _, r in reports}) > 1:
            # Mixed with versioned files, a report from before world versions names v0 scenarios bare.
            for _, r in reports:
                r["results"] = {full_name(e, "v0"): v for e, v in r["results"].items()}
        envs = list(dict.fromkeys(e for _, r in reports for e in r["results"]))
        columns = {}  # label -> (algorithm, per-scenario results, latency or None)
        for path, report in reports:
            # every name in the file (an algorithm, or one with its settings: `tao_td3 history=1`), the paper's order
            found = list(dict.fromkeys(a for e in envs for a in report["results"].get(e, {})))
            order = lambda a: ALGORITHMS.index(algorithm_of(a)) if algorithm_of(a) in ALGORITHMS else len(ALGORITHMS)
            for a in sorted(found, key=order):
                label = a if a not in columns else f"{a} [{os.path.basename(os.path.dirname(os.path.abspath(path)))}]"
                columns[label] = (algorithm_of(a),
                                  {e: report["results"][e][a] for e in envs if a in report["results"].get(e, {})},
                                  report.get("latency_ms", {}).get(a))
        print(f"### Monte Carlo: {first['episodes']} episodes per scenario, evaluation seed {first['seed']}\n")
        # The reference and the levels' figures are the same in every file of the same episodes: the first one's.
        reference = {}
        planned = {}
        for _, report in reports:
            for e, r in (report.get("reference") or {}).items():
                reference.setdefault(e, r)
            for e, p in (report.get("planning") or {}).items():
                planned.setdefault(e, p)
        ref_label = next((r.get("name") for r in reference.values() if r.get("name")), "reference")
        has_planning = any(m in res[e]["summary"]
                           for _, res, _ in columns.values() for e in res for m in PLANNING_METRICS)
        notes = ([SOLVABLE_NOTE] if has_planning or planned else []) + (
            [REFERENCE_NOTE + " † on a scenario with moving obstacles: blind to them."] if reference else [])
        if notes:
            print(" ".join(notes) + "\n")
        for metric in METRICS + PLANNING_METRICS:
            have = {c for c, (_, res, _) in columns.items() if any(metric in res[e]["summary"] for e in res)}
            refs = {e: r["summary"].get(metric) for e, r in reference.items() if e in envs and r["summary"].get(metric)}
            if not have and not refs:
                continue  # a file from before this metric existed
            shown = [c for c in columns if c in have]
            print(f"**{metric}**" + HEADINGS.get(metric, ""))
            print()
            print("| scenario | " + " | ".join(shown + ([ref_label] if refs else [])) + " |")
            print("|---|" + "---|" * (len(shown) + bool(refs)))
            for e in envs:
                cells = {c: res[e]["summary"][metric] for c, (_, res, _) in columns.items()
                         if c in shown and e in res and metric in res[e]["summary"]}
                best = None
                if metric not in NO_BEST and len(cells) > 1:
                    sign = -1 if metric in LOWER_IS_BETTER else 1
                    order = sorted(cells, key=lambda c: -sign * cells[c]["mean"])
                    top, rest = cells[order[0]], [cells[c] for c in order[1:]]
                    lo, hi = top["mean"] - top["ci95"], top["mean"] + top["ci95"]
                    if all((r["mean"] + r["ci95"] < lo) if sign > 0 else (r["mean"] - r["ci95"] > hi) for r in rest):
                        best = order[0]
                row = [(f"**{fmt(cells[c])}**" if c == best else fmt(cells[c])) if c in cells else "–" for c in shown]
                if refs:
                    blind = reference.get(e, {}).get("blind_to_dynamic_obstacles") and e in refs
                    row.append(fmt_reference(refs.get(e), metric) + (" †" if blind else ""))
                print(f"| {e} | " + " | ".join(row) + " |")
            print()
        if planned:
            print("**solvable share** (of the episodes; a property of the levels, the same for every policy; "
                  "Wilson 95% interval)\n")
            print("| scenario | solvable | episodes | median ℓ̂ (m) | planning time (s) |")
            print("|---|---|---|---|---|")
            for e in envs:
                if e in planned:
                    p, share = planned[e], planned[e]["solvable_share"]
                    median = p.get("shortest_path_median")
                    print(f"| {e} | {fmt_interval(share)} | {share['n']} | "
                          f"{'–' if median is None else f'{median:.2f}'} | {p.get('seconds', float('nan')):.0f} |")
            print()
        latency = {c: (a, lat) for c, (a, _, lat) in columns.items() if lat is not None}
        if latency:
            print("### Latency per action, jitted and warm\n")
            print("| algorithm | batch 1 (ms) | batch 1024 (µs per action) | paper (A100, batch not stated) |")
            print("|---|---|---|---|")
            for c, (a, lat) in latency.items():
                print(f"| {c} | {lat['batch1']:.3f} | {lat['batch1024_per_action'] * 1e3:.2f} | "
                      f"{PAPER_LATENCY.get(a, '–')} |")
            print()


if __name__ == "__main__":
    main()
