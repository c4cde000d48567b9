#!/usr/bin/env bash
# Reproduce the shipped HINN checkpoint (fa_marl/checkpoints/hinn_v1.pt + hinn_v1.json), its
# prediction table and the v1 policy comparison. Run from the repository root, after
# `pip install -e .`. Wall times on the shared 2-core dev machine are in README.md here.
set -euo pipefail

DATA=${DATA:-data/hinn}          # git-ignored; about 110 MB (shards + merged dataset)
OUT=${OUT:-runs/hinn}            # git-ignored

# 1. Dataset: >= 200k samples, seed 0, 2 processes (resumable: rerun the same line).
fa-marl collect --out "$DATA" --samples 200000 --workers 2 --seed 0

# 2. Train the shipped model (settings: see hinn_v1.json "train_config"/"model_config").
fa-marl train-hinn --data "$DATA" --out fa_marl/checkpoints/hinn_v1.pt \
    --log-dir "$OUT/train" --seed 0

# 3. Prediction table: HINN vs CV vs CTRV on the test split -> prediction.json, prediction.png.
fa-marl predict-eval --data "$DATA" --checkpoint fa_marl/checkpoints/hinn_v1.pt \
    --out "$OUT/prediction"

# 4. Policies on the v1 suite (150 episodes), with 95% confidence intervals.
for policy in heuristic hinn oracle; do
    fa-marl eval --policy "$policy" --suite v1 --workers 2 --out "$OUT/v1-$policy"
done
# Variants and controls reported in README.md (lookahead / ahead, CTRV-driven goal, oracle).
ev() { name=$1; shift; fa-marl eval --suite v1 --workers 2 --out "$OUT/v1-$name" "$@"; }
ev hinn-1.0-a1.5 --policy hinn --policy-arg ahead=1.5
ev hinn-0.5 --policy hinn --policy-arg lookahead=0.5
ev hinn-0.5-a1.25 --policy hinn --policy-arg lookahead=0.5 --policy-arg ahead=1.25
ev hinn-2.0 --policy hinn --policy-arg lookahead=2.0
ev hinn-2.0-a0.5 --policy hinn --policy-arg lookahead=2.0 --policy-arg ahead=0.5
ev ctrv --policy hinn --policy-arg predictor=ctrv
ev oracle-a1.0 --policy oracle --policy-arg ahead=1.0
fa-marl show "$OUT"/v1-*
