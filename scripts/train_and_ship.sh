#!/usr/bin/env bash
# One ten-seed run of a world's protocol, trained (or resumed) and shipped into results/:
#   bash scripts/train_and_ship.sh WORLD RUNS_DIR NAME [train.py flags, e.g. --algo td3 --backbone separate]
# trains 10 seeds x 10,000 episodes on training-WORLD into RUNS_DIR/NAME unless its policy is
# already exported (--resume continues an interrupted run), copies config.json, metrics.csv,
# train_log.csv and stdout.log (its run folder written RUNS/WORLD/NAME) to results/runs/WORLD/NAME/
# (when RUNS_DIR is elsewhere) and the
# policy to results/policies/WORLD/NAME/. Used by scripts/reproduce_v1.sh and reproduce_v2.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
world=$1 runs=$2 name=$3
shift 3
out="$runs/$name"
if [ ! -f "$out/policy/policy.json" ]; then
  mkdir -p "$out"
  python train.py "$@" --seeds 10 --env "training-$world" --out "$out" --resume 2>&1 | tee -a "$out/stdout.log"
fi
if [ "$runs" != "results/runs/$world" ]; then
  mkdir -p "results/runs/$world/$name"
  cp "$out/config.json" "$out/metrics.csv" "$out/train_log.csv" "results/runs/$world/$name/"
  # the log names the run folder: written as RUNS/WORLD/NAME, no path of this machine in the repository
  if [ -f "$out/stdout.log" ]; then sed "s#${runs%/}/#RUNS/$world/#g" "$out/stdout.log" > "results/runs/$world/$name/stdout.log"; fi
fi
rm -rf "results/policies/$world/$name"
mkdir -p "results/policies/$world"
cp -r "$out/policy" "results/policies/$world/$name"
