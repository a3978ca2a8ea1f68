#!/usr/bin/env bash
# End-to-end test of plan_subscriber.py with the official iceoryx2 package (requirements.txt) against the
# Rust publisher transport/examples/plan_publisher.rs, on a namespace of its own:
#   1. the ctypes mirror has the Rust sizes and alignments;
#   2. a mirror with another type name is refused by iceoryx2's type check (exit 1, "layout mismatch");
#   3. the subscriber receives all COUNT plans, every field bit-identical to what was sent;
#   4. the service's attributes read by the Python binding are those the Rust side created it with, and
#      their layout version is the program's (msg::LAYOUT_VERSION).
# Environment: SAARTI_PY_VENV (default target/py-venv; created and provisioned if needed), COUNT (20).
set -euo pipefail
cd "$(dirname "$0")/../.."

VENV="${SAARTI_PY_VENV:-target/py-venv}"
COUNT="${COUNT:-20}"
HERE=examples/python

if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
"$PY" -m pip install --quiet --disable-pip-version-check -r "$HERE/requirements.txt"

cargo build --release --quiet -p transport --example plan_publisher
PUB=target/release/examples/plan_publisher

tmp="$(mktemp -d)"
pub=""
cleanup() {
    if [ -n "$pub" ]; then kill "$pub" 2>/dev/null || true; fi
    rm -rf "$tmp"
}
trap cleanup EXIT
fail() {
    echo "test_plan_subscriber: FAIL: $*" >&2
    for f in "$tmp"/*.err; do
        [ -s "$f" ] && { echo "--- $f" >&2; cat "$f" >&2; }
    done
    exit 1
}

# 1. Layout of the mirror = layout of the Rust structs.
diff <("$PY" "$HERE/plan_subscriber.py" --layout) <("$PUB" --layout) >"$tmp/layout.err" ||
    fail "ctypes and Rust layouts differ"

ns="pytest$$"
"$PUB" --namespace "$ns" --count "$COUNT" --json --wait-s 60 >"$tmp/sent.jsonl" 2>"$tmp/publisher.err" &
pub=$!

# 2. A stale mirror (another type name, same size) is refused while the publisher waits for its reader.
sed 's/saarti::PlanMsg::v2/saarti::PlanMsg::v0/' "$HERE/plan_subscriber.py" >"$tmp/stale.py"
if "$PY" "$tmp/stale.py" --namespace "$ns" --count 1 --timeout 30 >/dev/null 2>"$tmp/stale.err"; then
    fail "a mirror with another type name was accepted"
fi
grep -q "layout mismatch" "$tmp/stale.err" || fail "the stale mirror failed without a layout-mismatch message"

# 3. Every plan, every field.
"$PY" "$HERE/plan_subscriber.py" --namespace "$ns" --count "$COUNT" --timeout 30 --json --full \
    >"$tmp/received.jsonl" 2>"$tmp/subscriber.err" || fail "the subscriber failed"
wait "$pub" || { pub=""; fail "the publisher failed"; }
pub=""
[ "$(wc -l <"$tmp/sent.jsonl")" -eq "$COUNT" ] || fail "the publisher sent $(wc -l <"$tmp/sent.jsonl") plans"
"$PY" "$HERE/compare_plans.py" "$tmp/received.jsonl" --sent "$tmp/sent.jsonl" 2>"$tmp/compare.err" ||
    fail "received plans differ from the sent ones"

# 4. Attributes: what Python reads = what the Rust side creates the service with; the layout version is the
# program's.
"$PUB" --namespace "${ns}a" --count 1 --run-id "attr$$" --wait-s 60 >/dev/null 2>"$tmp/attr-publisher.err" &
pub=$!
"$PY" "$HERE/plan_subscriber.py" --namespace "${ns}a" --attributes --count 1 --json --timeout 30 \
    >"$tmp/attr-run.txt" 2>"$tmp/attributes.err" || fail "plan_subscriber.py --attributes failed"
wait "$pub" || { pub=""; fail "the attribute publisher failed"; }
pub=""
grep '^saarti\.' "$tmp/attr-run.txt" >"$tmp/attributes.txt" || fail "no attributes printed"
"$PUB" --attributes --run-id "attr$$" | sort >"$tmp/created.txt"
diff "$tmp/attributes.txt" "$tmp/created.txt" >"$tmp/attributes-diff.err" ||
    fail "the attributes Python reads differ from those the service was created with"
version="$(sed -n 's/^pub const LAYOUT_VERSION: u32 = \([0-9]*\);/\1/p' msg/src/header.rs)"
grep -qx "saarti.layout_version=$version" "$tmp/attributes.txt" ||
    fail "the service's layout version is not the program's ($version)"

echo "test_plan_subscriber: ok, $COUNT plans received bit-identical on $ns/optimizer/plan, attributes checked"
