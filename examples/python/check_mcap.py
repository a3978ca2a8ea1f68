#!/usr/bin/env python3
"""Check a saarti MCAP recording (`run.mcap` of `saarti run --out DIR`) with the `mcap` Python package.

    python check_mcap.py DIR/run.mcap --records DIR/records.csv [--timing DIR/timing.csv]

Checks that every channel is there with its schema; that the per-tick channels hold one message per tick,
in tick order, logged at the tick's simulated time and published at a wall-clock time; that their values
equal the run's records (and timings); that every JSON message is valid against the JSON schema stored in
the file for its channel (`jsonschema`); that the `foxglove.SceneUpdate` messages, besides, use only fields
of Foxglove's own definition of that message with the right types (`foxglove-schemas-protobuf`); that the
raw channels hold payloads of the sizes their metadata names, whose plans decode to the JSON plans; and
that the scenario channel's TOML parses. Exit status 0 when every check passes, 1 otherwise (with the
failures on stderr), 2 on a usage error.
"""

import argparse
import csv
import json
import math
import struct
import sys
import time
import tomllib

import jsonschema
from mcap.reader import make_reader

PER_TICK = [
    "/saarti/state",
    "/saarti/command",
    "/saarti/warm_start",
    "/saarti/plan",
    "/saarti/candidates",
    "/saarti/timing",
    "/saarti/scene",
]
ONCE = ["/saarti/scenario", "/saarti/road"]
RAW = {
    "/saarti/raw/plant/state": "saarti::PlantStateMsg::v2",
    "/saarti/raw/scene": "saarti::SceneMsg::v2",
    "/saarti/raw/checker/warm_start": "saarti::WarmStartMsg::v2",
    "/saarti/raw/optimizer/plan": "saarti::PlanMsg::v2",
}
SCHEMAS = {
    "/saarti/scenario": "saarti.Scenario",
    "/saarti/state": "saarti.State",
    "/saarti/command": "saarti.Command",
    "/saarti/warm_start": "saarti.WarmStart",
    "/saarti/plan": "saarti.Plan",
    "/saarti/candidates": "saarti.Candidates",
    "/saarti/timing": "saarti.Timing",
    "/saarti/road": "foxglove.SceneUpdate",
    "/saarti/scene": "foxglove.SceneUpdate",
}

# channel -> {json field: records.csv column} (the same name unless given)
FROM_RECORDS = {
    "/saarti/state": [
        "tick", "time", "s", "d", "dpsi", "psidot", "vx", "vy", "sideslip", "mu_act", "fyf_act", "fyr_act",
        "fxf_act", "fxr_act", "steer", "road_margin", "obstacle_clearance", "collision", "off_road",
    ],
    "/saarti/command": ["tick", "fyf_cmd", "fx_cmd", "mu_t", "command_source", "degraded"],
    "/saarti/warm_start": [
        "tick", "warm_start_index", "warm_start_previous_plan", "warm_start_feasible", "warm_start_cost",
    ],
    "/saarti/candidates": [
        "tick", "candidates", "feasible", "pruned_friction", "pruned_actuator", "pruned_off_road",
        "pruned_collision", "pruned_reverse",
    ],
    # in lockstep the applied command is the plan's u*_0, with the plan's mu
    "/saarti/plan": {
        "tick": "tick", "fyf": "fyf_cmd", "fx": "fx_cmd", "mu_t": "mu_t", "solver_status": "solver_status",
        "qp_solver": "qp_solver", "solver_iterations": "solver_iterations", "fallback": "fallback",
        "plan_cost": "plan_cost", "slack_s": "slack_s", "slack_d": "slack_d", "slack_vx": "slack_vx",
    },
}
TIMING_FIELDS = ["tick", "publisher_us", "sampler_us", "checker_us", "optimizer_us", "cycle_us"]

failures = []


def fail(message):
    failures.append(message)


def csv_value(text):
    """A records.csv cell as JSON would carry it (NaN as None)."""
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    value = float(text)
    return None if math.isnan(value) else value


def same(a, b):
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if a is None or b is None:
        return a is None and b is None
    return float(a) == float(b)


def read_csv(path):
    with open(path, newline="") as f:
        return [{k: csv_value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def check_proto(value, descriptor, path):
    """`value` (a JSON object of Foxglove's JSON encoding) uses only fields of the protobuf message
    `descriptor`, each with a compatible type, and has every one of them."""
    from google.protobuf.descriptor import FieldDescriptor as FD

    if descriptor.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        # Foxglove's JSON encoding writes time and duration as {sec, nsec}
        if set(value) != {"sec", "nsec"} or not all(isinstance(value[k], int) for k in value):
            fail(f"{path}: a {descriptor.full_name} must be {{sec, nsec}} integers, got {value}")
        return
    if not isinstance(value, dict):
        fail(f"{path}: expected an object for {descriptor.full_name}")
        return
    names = {f.name for f in descriptor.fields}
    for extra in sorted(set(value) - names):
        fail(f"{path}.{extra}: {descriptor.full_name} has no such field")
    for missing in sorted(names - set(value)):
        fail(f"{path}.{missing}: a field of {descriptor.full_name} is missing")
    for field in descriptor.fields:
        if field.name not in value:
            continue
        v = value[field.name]
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == 3
        items = v if repeated else [v]
        if repeated and not isinstance(v, list):
            fail(f"{path}.{field.name}: expected a list")
            continue
        for i, item in enumerate(items):
            where = f"{path}.{field.name}" + (f"[{i}]" if repeated else "")
            if field.type == FD.TYPE_MESSAGE:
                check_proto(item, field.message_type, where)
            elif field.type == FD.TYPE_ENUM:
                if item not in [e.number for e in field.enum_type.values]:
                    fail(f"{where}: {item} is not a value of {field.enum_type.full_name}")
            elif field.type == FD.TYPE_BOOL:
                if not isinstance(item, bool):
                    fail(f"{where}: expected a boolean")
            elif field.type == FD.TYPE_STRING:
                if not isinstance(item, str):
                    fail(f"{where}: expected a string")
            elif field.type in (FD.TYPE_DOUBLE, FD.TYPE_FLOAT):
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    fail(f"{where}: expected a number")
            else:  # the integer types
                if isinstance(item, bool) or not isinstance(item, int):
                    fail(f"{where}: expected an integer")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mcap")
    parser.add_argument("--records", required=True, help="the run's records.csv")
    parser.add_argument("--timing", help="the run's timing.csv")
    args = parser.parse_args()

    records = read_csv(args.records)
    ticks = len(records)
    timing = read_csv(args.timing) if args.timing else None
    try:
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    except ImportError:
        print("check_mcap: foxglove-schemas-protobuf is not installed (requirements.txt)", file=sys.stderr)
        return 2

    by_topic = {}
    validators = {}
    with open(args.mcap, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        for topic in PER_TICK + ONCE + list(RAW):
            if topic not in channels:
                fail(f"channel {topic} is missing")
        for schema, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
            if channel.message_encoding == "json":
                if schema is None or schema.encoding != "jsonschema":
                    fail(f"{channel.topic}: a JSON channel without a JSON schema")
                    continue
                if channel.topic in SCHEMAS and schema.name != SCHEMAS[channel.topic]:
                    fail(f"{channel.topic}: schema {schema.name}, expected {SCHEMAS[channel.topic]}")
                if schema.id not in validators:
                    text = json.loads(schema.data)
                    jsonschema.Draft202012Validator.check_schema(text)
                    validators[schema.id] = jsonschema.Draft202012Validator(text)
                value = json.loads(message.data)
                for error in validators[schema.id].iter_errors(value):
                    fail(f"{channel.topic} at {message.log_time}: {error.json_path}: {error.message}")
                if schema.name == "foxglove.SceneUpdate":
                    check_proto(value, SceneUpdate.DESCRIPTOR, channel.topic)

    decoded = {t: [json.loads(m.data) for _, _, m in by_topic.get(t, [])] for t in PER_TICK + ONCE}
    for topic in ONCE:
        if len(decoded[topic]) != 1:
            fail(f"{topic}: {len(decoded[topic])} messages, expected one")
    now = time.time_ns()
    for topic in PER_TICK:
        entries = by_topic.get(topic, [])
        if len(entries) != ticks:
            fail(f"{topic}: {len(entries)} messages for {ticks} ticks")
            continue
        for (_, _, message), record in zip(entries, records):
            expected_log = round(record["time"] * 1e9)
            if message.log_time != expected_log:
                fail(f"{topic} tick {record['tick']}: log time {message.log_time}, the tick's time is {expected_log} ns")
            # published on the wall clock within the last day
            if not (now - 86_400 * 10**9 < message.publish_time <= now):
                fail(f"{topic} tick {record['tick']}: publish time {message.publish_time} is not a recent wall-clock time")
    for topic in PER_TICK[:-1]:
        ticks_seen = [m.get("tick") for m in decoded[topic]]
        if ticks_seen != list(range(ticks)):
            fail(f"{topic}: ticks {ticks_seen[:5]}..., expected 0..{ticks - 1}")

    compared = 0
    for topic, fields in FROM_RECORDS.items():
        pairs = fields.items() if isinstance(fields, dict) else [(f, f) for f in fields]
        for message, record in zip(decoded[topic], records):
            for field, column in pairs:
                compared += 1
                if not same(message[field], record[column]):
                    fail(f"{topic} tick {record['tick']}: {field} = {message[field]}, records.csv {column} = {record[column]}")
    for message, record in zip(decoded["/saarti/plan"], records):
        if len(message["states"]) != len(message["inputs"]) + 1:
            fail(f"/saarti/plan tick {record['tick']}: {len(message['states'])} states for {len(message['inputs'])} inputs")
        # x*_0 = x_t is a constraint of the QP, met to the solver's tolerance
        x0 = message["states"][0] if message["states"] else [math.inf, math.inf]
        if abs(x0[0] - record["s"]) > 1e-6 or abs(x0[1] - record["d"]) > 1e-6:
            fail(f"/saarti/plan tick {record['tick']}: the plan starts at {x0[:2]}, not at the measured state")
    if timing is not None:
        for message, row in zip(decoded["/saarti/timing"], timing):
            for field in TIMING_FIELDS:
                compared += 1
                if not same(message[field], row[field]):
                    fail(f"/saarti/timing tick {row['tick']}: {field} = {message[field]}, timing.csv = {row[field]}")

    for topic, type_name in RAW.items():
        entries = by_topic.get(topic, [])
        if not entries:
            continue
        _, channel, _ = entries[0]
        if channel.metadata.get("type_name") != type_name:
            fail(f"{topic}: type {channel.metadata.get('type_name')}, expected {type_name}")
        size = int(channel.metadata.get("size", "0"))
        for _, _, message in entries:
            if len(message.data) != size:
                fail(f"{topic}: a message of {len(message.data)} bytes, the channel says {size}")
                break
    # the raw plans read from their bytes: MsgHeader (tick u64, publish u64, compute u64, version u32,
    # flags u32), then input [f64; 2], mu f64
    raw_plans = by_topic.get("/saarti/raw/optimizer/plan", [])
    if len(raw_plans) != ticks:
        fail(f"/saarti/raw/optimizer/plan: {len(raw_plans)} plans for {ticks} ticks")
    for (_, _, message), plan in zip(raw_plans, decoded["/saarti/plan"]):
        tick, _, _, version, _, fyf, fx, mu = struct.unpack_from("<QQQIIddd", message.data)
        if (tick, version) != (plan["tick"], 2) or not (same(fyf, plan["fyf"]) and same(fx, plan["fx"]) and same(mu, plan["mu_t"])):
            fail(f"raw plan of tick {tick} does not decode to the JSON plan")
    raw_states = by_topic.get("/saarti/raw/plant/state", [])
    if len(raw_states) < ticks:
        fail(f"/saarti/raw/plant/state: {len(raw_states)} states for {ticks} ticks")

    scenario = decoded["/saarti/scenario"][0] if decoded["/saarti/scenario"] else {}
    try:
        parsed = tomllib.loads(scenario.get("scenario_toml", ""))
        if "name" not in parsed or "discretization" not in parsed:
            fail("the scenario's TOML has no name or discretization")
    except tomllib.TOMLDecodeError as e:
        fail(f"the scenario's TOML does not parse: {e}")
    road = decoded["/saarti/road"][0] if decoded["/saarti/road"] else {"entities": []}
    if [e["id"] for e in road["entities"]] != ["road"] or len(road["entities"][0]["lines"]) != 3:
        fail("/saarti/road: expected one entity `road` with its two edges and centre line")
    for update in decoded["/saarti/scene"]:
        ids = {e["id"] for e in update["entities"]}
        for wanted in ("vehicle", "plan", "warm_start", "driven", "obstacle/0"):
            if wanted not in ids:
                fail(f"/saarti/scene: no entity {wanted}")
                break

    if failures:
        for f in failures[:50]:
            print(f"check_mcap: {f}", file=sys.stderr)
        print(f"check_mcap: {len(failures)} failures", file=sys.stderr)
        return 1
    messages = sum(len(v) for v in by_topic.values())
    print(
        f"check_mcap: {args.mcap}: {len(by_topic)} channels, {messages} messages, {ticks} ticks; "
        f"{compared} values equal to the records; every JSON message valid against its stored schema"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
