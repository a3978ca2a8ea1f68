#!/usr/bin/env bash
# The Ray example on a local Ray instance (2 CPUs, a 100 MB object store): a reduced study in 3 Ray tasks,
# merged, must give the table of `saarti montecarlo` in one process byte for byte.
# Environment: SAARTI_RAY_VENV (default target/ray-venv; created and provisioned with the pinned Ray).
set -euo pipefail
cd "$(dirname "$0")/../.."

VENV="${SAARTI_RAY_VENV:-target/ray-venv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
started=$(date +%s)
"$PY" -m pip install --quiet --disable-pip-version-check -r examples/ray/requirements.txt
echo "test_ray: Ray installed in $(( $(date +%s) - started )) s"
cargo build --release --quiet -p saarti --bins

dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
export RAY_USAGE_STATS_ENABLED=0
study=(--runs-per-cell 2 --seed 5)
"$PY" examples/ray/montecarlo.py --saarti target/release/saarti --shards 3 --num-cpus 2 \
    --object-store-mb 100 --out "$dir/ray" "${study[@]}" >"$dir/ray.out" 2>"$dir/ray.err" || {
    cat "$dir/ray.out" "$dir/ray.err" >&2
    exit 1
}
target/release/saarti montecarlo "${study[@]}" --jobs 2 --out "$dir/single" >/dev/null 2>&1
for f in runs.csv summary.json table.txt; do
    cmp "$dir/ray/$f" "$dir/single/$f" || {
        echo "test_ray: $f of the Ray study differs from the single-process one" >&2
        exit 1
    }
done
echo "test_ray: 3 Ray tasks merged into the single-process table, byte for byte ($(( $(tail -n +2 "$dir/ray/runs.csv" | wc -l) )) runs)"
