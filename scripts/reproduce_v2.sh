#!/usr/bin/env bash
# The study on world v2. Part 1, the main comparison: TAO-TD3, TD3 and SAC (paper settings, shared
# backbone, float32, as on v0 and v1); part 2, the stacked-window TD3 and TAO-TD3 at H = 1. Each is
# 10 seeds x 10,000 episodes on training-v2, then
# the 3,000-episode Monte Carlo on the five v2 scenarios (each level planned, SPL, the goal rate
# among solvable episodes and the map-aware reference) and the collision/timeout census, into results/:
#   bash scripts/reproduce_v2.sh [RUNS_DIR]
# RUNS_DIR (default results/runs/v2) receives the runs with their checkpoints; only config.json,
# metrics.csv, train_log.csv and stdout.log are copied to results/runs/v2/<algo>/, the policies to
# results/policies/v2/<algo>/. Resumable: rerunning continues an interrupted run. Settings (v1's
# world settings and the paper's hyperparameters, train.py's defaults) fixed and committed before
# any v2 training: world v2 became the default in 599eb9d, 2026-12-22. TD3 runs first (the shortest).
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-results/runs/v2}
# How seed 0's episodes end (wrap-arounds among the collisions): census POLICIES ALGOS OUT
census() { python scripts/census.py --policies "$1" --algos $2 --env static3-v2 training-v2 \
  --episodes 1000 --seed 0 --policy-seed 0 --out "results/eval/$3"; }
# Does an agent with a window use it? The same policy with the past cut off (padded as at reset).
window_cut() { python scripts/memory_ablation.py --policies "results/policies/v2/$1" --env training-v2 static3-v2 \
  dynamic-v2 --keep 20 1 --episodes 3000 --out "results/eval/memory_ablation_v2_$1.json"; }

for algo in td3 sac tao_td3; do
  bash scripts/train_and_ship.sh v2 "$RUNS" "$algo" --algo "$algo"
done
# The Monte Carlo, one file for part 1 and one per memory baseline, all on the same episodes (--seed 0
# fixes every episode's map, start, goal and noise, whatever the policies), read side by side by
# compare_runs.py, report_tables.py and plot_eval.py: first the main comparison with the map-aware
# reference, as soon as part 1 has trained.
python eval.py --episodes 3000 --env all-v2 --algos tao_td3 td3 sac --policies results/policies/v2 \
  --out results/eval/v2
census results/policies/v2 "tao_td3 td3 sac" census_v2.json
window_cut tao_td3
# Fig. 5 of the paper for the three (trajectories), and the README's GIF for the shipped (v2)
# policies: TAO-TD3's first seed among moving obstacles.
mkdir -p results/figures/v2
for env in static2 static3 dynamic; do
  python scripts/plot_trajectories.py --policies results/policies/v2 --algos tao_td3 td3 sac --env "$env-v2" \
    --out "results/figures/v2/trajectories_$env.png"
done
python scripts/plot_trajectories.py --policies results/policies/v2 --env dynamic-v2 --algos tao_td3 \
  --gif results/figures/v2/episode.gif

# Part 2, the two memory baselines (settings fixed and committed in 45e4a5a, 2026-12-22, before
# either trained): memory without recurrence (TD3 on the flattened 20-observation window) and
# recurrence without memory (TAO-TD3's network and settings, a window of one observation). Each
# one's Monte Carlo (the reference is in the first file), census and window cut as soon as it has
# trained; TAO-TD3 at H = 1 is named `tao_td3 history=1`.
bash scripts/train_and_ship.sh v2 "$RUNS" td3_stacked --algo td3_stacked
python eval.py --episodes 3000 --env all-v2 --algos td3_stacked --no-reference \
  --policies results/policies/v2/td3_stacked --out results/eval/v2_td3_stacked
census results/policies/v2/td3_stacked td3_stacked census_v2_td3_stacked.json
window_cut td3_stacked
bash scripts/train_and_ship.sh v2 "$RUNS" tao_td3_h1 --algo tao_td3 --history 1
python eval.py --episodes 3000 --env all-v2 --algos tao_td3 --no-reference \
  --policies results/policies/v2/tao_td3_h1 --out results/eval/v2_tao_td3_h1
census results/policies/v2/tao_td3_h1 tao_td3 census_v2_tao_td3_h1.json

# All five side by side: the tables, Fig. 3 and 4, and Fig. 5 for the memory question (TAO-TD3
# against TD3, the stacked-window TD3 and TAO-TD3 at H = 1, dashed).
python scripts/report_tables.py --eval results/eval/v2/eval.json results/eval/v2_td3_stacked/eval.json results/eval/v2_tao_td3_h1/eval.json \
  --runs results/runs/v2/tao_td3 results/runs/v2/td3 results/runs/v2/sac results/runs/v2/td3_stacked \
  results/runs/v2/tao_td3_h1 > results/tables_v2.md
python scripts/plot_learning_curves.py results/runs/v2/tao_td3 results/runs/v2/td3 results/runs/v2/sac \
  results/runs/v2/td3_stacked results/runs/v2/tao_td3_h1 --smooth 5 --out results/figures/v2/learning_curves.png
python scripts/plot_eval.py results/eval/v2/eval.json results/eval/v2_td3_stacked/eval.json results/eval/v2_tao_td3_h1/eval.json --out results/figures/v2/monte_carlo.png
python scripts/plot_trajectories.py --policies results/policies/v2 results/policies/v2/tao_td3_h1 \
  --algos tao_td3 td3 td3_stacked --env dynamic-v2 --out results/figures/v2/trajectories_memory_dynamic.png

# The study at convergence (results/peers_plan.md, fixed before any evaluation): agents of rejax
# (pip install -e '.[peers]'), ten seeds each, in checkpointed chunks; each run resumes when run
# again. Its run files go to results/runs/v2_peers/, its policies (one per budget of the ladder)
# to results/policies/v2_peers/.
peer_run() {  # AGENT ENV [more flags of scripts/peer_agents.py]
  out="$RUNS/v2_peers/$1-$2"
  mkdir -p "$out" "results/runs/v2_peers/$1-$2" "results/policies/v2_peers/$1-$2"
  python scripts/peer_agents.py --agent "$1" --env "$2" "${@:3}" --out "$out" 2>&1 | tee -a "$out/stdout.log"
  cp "$out/config.json" "$out/curve.csv" "$out/chunks.csv" "results/runs/v2_peers/$1-$2/"
  sed "s#${RUNS%/}/#RUNS/#g" "$out/stdout.log" > "results/runs/v2_peers/$1-$2/stdout.log"
  cp -r "$out"/policy_* "results/policies/v2_peers/$1-$2/"
}
peer_run ppo training-v2 --until 20971520
python eval.py --episodes 3000 --env all-v2 --algos ppo --no-reference \
  --policies results/policies/v2_peers/ppo-training-v2 --out results/eval/v2_ppo
for steps in 5242880 20971520; do  # PPO against each of the paper's agents (comparison 1)
  for a in v2/eval.json:tao_td3 v2/eval.json:td3 v2/eval.json:sac v2_td3_stacked/eval.json; do
    python scripts/compare_runs.py "results/eval/$a" "results/eval/v2_ppo/eval.json:ppo steps=$steps"
  done
done
python scripts/compare_runs.py "results/eval/v2_ppo/eval.json:ppo steps=5242880" \
  "results/eval/v2_ppo/eval.json:ppo steps=20971520"  # is PPO still improving (comparison 2)
# Memory at the budgets the machine allows (results/peers_plan.md, "Budgets of the memory
# variants"), dynamic-v2 first; each run keeps the plan's config and stops at its budget
peer_run ppo dynamic-v2 --until 20971520
# How the two plain PPOs' episodes end, seed 0 (why the one trained on dynamic-v2 times out on static maps;
# here, before PPO on training-v2 goes on past 21M: the census flies every policy of a folder)
python scripts/census.py --policies results/policies/v2_peers/ppo-dynamic-v2 results/policies/v2_peers/ppo-training-v2 \
  --algos ppo --env static3-v2 training-v2 dynamic-v2 --episodes 1000 --seed 0 --policy-seed 0 \
  --out results/eval/census_v2_ppo_peers.json --table results/tables_v2_census_ppo_peers.md
peer_run ppo_window dynamic-v2 --until 20971520
# How the windowed PPO's episodes end, on the census's episodes of the plain PPOs above
python scripts/census.py --policies results/policies/v2_peers/ppo_window-dynamic-v2 \
  --algos ppo_window --env static3-v2 training-v2 dynamic-v2 --episodes 1000 --seed 0 --policy-seed 0 \
  --out results/eval/census_v2_ppo_window_dynamic.json --table results/tables_v2_census_ppo_window_dynamic.md
peer_run ppo_tao dynamic-v2 --seeds 4 --until 5242880
peer_run ppo_window training-v2 --until 20971520
# How the windowed PPO trained on training-v2 ends its episodes, on the same census episodes
python scripts/census.py --policies results/policies/v2_peers/ppo_window-training-v2 \
  --algos ppo_window --env static3-v2 training-v2 dynamic-v2 --episodes 1000 --seed 0 --policy-seed 0 \
  --out results/eval/census_v2_ppo_window_training.json --table results/tables_v2_census_ppo_window_training.md
peer_run ppo_tao training-v2 --seeds 4 --until 5242880
# rejax's SAC and TD3 at the data jaxnav's own get (results/peers_plan.md, "Budget of rejax's
# SAC and TD3"): 2^20 steps per seed, their default in scripts/peer_agents.py
peer_run rejax_sac training-v2
peer_run rejax_td3 training-v2
peer_run ppo training-v2  # on to the top rung, 52.4M: comparison 2 at 52.4M against 21M
peer_eval() {  # RUN OUT ALGO: a peer run's policies on the 3,000 episodes of the five v2 scenarios
  python eval.py --episodes 3000 --env all-v2 --algos "$3" --no-reference \
    --policies "results/policies/v2_peers/$1" --out "results/eval/$2"
}
peer_eval ppo-dynamic-v2 v2_ppo_dynamic ppo
peer_eval ppo_window-dynamic-v2 v2_ppo_window_dynamic ppo_window
peer_eval ppo_tao-dynamic-v2 v2_ppo_tao_dynamic ppo_tao
peer_eval ppo_window-training-v2 v2_ppo_window ppo_window
peer_eval ppo_tao-training-v2 v2_ppo_tao ppo_tao
peer_eval rejax_sac-training-v2 v2_rejax_sac rejax_sac
peer_eval rejax_td3-training-v2 v2_rejax_td3 rejax_td3
# How the remaining peers end their episodes: seed 0 on the plain PPOs' census episodes (fixed
# 2026-12-24, before any of them was evaluated)
for run in ppo_tao-dynamic-v2 ppo_tao-training-v2 rejax_sac-training-v2 rejax_td3-training-v2; do
  python scripts/census.py --policies "results/policies/v2_peers/$run" --algos "${run%%-*}" \
    --env static3-v2 training-v2 dynamic-v2 --episodes 1000 --seed 0 --policy-seed 0 \
    --out "results/eval/census_v2_$run.json" --table "results/tables_v2_census_$run.md"
done
for a in sac td3; do  # rejax's against jaxnav's at about equal data, and against PPO
  python scripts/compare_runs.py "results/eval/v2/eval.json:$a" "results/eval/v2_rejax_$a/eval.json:rejax_$a steps=1048576"
  for steps in 5242880 20971520; do
    python scripts/compare_runs.py "results/eval/v2_rejax_$a/eval.json:rejax_$a steps=1048576" \
      "results/eval/v2_ppo/eval.json:ppo steps=$steps"
  done
done
python eval.py --episodes 3000 --env all-v2 --algos ppo --no-reference \
  --policies results/policies/v2_peers/ppo-training-v2 --out results/eval/v2_ppo  # now with 52.4M
python scripts/compare_runs.py "results/eval/v2_ppo/eval.json:ppo steps=20971520" \
  "results/eval/v2_ppo/eval.json:ppo steps=52428800"
E=results/eval
D="env=dynamic-v2 "
for steps in 5242880 20971520; do
  # where it trained: each variant on dynamic-v2 against the same on training-v2
  python scripts/compare_runs.py "$E/v2_ppo/eval.json:ppo steps=$steps" "$E/v2_ppo_dynamic/eval.json:ppo ${D}steps=$steps"
  python scripts/compare_runs.py "$E/v2_ppo_window/eval.json:ppo_window steps=$steps" \
    "$E/v2_ppo_window_dynamic/eval.json:ppo_window ${D}steps=$steps"
  # memory (comparison 3): the window against none, trained on each scenario
  python scripts/compare_runs.py "$E/v2_ppo_dynamic/eval.json:ppo ${D}steps=$steps" \
    "$E/v2_ppo_window_dynamic/eval.json:ppo_window ${D}steps=$steps"
  python scripts/compare_runs.py "$E/v2_ppo/eval.json:ppo steps=$steps" "$E/v2_ppo_window/eval.json:ppo_window steps=$steps"
done
steps=5242880  # the TAO encoder's budget: against no memory and against the window, each scenario
for a in "v2_ppo_dynamic/eval.json:ppo ${D}" "v2_ppo_window_dynamic/eval.json:ppo_window ${D}"; do
  python scripts/compare_runs.py "$E/${a}steps=$steps" "$E/v2_ppo_tao_dynamic/eval.json:ppo_tao ${D}steps=$steps"
done
for a in "v2_ppo/eval.json:ppo " "v2_ppo_window/eval.json:ppo_window "; do
  python scripts/compare_runs.py "$E/${a}steps=$steps" "$E/v2_ppo_tao/eval.json:ppo_tao steps=$steps"
done
python scripts/compare_runs.py "$E/v2_ppo_tao/eval.json:ppo_tao steps=$steps" \
  "$E/v2_ppo_tao_dynamic/eval.json:ppo_tao ${D}steps=$steps"
# The paired window cut of ppo_tao (plan, comparison 3), on the scenarios of TAO-TD3's cut
for where in dynamic-v2 training-v2; do
  python scripts/memory_ablation.py --policies "results/policies/v2_peers/ppo_tao-$where/policy_5242880" \
    --env training-v2 static3-v2 dynamic-v2 --keep 20 1 --episodes 3000 \
    --out "results/eval/memory_ablation_v2_ppo_tao-$where.json"
done
# Goal rate against environment steps and wall-clock, every agent (REPORT: "At convergence")
P=results/runs/v2_peers
python scripts/plot_convergence.py --ours results/runs/v2/{tao_td3,td3,sac,td3_stacked,tao_td3_h1} \
  --peers $P/{ppo,ppo_window,ppo_tao,rejax_sac,rejax_td3}-training-v2 \
  --evals results/eval/v2 results/eval/v2_td3_stacked results/eval/v2_tao_td3_h1 \
  results/eval/v2_{ppo,ppo_window,ppo_tao,rejax_sac,rejax_td3} \
  --scenario training-v2 --out results/figures/v2/convergence.png --table results/tables_v2_cost.md
python scripts/plot_convergence.py --ours results/runs/v2/{tao_td3,td3,sac,td3_stacked,tao_td3_h1} \
  --peers $P/ppo-training-v2 $P/{ppo,ppo_window,ppo_tao}-dynamic-v2 \
  --evals results/eval/v2 results/eval/v2_td3_stacked results/eval/v2_tao_td3_h1 results/eval/v2_ppo \
  results/eval/v2_{ppo,ppo_window,ppo_tao}_dynamic --scenario dynamic-v2 \
  --out results/figures/v2/convergence_dynamic.png --table results/tables_v2_cost_dynamic.md

# The ceiling among moving obstacles (issue 35): the clairvoyant reference, holding still and the
# proven-avoidable share on dynamic-v2, beside every v2 agent and the peer PPO (the clairvoyant's
# settings fixed in f77fa6d before this run).
python eval.py --episodes 3000 --env dynamic-v2 --algos tao_td3 td3 sac td3_stacked ppo --clairvoyant \
  --policies results/policies/v2 results/policies/v2/tao_td3_h1 results/policies/v2_peers/ppo-training-v2 \
  --out results/eval/v2_ceiling

# Density at equal trip length (issue 35; results/levels/README.md): the four static scenarios' level
# sets whose every shortest path l-hat lies in one band, [4.0, 5.0] m, chosen from the levels alone
# (the survey below) and committed in ebeb392 before any agent flew them; then every v2 agent and the
# map-aware reference on them, in one evaluation, and the verdict tables.
python scripts/save_levels.py --survey --env static1-v2 training-v2 static2-v2 static3-v2 --episodes 2000 --seed 0
for s in static1-v2 training-v2 static2-v2 static3-v2; do
  python scripts/save_levels.py --env "$s" --episodes 1000 --seed 0 --band 4.0 5.0 --out "results/levels/$s-band.npz"
done
python eval.py --levels results/levels/static1-v2-band.npz results/levels/training-v2-band.npz \
  results/levels/static2-v2-band.npz results/levels/static3-v2-band.npz --algos tao_td3 td3 sac td3_stacked ppo \
  --policies results/policies/v2 results/policies/v2/tao_td3_h1 results/policies/v2_peers/ppo-training-v2 \
  --out results/eval/v2_density
python scripts/density_table.py results/eval/v2_density/eval.json > results/tables_v2_density.md

# Who hit whom among moving obstacles (issue 35, part 2): seed 0 of every v2 agent and the peer PPO,
# the map-aware reference and the clairvoyant one (settings fixed in f77fa6d) on the Monte Carlo's
# 3,000 dynamic-v2 episodes: collisions static or moving, who closed the gap, inside the sensor's sector.
python scripts/census.py --policies results/policies/v2 results/policies/v2/tao_td3_h1 \
  results/policies/v2_peers/ppo-training-v2 --algos tao_td3 td3 sac td3_stacked ppo \
  --references reference clairvoyant --env dynamic-v2 --episodes 3000 --seed 0 --policy-seed 0 \
  --out results/eval/census_v2_dynamic.json --table results/tables_v2_census_dynamic.md
