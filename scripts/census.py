"""How do the Monte Carlo episodes end? A census of collisions and timeouts (issues 11 and 35).

    python scripts/census.py --policies results/policies/v0 --env static3 --episodes 1000 --seed 0 \
        --policy-seed 0 --out results/eval/census.json
    python scripts/census.py --policies results/policies/v2 --algos tao_td3 --env dynamic-v2 \
        --references reference clairvoyant --episodes 100 --table census.md --out census.json

For one training seed (--policy-seed) of each algorithm's policy folder (ours or a peer's, as in
eval.py), and with --references for the map-aware reference (`jaxnav.env.reference`) and the
clairvoyant one (`jaxnav.env.clairvoyant`), plays the evaluation episodes of eval.py (the same
maps, starts, goals, noise and obstacle motion: keys from --seed alone) with
`jaxnav.rl.census.record_episodes` and classes every end with `jaxnav.rl.census.classify`:

* each collision by the visibility of the obstacle hit over the last H = 20 observations before it:
  continuous, wraparound (seen, lost, seen again: the paper's Fig. 1), late, lost, never; and wall
  (the map boundary), counted apart;
* each obstacle collision also by whether the obstacle was static or moving, whose motion closed
  more of the gap on the fatal step (the UAV's or the obstacle's: `census.step_clearances`), and
  whether the obstacle lay inside the sensor's sector (range and ±fov) on the step before
  (`census.sector_slots`; geometric, unlike "visible", which means the first hit of a beam);
* each timeout as looping (came back to one place in >= 3 separate runs of steps, >= 20 steps
  after it was there, within 0.5 m) or not.

Prints two markdown tables per scenario and agent (the classes; the static/moving x who closed the
gap x sector split), writes them to --table if given, and writes counts and per-episode labels
and closings (m) as JSON. A bare scenario name means the world the policy was trained on (the
latest world for the references alone); `all` its five scenarios; the references run on every
scenario of the census. One compiled program per (world version, agent): the scenario's params are
traced.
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
from jax.sharding import PartitionSpec

import jaxnav
from jaxnav.env import level_plans, worlds
from jaxnav.rl import agents, census, distributed, policies, rollouts

COLUMNS = ("goal",) + census.COLLISION_CLASSES + census.TIMEOUT_CLASSES
REFERENCES = ("reference", "clairvoyant")  # --references: the map-aware one and the clairvoyant one


@functools.partial(jax.jit, static_argnames=("env", "controller", "slots", "max_steps", "sharding"))
def _stream(policy_params, plans, env_params, keys, env, controller, slots, max_steps, sharding):
    """Each device records its own block of episodes (rows of keys and plans) through `slots` slots."""
    def block(policy_params, plans, env_params, keys):
        starts = rollouts.episode_starts(env, env_params, keys, min(slots, keys.shape[0]))
        if controller == "reference":
            actor = rollouts.reference_actor(env_params, plans)
        elif controller == "clairvoyant":
            actor = rollouts.clairvoyant_actor(env, env_params, plans, keys, starts[1], max_steps)
        else:
            actor = census.as_actor(policies.policy_fn(controller, policy_params), controller.history)
        return census.stream_records(env, env_params, actor, keys, slots, max_steps=max_steps, starts=starts)

    same, rows = PartitionSpec(), sharding.spec
    return distributed.on_each_device(block, sharding, (same, rows, same, rows))(policy_params, plans, env_params, keys)


def record(env, env_params, controller, keys, slots: int, plans=None) -> census.Record:
    """All episodes of `keys` (E, 2), split into one block per local device (padded by repeating
    the last episode), each device's recorded through `slots` slots that refill as soon as an
    episode ends (`census.stream_records`) -> Record of NumPy arrays with a leading (E,) axis.
    `controller`: a policy's (hp, params of one seed), or a name of `REFERENCES`, which flies
    `plans` (`reference_plans`, (E,))."""
    E = keys.shape[0]
    D = len(jax.devices())
    n = -(-E // D) * D
    pad = lambda x: np.concatenate([x, np.repeat(x[-1:], n - E, axis=0)]) if n > E else x
    sharding = distributed.seed_sharding(n)
    hp, policy_params = (controller, None) if isinstance(controller, str) else controller
    plans = None if plans is None else jax.device_put(jax.tree.map(pad, plans), sharding)
    rec = _stream(policy_params, plans, env_params, jax.device_put(pad(keys), sharding), env, hp,
                  min(slots, n // sharding.mesh.size), int(env_params.max_steps_in_episode), sharding)
    return jax.tree.map(lambda x: np.asarray(x)[:E], jax.device_get(rec))


def reference_plans(env, env_params, keys):
    """The map-aware reference's plan of every episode's level -> `reference.Plan` (E,), NumPy:
    the levels and plans of `rollouts.evaluate_reference` (`rollouts.episode_levels`,
    `level_plans.reference_plans`)."""
    return level_plans.reference_plans(env_params, rollouts.episode_levels(env, env_params, keys))


def _metres(x) -> list:
    """(E,) float -> list rounded to 0.1 mm, nan as None (JSON)."""
    return [None if not np.isfinite(v) else round(float(v), 4) for v in np.asarray(x, np.float64)]


def path_length(rec: census.Record) -> np.ndarray:
    """(E,) metres flown per episode (a timeout that barely moved stalled rather than looped)."""
    steps = np.linalg.norm(np.diff(rec.pos, axis=1), axis=-1)  # (E, T)
    return np.where(np.arange(steps.shape[1]) < rec.length[:, None], steps, 0.0).sum(1)


def main(argv: list[str] | None = None) -> int:
    from jaxnav.cli import evaluate as eval_cli  # eval.py's: check_request, the shipped policies

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=[eval_cli.DEFAULT_POLICIES],
                   help="policy folder, run folder, or folder of them per algorithm; several as in eval.py")
    p.add_argument("--algos", nargs="*", default=list(agents.PAPER_ALGORITHMS),
                   help="algorithms (ours or peers'); none: the references alone")
    p.add_argument("--references", nargs="*", choices=REFERENCES, default=None,
                   help="also the map-aware reference and/or the clairvoyant one; the flag alone: both")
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
    p.add_argument("--batch", type=int, default=500,
                   help="parallel slots per device (each takes the next episode as soon as its own ends)")
    p.add_argument("--out", default=os.path.join("results", "eval", "census.json"))
    p.add_argument("--table", default=None, help="also write the printed markdown tables to this file")
    args = p.parse_args(argv)
    refs = list(REFERENCES) if args.references == [] else list(dict.fromkeys(args.references or []))

    try:
        if args.episodes < 1 or args.batch < 1:
            raise ValueError("--episodes and --batch must be >= 1")
        census.check_settings(args.history, args.radius, args.gap, args.count, args.loop_rule)  # before any flight
        found = eval_cli.check_request(args.env, args.algos, args.policies)
        if not found and not refs:
            raise FileNotFoundError(f"no policies for {', '.join(args.algos)} in {', '.join(args.policies)}")
        loaded = {}
        for algo, folder in found.items():
            hp, stacked, meta = policies.load_policies(folder)
            seeds = jax.tree.leaves(stacked)[0].shape[0]
            if not 0 <= args.policy_seed < seeds:
                raise ValueError(f"--policy-seed must lie in [0, {seeds}) for {folder}, got {args.policy_seed}")
            one = jax.tree.map(lambda x: x[args.policy_seed], stacked)
            loaded[algo] = ((hp, one), meta, policies.scenarios_for(args.env, meta))
        if refs:  # every scenario of the census; bare names the latest world when there are no policies
            targets = [n for *_, t in loaded.values() for n in t] or policies.scenarios_for(
                args.env, {"world": worlds.LATEST})
            for name in refs:
                loaded[name] = (name, {}, list(dict.fromkeys(targets)))
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    keys = np.asarray(rollouts.episode_keys(args.seed, args.episodes))
    settings = {k: getattr(args, k)
                for k in ("episodes", "seed", "policy_seed", "history", "radius", "gap", "count", "loop_rule")}
    report = {**settings, "references": refs, "policies": found, "results": {}}
    rows = []
    for algo, (_, meta, targets) in loaded.items():
        what = (f"seed {args.policy_seed} of {found[algo]}, trained on world {policies.policy_world(meta)}"
                if algo in found else "not learned")
        print(f"{algo}: {what}; census on {', '.join(targets)}", file=sys.stderr)
    for name in dict.fromkeys(n for *_, targets in loaded.values() for n in targets):
        env, env_params = jaxnav.make(name)
        plans = None
        for algo, (controller, meta, targets) in loaded.items():
            if name not in targets:
                continue
            t0 = time.time()
            if isinstance(controller, str) and plans is None:  # one plan per level, for both references
                plans = reference_plans(env, env_params, keys)
            rec = record(env, env_params, controller, keys, args.batch, plans if isinstance(controller, str) else None)
            out = census.classify(rec, args.history, args.radius, args.gap, args.count, args.loop_rule)
            report["results"].setdefault(name, {})[algo] = {
                "counts": out["counts"], "split": out["split"], "labels": out["labels"].tolist(),
                "slot": out["slot"].tolist(), "motion": out["motion"].tolist(), "mover": out["mover"].tolist(),
                "sector": out["sector"].tolist(), "closed_uav": _metres(out["closed_uav"]),
                "closed_obstacle": _metres(out["closed_obstacle"]), "clear_before": _metres(out["clear_before"]),
                "length": rec.length.tolist(), "returns": out["returns"].tolist(),
                "path_length": np.round(path_length(rec), 3).tolist(), "seconds": time.time() - t0}
            rows.append((name, algo, out["counts"], out["split"]))
            print(f"{name} {algo}: {time.time() - t0:.1f} s", file=sys.stderr, flush=True)

    lines = [f"{args.episodes} episodes per scenario (evaluation seed {args.seed}), policy seed {args.policy_seed}; "
             f"collisions by the hit obstacle's visibility over the last {args.history} observations, timeouts "
             f"looping when back within {args.radius} m of one place (>= {args.gap} steps later) {args.count}+ times",
             ""]
    head = ["scenario", "agent", "goal", "collisions", *census.COLLISION_CLASSES, "timeouts", "looping", "not looping"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, algo, c, _ in rows:
        collisions = sum(c[k] for k in census.COLLISION_CLASSES)
        timeouts = c["looping"] + c["not_looping"]
        cells = [name, algo, c["goal"], collisions, *(c[k] for k in census.COLLISION_CLASSES), timeouts,
                 c["looping"], c["not_looping"]]
        lines.append("| " + " | ".join(str(x) for x in cells) + " |")
    lines += ["", "Collisions by the obstacle hit (static or moving), whose motion closed more of the gap on the "
              "fatal step (the UAV's or the obstacle's) and whether the obstacle lay inside the sensor's sector "
              "(range and field of view) on the step before; walls apart", ""]
    split = [c for c in census.SPLIT_CLASSES if c != "wall"]
    head = ["scenario", "agent", "collisions", *(c.replace("/", " · ") for c in split), "wall"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, algo, c, sp in rows:
        cells = [name, algo, sum(c[k] for k in census.COLLISION_CLASSES), *(sp[k] for k in split), sp["wall"]]
        lines.append("| " + " | ".join(str(x) for x in cells) + " |")
    print("\n" + "\n".join(lines))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"\nwrote {args.out}")
    if args.table:
        os.makedirs(os.path.dirname(args.table) or ".", exist_ok=True)
        with open(args.table, "w") as f:
            f.write("\n".join(lines) + "\n")
        print(f"wrote {args.table}")
    return 0


if __name__ == "__main__":
    distributed.use_every_core()  # before any jax computation: the episodes are sharded over the cores
    sys.exit(main())
