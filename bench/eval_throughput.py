"""Monte Carlo evaluation speed: seconds for N episodes of one scenario for one policy and for all
of a folder's seeds at once (sharded over the host devices, as eval.py does), after compilation,
and the projected time of the paper's whole protocol (3 algorithms x 10 seeds x 5 scenarios x
3,000 episodes) from the all-seeds time.

    python bench/eval_throughput.py                        # 3,000 episodes, shipped policies
    python bench/eval_throughput.py --episodes 1000 --compare

Episode lengths decide the cost, so trained policies are timed where `results/policies/v2/ALGO`
(eval.py's default folder) exists; otherwise freshly initialised ones, which crash early and are flagged "untrained".
`--compare` also times one seed in the previous scheme, batches of `--slots` episodes that each
wait for their longest episode (`rollouts.rollouts`), in the same process.
"""
from __future__ import annotations

import argparse
import os

import jax
import numpy as np

import jaxnav
from jaxnav.cli.evaluate import DEFAULT_POLICIES
from jaxnav.rl import agents, distributed, policies, rollouts
from jaxnav.timing import median_time

distributed.use_every_core()  # as eval.py


def load(algo: str, root: str):
    path = os.path.join(root, algo)
    if os.path.exists(os.path.join(path, "policy.json")):
        hp, stacked, meta = policies.load_policies(path)
        return hp, stacked, "trained", meta
    hp = agents.HParams(algorithm=algo)
    keys = jax.random.split(jax.random.PRNGKey(0), 10)
    untrained = jax.vmap(lambda k: policies.policy_params(agents.init(k, hp).params, hp))(keys)
    return hp, untrained, "untrained", {"world": jaxnav.env.worlds.LATEST}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--env", default="training")
    ap.add_argument("--algos", nargs="+", default=list(agents.ALGORITHMS))
    ap.add_argument("--policies", default=DEFAULT_POLICIES)
    ap.add_argument("--slots", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--compare", action="store_true", help="also time fixed batches (rollouts)")
    args = ap.parse_args()

    keys = rollouts.episode_keys(0, args.episodes)
    print(f"# jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} cpus; "
          f"{args.episodes} episodes of {args.env}, {args.slots} slots; medians of {args.repeats}")
    print(f"{'algo':>8} {'policy':>9} {'mean len':>9} {'1 seed s':>9} {'batched s':>10} {'seeds':>6} "
          f"{'all seeds s':>12} {'protocol min':>13}")
    total = 0.0
    for algo in args.algos:
        hp, every, kind, meta = load(algo, args.policies)
        env, params = jaxnav.make(policies.scenarios_for([args.env], meta)[0])  # bare: the policy's world
        stacked = jax.tree.map(lambda x: x[:1], every)
        run = lambda s: rollouts.evaluate(env, params, hp, s, keys, slots=args.slots)
        mean_len = float(np.mean(run(stacked)["length"]))
        t_stream = median_time(run, stacked, repeats=args.repeats)
        n_seeds = jax.tree.leaves(every)[0].shape[0]
        t_all = median_time(run, every, repeats=args.repeats)
        t_batch = float("nan")
        if args.compare:
            pol = policies.policy_fn(hp, jax.tree.map(lambda x: x[0], stacked))
            batched = jax.jit(lambda k: rollouts.episode_metrics(rollouts.rollouts(env, params, pol, k, hp.history)))
            chunks = [keys[i:i + args.slots] for i in range(0, len(keys), args.slots)]
            t_batch = median_time(lambda: [jax.block_until_ready(batched(c)) for c in chunks], repeats=args.repeats)
        protocol = t_all * 10 / n_seeds * 5 * 3000 / args.episodes / 60  # 10 seeds x 5 scenarios
        total += protocol
        print(f"{algo:>8} {kind:>9} {mean_len:>9.1f} {t_stream:>9.2f} {t_batch:>10.2f} {n_seeds:>6} {t_all:>12.2f} "
              f"{protocol:>13.1f}", flush=True)
    print(f"# whole protocol, projected from these: {total:.1f} min")


if __name__ == "__main__":
    main()
