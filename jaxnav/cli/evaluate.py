"""Monte Carlo evaluation of trained policies:  python eval.py --episodes 3000 --env dynamic

Every algorithm and seed meets the same episodes (keys from --seed alone). Writes
OUT/eval.json and OUT/eval.csv (per seed and across seeds) and prints a table like the paper's.
Each level is first planned on its static obstacles (jaxnav.env.planning): whether it is solvable
(conservative: a level called closed may be open), its shortest path ℓ̂, hence SPL and the goal
rate among the solvable episodes. A map-aware reference (jaxnav.env.reference: not learned, no
sensor, blind to moving obstacles) flies the same episodes as its own row (--no-reference: not).
`--clairvoyant` adds, on scenarios with moving obstacles, the clairvoyant reference (jaxnav.env.clairvoyant:
the map and the obstacles' future known), a UAV holding still, the share of episodes proven
avoidable (some controller survived them) and every row's rates among those.
`--levels FILE ...` evaluates on the maps of level files (scripts/save_levels.py, results/levels/)
instead, each file's scenario, with the per-step noise of --seed: a file saved with the same seed
gives the numbers of the seeded run.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys

import jaxnav
from jaxnav.env import clairvoyant, levels, reference, scenarios
from jaxnav.rl import agents, distributed, evaluation, peers, policies, statistics

distributed.use_every_core()  # before any jax computation

SHIPPED_WORLD = "v2"  # the world whose policies eval.py and the scripts use by default
SHIPPED = os.path.join("results", "policies", SHIPPED_WORLD)  # in the git repository: results/policies/<world>/<algo>/
TABLE_PLANNING = ("spl", "goal_rate_solvable")  # printed; eval.json also has goal_rate_unsolvable
REFERENCE_ALGO = "reference"  # its `algo` in eval.csv
REFERENCE_LABEL = reference.NAME  # its row in the printed table
CLAIRVOYANT_LABEL = clairvoyant.NAME
HOLDING_LABEL = "holding still (v = 0, ω = 0)"


def shipped_policies() -> str:
    """The folder of the shipped policies: `results/policies/<world>` beside the package's parent
    folder (the clone's root) when it exists, so that any working directory inside the clone finds
    them, written relative to the working directory (so that eval.json names no machine's path);
    else the same path relative to the working directory."""
    clone = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    beside = os.path.join(clone, SHIPPED)
    return os.path.relpath(beside) if os.path.isdir(beside) else SHIPPED


DEFAULT_POLICIES = shipped_policies()


@dataclasses.dataclass
class Request:
    """What one run evaluates, checked and loaded (`load_request`)."""
    policies: dict          # report name -> policy folder
    loaded: dict            # report name -> (hp, stacked params (S, ...), policy.json)
    targets: dict           # report name -> the versioned scenarios it is evaluated on
    episodes: int | dict    # per scenario; level files of different sizes: {scenario: levels}
    seed: int
    reference: bool
    level_sets: dict        # scenario -> (level file, levels), with --levels
    clairvoyant: bool = False  # the ceiling among moving obstacles (--clairvoyant)

    def scenarios(self) -> list[str]:
        """Every scenario some policy is evaluated on, in order."""
        return list(dict.fromkeys(n for names in self.targets.values() for n in names))


def share_note() -> str:
    return ("planning.reachable on the level's static obstacles, conservative (True proves a level "
            "solvable; one called closed may be open): SPL and goal_rate_solvable are over the episodes "
            "called solvable")


def find_policies(root: str, algos: list[str]) -> dict[str, str]:
    """name -> policy folder, the name being the algorithm with the settings it was trained with
    where they are not the defaults (`policies.policy_name`: `tao_td3`, `tao_td3 history=1`), or
    for each configuration of a sweep `ALGO LABEL` (e.g. `td3 actor_lr=0.0001`). `root` may be a
    policy folder, a run folder (root/policy), a sweep's policy folder (with sweep.json), a peer
    run folder (`scripts/peer_agents.py`: one root/policy_STEPS per budget, each named by its
    steps) or a folder of those, one per algorithm (root/ALGO or root/ALGO/policy)."""
    def policies_in(path) -> dict[str, str]:
        for cand in (path, os.path.join(path, "policy")):
            if os.path.exists(os.path.join(cand, "policy.json")):
                with open(os.path.join(cand, "policy.json")) as f:
                    return {policies.policy_name(json.load(f)): cand}
            if os.path.exists(os.path.join(cand, "sweep.json")):
                with open(os.path.join(cand, "sweep.json")) as f:
                    sweep = json.load(f)
                return {f"{sweep['algorithm']} {c['label']}": os.path.join(cand, c["label"]) for c in sweep["configs"]}
        budgets = [d for d in os.listdir(path) if d.startswith("policy_") and peers.is_peer_folder(
            os.path.join(path, d))] if os.path.isdir(path) else []
        out = {}
        for d in budgets:
            with open(os.path.join(path, d, "policy.json")) as f:
                meta = json.load(f)
            if d != f"policy_{meta.get('env_steps')}":  # the name says the budget; a copy or a rename would not
                raise ValueError(f"{os.path.join(path, d)} holds the policy at {meta.get('env_steps')} steps: a peer "
                                 "run's policy folder is named policy_<its env_steps>")
            out[policies.policy_name(meta)] = os.path.join(path, d)
        return dict(sorted(out.items(), key=lambda item: int(item[1].rsplit("_", 1)[1])))

    single = policies_in(root)
    if single:
        return single
    found = {}
    for algo in algos:
        found.update(policies_in(os.path.join(root, algo)))
    return found


def other_policies(roots: list[str], algos: list[str]) -> str:
    """", which holds policies of ALGO, ...: pass --algos ..." when `roots` hold policies of other
    algorithms than `algos` (eval.py's default --algos leaves the peers out), else ""."""
    allowed = list(agents.ALGORITHMS + peers.ALGORITHMS)
    try:
        others = sorted({policies.algorithm_of(n) for n in check_request([], allowed, roots)} - set(algos))
    except (ValueError, FileNotFoundError):
        return ""
    return f", which holds policies of {', '.join(others)}: pass --algos {' '.join(others)}" if others else ""


def how_to_train(algo: str) -> str:
    """The command that trains policies of `algo`, for an error or a note."""
    if algo in peers.ALGORITHMS:
        return f"`python scripts/peer_agents.py --agent {algo} --out RUNS/{algo}`"
    return f"`python train.py --algo {algo} --seeds 10` (then --policies results/runs/<run>)"


def check_request(env_names: list[str], algos: list[str], roots: str | list[str]) -> dict[str, str]:
    """Raise on an unknown scenario (`all`, `all-vN` allowed) or algorithm, a missing policy
    folder, or two folders of the same name -> the policy folders found in `roots` (one
    folder or several) for `algos` (name -> folder; may be empty)."""
    for name in env_names:
        if scenarios.split_name(name)[0] != "all":
            scenarios.full_name(name)  # raises on an unknown scenario
    allowed = agents.ALGORITHMS + peers.ALGORITHMS
    unknown = [a for a in algos if a not in allowed]
    if unknown:
        raise ValueError(f"unknown algorithm(s) {unknown}; allowed: {', '.join(allowed)}")
    found = {}
    for root in [roots] if isinstance(roots, str) else roots:
        if not os.path.isdir(root):
            # The default folder is missing when run outside a clone (e.g. a pip install): say where it is.
            where = (f": the shipped policies are {SHIPPED} in the git repository; run inside a clone of it, "
                     "or pass --policies FOLDER") if root == DEFAULT_POLICIES else ""
            raise FileNotFoundError(f"no policy folder {root!r}{where}")
        for name, folder in find_policies(root, algos).items():
            if policies.algorithm_of(name) not in algos:
                continue
            if name in found and os.path.realpath(found[name]) != os.path.realpath(folder):
                raise ValueError(f"two policy folders are both {name!r}: {found[name]} and {folder}")
            found[name] = folder
    return found


def _nan_to_none(x):
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return None if isinstance(x, float) and x != x else x


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults in the help, except None (an option whose default the help text describes)."""

    def _get_help_string(self, action):
        return action.help if action.default is None else super()._get_help_string(action)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per scenario (default: 3000, the paper's); with --levels: the first N levels of "
                        "each file (default: all)")
    p.add_argument("--env", nargs="+", default=None,
                   help=f"scenarios ({', '.join(jaxnav.SCENARIOS)}); a bare name means the world version each policy "
                        f"was trained on, a versioned one (training-v0) that version; all: the five of the policy's "
                        f"version, all-v0 / all-v1 / all-v2: the five of that version (default: all)")
    p.add_argument("--levels", nargs="+", default=None, metavar="FILE",
                   help="level files (scripts/save_levels.py): evaluate on their maps, each file's scenario, "
                        "instead of --env; step noise still from --seed")
    p.add_argument("--algos", nargs="+", default=list(agents.PAPER_ALGORITHMS),
                   help=f"algorithms to evaluate (allowed: {', '.join(agents.ALGORITHMS)}; and agents of "
                        f"another library, from their peer policy folders: {', '.join(peers.ALGORITHMS)})")
    p.add_argument("--policies", nargs="+", default=[DEFAULT_POLICIES], help="policy folder, run folder (of a sweep: "
                   "each configuration, named ALGO LABEL), or folder of them per algorithm; several side by side. A "
                   "policy trained with other settings than the defaults is named by them, e.g. 'tao_td3 history=1'")
    p.add_argument("--seed", type=int, default=0,
                   help="evaluation seed: fixes every episode's map, start, goal and noise")
    p.add_argument("--out", default=os.path.join("results", "eval"), help="output folder")
    p.add_argument("--reference", action=argparse.BooleanOptionalAction, default=True,
                   help=f"also fly the map-aware reference on the same episodes: the row '{reference.NAME}'")
    p.add_argument("--clairvoyant", action="store_true",
                   help="on scenarios with moving obstacles, also fly the clairvoyant reference and a UAV holding "
                        "still, and report the share of episodes proven avoidable and each row's rates among them "
                        "(costs more than the policies' own evaluation)")
    distributed.add_arguments(p)
    return p.parse_args(argv)


def load_request(args: argparse.Namespace) -> Request:
    """Check the arguments, read the level files and load the policies -> Request; raises
    ValueError or FileNotFoundError on bad input, and says on stderr which algorithms asked for
    have no policies."""
    level_sets = {}  # scenario -> (path, levels)
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.levels and args.env:
        raise ValueError("--levels fixes the scenarios (each file's own); leave out --env")
    for path in args.levels or []:
        lv, meta = levels.load(path)
        levels.check_meta(meta, jaxnav.make(meta["scenario"])[0], path=path)  # fits the scenario's env
        n = levels.num_levels(lv)
        if args.episodes is not None and args.episodes > n:
            raise ValueError(f"--episodes {args.episodes}, but {path} holds {n} levels")
        if meta["scenario"] in level_sets:
            raise ValueError(f"two level files of {meta['scenario']}: {level_sets[meta['scenario']][0]} and {path}")
        level_sets[meta["scenario"]] = (path, levels.take(lv, slice(0, args.episodes or n)))
    env_names = list(level_sets) if args.levels else (args.env or ["all"])
    counts = {name: levels.num_levels(lv) for name, (_, lv) in level_sets.items()}
    episodes = args.episodes
    if episodes is None:
        episodes = 3000 if not counts else next(iter(counts.values())) if len(set(counts.values())) == 1 else counts
    found = check_request(env_names, args.algos, args.policies)
    if not found:
        raise FileNotFoundError(
            f"no trained policies for {', '.join(args.algos)} in {' '.join(args.policies)!r}"
            f"{other_policies(args.policies, args.algos)}. Train them with "
            f"{how_to_train(args.algos[0]) if args.algos else 'train.py'}, or pass --policies a folder that holds them")
    missing = [a for a in args.algos if a not in {policies.algorithm_of(n) for n in found}]
    if missing:
        print(f"note: no policies for {', '.join(missing)} in {' '.join(args.policies)!r} "
              f"(train them with {how_to_train(missing[0])}); evaluating {', '.join(found)}", file=sys.stderr)
    loaded = {a: policies.load_policies(d) for a, d in found.items()}
    targets = {a: policies.scenarios_for(env_names, meta) for a, (_, _, meta) in loaded.items()}
    return Request(policies=found, loaded=loaded, targets=targets, episodes=episodes, seed=args.seed,
                   reference=args.reference, level_sets=level_sets, clairvoyant=args.clairvoyant)


def evaluate_each_scenario(request: Request):
    """-> (scenario, `evaluation.evaluate_scenario`'s result) for each scenario in turn, as each
    is done: the policies evaluated on it, the reference too unless --no-reference."""
    for name in request.scenarios():
        lv = request.level_sets[name][1] if name in request.level_sets else None
        here = {a: v for a, v in request.loaded.items() if name in request.targets[a]}
        yield name, evaluation.evaluate_scenario(name, here, seed=request.seed, levels=lv, reference=request.reference,
                                                 episodes=request.episodes if lv is None else None,
                                                 clairvoyant=request.clairvoyant)


def new_report(request: Request) -> dict:
    """eval.json before any scenario: the request, and a place for each scenario's parts."""
    report = {"episodes": request.episodes, "seed": request.seed, "policies": request.policies, "results": {},
              "planning": {}}
    if request.reference:
        report["reference"] = {}
    if request.clairvoyant:
        report.update(clairvoyant={}, holding_still={}, avoidable={})
    if request.level_sets:
        report["levels"] = {name: path for name, (path, _) in request.level_sets.items()}
    return report


def add_scenario(report: dict, name: str, scenario: dict) -> None:
    """One scenario's parts (`evaluation.evaluate_scenario`) into the report."""
    for part in ("planning", "results", "reference", "clairvoyant", "holding_still", "avoidable"):
        if part in scenario:
            report[part][name] = scenario[part]


def _width(request: Request) -> int:
    labels = [REFERENCE_LABEL] * request.reference + [CLAIRVOYANT_LABEL, HOLDING_LABEL] * request.clairvoyant
    return max(8, *(len(a) for a in labels), *(len(a) for a in request.loaded))


def print_header(request: Request) -> None:
    """Where each policy comes from and goes, then the table's header."""
    for algo, (_, _, meta) in request.loaded.items():
        print(f"{algo}: trained on world {policies.policy_world(meta)}; "
              f"evaluated on {', '.join(request.targets[algo])}")
    columns = statistics.METRICS + TABLE_PLANNING
    width = _width(request)
    print(f"{'env':>12} {'algo':>{width}} {'seeds':>5} " + " ".join(f"{m:>19}" for m in columns) + f" {'solvable':>19}")


def print_scenario(request: Request, name: str, scenario: dict) -> None:
    """The table's rows of one scenario: its planning, each policy (mean ± 95% interval across
    seeds), the reference (Wilson intervals for rates)."""
    columns = statistics.METRICS + TABLE_PLANNING
    width = _width(request)
    share = scenario["planning"]["solvable_share"]
    solvable_cell = f"{share['mean']:.3f} [{share['low']:.3f},{share['high']:.3f}]"
    print(f"{name:>12} planned {share['n']} levels in {scenario['planning']['seconds']:.0f} s: "
          f"{share['solvable']} solvable", flush=True)
    for algo, result in scenario["results"].items():
        summary = result["summary"]
        cells = " ".join(f"{summary[m]['mean']:>10.3f} ±{summary[m]['ci95']:>7.3f}" for m in columns)
        print(f"{name:>12} {algo:>{width}} {summary['goal_rate']['n']:>5} {cells} {solvable_cell:>19}", flush=True)
    def episodes_row(label, summary, note=""):  # a controller without seeds: Wilson intervals for rates
        cells = " ".join(f"{summary[m]['mean']:.3f} [{summary[m]['low']:.3f},{summary[m]['high']:.3f}]"
                         if m in statistics.RATES
                         else f"{summary[m]['mean']:>10.3f} ±{summary[m]['high'] - summary[m]['mean']:>7.3f}"
                         for m in columns)
        print(f"{name:>12} {label:>{width}} {'-':>5} {cells} {solvable_cell:>19}{note}", flush=True)

    if "reference" in scenario:
        blind = scenario["reference"]["blind_to_dynamic_obstacles"]
        episodes_row(REFERENCE_LABEL, scenario["reference"]["summary"], "  (blind to the moving obstacles)" * blind)
    if "avoidable" in scenario:
        episodes_row(CLAIRVOYANT_LABEL, scenario["clairvoyant"]["summary"],
                     f"  ({scenario['clairvoyant']['seconds']:.0f} s)")
        episodes_row(HOLDING_LABEL, scenario["holding_still"]["summary"])
        print_avoidable(name, scenario["avoidable"], width)


def print_avoidable(name: str, avoidable: dict, width: int) -> None:
    """The proven-avoidable share, and each row's goal and collision rates among those episodes."""
    share = avoidable["share"]
    print(f"{name:>12} proven avoidable: {share['avoidable']} of {share['n']} episodes, "
          f"{share['mean']:.3f} [{share['low']:.3f},{share['high']:.3f}]; survived by "
          + ", ".join(f"{c} {k}" for c, k in avoidable["proven_by"].items()), flush=True)
    for row, rates in avoidable["among"].items():
        label = {"clairvoyant": CLAIRVOYANT_LABEL, "reference": REFERENCE_LABEL}.get(row, row)
        if "summary" in rates:  # a policy: mean ± 95% across seeds
            cells = " ".join(f"{rates['summary'][m]['mean']:>10.3f} ±{rates['summary'][m]['ci95']:>7.3f}"
                             for m in ("goal_rate", "collision_rate"))
        else:
            cells = " ".join(f"{rates[m]['mean']:.3f} [{rates[m]['low']:.3f},{rates[m]['high']:.3f}]"
                             for m in ("goal_rate", "collision_rate"))
        print(f"{name:>12} {label:>{width}} among avoidable: goal, collision {cells}", flush=True)


def print_notes(request: Request) -> None:
    """What the table's intervals and columns mean."""
    print("± is the 95% interval across seeds; [low,high] Wilson 95% intervals (the reference has no seeds; "
          "the solvable share is a property of the levels)")
    print(f"solvable: {share_note()}")
    if request.clairvoyant:
        print(f"{CLAIRVOYANT_LABEL}: sampling model-predictive control on the reference's plan with the moving "
              "obstacles' true future (jaxnav.env.clairvoyant); not a learned policy")
        print(f"proven avoidable: {evaluation.AVOIDABLE}")
    if request.reference:
        print(f"{REFERENCE_LABEL}: a planner-follower that knows the static map (jaxnav.env.reference); not a "
              "learned policy, no sensor; on dynamic-* it does not see the moving obstacles")


def csv_rows(report: dict) -> list[dict]:
    """eval.csv's rows: one per scenario, policy and seed (`config`: the rest of the policy's name
    after its algorithm, e.g. a sweep's configuration, `history=1` or a peer's `steps=N`),
    and one per scenario for the reference, and with --clairvoyant the clairvoyant and holding
    still (no seed)."""
    metrics = statistics.METRICS + statistics.PLANNING_METRICS
    swept = any(" " in a for a in report["policies"])
    rows = []
    for name, planned in report["planning"].items():
        share = planned["solvable_share"]["mean"]
        for algo, result in report["results"][name].items():
            per_seed = result["per_seed"]
            for s in range(len(per_seed["goal_rate"])):
                config = {"config": algo.partition(" ")[2]} if swept else {}
                rows.append({"env": name, "algo": policies.algorithm_of(algo), **config, "seed": s,
                             **{m: float(per_seed[m][s]) for m in metrics}, "solvable_share": share})
        for part, algo in (("reference", REFERENCE_ALGO), ("clairvoyant", "clairvoyant"),
                           ("holding_still", "holding_still")):
            if name in report.get(part, {}):
                summary = report[part][name]["summary"]
                config = {"config": ""} if swept else {}
                rows.append({"env": name, "algo": algo, **config, "seed": "",
                             **{m: summary[m]["mean"] for m in metrics}, "solvable_share": share})
    return rows


def write_files(out: str, report: dict) -> None:
    """OUT/eval.json (strict JSON: a metric with no successes is null) and OUT/eval.csv."""
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "eval.json"), "w") as f:
        json.dump(_nan_to_none(report), f, indent=2)
    rows = csv_rows(report)
    with open(os.path.join(out, "eval.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {os.path.join(out, 'eval.json')} and eval.csv")


def _error(err: Exception) -> int:
    print(f"error: {err}", file=sys.stderr)
    return distributed.exit_code(2)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        distributed.initialize_from(args)
    except (ValueError, ConnectionError) as err:
        return _error(err)
    if not distributed.is_main():  # every process evaluates its seeds; process 0 reports
        sys.stdout = open(os.devnull, "w")
    try:
        request = load_request(args)
    except (ValueError, FileNotFoundError) as err:
        return _error(err)
    report = new_report(request)
    print_header(request)
    for name, scenario in evaluate_each_scenario(request):
        add_scenario(report, name, scenario)
        print_scenario(request, name, scenario)
    print_notes(request)
    if distributed.is_main():
        write_files(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
