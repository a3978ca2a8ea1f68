#!/usr/bin/env bash
# deploy/slurm/montecarlo.sbatch without a Slurm cluster: `submit` against a stand-in `sbatch` that
# records what it is asked (an array of SHARDS tasks, then a merge job depending on the array with
# afterok); then each task run as Slurm runs it (SLURM_ARRAY_TASK_ID, SLURM_CPUS_PER_TASK set) and the
# merge: the merged table must equal the single-process study byte for byte.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet -p saarti --bins

dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/bin"
cat >"$dir/bin/sbatch" <<'FAKE'
#!/usr/bin/env bash
echo "$*" >>"$SBATCH_LOG"
echo $((4200 + $(wc -l <"$SBATCH_LOG")))
FAKE
chmod +x "$dir/bin/sbatch"

export SHARDS=2 RUNS_PER_CELL=2 SEED=3 OUT="$dir/study" SAARTI="$PWD/target/release/saarti"
SBATCH_LOG="$dir/sbatch.log" PATH="$dir/bin:$PATH" deploy/slurm/montecarlo.sbatch submit >"$dir/submit.out"
grep -q -- "--array=0-1 .*montecarlo.sbatch task$" "$dir/sbatch.log" || {
    echo "test_sbatch: the array job was not submitted as expected:" >&2
    cat "$dir/sbatch.log" >&2
    exit 1
}
grep -q -- "--dependency=afterok:4201 .*montecarlo.sbatch merge$" "$dir/sbatch.log" || {
    echo "test_sbatch: the merge job does not depend on the array job:" >&2
    cat "$dir/sbatch.log" >&2
    exit 1
}

for id in 0 1; do
    SLURM_ARRAY_TASK_ID=$id SLURM_ARRAY_TASK_MIN=0 SLURM_CPUS_PER_TASK=2 \
        bash deploy/slurm/montecarlo.sbatch task >/dev/null 2>"$dir/task.err" || {
        cat "$dir/task.err" >&2
        exit 1
    }
done
bash deploy/slurm/montecarlo.sbatch merge >/dev/null 2>"$dir/merge.err" || {
    cat "$dir/merge.err" >&2
    exit 1
}
target/release/saarti montecarlo --runs-per-cell 2 --seed 3 --jobs 2 --out "$dir/single" >/dev/null 2>&1
for f in runs.csv summary.json table.txt; do
    cmp "$dir/study/$f" "$dir/single/$f"
done
echo "test_sbatch: submit asks for an array of 2 and a dependent merge; 2 tasks merged equal the single-process study"
