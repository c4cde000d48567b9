#!/usr/bin/env bash
# Mutation testing of the core modules with mutmut 3 (not part of CI).
#
#   bash tools/mutation/run.sh                       # the modules in pyproject's [tool.mutmut]
#   bash tools/mutation/run.sh fa_marl/envs/reward.py fa_marl/evaluation/metrics.py
#
# Runs in a copy of the COMMITTED tree (git archive HEAD) under $MUTATION_WORKDIR (default
# /tmp/fa-marl-mutation), one test process at a time (--max-children 1), then prints the
# score per module and writes the surviving mutants, with their diffs, to
# docs/mutation/survivors.txt. Equivalent mutants are listed in docs/mutation/triage.md.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
WORK=${MUTATION_WORKDIR:-/tmp/fa-marl-mutation}
PY=${PYTHON:-$ROOT/.venv/bin/python}
CHILDREN=${MUTATION_CHILDREN:-1}
rm -rf "$WORK"
mkdir -p "$WORK"
git -C "$ROOT" archive HEAD | tar -x -C "$WORK"
cd "$WORK"
if [ "$#" -gt 0 ]; then
    "$PY" "$ROOT/tools/mutation/report.py" --set-modules "$@"
fi
start=$(date +%s)
"$PY" -m mutmut run --max-children "$CHILDREN" > "$WORK/mutmut-run.log" 2>&1 || {
    tail -30 "$WORK/mutmut-run.log"
    exit 1
}
echo "mutmut run: $(( $(date +%s) - start )) s"
"$PY" "$ROOT/tools/mutation/report.py" --triage "$ROOT/docs/mutation/triage.md" \
    --out "$ROOT/docs/mutation/survivors.txt"
