"""Export the policies of a run's latest checkpoint (e.g. of a run that was stopped early):

    python scripts/export_policy.py results/runs/td3 results/policies/v0/td3

Writes OUT/policy.json and OUT/params.msgpack (actor + shared backbone, every seed); policy.json
records how many episodes the policies were trained for.
"""
import argparse
import json
import os

from jaxnav.rl.experiment import Run, RunConfig, export_policy, load_checkpoint


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run")
    parser.add_argument("out")
    args = parser.parse_args()
    with open(os.path.join(args.run, "config.json")) as f:
        config = RunConfig.from_json(json.load(f))
    runner = Run(config)
    ts = load_checkpoint(args.run, runner.initial_state())
    export_policy(args.out, config, ts)
    print(f"exported {config.algorithm}, {config.seeds} seeds after {int(ts.episode[0])} episodes to {args.out}")


if __name__ == "__main__":
    main()
