"""Learning curves (paper Fig. 3) from training runs' metrics.csv: mean across seeds and the
10th-90th percentile band of goal rate, collision rate and return. `--smooth K` first averages
each seed's curve over K consecutive evaluations (each one is only 30 maps, so a single seed's
rate moves in steps of 1/30).

    python scripts/plot_learning_curves.py results/runs/td3 [results/runs/sac ...] \
        --out results/figures/learning_curves.png
"""
import argparse
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxnav.env.render import ALGO_COLORS as COLORS
from jaxnav.rl.policies import algorithm_of, policy_name
from jaxnav.rl.reporting import by_episode, run_rows
from jaxnav.rl.statistics import trailing_mean

PANELS = [("goal_rate", "goal rate"), ("collision_rate", "collision rate"), ("return", "episodic return")]


def load(run_dir: str):
    """-> label (`policies.policy_name`: the algorithm, with its settings where they are not the
    defaults), episodes (K,), {metric: (K, seeds)}."""
    with open(os.path.join(run_dir, "config.json")) as f:
        label = policy_name(json.load(f))
    episodes, data = by_episode(run_rows(run_dir)[1], [m for m, _ in PANELS])
    return label, episodes, data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--out", default="results/figures/learning_curves.png")
    parser.add_argument("--smooth", type=int, default=1, help="evaluations per moving average (1: none)")
    args = parser.parse_args()
    if args.smooth < 1:
        parser.error(f"--smooth must be >= 1, got {args.smooth}")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in args.runs:
        label, ep, data = load(run)
        for ax, (metric, title) in zip(axes, PANELS):
            v = trailing_mean(data[metric], args.smooth)
            algorithm = algorithm_of(label)
            color = COLORS.get(algorithm)
            ax.plot(ep, v.mean(1), color=color, label=f"{label} ({v.shape[1]} seeds)",
                    linestyle="-" if label == algorithm else "--")  # a variant: its algorithm's colour, dashed
            ax.fill_between(ep, np.percentile(v, 10, axis=1), np.percentile(v, 90, axis=1), color=color, alpha=0.2)
            ax.set_title(title)
            ax.set_xlabel("training episode")
    axes[0].legend()
    for ax in axes[:2]:
        ax.set_ylim(-0.02, 1.02)
    window = f"; trailing mean of {args.smooth} evaluations" if args.smooth > 1 else ""
    fig.suptitle("Evaluation on 30 random training maps every 100 episodes "
                 f"(mean, 10th-90th percentile across seeds{window})")
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
