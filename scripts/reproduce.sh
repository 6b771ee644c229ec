#!/usr/bin/env bash
# Every file of the world-v0 reproduction under results/ from scratch, in order:
#   bash scripts/reproduce.sh [RUNS_DIR]
#
# RUNS_DIR (default results/runs) receives the three training runs with their checkpoints
# (about 120 MB each); only config.json, metrics.csv, train_log.csv and stdout.log (train.py's
# progress lines, from which report_tables.py reads the wall-clock) are committed. Training is
# resumable: rerunning this script continues an interrupted run from its last checkpoint.
# On the 2-core CPU of the report this is many hours (see results/REPORT.md); a GPU machine
# runs the same commands.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-results/runs}

for algo in tao_td3 td3 sac; do
  out="$RUNS/$algo"
  if [ -f "$out/policy/policy.json" ]; then
    echo "$algo: done"
  elif [ -d "$out/checkpoint" ] || [ -d "$out/checkpoint.old" ]; then
    python train.py --algo "$algo" --seeds 10 --env training-v0 --out "$out" --resume 2>&1 | tee -a "$out/stdout.log"
  else
    mkdir -p "$out"
    python train.py --algo "$algo" --seeds 10 --env training-v0 --out "$out" 2>&1 | tee -a "$out/stdout.log"
  fi
  if [ "$RUNS" != results/runs ]; then  # keep the logs beside the report
    mkdir -p "results/runs/$algo"
    cp "$out/config.json" "$out/metrics.csv" "$out/train_log.csv" "results/runs/$algo/"
    if [ -f "$out/stdout.log" ]; then cp "$out/stdout.log" "results/runs/$algo/"; fi  # wall-clock
  fi
  rm -rf "results/policies/v0/$algo"
  mkdir -p results/policies/v0
  cp -r "$out/policy" "results/policies/v0/$algo"
done

python scripts/render_scenarios.py
python scripts/world_stats.py --maps 300 --reach-maps 2500 --out results/worlds.md
python scripts/plot_learning_curves.py results/runs/tao_td3 results/runs/td3 results/runs/sac --smooth 5 \
  --out results/figures/learning_curves.png
python eval.py --episodes 3000 --env all --policies results/policies/v0 --out results/eval
python scripts/plot_eval.py results/eval/eval.json --out results/figures/monte_carlo.png
for env in static2 static3 dynamic; do
  python scripts/plot_trajectories.py --policies results/policies/v0 --env "$env" \
    --out "results/figures/trajectories_$env.png"
done
python scripts/plot_trajectories.py --policies results/policies/v0 --env dynamic --algos tao_td3 \
  --gif results/figures/episode.gif
python scripts/report_tables.py --eval results/eval/eval.json \
  --runs results/runs/tao_td3 results/runs/td3 results/runs/sac > results/tables.md
