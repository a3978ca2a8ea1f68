#!/usr/bin/env bash
# The MCAP recording of `saarti run --out` read back with the `mcap` Python package (pinned, in the same
# venv as the iceoryx2 example): every channel present, one message per tick on the per-tick channels,
# values equal to records.csv and timing.csv, every JSON message valid against the schema stored with it,
# the SceneUpdates against Foxglove's own message definition; and a file with one SceneUpdate altered is
# caught.
# Environment: SAARTI_PY_VENV (default target/py-venv; created and provisioned if needed).
set -euo pipefail
cd "$(dirname "$0")/../.."

VENV="${SAARTI_PY_VENV:-target/py-venv}"
HERE=examples/python
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
"$PY" -m pip install --quiet --disable-pip-version-check -r "$HERE/requirements.txt"
cargo build --release --quiet -p saarti --bins

dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT

for scenario in curve-15 straight-20; do
    target/release/saarti run --scenario "$scenario" --out "$dir/$scenario" >/dev/null 2>"$dir/run.err" || {
        cat "$dir/run.err" >&2
        exit 1
    }
    "$PY" "$HERE/check_mcap.py" "$dir/$scenario/run.mcap" --records "$dir/$scenario/records.csv" \
        --timing "$dir/$scenario/timing.csv"
done

"$PY" "$HERE/alter_mcap.py" "$dir/curve-15/run.mcap" "$dir/altered.mcap"
if "$PY" "$HERE/check_mcap.py" "$dir/altered.mcap" --records "$dir/curve-15/records.csv" 2>"$dir/check.err"; then
    echo "test_mcap: check_mcap.py passed a SceneUpdate with a misspelt field" >&2
    exit 1
fi
grep -q "thicknes" "$dir/check.err" || {
    echo "test_mcap: check_mcap.py failed on the altered file without naming the field:" >&2
    cat "$dir/check.err" >&2
    exit 1
}
echo "test_mcap: an altered SceneUpdate is refused: $(grep -c thicknes "$dir/check.err") failures name the field"
