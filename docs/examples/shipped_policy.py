"""Load a shipped policy and evaluate it from Python, on the same episodes as eval.py.

    python docs/examples/shipped_policy.py --policy results/policies/v2/tao_td3 --env dynamic-v2 --episodes 100

Works for jaxnav's own agents and for peer policies (e.g. results/policies/v2_peers/ppo-training-v2/
policy_5242880), which jaxnav flies without the library that trained them.
"""
import argparse
import os

import jax

import jaxnav
from jaxnav.rl import policies, rollouts, statistics

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default=os.path.join(ROOT, "results", "policies", "v2", "tao_td3"))
    p.add_argument("--env", default="dynamic-v2")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seeds", type=int, default=None, help="the first N seeds of the file (default: all)")
    args = p.parse_args(argv)

    hp, stacked, meta = policies.load_policies(args.policy)  # stacked: a leading seed axis
    if args.seeds:
        stacked = jax.tree.map(lambda x: x[: args.seeds], stacked)
    env, params = jaxnav.make(args.env)
    keys = rollouts.episode_keys(0, args.episodes)  # eval.py --seed 0: the same maps, starts and goals
    per_episode = rollouts.evaluate(env, params, hp, stacked, keys)  # arrays (seeds, episodes)
    per_seed = statistics.seed_metrics(per_episode, float(params.dt))
    name = policies.policy_name(meta)
    for metric in ("goal_rate", "collision_rate", "timeout_rate"):
        s = statistics.across_seeds(per_seed[metric])
        print(f"{name} on {args.env}, {args.episodes} episodes: {metric} {s['mean']:.3f} ± {s['ci95']:.3f} "
              f"({s['n']} seeds)")


if __name__ == "__main__":
    main()
