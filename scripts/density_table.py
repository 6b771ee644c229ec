"""Density at equal trip length: the verdict tables, as markdown, from eval.py's eval.json of the
band level sets (results/levels/README.md, "Density at equal trip length"):

    python scripts/density_table.py results/eval/v2_density/eval.json > results/tables_v2_density.md

* per agent and scenario: goal rate, collision rate and SPL, mean across seeds ± the Student t 95%
  interval (the map-aware reference, which has no seeds: its episode means ± their 95% interval);
* per agent and metric, the slope against density ρ: each seed's least-squares slope over the
  scenarios (their densities from Table I), then the mean of the seeds' slopes ± its t 95% interval
  (the reference: the least-squares slope of its means, its interval from the means' standard errors,
  each half its 95% interval / 1.96, normal);
* TAO-TD3's collision advantage over TD3 and over SAC (the other's collision rate − TAO-TD3's, so
  > 0 is fewer collisions for TAO-TD3) per scenario, Welch 95% across seeds as
  `scripts/compare_runs.py`; and whether it widens from the sparsest to the densest scenario: the
  difference of differences, computed from each seed's densest − sparsest change (the other agent's
  mean change − TAO-TD3's, Welch 95%), and the same for the seeds' slopes.

The scenarios are the files' static ones (no moving obstacles), in order of density; several files (of the
same episodes) are read side by side.
"""
from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np

from jaxnav.env import levels
from jaxnav.env.scenarios import SCENARIOS, split_name
from jaxnav.rl.statistics import Z95, across_seeds, welch

METRICS = ("goal_rate", "collision_rate", "spl")
TITLES = {"goal_rate": "goal rate", "collision_rate": "collision rate", "spl": "SPL"}
LABELS = {"tao_td3": "TAO-TD3", "td3": "TD3", "sac": "SAC", "td3_stacked": "stacked-window TD3",
          "tao_td3 history=1": "TAO-TD3 at H = 1"}
REFERENCE = "reference (map-aware, not learned)"
PER = 0.1  # slopes per +0.1 of density


def density(name: str) -> float:
    return float(SCENARIOS[split_name(name)[0]][2])


def label(agent: str) -> str:
    if agent.startswith("ppo steps="):
        return f"PPO (rejax), {int(agent.split('=')[1]) / 1e6:.1f}M steps"
    return LABELS.get(agent, agent)


def load(paths: list[str]) -> tuple[list[str], dict, dict, dict]:
    """-> (scenarios by density, {agent: {scenario: {metric: (seeds,)}}}, {scenario: reference summary},
    {scenario: planning})."""
    agents, ref, planning, first = {}, {}, {}, None
    for path in paths:
        with open(path) as f:
            report = json.load(f)
        if first is None:
            first = report
        elif (report["episodes"], report["seed"], report.get("levels")) != (first["episodes"], first["seed"],
                                                                             first.get("levels")):
            raise SystemExit(f"{path}: not the same episodes as {paths[0]}")
        for env, per_agent in report["results"].items():
            for agent, r in per_agent.items():
                agents.setdefault(agent, {})[env] = {m: np.asarray(v, np.float64) for m, v in r["per_seed"].items()}
        for env, r in report.get("reference", {}).items():
            ref[env] = r["summary"]
        planning.update(report.get("planning", {}))
    envs = sorted({e for a in agents.values() for e in a if SCENARIOS[split_name(e)[0]][1] == 0}, key=density)
    return envs, agents, ref, planning


def slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares slope of each row of y (seeds, scenarios) against x (scenarios,), per PER."""
    xc = x - x.mean()
    return (y - y.mean(-1, keepdims=True)) @ xc / (xc @ xc) * PER


def cell(s: dict) -> str:
    return f"{s['mean']:.3f} ± {s['ci95']:.3f}"


def ref_cell(summary: dict) -> tuple[float, float]:
    """The reference's mean and its 95% half-width (the larger side of its interval)."""
    mean = summary["mean"]
    return mean, max(mean - summary["low"], summary["high"] - mean)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("eval", nargs="+", help="eval.json of the band level sets (eval.py --levels)")
    args = p.parse_args(argv)
    envs, agents, ref, planning = load(args.eval)
    x = np.array([density(e) for e in envs])
    names = list(agents)
    with open(args.eval[0]) as f:
        head = json.load(f)
    print("# Density at equal trip length (world v2)\n")
    files = head.get("levels", {})
    print(f"From `python scripts/density_table.py {' '.join(args.eval)}`: {head['episodes']} episodes per scenario "
          f"(evaluation seed {head['seed']}), " + ("on the level files below (results/levels/README.md)" if files else
                                                   "on the seed's episodes (no level files)") +
          ". Mean across seeds ± Student t 95% interval; the map-aware reference (one set of episodes, no seeds) "
          "± its 95% interval over episodes (Wilson for rates).\n")
    print("| scenario | ρ | levels | solvable | median ℓ̂ (m) | level file | its filter: ℓ̂ band (m), acceptance |")
    print("|---|---|---|---|---|---|---|")
    for e in envs:
        pl = planning.get(e, {})
        share = pl.get("solvable_share", {})
        band = ""
        if e in files and os.path.isfile(files[e]):
            filt = levels.load(files[e])[1].get("filter")
            band = (f"[{filt['band'][0]:g}, {filt['band'][1]:g}], {filt['in_band']} of {filt['candidates']} "
                    f"candidates ({filt['acceptance']:.1%})") if filt else "none"
        print(f"| {e} | {density(e):.2f} | {share.get('n', '')} | {share.get('solvable', '')} | "
              f"{pl.get('shortest_path_median', math.nan):.2f} | {files.get(e, '')} | {band} |")
    for m in METRICS:
        print(f"\n## {TITLES[m]}\n")
        print("| agent | " + " | ".join(f"{e} (ρ {density(e):.2f})" for e in envs) +
              f" | slope per +{PER} ρ (95%) |")
        print("|---" * (len(envs) + 2) + "|")
        for a in names:
            y = np.stack([agents[a][e][m] for e in envs], -1)
            cells = [cell(across_seeds(agents[a][e][m])) for e in envs]
            s = across_seeds(slopes(x, y))
            print(f"| {label(a)} (n={y.shape[0]}) | " + " | ".join(cells) + f" | {s['mean']:+.3f} ± {s['ci95']:.3f} |")
        if all(e in ref for e in envs):
            means, halves = zip(*(ref_cell(ref[e][m]) for e in envs))
            xc = x - x.mean()
            w = xc / (xc @ xc) * PER
            slope, half = float(w @ np.array(means)), float(Z95 * math.sqrt(np.sum((w * np.array(halves) / Z95) ** 2)))
            print("| map-aware reference | " + " | ".join(f"{mu:.3f} ± {h:.3f}" for mu, h in zip(means, halves)) +
                  f" | {slope:+.3f} ± {half:.3f} |")
    print("\nSlope: each seed's least-squares slope of the metric over the four scenarios' densities, then the "
          "mean of the seeds' slopes ± its Student t 95% interval (n − 1 degrees of freedom); a slope below 0 "
          "clear of 0 is the metric falling with density at equal trip length. The reference's: the slope of "
          "its four means, the interval from their standard errors (95% half-width / 1.96), normal.")
    if "tao_td3" not in agents:
        return 0
    tao = agents["tao_td3"]
    lo, hi = envs[0], envs[-1]
    print("\n## TAO-TD3's collision advantage\n")
    others = [a for a in ("td3", "sac") if a in agents]
    print("Other agent's collision rate − TAO-TD3's (> 0: TAO-TD3 collides less), Welch 95% across seeds.\n")
    print("| scenario | " + " | ".join(f"{label(o)} − TAO-TD3" for o in others) + " |")
    print("|---" * (len(others) + 1) + "|")
    for e in envs:
        print(f"| {e} | " + " | ".join("{:+.3f} ± {:.3f}".format(*welch(tao[e]["collision_rate"],
                                                                         agents[o][e]["collision_rate"]))
                                       for o in others) + " |")
    print(f"\nDoes it widen with density? Difference of differences: ({hi} − {lo}) of the advantage, from each "
          f"seed's {hi} − {lo} change in collision rate (the other agent's mean change − TAO-TD3's, Welch 95%); "
          f"and the slope of the advantage per +{PER} ρ (the other agent's mean seed slope − TAO-TD3's, Welch "
          "95%). Widens: > 0 with the interval clear of 0.\n")
    print(f"| against | advantage at {lo} | advantage at {hi} | difference of differences | slope of the advantage "
          "| verdict |\n|---|---|---|---|---|---|")
    y_tao = np.stack([tao[e]["collision_rate"] for e in envs], -1)
    for o in others:
        y_o = np.stack([agents[o][e]["collision_rate"] for e in envs], -1)
        a_lo = welch(tao[lo]["collision_rate"], agents[o][lo]["collision_rate"])
        a_hi = welch(tao[hi]["collision_rate"], agents[o][hi]["collision_rate"])
        dd = welch(y_tao[:, -1] - y_tao[:, 0], y_o[:, -1] - y_o[:, 0])
        ds = welch(slopes(x, y_tao), slopes(x, y_o))
        verdict = ("widens" if dd[0] - dd[1] > 0 else "narrows" if dd[0] + dd[1] < 0
                   else "cannot be told from constant")
        print(f"| {label(o)} | {a_lo[0]:+.3f} ± {a_lo[1]:.3f} | {a_hi[0]:+.3f} ± {a_hi[1]:.3f} | "
              f"{dd[0]:+.3f} ± {dd[1]:.3f} | {ds[0]:+.3f} ± {ds[1]:.3f} | {verdict} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
