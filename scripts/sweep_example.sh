#!/usr/bin/env bash
# The committed example sweep (docs/training.md, "Sweeps"): TD3 on training-v1, actor and critic learning rates
# 1e-4 and 3e-4 (2 x 2 grid) x 2 seeds, 300 episodes, trained as one program, then each
# configuration evaluated on the same 500 training-v1 episodes:
#   bash scripts/sweep_example.sh [RUNS_DIR]
# Settings fixed before the run. Resumable: rerunning continues from the last checkpoint.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-results/runs}
out="$RUNS/sweep_td3_lr"
mkdir -p "$out"
python train.py --algo td3 --seeds 2 --episodes 300 --env training-v1 \
  --sweep actor_lr=1e-4,3e-4 critic_lr=1e-4,3e-4 --out "$out" --resume 2>&1 | tee -a "$out/stdout.log"
if [ "$RUNS" != results/runs ]; then
  mkdir -p results/runs/sweep_td3_lr
  cp "$out/config.json" "$out/metrics.csv" "$out/train_log.csv" "$out/stdout.log" results/runs/sweep_td3_lr/
fi
python eval.py --policies "$out" --algos td3 --episodes 500 --env training-v1 --out results/eval/sweep_td3_lr
