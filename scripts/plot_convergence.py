"""Goal rate against environment steps and against wall-clock, for every agent trained on a scenario,
ours (train.py's runs) and the peers (scripts/peer_agents.py's runs), with each shipped policy's
Monte Carlo goal rate (eval.py, deterministic action) as a marker at its budget; and the cost
table (wall-clock, environment steps per second).

    python scripts/plot_convergence.py --ours results/runs/v2/{tao_td3,td3,sac,td3_stacked,tao_td3_h1} \
        --peers results/runs/v2_peers/ppo-training-v2 \
        --evals results/eval/v2 results/eval/v2_td3_stacked results/eval/v2_tao_td3_h1 results/eval/v2_ppo \
        --scenario training-v2 --out results/figures/v2/convergence.png --table results/tables_v2_cost.md

The in-training curves are not one measure: ours are the greedy evaluations on 30 training maps
every 100 episodes (metrics.csv), the peers' are their own training episodes with sampled actions
(curve.csv). Only the markers, 3,000 Monte Carlo episodes per seed, compare agents.

Wall-clock: a peer run logs it per chunk (chunks.csv). Ours is rebuilt from the progress lines
(stdout.log), whose rate is episodes per second since the stretch began; a resumed stretch counts
from its checkpoint, so work redone after a stop is not counted twice. Both are on the shared
machine the runs had, under whatever else ran beside them (REPORT's provenance table).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
import warnings
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxnav.env import scenarios
from jaxnav.env.render import ALGO_COLORS
from jaxnav.rl import peers
from jaxnav.rl.policies import policy_name
from jaxnav.rl.reporting import by_episode, run_rows
from jaxnav.rl.statistics import trailing_mean

PEER_COLORS = {"ppo": "black", "ppo_window": "tab:pink", "ppo_tao": "tab:brown",
               "rejax_sac": "tab:olive", "rejax_td3": "tab:cyan"}
_STRETCH = re.compile(r"\((?:resuming at episode (\d+)|--resume: no checkpoint yet, starting at episode 0)\)")
_PROGRESS = re.compile(r"^episode\s+(\d+)/\d+\s+([\d.]+) ep/s")


def _rows(path: str) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def wall_minutes(stdout_log: str) -> dict[int, float]:
    """{episode: minutes of training up to it} from a train.py progress log, over its stretches."""
    stretches, current = [], None
    with open(stdout_log) as f:
        for line in f:
            head = _STRETCH.search(line) if not line.startswith("episode") else None
            if head is not None or (current is None and " -> " in line and "seeds x" in line):
                current = (int(head.group(1) or 0) if head else 0, {})
                stretches.append(current)
                continue
            m = _PROGRESS.match(line)
            if m and current is not None:
                episode, rate = int(m.group(1)), float(m.group(2))
                current[1][episode] = (episode - current[0]) / rate / 60
    minutes, offset = {}, 0.0
    for i, (start, times) in enumerate(stretches):
        end = stretches[i + 1][0] if i + 1 < len(stretches) else max(times, default=start)
        kept = {e: t for e, t in times.items() if e <= end}
        minutes.update({e: offset + t for e, t in kept.items()})
        offset += kept.get(end, max(kept.values(), default=0.0))
    return minutes


def load_ours(run: str) -> dict:
    """A train.py run -> label, steps (K,), minutes (K,), goal (K, seeds)."""
    with open(os.path.join(run, "config.json")) as f:
        config = json.load(f)
    episodes, goal = by_episode(run_rows(run)[1], ["goal_rate"])  # run_rows refuses a sweep's mixed rows
    logged, length = by_episode(_rows(os.path.join(run, "train_log.csv")), ["length"])
    if not np.array_equal(logged, episodes):
        raise ValueError(f"{run}: metrics.csv and train_log.csv log different episodes")
    block = np.diff(np.concatenate([[0], episodes]))
    # train_log's length is the mean over the block's episodes, so steps = length x episodes in the block
    steps = np.cumsum(length["length"] * block[:, None], axis=0).mean(1)
    wall = wall_minutes(os.path.join(run, "stdout.log"))
    return {"label": policy_name(config), "algorithm": config["algorithm"], "seeds": goal["goal_rate"].shape[1],
            "steps": steps, "minutes": np.array([wall.get(int(e), np.nan) for e in episodes]),
            "goal": goal["goal_rate"], "kind": "ours"}


def load_peer(run: str) -> dict:
    """A peer_agents.py run -> label, steps (K,), minutes (K,), goal (K, seeds)."""
    with open(os.path.join(run, "config.json")) as f:
        config = json.load(f)["config"]
    by_step = defaultdict(dict)
    for row in _rows(os.path.join(run, "curve.csv")):
        by_step[int(row["env_steps"])][int(row["seed"])] = float(row["goal_rate"])
    chunks = _rows(os.path.join(run, "chunks.csv"))
    c_steps = np.array([0] + [int(r["env_steps"]) for r in chunks], float)
    c_wall = np.array([0.0] + [float(r["wall_seconds"]) for r in chunks]) / 60
    steps = np.array(sorted(by_step), float)
    seeds = sorted(by_step[int(steps[0])])
    # its policies' name in eval.json, budget aside: `ppo`, `ppo env=dynamic-v2`
    name = policy_name({"format": peers.FORMAT, "algorithm": config["agent"], "env": config["env"],
                        "history": config.get("history")})
    label = config["agent"] + (f" ({config['env']})" if name != config["agent"] else "")
    return {"label": label, "name": name, "algorithm": config["agent"], "seeds": len(seeds), "steps": steps,
            # within a chunk, time is spread evenly over its rows (a chunk is one program)
            "minutes": np.where(steps <= c_steps[-1], np.interp(steps, c_steps, c_wall), np.nan),
            "goal": np.array([[by_step[int(s)][i] for i in seeds] for s in steps]), "kind": "peer",
            "env": config["env"]}


def monte_carlo(eval_dirs: list[str], scenario: str) -> tuple[dict[str, list[tuple[int | None, np.ndarray]]], set]:
    """{policy name without its budget (a run's label): [(budget in steps, or None for a train.py
    run's end; per-seed goal rates)]}, and the (episodes, seed) of the evaluations. A policy name
    met in two folders is a ValueError (its markers would be drawn twice, on one run)."""
    out, seen, episodes = defaultdict(list), {}, set()
    for d in eval_dirs:
        with open(os.path.join(d, "eval.json")) as f:
            ev = json.load(f)
        for name, r in ev["results"].get(scenario, {}).items():
            if name in seen:
                raise ValueError(f"{name!r} is in both {seen[name]} and {d}: give each policy's evaluation once")
            seen[name] = d
            episodes.add((ev["episodes"], ev["seed"]))
            m = re.fullmatch(r"(.+?)(?: steps=(\d+))?", name)
            out[m.group(1)].append((int(m.group(2)) if m.group(2) else None, np.asarray(r["per_seed"]["goal_rate"])))
    if eval_dirs and not seen:
        raise ValueError(f"no evaluation of {scenario} in {' '.join(eval_dirs)}: give --scenario as they name it")
    return out, episodes


def markers(run: dict, mc: dict, scenario: str) -> list[tuple[int | None, np.ndarray]]:
    """The Monte Carlo results of `run`'s policies on the figure's scenario, wherever it trained
    (`mc` holds that scenario's only)."""
    return mc.get(run.get("name", run["label"]), [])


def cost_table(runs: list[dict], mc: dict, scenario: str) -> str:
    lines = [f"| agent | seeds | environment steps per seed | wall-clock for all seeds | steps/s (all seeds) | "
             f"Monte Carlo goal on {scenario} (mean ± sd across seeds) |", "|---|---|---|---|---|---|"]
    for r in runs:
        done = ~np.isnan(r["minutes"])
        steps, minutes = r["steps"][done][-1], r["minutes"][done][-1]
        cells = [f"{g.mean():.3f} ± {g.std(ddof=1):.3f}" + (f" at {b / 1e6:.1f}M" if b else "")
                 for b, g in markers(r, mc, scenario)]
        lines.append(f"| {r['label']} | {r['seeds']} | {steps / 1e6:.2f}M | {minutes:.0f} min | "
                     f"{steps * r['seeds'] / (minutes * 60):,.0f} | {'; '.join(cells) or '–'} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ours", nargs="*", default=[], help="train.py run folders")
    p.add_argument("--peers", nargs="*", default=[], help="peer_agents.py run folders")
    p.add_argument("--evals", nargs="*", default=[], help="eval.py output folders (eval.json) for the markers")
    p.add_argument("--scenario", default="training-v2", help="the markers' scenario (default: %(default)s)")
    p.add_argument("--smooth", type=int, default=5, help="curve rows per trailing mean (default: %(default)s)")
    p.add_argument("--out", required=True, help="the figure (.png)")
    p.add_argument("--table", help="also write the cost table (markdown) here")
    args = p.parse_args(argv)
    if args.smooth < 1:
        p.error(f"--smooth must be >= 1, got {args.smooth}")
    if not args.ours and not args.peers:
        p.error("give at least one run folder (--ours or --peers)")
    try:
        args.scenario = scenarios.full_name(args.scenario)
        runs = [load_ours(r) for r in args.ours] + [load_peer(r) for r in args.peers]
        mc, evaluated = monte_carlo(args.evals, args.scenario)
    except ValueError as err:
        p.error(str(err))
    if len(evaluated) > 1:
        p.error(f"the evaluations are of different episodes (episodes, seed): {sorted(evaluated)}")
    what = (f"{next(iter(evaluated))[0]:,} episodes per seed (evaluation seed {next(iter(evaluated))[1]})"
            if evaluated else "none given")
    fig, axes = plt.subplots(1, 2, figsize=(14, 5), sharey=True)
    for r in runs:
        color = ALGO_COLORS.get(r["algorithm"]) or PEER_COLORS.get(r["algorithm"])
        # ours solid, a variant of ours (settings not the defaults) dotted in its algorithm's colour,
        # peers dashed, a peer trained on another scenario dash-dotted
        plain = r["label"] == r["algorithm"]
        style = ("--" if plain else "-.") if r["kind"] == "peer" else ("-" if plain else ":")
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a row no seed finished an episode in: a gap
            mean = np.nanmean(trailing_mean(r["goal"], args.smooth), axis=1)
        for ax, x in zip(axes, (r["steps"], r["minutes"])):
            ax.plot(x, mean, style, color=color, label=f"{r['label']} ({r['seeds']} seeds)")
        for budget, goal in markers(r, mc, args.scenario):
            i = len(r["steps"]) - 1 if budget is None else int(np.searchsorted(r["steps"], budget))
            if i >= len(r["steps"]) or np.isnan(r["minutes"][i]):
                print(f"note: {r['label']}'s marker at {budget} steps is past its curve's logged wall-clock; "
                      "not drawn (its cost-table cell stays)", file=sys.stderr)
                continue
            for ax, x in zip(axes, (r["steps"][i], r["minutes"][i])):
                ax.errorbar(x, goal.mean(), yerr=goal.std(ddof=1), fmt="o", color=color, ms=7, mec="black",
                            capsize=3, zorder=5)
    axes[0].set_xlabel("environment steps per seed")
    axes[1].set_xlabel("wall-clock minutes, all seeds together (2-core CPU, shared)")
    axes[0].set_ylabel("goal rate")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"Lines: in-training goal rate (ours: greedy, 30 maps per 100 episodes; peers: their sampled "
                 f"training episodes), trailing mean of {args.smooth} rows.\nMarkers: Monte Carlo on "
                 f"{args.scenario}, {what}, deterministic action (mean ± sd across seeds).",
                 fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    table = cost_table(runs, mc, args.scenario)
    print(table)
    if args.table:
        with open(args.table, "w") as f:
            f.write(f"# Cost of each agent (written by scripts/plot_convergence.py)\n\n{table}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
