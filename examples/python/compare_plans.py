#!/usr/bin/env python3
"""Check the plans `plan_subscriber.py --json` received against what was published.

    compare_plans.py RECEIVED.jsonl --sent SENT.jsonl
        SENT is `plan_publisher --json` (transport/examples/plan_publisher.rs); every field it printed must be
        bit-identical in RECEIVED (run the subscriber with --full).
    compare_plans.py RECEIVED.jsonl --record RECORDS.{csv,jsonl}
        RECORDS are a run's per-tick records (saarti's TickRecord, one per tick, CSV with a header row or
        JSON lines); the plan fields a record holds (runtime/src/node/recorder.rs) must be equal.

Either way every expected tick must have been received exactly once. Exit status 0 when all agree, 1 with
the first differences otherwise. Standard library only.
"""

import argparse
import csv
import json
import math
import struct
import sys

# TickRecord field -> how to get it from a received plan (the recorder copies them,
# runtime/src/node/recorder.rs). The checker's counts and the warm start are on checker/warm_start now, not
# on the plan.
RECORD_FIELDS = {
    "mu_t": lambda p: p["mu"],
    # The command the plant applied over the tick, which is the plan's input.
    "fyf_cmd": lambda p: p["input"][0],
    "fx_cmd": lambda p: p["input"][1],
    "solver_status": lambda p: p["status"],
    "qp_solver": lambda p: p["qp_solver"],
    "solver_iterations": lambda p: p["iterations"],
    "fallback": lambda p: p["fallback"] == 1,
    "plan_cost": lambda p: p["cost"],
    "slack_s": lambda p: p["slack"][0],
    "slack_d": lambda p: p["slack"][1],
    "slack_vx": lambda p: p["slack"][2],
}


def same(a, b) -> bool:
    """Exact equality; floats bit for bit (so -0.0 != 0.0 and NaN == NaN of the same bits)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, int) and isinstance(b, int):
        return a == b
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return False


def read_jsonl(path: str) -> list:
    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]


def cell(value: str):
    """A CSV cell as the Rust csv writer spells it: integer, float (shortest round trip) or bool."""
    if value in ("true", "false"):
        return value == "true"
    try:
        return int(value)
    except ValueError:
        return float(value)


def read_records(path: str) -> list:
    if path.endswith(".csv"):
        with open(path, newline="", encoding="utf-8") as f:
            return [{k: cell(v) for k, v in row.items()} for row in csv.DictReader(f)]
    return read_jsonl(path)


def by_tick(plans: list, errors: list) -> dict:
    out = {}
    for p in plans:
        if p["tick"] in out:
            errors.append(f"tick {p['tick']} received twice")
        out[p["tick"]] = p
    return out


def compare(expected: list, received: dict, check, errors: list) -> None:
    ticks = {e["tick"] for e in expected}
    for e in expected:
        got = received.get(e["tick"])
        if got is None:
            errors.append(f"tick {e['tick']}: not received")
            continue
        errors.extend(f"tick {e['tick']}: {d}" for d in check(e, got))
    extra = sorted(set(received) - ticks)
    if extra:
        errors.append(f"received ticks that were not expected: {extra[:10]}")


def check_sent(sent: dict, got: dict):
    for key, value in sent.items():
        if key not in got:
            yield f"{key} missing"
        elif not same(value, got[key]):
            yield f"{key}: sent {json.dumps(value)[:200]}, received {json.dumps(got[key])[:200]}"


def check_record(record: dict, got: dict):
    for key, of_plan in RECORD_FIELDS.items():
        if key not in record:
            yield f"the record has no column {key}"
            continue
        want, have = record[key], of_plan(got)
        # A CSV cell of a float field may read back as an integer ("0" is not written, but be lenient).
        if isinstance(want, int) and not isinstance(want, bool) and isinstance(have, float):
            want = float(want)
        # serde_json writes a NaN as null; any NaN matches any NaN.
        nan = isinstance(have, float) and math.isnan(have)
        if nan and (want is None or (isinstance(want, float) and math.isnan(want))):
            continue
        if not same(want, have):
            yield f"{key}: record {want!r}, plan {have!r}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("received", help="output of plan_subscriber.py --json")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--sent", help="output of plan_publisher --json")
    what.add_argument("--record", help="a run's per-tick records (.csv or .jsonl)")
    args = parser.parse_args()

    errors = []
    received = by_tick(read_jsonl(args.received), errors)
    if args.sent:
        expected, check = read_jsonl(args.sent), check_sent
    else:
        expected, check = read_records(args.record), check_record
    if not expected:
        errors.append("nothing expected: the sent/record file is empty")
    compare(expected, received, check, errors)
    if errors:
        for e in errors[:20]:
            print(f"compare_plans: {e}", file=sys.stderr)
        if len(errors) > 20:
            print(f"compare_plans: ... {len(errors) - 20} more", file=sys.stderr)
        return 1
    print(f"compare_plans: {len(expected)} plans received, all equal", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
