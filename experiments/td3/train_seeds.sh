#!/usr/bin/env bash
# TD3 training runs behind the shipped checkpoints and the learning curves.
#   bash experiments/td3/train_seeds.sh MODE FRAMES "SEEDS" [OUT_ROOT [EXTRA ARGS...]]
# e.g. the shipped td3 (goal mode, actions held 0.5 s, goals around the front point):
#   bash experiments/td3/train_seeds.sh goal 150000 "0 1 2" runs/td3 \
#     --action-repeat 5 --goal-box=-1,4,-2.5,2.5
# Runs the seeds one after another (one torch thread each: start one lane per core). Every
# run is resumable: the same command again continues where it stopped.
set -euo pipefail
mode=$1; frames=$2; seeds=$3; root=${4:-runs/td3}
shift $(( $# < 4 ? $# : 4 ))
for seed in $seeds; do
  python -m fa_marl.algos.td3.cli --mode "$mode" --frames "$frames" --seed "$seed" \
    --out "$root/$mode-s$seed" --no-progress "$@"
done
