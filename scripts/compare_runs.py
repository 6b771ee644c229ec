"""Two training runs side by side on their in-training evaluations, up to a common episode:

    python scripts/compare_runs.py results/runs/v1/td3 results/runs/v1/td3_bf16_3k --upto 3000 --last 10

For each run: the goal, collision and timeout rates of the last `--last` evaluations at or before
episode `--upto` (30 maps each, every seed), mean across seeds ± the 95% interval of the per-seed
means; then B − A with a Welch 95% interval. With `--blocks`, the same for every block of `--last`
consecutive evaluations up to `--upto`, in one table (the learning curves side by side). An
evaluation's maps depend only on its episode number, so both runs meet the same maps. Used to show
that a setting that should not change learning (e.g. `--precision bfloat16`) does not, by a
criterion fixed before the run.

Two Monte Carlo evaluations (eval.py's eval.json, `FILE:ALGO` where the file holds several
algorithms) the same way, scenario by scenario, from their per-seed rates:

    python scripts/compare_runs.py results/eval/eval.json:sac results/eval/separate_sac/eval.json

Both must come from the same episodes (count and evaluation seed), so that the difference is the
policies'. Several B files (one agent against each of several others) give one table, a column
`B − A` per B:

    python scripts/compare_runs.py results/eval/v2/eval.json:tao_td3 results/eval/v2/eval.json:td3 \
        results/eval/v2/eval.json:sac results/eval/v2_td3_stacked/eval.json

A report from before world versions names v0 scenarios bare; they are read as v0. Where
both files have them (eval.py since levels are planned), SPL and the goal rate among the solvable
episodes are compared too.
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

from jaxnav.env.scenarios import full_name
from jaxnav.rl.reporting import END_METRICS, last_evaluations, run_rows
from jaxnav.rl.statistics import across_seeds, welch


def per_seed(run: str, rows: list[dict], upto: int, last: int) -> tuple[dict, tuple[int, int]]:
    """A run's metrics rows -> {metric: (seeds,) means over the evaluations}, (first, last episode used)."""
    episodes, means = last_evaluations([r for r in rows if int(r["episode"]) <= upto], last)
    if len(episodes) < last:
        raise SystemExit(f"{run}: only {len(episodes)} evaluations at or before episode {upto}, need --last {last}")
    return means, (episodes[0], episodes[-1])


def eval_spec(spec: str) -> tuple[str, str]:
    """`FILE[:ALGO]` -> (FILE, ALGO or ""); FILE is an eval.json exactly when it ends in .json."""
    path, _, algo = spec.partition(":") if not os.path.exists(spec) else (spec, "", "")
    return path, algo


def monte_carlo(spec: str) -> tuple[dict, str, dict]:
    """`FILE[:ALGO]` -> (eval.json, algorithm, {scenario (versioned): {metric: (seeds,)}})."""
    path, algo = eval_spec(spec)
    with open(path) as f:
        report = json.load(f)
    found = sorted({a for per_algo in report["results"].values() for a in per_algo})
    if not algo:
        if len(found) != 1:
            raise SystemExit(f"{path} holds {', '.join(found)}: name one as {path}:ALGO")
        algo = found[0]
    elif algo not in found:
        raise SystemExit(f"{path} has no {algo!r} (it holds {', '.join(found)})")
    rates = {full_name(env, "v0"): {m: np.asarray(v) for m, v in per_algo[algo]["per_seed"].items()}
             for env, per_algo in report["results"].items() if algo in per_algo}
    return report, algo, rates


def compare_monte_carlo(spec_a: str, *specs_b: str) -> None:
    """A against each B, scenario by scenario: one `B − A` column per B (Welch 95%)."""
    ra, algo_a, a = monte_carlo(spec_a)
    others = [monte_carlo(spec) for spec in specs_b]
    for spec, (rb, _, _) in zip(specs_b, others):
        for key in ("episodes", "seed", "levels"):  # levels: the level files of `eval.py --levels`, if any
            if ra.get(key) != rb.get(key):
                raise SystemExit(f"the evaluations differ: {key} {ra.get(key)} against {rb.get(key)} "
                                 f"({spec}; not the same episodes)")
    scenarios = [env for env in a if all(env in b for _, _, b in others)]
    if not scenarios:
        raise SystemExit(f"no scenario in common: {', '.join(a)} against "
                         + "; ".join(', '.join(b) for _, _, b in others))
    print(f"Monte Carlo, {ra['episodes']} episodes per scenario (evaluation seed {ra['seed']}), "
          "mean across seeds ± 95% interval")
    if len(others) == 1:
        algo_b, b = others[0][1], others[0][2]
        print(f"A: {algo_a} ({spec_a}); B: {algo_b} ({specs_b[0]})")
        print("| scenario | metric | A | B | B − A (Welch 95%) |")
        print("|---|---|---|---|---|")
    else:
        names = _names(specs_b, [algo for _, algo, _ in others])
        print(f"A: {algo_a} ({spec_a}); " + "; ".join(f"{n}: {spec}" for n, spec in zip(names, specs_b)))
        print("| scenario | metric | A | " + " | ".join(f"{n} − A (Welch 95%)" for n in names) + " |")
        print("|---|---|---|" + "---|" * len(names))
    for env in scenarios:
        planned = [m for m in ("spl", "goal_rate_solvable") if m in a[env] and all(m in b[env] for _, _, b in others)]
        for m in list(END_METRICS) + planned:
            sa = across_seeds(a[env][m])
            cells = []
            for _, _, b in others:
                d, h = welch(a[env][m], b[env][m])
                cells.append(f"{d:+.3f} ± {h:.3f}")
            if len(others) == 1:
                sb = across_seeds(others[0][2][env][m])
                print(f"| {env} | {m} | {sa['mean']:.3f} ± {sa['ci95']:.3f} (n={sa['n']}) | {sb['mean']:.3f} ± "
                      f"{sb['ci95']:.3f} (n={sb['n']}) | {cells[0]} |")
            else:
                print(f"| {env} | {m} | {sa['mean']:.3f} ± {sa['ci95']:.3f} (n={sa['n']}) | "
                      + " | ".join(cells) + " |")


def _names(specs: tuple[str, ...], algos: list[str]) -> list[str]:
    """The B columns' names: each one's algorithm, and where two Bs share one, its file's folder
    (eval.py's files are all eval.json) or else the file's name."""
    def where(spec):
        path = os.path.abspath(eval_spec(spec)[0])
        return os.path.basename(os.path.dirname(path)) if os.path.basename(path) == "eval.json" else \
            os.path.splitext(os.path.basename(path))[0]
    return [algo if algos.count(algo) < 2 else f"{algo} [{where(spec)}]" for spec, algo in zip(specs, algos)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_a", help="run folder, or eval.json[:ALGO]")
    parser.add_argument("run_b", nargs="+", help="the same kind as run_a; several eval.json files: A against each")
    parser.add_argument("--upto", type=int, help="last episode considered (both runs; runs only)")
    parser.add_argument("--last", type=int, default=10, help="evaluations averaged per seed (runs only)")
    parser.add_argument("--blocks", action="store_true",
                        help="every block of --last evaluations up to --upto, not only the last (runs only)")
    args = parser.parse_args()
    evals = [eval_spec(a)[0].endswith(".json") for a in (args.run_a, *args.run_b)]
    if any(evals):
        if not all(evals):
            parser.error("compare two run folders or two eval.json files, not one of each")
        if args.upto is not None:
            parser.error("--upto is for run folders (a Monte Carlo has no episodes of training)")
        return compare_monte_carlo(args.run_a, *args.run_b)
    if len(args.run_b) > 1:
        parser.error("run folders are compared two at a time")
    args.run_b = args.run_b[0]
    if args.upto is None:
        parser.error("--upto is required for run folders")
    try:
        rows_a, rows_b = run_rows(args.run_a)[1], run_rows(args.run_b)[1]
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    if args.blocks:
        # Blocks both runs have evaluated: one still training is compared as far as it got.
        evaluated = sorted({int(r["episode"]) for r in rows_a} & {int(r["episode"]) for r in rows_b})
        ends = [e for e in evaluated[args.last - 1::args.last] if e <= args.upto]
        if not ends:
            raise SystemExit(f"the runs have no {args.last} evaluations in common at or before episode {args.upto}")
    else:
        ends = [args.upto]
    compared = []
    for end in ends:
        a, span = per_seed(args.run_a, rows_a, end, args.last)
        b, span_b = per_seed(args.run_b, rows_b, end, args.last)
        if span != span_b:
            raise SystemExit(f"the runs' evaluations differ: episodes {span} against {span_b}")
        compared.append((span, a, b))

    def label(run):
        with open(os.path.join(run, "config.json")) as f:
            return f"{os.path.basename(os.path.normpath(run))} ({json.load(f)['hp'] or 'defaults'})"

    def cells(a, b, m):
        sa, sb = across_seeds(a[m]), across_seeds(b[m])
        d, h = welch(a[m], b[m])
        return (f"{sa['mean']:.3f} ± {sa['ci95']:.3f} (n={sa['n']}) | {sb['mean']:.3f} ± {sb['ci95']:.3f} "
                f"(n={sb['n']}) | {d:+.3f} ± {h:.3f} |")

    if not args.blocks:
        span, a, b = compared[0]
        print(f"evaluations at episodes {span[0]}..{span[1]}, mean across seeds ± 95% interval")
        print(f"| metric | A: {label(args.run_a)} | B: {label(args.run_b)} | B − A (Welch 95%) |")
        print("|---|---|---|---|")
        for m in END_METRICS:
            print(f"| {m} | {cells(a, b, m)}")
        return
    print(f"blocks of {args.last} evaluations up to episode {compared[-1][0][1]}, mean across seeds ± 95% interval")
    print(f"| episodes | metric | A: {label(args.run_a)} | B: {label(args.run_b)} | B − A (Welch 95%) |")
    print("|---|---|---|---|---|")
    for span, a, b in compared:
        for m in END_METRICS:
            print(f"| {span[0]}..{span[1]} | {m} | {cells(a, b, m)}")


if __name__ == "__main__":
    main()
