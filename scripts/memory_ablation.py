"""Does a trained policy use its memory? Evaluate it with its past cut off at test time: TAO-TD3,
the stacked-window TD3, or a peer policy that reads a window (`ppo_window`, `ppo_tao`, a
`policy_STEPS` folder of `scripts/peer_agents.py`).

    python scripts/memory_ablation.py --policies results/policies/v0/tao_td3 --env training static3 dynamic \
        --keep 20 1 --episodes 3000 --out results/eval/memory_ablation.json

With `--keep K` the policy sees only the last K observations of its H-step window, and the older
rows are filled as at reset (eq. 6), with copies of the oldest kept one (`tao.forget_past`). K = 1 is the present
observation alone, what TD3 sees, in a form the policy met at the start of every training
episode; so a change in behaviour is the loss of the past, not an unfamiliar input. (Feeding the
LSTM a shorter sequence instead would also be out of its training distribution.) K = H is the
plain evaluation. Episodes are the evaluation keys of eval.py: the same maps, starts, goals and
noise for every K. Prints a markdown table (mean across seeds ± 95% interval), then, the runs
being paired (the same seeds on the same episodes), the change each cut makes seed by seed (the
fewest kept minus all of them, mean ± the 95% t-interval of the per-seed differences, far
narrower than the two rows' intervals suggest) and the share of episodes won only with the
window and only without it; and writes the per-seed numbers as JSON. `--from FILE` prints the
tables of a JSON written earlier, without evaluating:

    python scripts/memory_ablation.py --from results/eval/memory_ablation_v2_tao_td3.json
"""
import argparse
import json
import os
import sys

import numpy as np

import jaxnav
from jaxnav.cli.evaluate import DEFAULT_POLICIES
from jaxnav.rl import distributed, policies, rollouts, statistics

METRICS = ("goal_rate", "collision_rate", "timeout_rate", "velocity")


def print_scenario(name: str, result: dict) -> None:
    """The table rows of one scenario of the JSON: each K, then the paired change of the fewest kept."""
    kept = sorted((k for k in result if k.isdigit()), key=int, reverse=True)
    for k in kept:
        cells = [f"{s['mean']:.3f} ± {s['ci95']:.3f}" for s in (statistics.across_seeds(result[k][m]) for m in METRICS)]
        print(f"| {name} | {k} | " + " | ".join(cells) + " |", flush=True)
    if len(kept) > 1:
        full, least = kept[0], kept[-1]
        change = [statistics.across_seeds(np.subtract(result[least][m], result[full][m])) for m in METRICS]
        print(f"| {name} | {least} − {full}, paired | "
              + " | ".join(f"{c['mean']:+.3f} ± {c['ci95']:.3f}" for c in change) + " |")
        if "paired" in result:
            won = result["paired"]
            print(f"| {name} | won only with {full} / only with {least} | {won['goal_only_with_full']:.3f} / "
                  f"{won['goal_only_with_least']:.3f} of episodes | | | |", flush=True)


def print_header(policies: str, episodes: int, trained: str = "") -> None:
    print(f"{policies}, {episodes} episodes per scenario{trained}\n")
    print("| scenario | observations kept | " + " | ".join(METRICS) + " |")
    print("|---|---|" + "---|" * len(METRICS))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", default=os.path.join(DEFAULT_POLICIES, "tao_td3"))
    p.add_argument("--env", nargs="+", default=["training", "static3", "dynamic"])
    p.add_argument("--keep", nargs="+", type=int, default=[20, 1], help="observations kept of the window")
    p.add_argument("--episodes", type=int, default=3000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON of the results")
    p.add_argument("--from", dest="source", default=None, help="print the tables of this JSON instead of evaluating")
    args = p.parse_args()
    if args.source:
        with open(args.source) as f:
            out = json.load(f)
        print_header(out["policies"], out["episodes"])
        for name, result in out["results"].items():
            print_scenario(name, result)
        return
    hp, params, meta = policies.load_policies(args.policies)
    window = rollouts.window_length(hp)
    if window < 2:
        sys.exit(f"error: {args.policies} holds {hp.algorithm} policies with a window of {window}; the ablation "
                 "needs one that reads a window (tao_td3 or td3_stacked with --history >= 2, ppo_window, ppo_tao)")
    bad = [k for k in args.keep if not 1 <= k <= window]
    if bad or args.episodes < 1:
        sys.exit(f"error: --keep must lie in [1, {window}] (got {bad}) and --episodes >= 1")
    try:  # every scenario named before any is flown: all (-vN) expands, a bare name is the policy's world
        names = policies.scenarios_for(args.env, meta)
    except ValueError as err:
        sys.exit(f"error: --env: {err}")
    keys = rollouts.episode_keys(args.seed, args.episodes)
    out = {"policies": args.policies, "episodes": args.episodes, "seed": args.seed, "results": {}}
    print_header(args.policies, args.episodes, f": {hp.algorithm} trained with H = {window}")
    for name in names:
        env, env_params = jaxnav.make(name)
        goal = {}
        for h in args.keep:
            per_episode = rollouts.evaluate(env, env_params, hp, params, keys, keep=h)
            per_seed = statistics.seed_metrics(per_episode, float(env_params.dt))
            goal[h] = per_episode["goal"]
            out["results"].setdefault(name, {})[str(h)] = {m: per_seed[m].tolist() for m in METRICS}
        full, least = max(args.keep), min(args.keep)
        if full != least:  # paired: the same episodes, seed by seed
            out["results"][name]["paired"] = {"goal_only_with_full": float(np.mean(goal[full] & ~goal[least])),
                                              "goal_only_with_least": float(np.mean(~goal[full] & goal[least]))}
        print_scenario(name, out["results"][name])
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    distributed.use_every_core()
    main()
