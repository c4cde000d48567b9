#!/usr/bin/env bash
# After the runs of train_seeds.sh: ship the seed-0 checkpoints (evaluated on v1), draw the
# learning curves, measure throughput, keep the runs' small CSVs as results.
#   bash experiments/td3/finish.sh [RUN_ROOT]
set -euo pipefail
root=${1:-runs/td3}
res=experiments/td3/results
mkdir -p "$res/runs"
python experiments/td3/ship.py "$root/goal-s0" fa_marl/checkpoints/td3_goal_v1.pt --workers 2 | tee "$res/ship_goal.json"
python experiments/td3/ship.py "$root/velocity-s0" fa_marl/checkpoints/td3_velocity_v1.pt --workers 2 | tee "$res/ship_velocity.json"
python experiments/td3/plot_curves.py "$res/goal_curves.png" "$root"/goal-s* --title "TD3, goal mode, smoke suite"
python experiments/td3/plot_curves.py "$res/velocity_curves.png" "$root"/velocity-s* --title "TD3, velocity mode, smoke suite"
for run in "$root"/*-s*; do
  mkdir -p "$res/runs/$(basename "$run")"
  cp "$run"/config.json "$run"/eval.csv "$run"/eval_episodes.csv "$run"/train_episodes.csv "$res/runs/$(basename "$run")/"
done
