"""Each Monte Carlo metric per scenario and algorithm (paper Fig. 4) from eval.py's eval.json:
bars are the mean across seeds, whiskers the 95% interval.

    python scripts/plot_eval.py results/eval/eval.json --out results/figures/monte_carlo.png
    python scripts/plot_eval.py results/eval/v1/eval.json results/eval/v1_sac/eval.json --out ...

Several files (evaluations of different policies on the same episodes) are drawn as one figure.
"""
import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from jaxnav.env.render import ALGO_COLORS as COLORS  # noqa: E402

PANELS = [("goal_rate", "goal rate"), ("collision_rate", "collision rate"), ("timeout_rate", "timeout rate"),
          ("velocity", "velocity on successes (m/s)"), ("time_to_goal", "time to goal (s)"), ("path_length", "path length (m)")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("eval_json", nargs="+")
    parser.add_argument("--out", default="results/figures/monte_carlo.png")
    args = parser.parse_args()
    report = None
    for path in args.eval_json:
        with open(path) as f:
            part = json.load(f)
        if report is None:
            report = part
            continue
        same = lambda r: (r["episodes"], r.get("seed"), list(r["results"]))
        if same(part) != same(report):
            raise SystemExit(f"{path}: other episodes, seed or scenarios than {args.eval_json[0]}")
        for env, algos in part["results"].items():
            clash = set(algos) & set(report["results"][env])
            if clash:
                raise SystemExit(f"{path}: {sorted(clash)} already in an earlier file")
            report["results"][env].update(algos)
    envs = list(report["results"])
    algos = sorted({a for e in envs for a in report["results"][e]}, key=lambda a: list(COLORS).index(a))
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    width = 0.8 / len(algos)
    x = np.arange(len(envs))
    for ax, (metric, title) in zip(axes.flat, PANELS):
        for j, algo in enumerate(algos):
            s = [report["results"][e].get(algo, {}).get("summary", {}).get(metric, {}) for e in envs]
            mean = [np.nan if v.get("mean") is None else v["mean"] for v in s]
            err = [np.nan if v.get("ci95") is None else v["ci95"] for v in s]
            ax.bar(x + (j - (len(algos) - 1) / 2) * width, mean, width, yerr=err, color=COLORS[algo], label=algo, capsize=3)
        ax.set_xticks(x, envs)
        ax.set_title(title)
    # one legend outside the panels: inside, it hid the goal-rate bars
    fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="upper right", ncol=len(algos))
    fig.suptitle(f"Monte Carlo evaluation, {report['episodes']} episodes per scenario, same episodes for every "
                 "policy (bars: mean across seeds; whiskers: 95% interval)", x=0.4)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
