"""Train TAO-TD3, TD3 or SAC, all seeds at once:  python train.py --seeds 10

Every hyperparameter is a flag with the paper's value as its default (see --help).
A sweep trains a grid of continuous settings times the seeds in one program:
    python train.py --algo td3 --seeds 2 --sweep actor_lr=1e-4,3e-4 critic_lr=1e-4,3e-4
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import jax

from jaxnav.rl import agents, distributed
from jaxnav.rl.experiment import RunConfig, run

distributed.use_every_core()  # before any jax computation

_DEFAULT_HP = agents.HParams()
_SKIP = {"algorithm", "obs_dim", "action_dim"}
# Settings whose default is None, so their type cannot be read off the default.
_FLAG_TYPES = {"replay_extra_slots": int, "target_entropy": float}


def _parse_tuple(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.replace(",", " ").split())


def _parse_sweep(items: list[str] | None) -> dict:
    """['actor_lr=1e-4,3e-4', ...] -> {'actor_lr': [0.0001, 0.0003], ...}"""
    sweep = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not name or not values.strip():
            raise ValueError(f"--sweep {item!r}: expected NAME=VALUE,VALUE,... (e.g. actor_lr=1e-4,3e-4)")
        if name in sweep:
            raise ValueError(f"--sweep names {name} twice")
        try:
            sweep[name] = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise ValueError(f"--sweep {item!r}: values must be numbers") from None
    return sweep


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="tao_td3", choices=[*agents.ALGORITHMS, "all"],
                   help="algorithm (default: tao_td3; all: the paper's three in turn, "
                        + ", ".join(agents.PAPER_ALGORITHMS)
                        + "; td3_stacked: TD3 on the flattened window of --history observations, ours)")
    p.add_argument("--seeds", type=int, default=10, help="seeds trained together under vmap (paper: 10)")
    p.add_argument("--episodes", type=int, default=10_000, help="episodes per seed (paper: 10,000)")
    p.add_argument("--env", default="training",
                   help="training scenario (Table I), with its world version (training-v0, training-v1, "
                        "training-v2); a bare name means the latest version (default: training, i.e. training-v2)")
    p.add_argument("--out", default=None, help="run folder (default results/runs/ALGO-TIMESTAMP)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--eval-every", type=int, default=100, help="episodes between evaluations (paper: 100)")
    p.add_argument("--chunk-episodes", type=int, default=None,
                   help="episodes per compiled program, its evaluations inside, a checkpoint after each (a multiple "
                        "of --eval-every; default: the largest multiple up to 1,000); results do not depend on it")
    p.add_argument("--eval-episodes", type=int, default=30, help="maps per evaluation (paper: 30)")
    p.add_argument("--seed", type=int, default=0,
                   help="base PRNG seed; seed i uses fold_in(PRNGKey(SEED), i) (default: 0)")
    p.add_argument("--sweep", nargs="+", default=None, metavar="NAME=V1,V2",
                   help="train the grid of these continuous settings x --seeds in one program, e.g. "
                        f"actor_lr=1e-4,3e-4 critic_lr=1e-4,3e-4 (settings: {', '.join(agents.TUNABLE)}); "
                        "CSV rows and policy/ folders are keyed by configuration")
    distributed.add_arguments(p)
    hp = p.add_argument_group("hyperparameters (defaults: the paper's Table III / SPEC §7)")
    for field in dataclasses.fields(agents.HParams):
        if field.name in _SKIP:
            continue
        default = getattr(_DEFAULT_HP, field.name)
        kind = _FLAG_TYPES.get(field.name) or (_parse_tuple if isinstance(default, tuple) else type(default))
        hp.add_argument("--" + field.name.replace("_", "-"), type=kind, default=None, dest="hp_" + field.name,
                        metavar=field.name.upper(),
                        help=f"{field.metadata['doc']}; default: {default}")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        distributed.initialize_from(args)
    except (ValueError, ConnectionError) as err:
        print(f"error: {err}", file=sys.stderr)
        return distributed.exit_code(2)
    overrides = {k[3:]: v for k, v in vars(args).items() if k.startswith("hp_") and v is not None}
    algos = list(agents.PAPER_ALGORITHMS) if args.algo == "all" else [args.algo]
    stamp = time.strftime("%Y%m%d-%H%M%S")
    runs = []
    try:  # every run's settings are checked before the first one trains
        sweep = _parse_sweep(args.sweep)
        if args.out is None and jax.process_count() > 1:
            raise ValueError("--out is needed with several processes: one run folder that every host sees")
        for algo in algos:
            if args.out is None:
                out = os.path.join("results", "runs", f"{algo}-{stamp}")
            else:
                out = args.out if len(algos) == 1 else os.path.join(args.out, algo)
            config = RunConfig(algorithm=algo, seeds=args.seeds, episodes=args.episodes, env=args.env,
                               eval_every=args.eval_every, chunk_episodes=args.chunk_episodes,
                               eval_episodes=args.eval_episodes, seed=args.seed,
                               hp=overrides, sweep=sweep)
            config.validate()
            runs.append((config, out))
        for config, out in runs:
            run(config, out, resume=args.resume)
            if distributed.is_main():
                print(f"policies exported to {os.path.join(out, 'policy')}")
    except (ValueError, FileNotFoundError, FileExistsError, FloatingPointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return distributed.exit_code(2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
