"""The geometry of each world's maps, measured on generated maps with `jaxnav.env.mapstats`:

    python scripts/world_stats.py --maps 300 --reach-maps 2500 --out results/worlds.md  # every scenario
    python scripts/world_stats.py --calibrate                 # v1's area scales (covered = ρ)

Per scenario: the obstacles' median solidity (area / hull area), median deepest pocket and the
share with a pocket deeper than 0.5 m; the covered fraction of the map (union inside the map,
rasterised at 5 cm) against ρ; obstacles left out for want of a clear placement; and the share of
maps whose goal is reachable, with its Wilson 95% interval: some point within `goal_radius` of the
goal connected to the start in the free space of the UAV disk's centre among the static obstacles
(dynamic ones dropped), by exact geometry (`mapstats.reachable`: shapely buffers, conservative by
at most 0.24 mm for the 0.2 m disk). The reachability sample (`--reach-maps`, 2,500 by default:
±2 points at 95% for any share) extends the geometry sample (`--maps`): the first maps are shared.
The v1 targets (SPEC §2, issue 11) are checked on `training-v1` and the script exits 1 if they fail.
"""
from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np

import jaxnav
from jaxnav.env import mapstats, scenarios, worlds
from jaxnav.env.mapstats import provenance
from jaxnav.rl.statistics import wilson  # the one Wilson interval (scipy's)

TARGETS = {"median solidity <=": 0.70, "median deepest pocket >=": 0.8, "share of pockets > 0.5 m >=": 0.60}
COVER_TOLERANCE = 0.02
def sample_maps(name: str, num_maps: int, seed: int, **overrides):
    """num_maps reset states of a scenario (keys from `seed`), as NumPy."""
    env, params = jaxnav.make(name, **overrides)
    keys = jax.random.split(jax.random.PRNGKey(seed), num_maps)
    _, states = jax.jit(jax.vmap(env.reset_env, in_axes=(0, None)))(keys, params)
    return params, jax.tree.map(np.asarray, jax.device_get(states))


def stats(name: str, num_maps: int, seed: int, cell: float, reach_maps: int) -> dict:
    params, every = sample_maps(name, max(num_maps, reach_maps), seed)  # the keys' split is prefix-stable
    st = jax.tree.map(lambda a: a[:num_maps], every)
    polys = [p for i in range(num_maps) for p in mapstats.polygons(st, i)]
    sol = np.array([mapstats.solidity(p) for p in polys])
    pocket = np.array([mapstats.deepest_pocket(p) for p in polys])
    cov = mapstats.covered(st, params.map_size, cell)
    expected = num_maps * (params.num_static + params.num_dynamic)
    t0 = time.perf_counter()
    reach = [mapstats.reachable(mapstats.polygons(every, i, static_only=True), params.map_size, params.uav_radius,
                                every.pos[i], every.goal[i], params.goal_radius) for i in range(reach_maps)]
    reach_s = time.perf_counter() - t0
    return {
        "scenario": name, "rho": params.density, "obstacles": len(polys),
        "solidity": float(np.median(sol)), "pocket": float(np.median(pocket)),
        "pocket>0.5": float(np.mean(pocket > 0.5)), "covered": float(cov.mean()),
        "covered_ci": float(1.96 * cov.std(ddof=1) / np.sqrt(num_maps)),
        "left_out": 1.0 - len(polys) / expected, "reachable": float(np.mean(reach)),
        "reachable_ci": wilson(int(np.sum(reach)), reach_maps), "reach_s": reach_s,
        "vertices": f"{params.min_vertices}-{params.max_vertices}",
    }


def calibrate(name: str, num_maps: int, seed: int, cell: float, iters: int = 8) -> tuple[float, float]:
    """The area scale whose mean covered fraction is ρ (secant on common random maps)."""
    params = jaxnav.make(name)[1]
    f = lambda c: mapstats.covered(sample_maps(name, num_maps, seed, area_scale=c)[1], params.map_size,
                                   cell).mean() - params.density
    c0, c1 = 1.0, 1.5
    f0, f1 = f(c0), f(c1)
    for _ in range(iters):
        if abs(f1) < 1e-3 or f1 == f0:
            break
        c0, c1, f0 = c1, c1 - f1 * (c1 - c0) / (f1 - f0), f1
        f1 = f(c1)
    return c1, f1 + params.density


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--maps", type=int, default=300, help="maps per scenario")
    p.add_argument("--reach-maps", type=int, default=2500,
                   help="maps per scenario for reachability (2,500: a 95%% interval of at most ±2 points)")
    p.add_argument("--seed", type=int, default=2024, help="seed of the maps (not one the evaluation uses)")
    p.add_argument("--cell", type=float, default=0.05, help="raster cell, m")
    p.add_argument("--versions", nargs="+", default=list(worlds.WORLDS))
    p.add_argument("--calibrate", action="store_true", help="print v1's area scales instead")
    p.add_argument("--out", default=None, help="also write the table (markdown) here")
    args = p.parse_args(argv)

    if args.calibrate:
        for name in scenarios.scenario_names("v1"):
            c, cov = calibrate(name, args.maps, args.seed, args.cell)
            print(f"{name}: area_scale {c:.3f} -> covered {cov:.4f} (rho {jaxnav.make(name)[1].density})", flush=True)
        return 0

    cols = ["scenario", "vertices", "obstacles", "solidity", "pocket", "pocket>0.5", "rho", "covered",
            "left_out", "reachable"]
    start = time.perf_counter()
    reach_s, n_scen = 0.0, 0
    tol = mapstats.buffer_excess(jaxnav.make("training-v1")[1].uav_radius) * 1000
    lines = [f"`python scripts/world_stats.py --maps {args.maps} --reach-maps {args.reach_maps} --seed {args.seed}`"
             f" ({provenance()})", "",
             f"Geometry on {args.maps} maps per scenario (covered fraction on a {args.cell * 100:.0f} cm raster); "
             f"reachability on {args.reach_maps} maps per scenario (the first {min(args.maps, args.reach_maps)} "
             f"are the geometry's), exact (shapely buffers of the static obstacles by the UAV radius, "
             f"conservative by at most {tol:.2f} mm), with its Wilson 95% interval.", "",
             "| scenario | vertices | obstacles | median solidity | median deepest pocket (m) | pockets > 0.5 m "
             "| ρ | covered fraction | left out | goal reachable, exact (shapely), static obstacles only |",
             "|" + "---|" * len(cols)]
    ok = True
    for version in args.versions:
        for name in scenarios.scenario_names(version):
            s = stats(name, args.maps, args.seed, args.cell, args.reach_maps)
            reach_s, n_scen = reach_s + s["reach_s"], n_scen + 1
            lo, hi = s["reachable_ci"]
            lines.append(f"| {s['scenario']} | {s['vertices']} | {s['obstacles']} | {s['solidity']:.2f} "
                         f"| {s['pocket']:.2f} "
                         f"| {s['pocket>0.5']:.0%} | {s['rho']:.2f} | {s['covered']:.3f} ± {s['covered_ci']:.3f} "
                         f"| {s['left_out']:.2%} | {s['reachable']:.1%} [{lo:.1%}, {hi:.1%}] |")
            print(lines[-1], flush=True)
            if version in ("v1", "v2"):  # v2 keeps v1's obstacles, so it must keep its cover too
                ok &= abs(s["covered"] - s["rho"]) <= COVER_TOLERANCE
                if s["scenario"] == "training-v1":
                    ok &= s["solidity"] <= TARGETS["median solidity <="]
                    ok &= s["pocket"] >= TARGETS["median deepest pocket >="]
                    ok &= s["pocket>0.5"] >= TARGETS["share of pockets > 0.5 m >="]
    verdict = ("v1 meets its targets" if ok else "v1 MISSES a target") + (
        f" (training-v1: median solidity <= 0.70, median deepest pocket >= 0.8 m, >= 60% of pockets > 0.5 m;"
        f" every v1 and v2 scenario: covered within ±{COVER_TOLERANCE} of ρ)")
    lines += ["", verdict, "", f"{time.perf_counter() - start:.0f} s in all, of which {reach_s:.0f} s the exact "
              f"reachability ({n_scen} scenarios)."]
    print(verdict)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")
    return 0 if ok or "v1" not in args.versions else 1


if __name__ == "__main__":
    sys.exit(main())
