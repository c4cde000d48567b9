#!/usr/bin/env bash
# TD3 training runs behind the shipped checkpoints and the learning curves.
#   bash experiments/td3/train_seeds.sh MODE FRAMES "SEEDS" [OUT_ROOT]
# e.g. bash experiments/td3/train_seeds.sh goal 60000 "0 1 2" runs/td3
# Runs the seeds one after another (one torch thread each: start one lane per core, e.g. one
# per mode). Every run is resumable: the same command again continues where it stopped.
set -euo pipefail
mode=$1; frames=$2; seeds=$3; root=${4:-runs/td3}
for seed in $seeds; do
  python -m fa_marl.algos.td3.cli --mode "$mode" --frames "$frames" --seed "$seed" \
    --out "$root/$mode-s$seed" --no-progress
done
