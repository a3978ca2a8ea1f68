//! Test helper for `examples/python`: publishes `--count` [`PlanMsg`]s with deterministic values on
//! `<namespace>/optimizer/plan` through the `transport` crate, as the optimizer stage would, and prints what it sent.
//!
//! ```text
//! cargo run --release -p transport --example plan_publisher -- --namespace demo --count 20
//!     [--period-ms 20] [--subscribers 1] [--wait-s 30] [--json] [--layout] [--attributes] [--run-id ID]
//! ```
//!
//! - `--layout` prints `size_of`/`align_of` of the payload types (for the Python ctypes mirror) and exits.
//! - The services are created as a saarti runner creates them, with the run's attributes (`--run-id`, or a
//!   random id); `--attributes` prints the plan service's attributes as `key=value` lines and exits.
//! - Waits until `--subscribers` subscribers are connected (at most `--wait-s`), because a subscriber that
//!   connects after the last send would get only the history (1 plan), and then sends one plan every
//!   `--period-ms` (4 fit in a subscriber's queue, so a reader may fall behind by 3).
//! - `--json` prints one line per sent plan with every field (except `publish_time_ns`, which `send`
//!   stamps), in the format of `plan_subscriber.py --json --full`, so a test can compare the two.
//! - After the last plan it keeps the publisher alive until the subscribers are gone (at most `--wait-s`):
//!   what is still queued for a reader stays readable.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use model::Trajectory;
use msg::{MsgHeader, PlanMsg};
use serde_json::json;
use transport::{BatchConfig, Endpoint, Namespace, Outbox, RunIdentity, WaitMode, shutdown_requested};

struct Args {
    namespace: String,
    count: u64,
    period: Duration,
    subscribers: usize,
    wait: Duration,
    json: bool,
    layout: bool,
    attributes: bool,
    run_id: Option<String>,
}

fn parse() -> Result<Args, String> {
    let mut args = Args {
        namespace: Namespace::DEFAULT.to_owned(),
        count: 20,
        period: Duration::from_millis(20),
        subscribers: 1,
        wait: Duration::from_secs(30),
        json: false,
        layout: false,
        attributes: false,
        run_id: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        let number = |v: String| v.parse::<u64>().map_err(|e| format!("{flag}: {e}"));
        match flag.as_str() {
            "--namespace" => args.namespace = value()?,
            "--count" => args.count = number(value()?)?,
            "--period-ms" => args.period = Duration::from_millis(number(value()?)?),
            "--subscribers" => args.subscribers = number(value()?)? as usize,
            "--wait-s" => args.wait = Duration::from_secs(number(value()?)?),
            "--json" => args.json = true,
            "--layout" => args.layout = true,
            "--attributes" => args.attributes = true,
            "--run-id" => args.run_id = Some(value()?),
            _ => return Err(format!("unknown argument {flag:?}")),
        }
    }
    Ok(args)
}

/// The plan of tick `k`: every field distinct and exactly representable, so a reader can check them all.
fn plan(k: u64) -> PlanMsg {
    let kf = k as f64;
    let mut trajectory = Trajectory::zeroed();
    trajectory.len = 30 + (k % 8) as u32;
    for (i, x) in trajectory.states.iter_mut().enumerate() {
        for (j, v) in x.iter_mut().enumerate() {
            *v = kf * 1000.0 + i as f64 + j as f64 * 0.125;
        }
    }
    for (i, u) in trajectory.inputs.iter_mut().enumerate() {
        *u = [-(kf * 100.0) - i as f64 * 0.5, kf * 10.0 + i as f64 * 0.25];
    }
    let k32 = k as u32;
    PlanMsg {
        header: MsgHeader {
            compute_time_ns: 1_000_000 + k,
            flags: k32 % 3,
            ..MsgHeader::new(k)
        },
        input: [1500.0 - kf * 12.5, -800.0 + kf * 0.75],
        mu: 0.5 + kf / 64.0,
        trajectory,
        status: k32 % 5,
        iterations: 10 + k32,
        fallback: k32 % 2,
        qp_solver: (k32 + 1) % 2,
        slack: [kf / 8.0, kf / 16.0, kf / 32.0],
        cost: 100.0 + kf * 2.5,
    }
}

/// Every field of `p` (those past the trajectory's length are zero here and in shared memory), with the
/// keys `plan_subscriber.py --json --full` uses.
fn to_json(p: &PlanMsg) -> serde_json::Value {
    let t = &p.trajectory;
    let n = t.steps();
    json!({
        "tick": p.header.tick,
        "compute_time_ns": p.header.compute_time_ns,
        "layout_version": p.header.layout_version,
        "flags": p.header.flags,
        "input": p.input,
        "mu": p.mu,
        "status": p.status,
        "iterations": p.iterations,
        "fallback": p.fallback,
        "qp_solver": p.qp_solver,
        "slack": p.slack,
        "cost": p.cost,
        "horizon": t.len,
        "states": &t.states[..=n],
        "inputs": &t.inputs[..n],
    })
}

fn print_layout() {
    use core::mem::{align_of, size_of};
    println!("MsgHeader {} {}", size_of::<MsgHeader>(), align_of::<MsgHeader>());
    println!(
        "Trajectory {} {}",
        size_of::<Trajectory>(),
        align_of::<Trajectory>()
    );
    println!("PlanMsg {} {}", size_of::<PlanMsg>(), align_of::<PlanMsg>());
}

/// Waits until `done(subscriber count)` holds; false after `limit` or on SIGINT/SIGTERM.
fn wait_for(outbox: &Outbox<PlanMsg>, limit: Duration, done: impl Fn(usize) -> bool) -> bool {
    let start = Instant::now();
    while !done(outbox.subscriber_count()) {
        if start.elapsed() >= limit || shutdown_requested() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    true
}

/// The run identity of `--run-id`, or a fresh one.
fn run_identity(args: &Args) -> Result<RunIdentity, String> {
    match &args.run_id {
        Some(id) => RunIdentity::new(id).map_err(|e| e.to_string()),
        None => Ok(RunIdentity::random()),
    }
}

/// `key=value` lines of the attributes the plan service is created with, as plan_subscriber.py prints what
/// it reads.
fn print_attributes(run: &RunIdentity) {
    for (key, value) in run.service_attributes(msg::Topic::Plan, false) {
        println!("{key}={value}");
    }
}

fn run(args: &Args) -> Result<(), String> {
    let namespace = Namespace::new(&args.namespace).map_err(|e| e.to_string())?;
    let run = run_identity(args)?;
    let (stage, _) =
        Endpoint::open(&namespace, "plan-publisher", WaitMode::Event).map_err(|e| e.to_string())?;
    // as the runner does: every service of the run created with its attributes, then opened as the run's
    // (candidate batches of one candidate: this example sends none, and the segment stays small)
    let _services = stage
        .create_run_services(&run, BatchConfig::new(1))
        .map_err(|e| e.to_string())?;
    let stage = stage.for_run(&run);
    let outbox = stage.outbox::<PlanMsg>().map_err(|e| e.to_string())?;
    eprintln!(
        "plan_publisher: {} open, waiting for {} subscriber(s)",
        outbox.service(),
        args.subscribers
    );
    if !wait_for(&outbox, args.wait, |n| n >= args.subscribers) {
        return Err(format!(
            "{} subscriber(s) did not connect to {} within {:?}",
            args.subscribers,
            outbox.service(),
            args.wait
        ));
    }
    for k in 0..args.count {
        if shutdown_requested() {
            return Err("interrupted".into());
        }
        let message = plan(k);
        let delivered = outbox.send_copy(&message).map_err(|e| e.to_string())?;
        if args.json {
            println!("{}", to_json(&message));
        }
        if delivered < args.subscribers {
            eprintln!("plan_publisher: tick {k} reached {delivered} subscriber(s)");
        }
        std::thread::sleep(args.period);
    }
    eprintln!(
        "plan_publisher: sent {} plans, waiting for the subscribers to leave",
        args.count
    );
    if !wait_for(&outbox, args.wait, |n| n == 0) {
        eprintln!(
            "plan_publisher: subscribers still connected after {:?}",
            args.wait
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(args) => args,
        Err(e) => {
            eprintln!("plan_publisher: {e}");
            return ExitCode::from(2);
        }
    };
    if args.layout {
        print_layout();
        return ExitCode::SUCCESS;
    }
    if args.attributes {
        return match run_identity(&args) {
            Ok(run) => {
                print_attributes(&run);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("plan_publisher: {e}");
                ExitCode::from(2)
            }
        };
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plan_publisher: {e}");
            ExitCode::FAILURE
        }
    }
}
