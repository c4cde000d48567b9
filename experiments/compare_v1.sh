#!/usr/bin/env bash
# The README's comparison table: every policy on the fixed suite v1, then one table.
#   bash experiments/compare_v1.sh [OUT_DIR]   (about 4-6 minutes on 2 idle cores)
set -euo pipefail
out=${1:-runs/compare-v1}
mkdir -p "$out"
run() { name=$1; shift; [ -f "$out/$name/summary.json" ] || fa-marl eval --suite v1 --workers 2 --no-progress --out "$out/$name" "$@" | tail -n 1; }
run heuristic --policy heuristic
run hinn --policy hinn
run oracle --policy oracle
run oracle-0.3s --policy oracle --policy-arg lookahead=0.3
run idle --policy idle
run random --policy random
fa-marl show "$out/heuristic" "$out/hinn" "$out/oracle" "$out/oracle-0.3s" "$out/idle" "$out/random"
