"""Each Monte Carlo metric per scenario and algorithm (paper Fig. 4) from eval.py's eval.json:
bars are the mean across seeds, whiskers the 95% interval.

    python scripts/plot_eval.py results/eval/eval.json --out results/figures/monte_carlo.png
    python scripts/plot_eval.py results/eval/v1/eval.json results/eval/v1_sac/eval.json --out ...

Several files (evaluations of different policies on the same episodes) are drawn as one figure.
Files written since the levels are planned add two panels, SPL and the goal rate among the
solvable episodes (the solvable share in its title), and the map-aware reference as grey hatched
bars with Wilson whiskers (not a learned policy; on dynamic-* blind to the moving obstacles);
older files draw as before.
"""
import argparse
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxnav.env.render import ALGO_COLORS as COLORS
from jaxnav.rl.policies import algorithm_of

PANELS = [("goal_rate", "goal rate"), ("collision_rate", "collision rate"), ("timeout_rate", "timeout rate"),
          ("velocity", "velocity on successes (m/s)"), ("time_to_goal", "time to goal (s)"),
          ("path_length", "path length (m)")]
PLANNING_PANELS = [("spl", "SPL (over solvable episodes)"), ("goal_rate_solvable", "goal rate among solvable episodes")]
REFERENCE = "reference"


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
        for key in ("reference", "planning"):  # the same episodes: the first file that has them
            for env, value in (part.get(key) or {}).items():
                report.setdefault(key, {}).setdefault(env, value)
    envs = list(report["results"])
    # names are algorithms, or algorithms with their settings (`tao_td3 history=1`): the algorithm's colour, hatched
    algos = sorted({a for e in envs for a in report["results"][e]},
                   key=lambda a: (list(COLORS).index(algorithm_of(a)) if algorithm_of(a) in COLORS else len(COLORS), a))
    planned = any(m in report["results"][e][a].get("summary", {}) for e in envs for a in report["results"][e]
                  for m, _ in PLANNING_PANELS)
    panels = PANELS + (PLANNING_PANELS if planned else [])
    refs = report.get("reference") or {}
    bars = algos + ([REFERENCE] if refs else [])
    fig, axes = plt.subplots(2, len(panels) // 2, figsize=(5 * len(panels) // 2, 7.5))
    width = 0.8 / len(bars)
    x = np.arange(len(envs))
    for ax, (metric, title) in zip(axes.flat, panels):
        for j, algo in enumerate(bars):
            offset = x + (j - (len(bars) - 1) / 2) * width
            if algo == REFERENCE:
                s = [refs.get(e, {}).get("summary", {}).get(metric) or {} for e in envs]
                mean = np.array([np.nan if v.get("mean") is None else v["mean"] for v in s])
                low = np.array([np.nan if v.get("low") is None else v["low"] for v in s])
                high = np.array([np.nan if v.get("high") is None else v["high"] for v in s])
                name = next((r.get("name") for r in refs.values() if r.get("name")), REFERENCE)
                ax.bar(offset, mean, width, yerr=[np.maximum(mean - low, 0), np.maximum(high - mean, 0)],
                       color="0.8", hatch="//", edgecolor="0.4",
                       label=f"{name}; on dynamic-* blind to the moving obstacles", capsize=3)
                continue
            s = [report["results"][e].get(algo, {}).get("summary", {}).get(metric, {}) for e in envs]
            mean = [np.nan if v.get("mean") is None else v["mean"] for v in s]
            err = [np.nan if v.get("ci95") is None else v["ci95"] for v in s]
            variant = algo != algorithm_of(algo)
            ax.bar(offset, mean, width, yerr=err, color=COLORS.get(algorithm_of(algo), "0.5"), label=algo, capsize=3,
                   hatch=".." if variant else None, edgecolor="white" if variant else None)
        ax.set_xticks(x, envs)
        ax.set_title(title)
    if planned and report.get("planning"):
        shares = [report["planning"].get(e, {}).get("solvable_share", {}).get("mean") for e in envs]
        axes.flat[len(panels) - 1].set_title("goal rate among solvable episodes\n(solvable: "
                                             + ", ".join("–" if v is None else f"{v:.2f}" for v in shares) + ")")
    # one legend outside the panels: inside, it hid the goal-rate bars
    title = (f"Monte Carlo evaluation, {report['episodes']} episodes per scenario, same episodes for every "
             "policy (bars: mean across seeds; whiskers: 95% interval)")
    if refs:  # a longer legend: on a line of its own under the title
        fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.955),
                   ncol=len(bars))
        fig.suptitle(title + "; reference: one run, Wilson 95%", y=0.995)
        fig.tight_layout(rect=(0, 0, 1, 0.9))
    else:
        fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="upper right", ncol=len(bars))
        fig.suptitle(title, x=0.4)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
