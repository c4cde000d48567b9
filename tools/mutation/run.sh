#!/usr/bin/env bash
# Mutation testing of the core modules with mutmut 3 (not part of CI).
#
#   bash tools/mutation/run.sh                       # every module in tools/mutation/selections.toml
#   bash tools/mutation/run.sh fa_marl/envs/lidar.py fa_marl/envs/world.py
#   MUTANTS='fa_marl.envs.world.xǁWorldǁstep*' bash tools/mutation/run.sh fa_marl/envs/world.py
#   MUTATION_TREE=worktree bash tools/mutation/run.sh ...   # uncommitted tests/sources too
#
# Each module runs on its own, in its own copy of the COMMITTED tree (git archive HEAD; with
# MUTATION_TREE=worktree the tracked and untracked-but-not-ignored files of the working tree)
# under $MUTATION_WORKDIR/<module> (default /tmp/fa-marl-mutation; <module> the dotted path
# below fa_marl/, e.g. envs.world or algos.td3.config, so that two config.py never share a
# work copy), with that module's own
# test selection from tools/mutation/selections.toml and one test process at a time
# (--max-children 1). MUTANTS (space-separated mutmut names or globs) runs only those: a
# sample. Then it prints the score per module over every work copy there and writes the
# surviving mutants, with their diffs, to docs/mutation/survivors.txt (replacing only the
# entries of the modules it reports; the others' stay). Equivalent mutants are listed in
# docs/mutation/triage.md.
set -euo pipefail
# One OpenMP thread: mutmut forks a child per mutant from a process that may have started
# torch's thread pool, and a forked child then deadlocks in torch (seen in torch.load).
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
WORK=${MUTATION_WORKDIR:-/tmp/fa-marl-mutation}
PY=${PYTHON:-$ROOT/.venv/bin/python}
CHILDREN=${MUTATION_CHILDREN:-1}
SELECTIONS=$ROOT/tools/mutation/selections.toml
if [ "$#" -gt 0 ]; then
    modules=("$@")
else
    mapfile -t modules < <(grep -o '^\["[^"]*"\]' "$SELECTIONS" | tr -d '[]"')
fi
mkdir -p "$WORK"
for module in "${modules[@]}"; do
    name=${module%.py}
    name=${name#fa_marl/}
    dir=$WORK/${name//\//.}
    rm -rf "$dir"
    mkdir -p "$dir"
    if [ "${MUTATION_TREE:-head}" = worktree ]; then
        (cd "$ROOT" && git ls-files -z --cached --others --exclude-standard \
            | tar --null --ignore-failed-read -T - -cf -) | tar -x -C "$dir"
    else
        git -C "$ROOT" archive HEAD | tar -x -C "$dir"
    fi
    (
        cd "$dir"
        "$PY" "$ROOT/tools/mutation/report.py" --set-modules "$module" --selections "$SELECTIONS"
        start=$(date +%s)
        # shellcheck disable=SC2086  # MUTANTS is a list of names or globs
        "$PY" -m mutmut run --max-children "$CHILDREN" ${MUTANTS:-} > "$dir/mutmut-run.log" 2>&1 || {
            tail -30 "$dir/mutmut-run.log"
            exit 1
        }
        echo "$module: mutmut run $(( $(date +%s) - start )) s" | tee "$dir/time.txt"
    )
done
workdirs=()
for dir in "$WORK"/*/; do
    [ -d "$dir/mutants" ] && workdirs+=("$dir")
done
"$PY" "$ROOT/tools/mutation/report.py" --workdirs "${workdirs[@]}" \
    --triage "$ROOT/docs/mutation/triage.md" --out "$ROOT/docs/mutation/survivors.txt"
