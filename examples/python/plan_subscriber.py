#!/usr/bin/env python3
"""Subscribe to saarti's `<namespace>/optimizer/plan` with the official iceoryx2 Python package.

The payload is read in place from shared memory through a ctypes mirror of the Rust `#[repr(C)]`
`msg::PlanMsg` (msg/src/plan.rs, model/src/trajectory.rs). iceoryx2 only connects the two sides
when the type name, size and alignment agree, so a stale mirror is refused when the service is opened;
the service's attributes (the run id, the layout version, the payload's type name, size and alignment, set
by the saarti runner that created it) are checked when it is opened, and `MsgHeader.layout_version` on every
plan as well.

    python plan_subscriber.py [--namespace saarti] [--count N] [--timeout S] [--json [--full]]
    --attributes also prints the service's attributes (`key=value` lines, sorted) on stdout when it opens

Exit status: 0 when --count plans arrived (or, without --count, when the publisher left or the timeout
passed after at least one plan), 1 on an error (service missing, layout mismatch, too few plans), 2 on a
usage error, 130 on SIGINT/SIGTERM.
"""

import argparse
import ctypes
import json
import re
import signal
import sys
import time

# ---------------------------------------------------------------------------------------------------------
# ctypes mirror of the Rust payload. Field order, types and sizes follow the Rust structs exactly; ctypes
# pads like a C compiler, which is what #[repr(C)] does, and the explicit `_pad` fields of the Rust side are
# spelled out here too. Change these together with msg::LAYOUT_VERSION (msg/src/header.rs).
# ---------------------------------------------------------------------------------------------------------

MAX_HORIZON = 64  # model::dynamics::MAX_HORIZON
LAYOUT_VERSION = 2  # msg::LAYOUT_VERSION
TYPE_NAME = "saarti::PlanMsg::v2"  # #[type_name] of PlanMsg
TOPIC = "optimizer/plan"  # msg::Topic::Plan.path()
# Attribute keys of a saarti service (transport/src/run.rs).
RUN_ID_KEY = "saarti.run_id"
LAYOUT_VERSION_KEY = "saarti.layout_version"
PAYLOAD_KEY = "saarti.payload"
PAYLOAD_SIZE_KEY = "saarti.payload_size"
PAYLOAD_ALIGN_KEY = "saarti.payload_align"
# size_of / align_of on the Rust side (`cargo run -p transport --example plan_publisher -- --layout`).
RUST_LAYOUT = {
    "MsgHeader": (32, 8),
    "Trajectory": (4152, 8),
    "PlanMsg": (4256, 8),
}

u32 = ctypes.c_uint32
u64 = ctypes.c_uint64
f64 = ctypes.c_double


class MsgHeader(ctypes.Structure):
    """msg::MsgHeader"""

    _fields_ = [
        ("tick", u64),
        ("publish_time_ns", u64),  # CLOCK_MONOTONIC at publication
        ("compute_time_ns", u64),
        ("layout_version", u32),
        ("flags", u32),
    ]


class Trajectory(ctypes.Structure):
    """model::trajectory::Trajectory: `len` steps, states[0..=len], inputs[0..len] in use."""

    _fields_ = [
        ("len", u32),
        ("_pad", u32),
        ("states", (f64 * 6) * (MAX_HORIZON + 1)),  # [s, d, dpsi, psidot, vx, vy]
        ("inputs", (f64 * 2) * MAX_HORIZON),  # [Fyf, Fx]
    ]


class PlanMsg(ctypes.Structure):
    """msg::PlanMsg, the payload of `<namespace>/optimizer/plan`."""

    _fields_ = [
        ("header", MsgHeader),
        ("input", f64 * 2),  # (Fyf, Fx) to apply now, N
        ("mu", f64),
        ("trajectory", Trajectory),
        ("status", u32),  # msg::QpStatusCode
        ("iterations", u32),
        ("fallback", u32),
        ("qp_solver", u32),  # msg::QpSolverCode: 0 clarabel, 1 riccati
        ("slack", f64 * 3),  # (sigma_s, sigma_d, sigma_vx)
        ("cost", f64),
    ]

    @staticmethod
    def type_name() -> str:
        """The name iceoryx2 matches (with size and alignment) against the Rust side's."""
        return TYPE_NAME


MIRRORS = {
    "MsgHeader": MsgHeader,
    "Trajectory": Trajectory,
    "PlanMsg": PlanMsg,
}


def layout_lines() -> list:
    """`<name> <size> <alignment>` of every mirror, in the format of plan_publisher --layout."""
    return [f"{n} {ctypes.sizeof(t)} {ctypes.alignment(t)}" for n, t in MIRRORS.items()]


def check_mirror() -> None:
    """Refuse to run when this interpreter lays the mirror out differently from the Rust build."""
    for name, t in MIRRORS.items():
        got = (ctypes.sizeof(t), ctypes.alignment(t))
        if got != RUST_LAYOUT[name]:
            raise Failure(
                f"layout mismatch: ctypes {name} is {got[0]} B, align {got[1]}; the Rust struct is "
                f"{RUST_LAYOUT[name][0]} B, align {RUST_LAYOUT[name][1]}"
            )


# ---------------------------------------------------------------------------------------------------------
# Turning a plan into plain Python values (read in place, before the sample is released).
# ---------------------------------------------------------------------------------------------------------


def plan_dict(p: PlanMsg, states: int, full: bool) -> dict:
    t = p.trajectory
    n = min(t.len, MAX_HORIZON)
    out = {
        "tick": p.header.tick,
        "publish_time_ns": p.header.publish_time_ns,
        "input": list(p.input),
        "mu": p.mu,
        "status": p.status,
        "iterations": p.iterations,
        "fallback": p.fallback,
        "qp_solver": p.qp_solver,
        "cost": p.cost,
        "slack": list(p.slack),
        "horizon": t.len,
        "states": [list(t.states[k]) for k in range(n + 1 if full else min(n + 1, states))],
    }
    if full:
        out.update(
            {
                "compute_time_ns": p.header.compute_time_ns,
                "layout_version": p.header.layout_version,
                "flags": p.header.flags,
                "inputs": [list(t.inputs[k]) for k in range(n)],
            }
        )
    return out


def human_line(d: dict, hop_us: float) -> str:
    x0 = d["states"][0] if d["states"] else [float("nan")] * 6
    return (
        f"tick {d['tick']:5d}  Fyf {d['input'][0]:10.1f} N  Fx {d['input'][1]:10.1f} N  mu {d['mu']:.3f}  "
        f"status {d['status']} ({d['iterations']} it){'  FALLBACK' if d['fallback'] else ''}  "
        f"J {d['cost']:.4g}  "
        f"slack [{', '.join(f'{s:.3g}' for s in d['slack'])}]  "
        f"x0 s={x0[0]:.2f} d={x0[1]:.3f} vx={x0[4]:.2f}  hop {hop_us:.0f} us"
    )


# ---------------------------------------------------------------------------------------------------------
# iceoryx2
# ---------------------------------------------------------------------------------------------------------


class Failure(Exception):
    """An error with a message for the user; exit status 1."""


class Interrupted(Exception):
    """SIGINT or SIGTERM; exit status 130."""


def existing_payload(iox2, service_name) -> str:
    """What the existing service carries, from its static configuration (best effort)."""
    try:
        details = iox2.Service.details(
            service_name,
            iox2.config.global_config(),
            iox2.MessagingPattern.PublishSubscribe,
            iox2.ServiceType.Ipc,
        )
        # The Python binding exposes the type details only in the debug text of the details.
        text = str(details)
        payload = text[text.index("payload: TypeDetail") :]
        m = re.search(r'data: "([^"]*)" \},\s*size: (\d+),\s*alignment: (\d+)', payload)
        if m:
            return f"{m.group(1)}, {m.group(2)} B, align {m.group(3)}"
    except Exception:  # noqa: BLE001 - only for the message
        pass
    return "another type"


# Open errors of a service that is being created or removed right now: retried until the timeout.
TRANSIENT = ("DoesNotExist", "InsufficientPermissions", "ServiceInCorruptedState", "HangsInCreation",
             "IsMarkedForDestruction")


def open_ports(iox2, node, name: str, deadline):
    """Opens (never creates) the plan service and its event service; waits for them until `deadline`."""
    service_name = iox2.ServiceName.new(name)
    ours = f"{TYPE_NAME}, {ctypes.sizeof(PlanMsg)} B, align {ctypes.alignment(PlanMsg)}"
    while True:
        try:
            # No QoS requirements: whatever the creator chose (4 subscribers, buffer 4, history 1, safe
            # overflow for the plan) is accepted, and the subscriber takes the service's buffer and history.
            pubsub = node.service_builder(service_name).publish_subscribe(PlanMsg).open()
            # The creator opens the event service of the same name right after the publish-subscribe one.
            event = node.service_builder(service_name).event().open()
            break
        except iox2.PublishSubscribeOpenError as e:
            reason = e.args[0] if e.args else str(e)
            if reason == "IncompatibleTypes":
                raise Failure(
                    f"layout mismatch on {name}: it carries {existing_payload(iox2, service_name)}, this "
                    f"mirror is {ours}; update plan_subscriber.py to msg/src/plan.rs"
                ) from None
            if reason not in TRANSIENT:
                raise Failure(f"cannot open {name}: {reason}") from None
        except iox2.EventOpenError as e:
            reason = e.args[0] if e.args else str(e)
            if reason not in TRANSIENT:
                raise Failure(f"cannot open the event service {name}: {reason}") from None
        if deadline is not None and time.monotonic() >= deadline:
            if reason == "DoesNotExist":
                raise Failure(
                    f"service {name} does not exist: is a pipeline running with this --namespace "
                    f"(e.g. `saarti run --mode ipc --namespace {name.split('/')[0]}`)?"
                )
            raise Failure(f"cannot open {name}: {reason}")
        time.sleep(0.05)
    try:
        subscriber = pubsub.subscriber_builder().create()
    except iox2.SubscriberCreateError as e:
        raise Failure(
            f"cannot subscribe to {name}: {e.args[0] if e.args else e} (all subscriber slots taken?)"
        ) from None
    try:
        listener = event.listener_builder().create()
    except iox2.ListenerCreateError as e:
        raise Failure(f"cannot listen on {name}: {e.args[0] if e.args else e}") from None
    return pubsub, subscriber, listener


def service_attributes(pubsub) -> dict:
    """The attributes of an opened service as {key: value} (one value per key for saarti's services)."""
    return {a.key.to_string(): a.value.to_string() for a in pubsub.attributes.values}


def check_attributes(name: str, attributes: dict) -> None:
    """Refuse a service not created by a saarti runner of this layout, naming what differs."""
    if RUN_ID_KEY not in attributes:
        raise Failure(f"{name} has no {RUN_ID_KEY} attribute: it was not created by a saarti runner")
    expected = {
        LAYOUT_VERSION_KEY: str(LAYOUT_VERSION),
        PAYLOAD_KEY: TYPE_NAME,
        PAYLOAD_SIZE_KEY: str(ctypes.sizeof(PlanMsg)),
        PAYLOAD_ALIGN_KEY: str(ctypes.alignment(PlanMsg)),
    }
    for key, want in expected.items():
        got = attributes.get(key)
        if got != want:
            raise Failure(f"{name}: attribute {key} is {got!r}, this mirror needs {want!r}")


def open_service(iox2, args, node_suffix: str):
    """The node and the opened plan service's ports of `args.namespace`, its attributes checked."""
    name = f"{args.namespace}/{TOPIC}"
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(f"{args.namespace}/{node_suffix}"))
        .create(iox2.ServiceType.Ipc)
    )
    deadline = None if args.timeout == 0 else time.monotonic() + args.timeout
    pubsub, subscriber, listener = open_ports(iox2, node, name, deadline)
    attributes = service_attributes(pubsub)
    check_attributes(name, attributes)
    return node, pubsub, subscriber, listener, attributes


def import_iceoryx2():
    try:
        import iceoryx2 as iox2
    except ImportError:
        raise Failure(
            "the iceoryx2 Python package is not installed: pip install -r examples/python/requirements.txt"
        ) from None
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    return iox2


def run(args) -> int:
    iox2 = import_iceoryx2()
    name = f"{args.namespace}/{TOPIC}"
    deadline = lambda: None if args.timeout == 0 else time.monotonic() + args.timeout  # noqa: E731
    _node, pubsub, subscriber, listener, attributes = open_service(iox2, args, "py-plan-subscriber")
    waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)  # handles SIGINT/SIGTERM
    guard = waitset.attach_notification(listener)
    if args.attributes:
        for key in sorted(attributes):
            print(f"{key}={attributes[key]}", flush=True)
    print(
        f"plan_subscriber: subscribed to {name} (run {attributes[RUN_ID_KEY]}, layout version "
        f"{attributes[LAYOUT_VERSION_KEY]})",
        file=sys.stderr,
    )

    received = 0
    first_tick = last_tick = None
    missing = 0
    idle_until = deadline()
    while args.count is None or received < args.count:
        # Drain the queue first: the history (the last plan) or plans queued before we waited.
        while args.count is None or received < args.count:
            sample = subscriber.receive()
            if sample is None:
                break
            now_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC)  # the clock of publish_time_ns
            plan = sample.payload().contents  # in place, in shared memory
            version = plan.header.layout_version
            d = plan_dict(plan, args.states, args.full) if version == LAYOUT_VERSION else None
            del plan
            sample.delete()  # give the chunk back (a subscriber may hold only 2)
            if d is None:
                raise Failure(
                    f"{name}: a plan of layout version {version} arrived, this mirror is {LAYOUT_VERSION}"
                )
            if last_tick is not None and d["tick"] > last_tick + 1:
                missing += d["tick"] - last_tick - 1
                print(f"plan_subscriber: ticks {last_tick + 1}..{d['tick'] - 1} missed", file=sys.stderr)
            first_tick = d["tick"] if first_tick is None else first_tick
            last_tick = d["tick"]
            received += 1
            if args.json:
                print(json.dumps(d, separators=(",", ":")), flush=True)
            else:
                print(human_line(d, max(0, now_ns - d["publish_time_ns"]) / 1000.0), flush=True)
            idle_until = deadline()
        if args.count is not None and received >= args.count:
            break
        if received > 0 and pubsub.dynamic_config.number_of_publishers == 0 and not subscriber.has_samples():
            print("plan_subscriber: the publisher left", file=sys.stderr)
            break
        wait = 0.1 if idle_until is None else min(0.1, idle_until - time.monotonic())
        if wait <= 0:
            if received == 0 or args.count is not None:
                raise Failure(
                    f"timed out after {args.timeout} s without a plan on {name} ({received} received"
                    + (f" of {args.count})" if args.count is not None else ")")
                )
            break
        # Wake on the publisher's notification (or after `wait`, to notice a publisher that left).
        _, result = waitset.wait_and_process_with_timeout(iox2.Duration.from_secs_f64(wait))
        if result in (iox2.WaitSetRunResult.Interrupt, iox2.WaitSetRunResult.TerminationRequest):
            raise Interrupted()
        listener.try_wait()  # consume the notifications; the queue is what counts
    del guard  # kept until here: dropping the guard detaches the listener

    span = f", ticks {first_tick}..{last_tick}" if received else ""
    print(f"plan_subscriber: {received} plans{span}, {missing} missed", file=sys.stderr)
    if args.count is not None and received < args.count:
        raise Failure(f"{received} of {args.count} plans received")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--namespace", default="saarti", help="namespace of the pipeline (default: saarti)")
    parser.add_argument("--count", type=int, help="exit after N plans (default: until the publisher leaves)")
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="seconds to wait for the service and for each next plan; 0 waits forever (default: 10)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON line per plan on stdout")
    parser.add_argument("--full", action="store_true", help="with --json: every field, the whole trajectory")
    parser.add_argument("--states", type=int, default=3, help="predicted states per line (default: 3)")
    parser.add_argument("--layout", action="store_true", help="print the ctypes sizes, alignments and exit")
    parser.add_argument(
        "--attributes", action="store_true", help="print the plan service's attributes (key=value) when it opens"
    )
    args = parser.parse_args()
    if args.count is not None and args.count < 1:
        parser.error("--count must be at least 1")
    if args.timeout < 0 or args.states < 0:
        parser.error("--timeout and --states must not be negative")

    if args.layout:
        print("\n".join(layout_lines()))
        return 0

    def on_sigterm(_signum, _frame):
        raise Interrupted()

    # SIGINT raises KeyboardInterrupt; once iceoryx2's WaitSet waits, it reports both signals itself.
    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        check_mirror()
        return run(args)
    except Failure as e:
        print(f"plan_subscriber: error: {e}", file=sys.stderr)
        return 1
    except (Interrupted, KeyboardInterrupt):
        print("plan_subscriber: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
