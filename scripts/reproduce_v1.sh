#!/usr/bin/env bash
# World v1's full protocol (issue 11): TAO-TD3, standard-setting TD3 and SAC (shared backbone, as v0),
# 10 seeds x 10,000 episodes each on training-v1, then the 3,000-episode Monte Carlo on the five
# v1 scenarios and the collision/timeout census, into results/:
#   bash scripts/reproduce_v1.sh [RUNS_DIR]
# RUNS_DIR (default results/runs/v1) receives the runs with their checkpoints; only config.json,
# metrics.csv, train_log.csv and stdout.log are copied to results/runs/v1/<algo>/, the policies to
# results/policies/v1/<algo>/. Resumable: rerunning continues an interrupted run. Settings fixed
# before any v1 result was seen (world v1 in 15c7e7d, 2026-12-13); the committed runs of
# 2026-12-14 were trained with these commands.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-results/runs/v1}

for algo in tao_td3 td3 sac; do
  bash scripts/train_and_ship.sh v1 "$RUNS" "$algo" --algo "$algo"
done

python eval.py --episodes 3000 --env all-v1 --algos tao_td3 td3 --policies results/policies/v1 --out results/eval/v1
# SAC finished later (2026-12-14, 2dced41) and was evaluated on its own, on the same episodes (--seed 0).
python eval.py --episodes 3000 --env all-v1 --algos sac --policies results/policies/v1 --out results/eval/v1_sac
python scripts/census.py --policies results/policies/v1 --algos tao_td3 td3 sac --env static3-v1 training-v1 \
  --episodes 1000 --seed 0 --policy-seed 0 --out results/eval/census_v1.json
python scripts/report_tables.py --eval results/eval/v1/eval.json results/eval/v1_sac/eval.json \
  --runs results/runs/v1/tao_td3 results/runs/v1/td3 results/runs/v1/sac > results/tables_v1.md

# Standard baselines on v1 (issue 11, part 4): TD3 and SAC with separate actor and critic networks
# (--backbone separate), the same protocol; each evaluated on its own, on the same episodes (--seed 0).
# The committed runs were trained on 2026-12-14 from a frozen checkout of 647ec52's code (commit 5825ee1).
for algo in td3 sac; do
  name="${algo}_separate"
  bash scripts/train_and_ship.sh v1 "$RUNS" "$name" --algo "$algo" --backbone separate
  python eval.py --episodes 3000 --env all-v1 --algos "$algo" --policies "results/policies/v1/$name" \
    --out "results/eval/v1_separate_$algo"
  python scripts/census.py --policies "results/policies/v1/$name" --algos "$algo" --env static3-v1 training-v1 \
    --episodes 1000 --seed 0 --policy-seed 0 --out "results/eval/census_v1_separate_$algo.json"
done
python scripts/report_tables.py --eval results/eval/v1/eval.json results/eval/v1_sac/eval.json \
  results/eval/v1_separate_td3/eval.json results/eval/v1_separate_sac/eval.json \
  --runs results/runs/v1/tao_td3 results/runs/v1/td3 results/runs/v1/sac results/runs/v1/td3_separate \
  results/runs/v1/sac_separate > results/tables_v1_separate.md

# Fig. 3, 4 and 5 of the paper for world v1 (learning curves, Monte Carlo rates, trajectories).
mkdir -p results/figures/v1
python scripts/plot_learning_curves.py results/runs/v1/tao_td3 results/runs/v1/td3 results/runs/v1/sac --smooth 5 \
  --out results/figures/v1/learning_curves.png
python scripts/plot_eval.py results/eval/v1/eval.json results/eval/v1_sac/eval.json --out results/figures/v1/monte_carlo.png
for env in static2 static3 dynamic; do
  python scripts/plot_trajectories.py --policies results/policies/v1 --algos tao_td3 td3 sac --env "$env-v1" \
    --out "results/figures/v1/trajectories_$env.png"
done
