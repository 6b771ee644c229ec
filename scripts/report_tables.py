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
* wall-clock of each run, segment by segment, from the progress lines of its `stdout.log` (the
  output of train.py, copied beside the run's logs) where there is one;
* latency per action (when eval.py ran with --latency), beside the paper's A100 figures.

Several `--eval` files (all of the same episodes) become columns of the same tables; an algorithm
met again is labelled with its file's folder, e.g. `tao_td3 [separate]`.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxnav.rl.agents import ALGORITHMS  # noqa: E402
from jaxnav.rl.evaluation import METRICS, across_seeds  # noqa: E402
from jaxnav.env.scenarios import full_name, split_name  # noqa: E402

PAPER_LATENCY = {"tao_td3": "≈ 30 ms (≈ 100× TD3)", "td3": "≈ 0.3 ms", "sac": "≈ 0.3 ms"}
PAPER_END = {"tao_td3": "≈ 0.92 / ≈ 0.04", "td3": "≈ 0.89 / –", "sac": "≈ 0.89 / –"}
LOWER_IS_BETTER = {"collision_rate", "timeout_rate", "time_to_goal", "path_length"}
NO_BEST = {"path_length"}  # shorter is not better when it comes with fewer successes


END_METRICS = ("goal_rate", "collision_rate", "timeout_rate")


def last_evaluations(rows: list[dict], last: int) -> tuple[list[int], dict]:
    """A run's metrics rows -> the episodes of its last `last` evaluations, and per metric the
    (seeds,) means over them."""
    episodes = sorted({int(r["episode"]) for r in rows})[-last:]
    seeds = sorted({int(r["seed"]) for r in rows})
    return episodes, {metric: np.array([np.mean([float(r[metric]) for r in rows
                                                 if int(r["seed"]) == s and int(r["episode"]) in episodes])
                                        for s in seeds]) for metric in END_METRICS}


def end_of_training(rows: list[dict], last: int) -> dict:
    episodes, per_seed = last_evaluations(rows, last)
    out = {metric: across_seeds(v) for metric, v in per_seed.items()}
    out["episodes"] = (episodes[0], episodes[-1])
    return out


def run_rows(run: str) -> tuple[str, list[dict]]:
    with open(os.path.join(run, "config.json")) as f:
        algo = json.load(f)["algorithm"]
    with open(os.path.join(run, "metrics.csv"), newline="") as f:
        return algo, list(csv.DictReader(f))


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
    ci = "" if not np.isfinite(s["ci95"]) else f" ± {s['ci95']:.{digits}f}"
    return f"{s['mean']:.{digits}f}{ci}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--eval", nargs="*", default=[], help="eval.json files written by eval.py, side by side "
                    "(an algorithm found in several is labelled with its file's folder)")
    ap.add_argument("--runs", nargs="*", default=[], help="run folders (metrics.csv, config.json)")
    ap.add_argument("--last", type=int, default=5, help="in-training evaluations averaged for 'end of training'")
    ap.add_argument("--block", type=int, default=1000, help="episodes per block of the side-by-side table")
    args = ap.parse_args()
    if args.last < 1 or args.block < 1:
        ap.error(f"--last and --block must be >= 1, got {args.last} and {args.block}")

    if args.runs:
        print(f"### End of training (last {args.last} evaluations, 30 maps each)\n")
        print("| algorithm | episodes | goal | collision | timeout | paper goal / collision |")
        print("|---|---|---|---|---|---|")
        runs = {run: run_rows(run) for run in args.runs}  # (algorithm, metrics rows), read once
        names = [algo for algo, _ in runs.values()]
        if len(set(names)) < len(names):  # e.g. two TAO-TD3 backbones: tell them apart by folder
            names = [os.path.basename(os.path.normpath(run)) for run in runs]
        for name, (algo, rows) in zip(names, runs.values()):
            r = end_of_training(rows, args.last)
            print(f"| {name} | {r['episodes'][0]}–{r['episodes'][1]} | {fmt(r['goal_rate'])} | "
                  f"{fmt(r['collision_rate'])} | {fmt(r['timeout_rate'])} | {PAPER_END.get(algo, '–')} |")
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
        logs = {run: os.path.join(run, "stdout.log") for run in args.runs}
        logs = {run: wall_clock(log) for run, log in logs.items() if os.path.exists(log)}
        logs = {run: segments for run, segments in logs.items() if segments}
        if logs:
            print("### Wall-clock (from each run's stdout.log)\n")
            print("| run | episodes | minutes | XLA devices |")
            print("|---|---|---|---|")
            for run, segments in logs.items():
                for a, b, minutes, devices in segments:
                    print(f"| {os.path.basename(run)} | {a}–{b} | {minutes:.1f} | {devices} |")
                total = sum(m for _, _, m, _ in segments)
                print(f"| {os.path.basename(run)} | **total** | **{total:.1f}** | |")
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
            for a in ALGORITHMS:
                if any(a in report["results"].get(e, {}) for e in envs):  # met again: named by its folder
                    label = a if a not in columns else f"{a} [{os.path.basename(os.path.dirname(os.path.abspath(path)))}]"
                    columns[label] = (a, {e: report["results"][e][a] for e in envs if a in report["results"].get(e, {})},
                                      report.get("latency_ms", {}).get(a))
        print(f"### Monte Carlo: {first['episodes']} episodes per scenario, evaluation seed {first['seed']}\n")
        for metric in METRICS:
            print(f"**{metric}**" + (" (over successful episodes)" if metric in ("velocity", "time_to_goal", "path_length") else ""))
            print()
            print("| scenario | " + " | ".join(columns) + " |")
            print("|---|" + "---|" * len(columns))
            for e in envs:
                cells = {c: res[e]["summary"][metric] for c, (_, res, _) in columns.items() if e in res}
                best = None
                if metric not in NO_BEST and len(cells) > 1:
                    sign = -1 if metric in LOWER_IS_BETTER else 1
                    order = sorted(cells, key=lambda c: -sign * cells[c]["mean"])
                    top, rest = cells[order[0]], [cells[c] for c in order[1:]]
                    lo, hi = top["mean"] - top["ci95"], top["mean"] + top["ci95"]
                    if all((r["mean"] + r["ci95"] < lo) if sign > 0 else (r["mean"] - r["ci95"] > hi) for r in rest):
                        best = order[0]
                row = [(f"**{fmt(cells[c])}**" if c == best else fmt(cells[c])) if c in cells else "–" for c in columns]
                print(f"| {e} | " + " | ".join(row) + " |")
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
