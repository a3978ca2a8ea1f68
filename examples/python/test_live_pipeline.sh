#!/usr/bin/env bash
# End-to-end test of plan_subscriber.py beside a live lockstep pipeline: the subscriber (official iceoryx2
# package, pinned in requirements.txt) is started first and waits for the service; `saarti run --mode ipc
# --observers 1` waits for it before the first tick; every tick's plan must arrive exactly once with the
# values of the run's records.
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

ns="pylive$$"
dir="$(mktemp -d)"
sub=""
cleanup() {
    if [ -n "$sub" ]; then kill "$sub" 2>/dev/null || true; fi
    rm -rf "$dir"
}
trap cleanup EXIT

for scenario in curve-15 tight-10; do
    "$PY" "$HERE/plan_subscriber.py" --namespace "$ns" --timeout 120 --json >"$dir/plans.jsonl" 2>"$dir/sub.err" &
    sub=$!
    target/release/saarti run --mode ipc --scenario "$scenario" --namespace "$ns" --observers 1 \
        --out "$dir/run" >"$dir/run.out" 2>"$dir/run.err" || {
        cat "$dir/run.err" >&2
        exit 1
    }
    wait "$sub" || {
        echo "test_live_pipeline: the subscriber failed" >&2
        cat "$dir/sub.err" >&2
        exit 1
    }
    sub=""
    "$PY" "$HERE/compare_plans.py" "$dir/plans.jsonl" --record "$dir/run/records.csv"
    echo "test_live_pipeline: $scenario: $(wc -l <"$dir/plans.jsonl") plans, all equal to the run's records"
done
