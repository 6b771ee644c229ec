"""How do the Monte Carlo episodes end? A census of collisions and timeouts (issue 11, part 2).

    python scripts/census.py --policies results/policies/v0 --env static3 --episodes 1000 --seed 0 \
        --policy-seed 0 --out results/eval/census.json

For one training seed (--policy-seed) of each algorithm's policy folder, plays the evaluation
episodes of eval.py (the same maps, starts, goals and noise: keys from --seed alone) with
`jaxnav.rl.census.record_episodes` and classes every end with `jaxnav.rl.census.classify`:

* each collision by the visibility of the obstacle hit over the last H = 20 observations before it:
  continuous, wraparound (seen, lost, seen again: the paper's Fig. 1), late, lost, never; and wall
  (the map boundary), counted apart;
* each timeout as looping (came back to one place in >= 3 separate runs of steps, >= 20 steps
  after it was there, within 0.5 m) or not.

Prints a markdown table per scenario and algorithm and writes counts and per-episode labels as
JSON. A bare scenario name means the world the policy was trained on; `all` its five scenarios.
One compiled program per (world version, algorithm): the scenario's params are traced.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time

import jax
import numpy as np

import jaxnav
from jaxnav.rl import agents, census, distributed, policies, rollouts

COLUMNS = ("goal",) + census.COLLISION_CLASSES + census.TIMEOUT_CLASSES


@functools.partial(jax.jit, static_argnames=("env", "hp", "max_steps"))
def _record(policy_params, env_params, keys, env, hp, max_steps):
    return census.record_episodes(env, env_params, policies.policy_fn(hp, policy_params), keys, hp.history,
                                  max_steps=max_steps)


def record(env, env_params, hp, policy_params, keys, batch: int) -> census.Record:
    """All episodes of `keys`, `batch` at a time (the last batch padded), episodes sharded over the
    local devices -> Record of NumPy arrays with a leading (E,) axis."""
    E = keys.shape[0]
    B = min(batch, E)
    sharding = distributed.seed_sharding(B)
    parts = []
    for lo in range(0, E, B):
        chunk = keys[lo:lo + B]
        n = chunk.shape[0]
        if n < B:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], B - n, axis=0)])
        rec = _record(policy_params, env_params, jax.device_put(chunk, sharding), env, hp,
                      int(env_params.max_steps_in_episode))
        parts.append(jax.tree.map(lambda x: np.asarray(x)[:n], jax.device_get(rec)))
    return jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


def path_length(rec: census.Record) -> np.ndarray:
    """(E,) metres flown per episode (a timeout that barely moved stalled rather than looped)."""
    steps = np.linalg.norm(np.diff(rec.pos, axis=1), axis=-1)  # (E, T)
    return np.where(np.arange(steps.shape[1]) < rec.length[:, None], steps, 0.0).sum(1)


def main(argv: list[str] | None = None) -> int:
    from jaxnav.cli import evaluate as eval_cli  # eval.py's: check_request, the shipped policies

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=[eval_cli.DEFAULT_POLICIES],
                   help="policy folder, run folder, or folder of them per algorithm; several as in eval.py")
    p.add_argument("--algos", nargs="+", default=list(agents.PAPER_ALGORITHMS))
    p.add_argument("--env", nargs="+", default=["static3"],
                   help="scenarios; bare: the policy's world; versioned (static3-v0); all / all-v0 / all-v1 / all-v2")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (eval.py's): fixes the episodes")
    p.add_argument("--policy-seed", type=int, default=0, help="which training seed of each policy folder")
    p.add_argument("--history", type=int, default=20, help="observations before a collision that are classed")
    p.add_argument("--radius", type=float, default=0.5, help="revisit radius, m")
    p.add_argument("--gap", type=int, default=20,
                   help="a revisit is of a position held at least this many steps before")
    p.add_argument("--count", type=int, default=3, help="separate returns that make a timeout looping")
    p.add_argument("--loop-rule", choices=("anchor", "union"), default="anchor", help="see census.classify")
    p.add_argument("--batch", type=int, default=500, help="episodes per compiled call")
    p.add_argument("--out", default=os.path.join("results", "eval", "census.json"))
    args = p.parse_args(argv)

    try:
        if args.episodes < 1 or args.batch < 1:
            raise ValueError("--episodes and --batch must be >= 1")
        found = eval_cli.check_request(args.env, args.algos, args.policies)
        if not found:
            raise FileNotFoundError(f"no policies for {', '.join(args.algos)} in {', '.join(args.policies)}")
        loaded = {}
        for algo, folder in found.items():
            hp, stacked, meta = policies.load_policies(folder)
            seeds = jax.tree.leaves(stacked)[0].shape[0]
            if not 0 <= args.policy_seed < seeds:
                raise ValueError(f"--policy-seed must lie in [0, {seeds}) for {folder}, got {args.policy_seed}")
            one = jax.tree.map(lambda x: x[args.policy_seed], stacked)
            loaded[algo] = (hp, one, meta, policies.scenarios_for(args.env, meta))
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    keys = np.asarray(rollouts.episode_keys(args.seed, args.episodes))
    settings = {k: getattr(args, k)
                for k in ("episodes", "seed", "policy_seed", "history", "radius", "gap", "count", "loop_rule")}
    report = {**settings, "policies": found, "results": {}}
    rows = []
    for algo, (hp, one, meta, targets) in loaded.items():
        print(f"{algo}: seed {args.policy_seed} of {found[algo]}, trained on world {policies.policy_world(meta)}; "
              f"census on {', '.join(targets)}", file=sys.stderr)
    for name in dict.fromkeys(n for *_, targets in loaded.values() for n in targets):
        env, env_params = jaxnav.make(name)
        for algo, (hp, one, meta, targets) in loaded.items():
            if name not in targets:
                continue
            t0 = time.time()
            rec = record(env, env_params, hp, one, keys, args.batch)
            out = census.classify(rec, args.history, args.radius, args.gap, args.count, args.loop_rule)
            report["results"].setdefault(name, {})[algo] = {
                "counts": out["counts"], "labels": out["labels"].tolist(), "slot": out["slot"].tolist(),
                "length": rec.length.tolist(), "returns": out["returns"].tolist(),
                "path_length": np.round(path_length(rec), 3).tolist(), "seconds": time.time() - t0}
            rows.append((name, algo, out["counts"]))
            print(f"{name} {algo}: {time.time() - t0:.1f} s", file=sys.stderr, flush=True)

    print(f"\n{args.episodes} episodes per scenario (evaluation seed {args.seed}), policy seed {args.policy_seed}; "
          f"collisions by the hit obstacle's visibility over the last {args.history} observations, timeouts "
          f"looping when back within {args.radius} m of one place (>= {args.gap} steps later) {args.count}+ times\n")
    head = ["scenario", "algo", "goal", "collisions", *census.COLLISION_CLASSES, "timeouts", "looping", "not looping"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name, algo, c in rows:
        collisions = sum(c[k] for k in census.COLLISION_CLASSES)
        timeouts = c["looping"] + c["not_looping"]
        cells = [name, algo, c["goal"], collisions, *(c[k] for k in census.COLLISION_CLASSES), timeouts,
                 c["looping"], c["not_looping"]]
        print("| " + " | ".join(str(x) for x in cells) + " |")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    distributed.use_every_core()  # before any jax computation: the episodes are sharded over the cores
    sys.exit(main())
