"""The conservative lattice (`jaxnav.env.planning`) against the exact check (`mapstats.reachable`,
shapely) on random maps of every v0/v1 scenario, and what world v2's conditioning does to v1.

    python scripts/planning_check.py --maps 1000 --v2-maps 10000 > results/planning_check.md

Part 1, per v0/v1 scenario on `--maps` maps (static obstacles only): the share the exact check
calls open, the share the lattice calls open at 100 nodes (`planning.NODES`) and at v2's 64, the
lattice's open maps that the exact check calls closed (must be 0), and the lattice's open share of
the exact-open maps (its over-closing), with Wilson 95% intervals.
Part 2, per v2 scenario on `--v2-maps` maps drawn with the keys of v1's: the share kept exactly as
v1 drew it, started from v1's goal draw instead, given a goal on a lattice node (no candidate
hit), closer than `min_start_goal_dist`, with the obstacles dropped; the start-goal distance of
v1 and v2; and the covered fraction (obstacles are v1's, so it moves only with the dropped maps).
"""
from __future__ import annotations

import argparse
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav.env import mapstats, planning, worlds
from jaxnav.env.mapstats import provenance
from jaxnav.rl.statistics import wilson  # the one Wilson interval (scipy's)


def sample(name: str, n: int, seed: int, chunk: int = 2000):
    env, params = jaxnav.make(name)
    f = jax.jit(jax.vmap(env.sample_level, in_axes=(0, None)))
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    parts = [f(keys[i:i + chunk], params) for i in range(0, n, chunk)]
    return params, jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


def lattice_open(lvs, params, nodes: int, chunk: int = 2000) -> np.ndarray:
    f = jax.jit(jax.vmap(lambda lv: planning.reachable(lv, params, nodes)))
    n = lvs.start.shape[0]
    return np.concatenate([np.asarray(f(jax.tree.map(lambda x: x[i:i + chunk], lvs))) for i in range(0, n, chunk)])


def share(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def part1(n: int, seed: int) -> None:
    print(f"## The lattice against the exact check, {n:,} maps per scenario (seed {seed})\n")
    print("| scenario | exact open, % | lattice open (100 nodes), % | lattice open (64 nodes), % "
          "| lattice open, exact closed | lattice open / exact open (100 nodes), % | (64 nodes), % |")
    print("|---|---|---|---|---|---|---|")
    for version in ("v0", "v1"):
        for s in jaxnav.SCENARIOS:
            name = f"{s}-{version}"
            params, lvs = sample(name, n, seed)
            l100, l64 = lattice_open(lvs, params, planning.NODES), lattice_open(lvs, params, 64)
            lv = jax.tree.map(np.asarray, lvs.replace(noise_key=jnp.zeros(n)))
            exact = np.array([mapstats.reachable(mapstats.polygons(lv, i, static_only=True), float(params.map_size),
                                                 float(params.uav_radius), lv.start[i], lv.goal[i],
                                                 float(params.goal_radius)) for i in range(n)])
            e = int(exact.sum())
            print(f"| {name} | {share(e, n)} | {share(int(l100.sum()), n)} | {share(int(l64.sum()), n)} "
                  f"| {int((l100 & ~exact).sum())} + {int((l64 & ~exact).sum())} "
                  f"| {share(int((l100 & exact).sum()), e)} | {share(int((l64 & exact).sum()), e)} |", flush=True)
    print("\n'lattice open, exact closed' counts the 100-node and the 64-node lattice's; both must be 0.\n")


def part2(n: int, seed: int, covered_maps: int) -> None:
    print(f"## World v2 against v1 on the same keys, {n:,} maps per scenario (seed {seed})\n")
    print("| scenario | kept as v1, % | started at v1's goal, % | goal on a node, % | closer than min distance, % "
          "| obstacles dropped, % | start-goal m, v1 | v2 | covered, v1 | v2 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in jaxnav.SCENARIOS:
        params, v1 = sample(f"{s}-v1", n, seed)
        _, v2 = sample(f"{s}-v2", n, seed)
        s1, g1, s2, g2 = (np.asarray(a) for a in (v1.start, v1.goal, v2.start, v2.goal))
        kept = np.all(s1 == s2, 1) & np.all(g1 == g2, 1)
        swapped = np.all(s2 == g1, 1)
        node = g2 / planning.spacing(params, worlds.V2_NODES) - 0.5
        on_node = np.all(np.abs(node - np.round(node)) < 1e-3, 1)
        d1, d2 = np.linalg.norm(g1 - s1, axis=1), np.linalg.norm(g2 - s2, axis=1)
        short = d2 < params.min_start_goal_dist - 1e-5
        dropped = ~np.asarray(v2.active).any(1) & np.asarray(v1.active).any(1)
        m = covered_maps
        maps = lambda lv: SimpleNamespace(pos=np.asarray(lv.start[:m]), **{k: np.asarray(getattr(lv, k)[:m]) for k in
                                          ("active", "dynamic", "num_vertices", "centres", "shapes")})
        cov = [mapstats.covered(maps(lv), float(params.map_size)).mean() for lv in (v1, v2)]
        pct = lambda x: share(int(x.sum()), n)
        print(f"| {s}-v2 | {pct(kept)} | {pct(swapped)} | {pct(on_node)} | {pct(short)} | {pct(dropped)} "
              f"| {d1.mean():.2f} | {d2.mean():.2f} | {cov[0]:.3f} | {cov[1]:.3f} |", flush=True)
    print(f"\nCovered fraction: the union of the obstacles inside the map, rasterised at 5 cm, mean of the first "
          f"{covered_maps} maps. Start-goal distance: mean.\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", type=int, default=1000, help="maps per v0/v1 scenario for the exact check")
    p.add_argument("--v2-maps", type=int, default=10000, help="maps per v2 scenario")
    p.add_argument("--covered-maps", type=int, default=500, help="maps whose covered fraction is rasterised")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    t0 = time.time()
    print("# Planning check: the conservative lattice, the exact check, and world v2\n")
    print(f"{provenance()}. Command: `python scripts/planning_check.py --maps {a.maps} --v2-maps {a.v2_maps} "
          f"--covered-maps {a.covered_maps} --seed {a.seed}`.\n")
    part1(a.maps, a.seed)
    part2(a.v2_maps, a.seed + 1, a.covered_maps)
    print(f"Took {(time.time() - t0) / 60:.1f} min.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
