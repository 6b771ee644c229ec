"""Save the levels of a seeded evaluation as a level file:

    python scripts/save_levels.py --env static3-v1 --episodes 3000 --seed 0 --out results/levels/static3-v1.npz

Level i is the map, start, goal, heading and reset-observation noise of evaluation episode i of
`--seed` (`rollouts.episode_levels(env, params, rollouts.episode_keys(seed, n))`, the reset
half of each episode key, as `rollouts.rollouts` splits it). `python eval.py --levels FILE
--seed SEED` evaluates on exactly those maps, with the per-step noise of its own --seed, and
gives the numbers of `python eval.py --env SCENARIO --episodes N --seed SEED` when the seeds agree.

With `--band LO HI`, the levels of one band of shortest-path length (density at equal trip length):

    python scripts/save_levels.py --env static3-v2 --episodes 1000 --seed 0 --band 4.0 5.0 \\
        --out results/levels/static3-v2-band.npz

draws the candidate levels of the seed's episodes 0, 1, 2, ... in order, `--batch` at a time
(memory stays bounded), plans each (`jaxnav.env.level_plans.plan_levels`: solvable, and ℓ̂, the
shortest-path length in metres among the static obstacles) and keeps the first N solvable ones
with LO <= ℓ̂ <= HI, in episode order. The file's meta records the filter: the band, the seed, the
candidates drawn, how many of them lay in the band, the kept candidates' episode indices
(`episode_indices`: level j is episode `episode_indices[j]` of the seed) and the method. The per-step
noise of `eval.py --levels FILE --seed S` is episode j's of seed S, not episode
`episode_indices[j]`'s: the maps are the seed's, the steps' noise the evaluation's.

`--survey` writes nothing: it prints the ℓ̂ distribution of episodes 0 .. N-1 of each `--env`
(several allowed), and the share of them in each 1 m band, which is how a band is chosen from the
levels alone (results/levels/README.md).
"""
from __future__ import annotations

import argparse
import os
import sys

import jax
import numpy as np

import jaxnav
from jaxnav.env import level_plans, levels, scenarios
from jaxnav.rl import rollouts

BAND_METHOD = ("candidates: the seed's episode levels 0, 1, 2, ... in order (rollouts.episode_levels of "
               "rollouts.episode_keys(seed, n), prefix-stable in n); kept: the first N that "
               "jaxnav.env.level_plans.plan_levels calls solvable with LO <= shortest <= HI (shortest = l-hat, "
               "m, the lattice shortest path among the static obstacles), in episode order")
SURVEY_CENTRES = np.arange(3.0, 7.01, 0.5)  # the 1 m bands --survey prints, [c - 0.5, c + 0.5]


def band_levels(env, params, seed: int, n: int, lo: float, hi: float, batch: int, max_candidates: int):
    """The first `n` solvable levels of the seed's episodes with lo <= ℓ̂ <= hi -> (levels (n,),
    their episode indices (n,), their ℓ̂ (n,), candidates drawn, of which in the band). Candidates
    are drawn and planned `batch` at a time; raises ValueError if `max_candidates` do not give n."""
    keys = rollouts.episode_keys(seed, max_candidates)  # episode_keys is prefix-stable: key i is episode i's
    kept, index, length, drawn, in_band = [], [], [], 0, 0
    while sum(len(i) for i in index) < n:
        if drawn >= max_candidates:
            raise ValueError(f"only {sum(len(i) for i in index)} of {drawn} candidates lie in [{lo}, {hi}] m; "
                             f"need {n} (raise --max-candidates or widen the band)")
        stop = min(drawn + batch, max_candidates)
        lv = rollouts.episode_levels(env, params, keys[drawn:stop])
        plans = level_plans.plan_levels(params, lv)
        shortest = np.asarray(plans["shortest"])
        ok = np.asarray(plans["solvable"]) & (shortest >= lo) & (shortest <= hi)
        where = np.flatnonzero(ok)
        kept.append(levels.take(jax.device_get(lv), where))
        index.append(drawn + where)
        length.append(shortest[where])
        in_band += len(where)
        drawn = stop
    index, length = np.concatenate(index)[:n], np.concatenate(length)[:n]
    lv = levels.take(jax.tree.map(lambda *xs: np.concatenate(xs), *kept), slice(0, n))
    return lv, index, length, drawn, in_band


def survey(names: list[str], seed: int, n: int) -> None:
    """Print the ℓ̂ distribution of episodes 0 .. n-1 of each scenario and each 1 m band's share."""
    pooled, shares = [], {}
    print(f"l-hat (m) of the solvable levels among episodes 0-{n - 1} of seed {seed}")
    print("| scenario | solvable | p10 | p25 | median | p75 | p90 |\n|---|---|---|---|---|---|---|")
    for name in names:
        env, params = jaxnav.make(name)
        plans = level_plans.plan_levels(params, rollouts.episode_levels(env, params, rollouts.episode_keys(seed, n)))
        ok = np.asarray(plans["solvable"])
        s = np.asarray(plans["shortest"])[ok]
        pooled.append(s)
        q = np.percentile(s, [10, 25, 50, 75, 90])
        print(f"| {name} | {ok.sum()}/{n} | " + " | ".join(f"{x:.2f}" for x in q) + " |")
        every = np.asarray(plans["shortest"])
        shares[name] = [float(np.mean(ok & (every >= c - 0.5) & (every <= c + 0.5))) for c in SURVEY_CENTRES]
    median = float(np.median(np.concatenate(pooled)))
    print(f"\npooled median of the {len(names)} scenarios: {median:.2f} m; the 1 m band centred on it rounded "
          f"to 0.5 m: [{round(median * 2) / 2 - 0.5:.1f}, {round(median * 2) / 2 + 0.5:.1f}]")
    print("\nshare of all n levels that are solvable with l-hat in the band (the acceptance rate)")
    print("| band (m) | " + " | ".join(names) + " | least |")
    print("|---" * (len(names) + 2) + "|")
    for j, c in enumerate(SURVEY_CENTRES):
        row = [shares[name][j] for name in names]
        print(f"| [{c - 0.5:.1f}, {c + 0.5:.1f}] | " + " | ".join(f"{x:.3f}" for x in row) + f" | {min(row):.3f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", required=True, nargs="+",
                   help=f"scenario (several with --survey); a bare name means the latest world "
                        f"(training = {scenarios.full_name('training')})")
    p.add_argument("--episodes", type=int, default=3000,
                   help="levels to save: evaluation episodes 0 .. N-1 (with --band: the first N in the band; "
                        "with --survey: the episodes surveyed)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed, as eval.py --seed")
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="keep only solvable levels whose shortest path l-hat (m) lies in [LO, HI], the first N "
                        "of the seed's episodes in order")
    p.add_argument("--batch", type=int, default=rollouts.LEVEL_BATCH, help="with --band: candidates drawn at a time")
    p.add_argument("--max-candidates", type=int, default=None,
                   help="with --band: give up after this many candidates (default: 100 N)")
    p.add_argument("--survey", action="store_true",
                   help="write nothing; print the l-hat distribution of episodes 0 .. N-1 of each --env")
    p.add_argument("--out", default=None, help="output .npz (required unless --survey)")
    args = p.parse_args(argv)
    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        names = [scenarios.full_name(e) for e in args.env]
        if args.survey:
            if args.band is not None or args.out is not None:
                raise ValueError("--survey writes nothing: leave out --band and --out")
        else:
            if len(names) != 1:
                raise ValueError(f"one --env per level file, got {len(names)}")
            if args.out is None:
                raise ValueError("--out is required (unless --survey)")
        if args.band is not None:
            if not 0 <= args.band[0] <= args.band[1]:
                raise ValueError(f"--band needs 0 <= LO <= HI, got {args.band}")
            if args.batch < 1:
                raise ValueError(f"--batch must be >= 1, got {args.batch}")
            max_candidates = args.max_candidates or 100 * args.episodes
            if max_candidates < args.episodes:
                raise ValueError(f"--max-candidates {max_candidates} < --episodes {args.episodes}")
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.survey:
        survey(names, args.seed, args.episodes)
        return 0
    name = names[0]
    env, params = jaxnav.make(name)
    command = f"python scripts/save_levels.py --env {name} --episodes {args.episodes} --seed {args.seed}"
    if args.band is None:
        keys = rollouts.episode_keys(args.seed, args.episodes)
        lv = rollouts.episode_levels(env, params, keys)  # the program evaluate runs on these keys
        meta = levels.meta_for(env, name, seed=args.seed, episodes=args.episodes, command=f"{command} --out {args.out}")
        note = ""
    else:
        lo, hi = args.band
        try:
            lv, index, length, drawn, in_band = band_levels(env, params, args.seed, args.episodes, lo, hi,
                                                            args.batch, max_candidates)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        command += f" --band {lo:g} {hi:g} --out {args.out}"
        band = {"band": [lo, hi], "unit": "m of l-hat", "candidates": drawn, "in_band": in_band,
                "acceptance": in_band / drawn, "kept_shortest": {"min": float(length.min()),
                                                                 "median": float(np.median(length)),
                                                                 "max": float(length.max())},
                "episode_indices": [int(i) for i in index], "method": BAND_METHOD}
        meta = levels.meta_for(env, name, seed=args.seed, episodes=args.episodes, command=command,
                               filter=band)
        note = (f"; band [{lo:g}, {hi:g}] m: {in_band} of {drawn} candidates in the band "
                f"({in_band / drawn:.1%}), kept the first {args.episodes} (episodes {index[0]}-{index[-1]})")
    levels.save(args.out, lv, meta)
    print(f"wrote {args.out}: {args.episodes} levels of {name} (seed {args.seed}), "
          f"{os.path.getsize(args.out) / 1e6:.2f} MB{note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
