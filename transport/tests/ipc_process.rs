//! The transport across processes: the test binary re-runs itself as a child stage (`child_stage` with
//! `SAARTI_IPC_CHILD` set), and the parent signals or kills it.

use core::time::Duration;
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::CallbackProgression;
use msg::{MsgHeader, PlanMsg, PlantStateMsg};
use transport::{Endpoint as Stage, Ipc, Namespace, WaitMode, Wake, list_services};

const PATIENCE: Duration = Duration::from_secs(20);
const ROLE: &str = "SAARTI_IPC_CHILD";
const NAMESPACE: &str = "SAARTI_IPC_NAMESPACE";
const SPIN: &str = "SAARTI_IPC_SPIN";

fn namespace(tag: &str) -> Namespace {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Namespace::new(&format!("ipcp{}/{n}-{tag}", std::process::id())).unwrap()
}

/// The child side; does nothing when run as an ordinary test.
#[test]
fn child_stage() {
    let Ok(role) = std::env::var(ROLE) else {
        return;
    };
    let ns = Namespace::new(&std::env::var(NAMESPACE).unwrap()).unwrap();
    let mode = if std::env::var(SPIN).is_ok() {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    let (stage, _) = Stage::open(&ns, "child", mode).unwrap();
    let plans = stage.inbox::<PlanMsg>().unwrap();
    match role.as_str() {
        // Wait for plans until SIGTERM, then leave cleanly.
        "waiter" => {
            let waiter = stage.waiter().unwrap();
            let attached = waiter.attach(&[&plans]).unwrap();
            loop {
                match attached.wait(Duration::MAX).unwrap() {
                    Wake::Ready => {
                        while let Some(plan) = plans.try_receive().unwrap() {
                            println!("tick {} hop_ns {}", plan.header.tick, plan.hop_ns());
                        }
                    }
                    Wake::Timeout => unreachable!("no timeout was set"),
                    Wake::Shutdown => {
                        println!("shutdown");
                        break;
                    }
                }
            }
        }
        // Answer every plan with a state of the same tick carrying the plan's hop in `compute_time_ns`.
        "echo" => {
            let states = stage.outbox::<PlantStateMsg>().unwrap();
            let waiter = stage.waiter().unwrap();
            let attached = waiter.attach(&[&plans]).unwrap();
            while attached.wait(Duration::MAX).unwrap() == Wake::Ready {
                while let Some(plan) = plans.try_receive().unwrap() {
                    let mut reply = states.loan().unwrap();
                    reply.header.tick = plan.header.tick;
                    reply.header.compute_time_ns = plan.hop_ns();
                    reply.send().unwrap();
                }
            }
        }
        // Subscribe, never read, wait to be killed.
        "victim" => loop {
            std::thread::sleep(Duration::from_secs(1));
        },
        other => panic!("unknown role {other}"),
    }
}

fn spawn_child(role: &str, ns: &Namespace) -> Child {
    spawn_child_in(role, ns, WaitMode::Event)
}

fn spawn_child_in(role: &str, ns: &Namespace, mode: WaitMode) -> Child {
    let mut command = Command::new(std::env::current_exe().unwrap());
    command
        .args(["--exact", "child_stage", "--nocapture", "--test-threads=1"])
        .env(ROLE, role)
        .env(NAMESPACE, ns.as_str())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    if mode == WaitMode::Spin {
        command.env(SPIN, "1");
    }
    command.spawn().unwrap()
}

fn eventually(what: &str, mut condition: impl FnMut() -> bool) {
    let start = Instant::now();
    while !condition() {
        assert!(start.elapsed() < PATIENCE, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, signal: libc::c_int) {
    // SAFETY: plain kill(2) of our own child.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
}

fn wait_exit(child: &mut Child) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < PATIENCE, "the child did not exit");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn plan(tick: u64) -> PlanMsg {
    // SAFETY: PlanMsg is plain numbers; all zeros is valid.
    let mut m: PlanMsg = unsafe { core::mem::zeroed() };
    m.header = MsgHeader::new(tick);
    m
}

#[test]
fn sigterm_ends_the_wait_loop_of_another_process_cleanly() {
    let ns = namespace("sigterm");
    let (stage, _) = Stage::open(&ns, "optimizer", WaitMode::Event).unwrap();
    let plans = stage.outbox::<PlanMsg>().unwrap();
    let mut child = spawn_child("waiter", &ns);
    eventually("the child's subscriber", || plans.subscriber_count() == 1);
    for tick in [5, 6] {
        plans.send_copy(&plan(tick)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(200));
    let asked = Instant::now();
    signal(&child, libc::SIGTERM);
    let status = wait_exit(&mut child);
    let took = asked.elapsed();
    let mut out = String::new();
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(status.success(), "child failed: {status:?}\n{out}");
    assert!(
        out.contains("tick 5 hop_ns") && out.contains("tick 6 hop_ns"),
        "{out}"
    );
    assert!(out.contains("shutdown"), "{out}");
    eprintln!("child stopped {took:?} after SIGTERM; it printed:\n{out}");
    assert_eq!(plans.subscriber_count(), 0, "the child removed its subscriber");
}

#[test]
fn a_killed_subscriber_never_blocks_and_is_cleaned_up() {
    let ns = namespace("sigkill");
    let (stage, _) = Stage::open(&ns, "optimizer", WaitMode::Event).unwrap();
    let plans = stage.outbox::<PlanMsg>().unwrap();
    let mut child = spawn_child("victim", &ns);
    let pid = child.id() as i32;
    eventually("the child's subscriber", || plans.subscriber_count() == 1);
    signal(&child, libc::SIGKILL);
    assert!(!wait_exit(&mut child).success());

    // The dead subscriber's queue fills and overflows; the publisher goes on at full speed.
    let mut slowest = Duration::ZERO;
    for tick in 0..500 {
        let t = Instant::now();
        plans.send_copy(&plan(tick)).unwrap();
        slowest = slowest.max(t.elapsed());
    }
    assert!(slowest < Duration::from_millis(50), "a send took {slowest:?}");

    // A stage starting now removes the dead node's resources (or another process just did).
    let (_janitor, report) = Stage::open(&ns, "janitor", WaitMode::Event).unwrap();
    eprintln!("cleanup at start: {report:?}");
    let dead_child = || {
        let mut found = false;
        Node::<Ipc>::list(Config::global_config(), |state| {
            if let NodeState::Dead(view) = &state
                && view
                    .details()
                    .as_ref()
                    .is_some_and(|d| d.process_id().value() == pid)
            {
                found = true;
            }
            CallbackProgression::Continue
        })
        .unwrap();
        found
    };
    eventually("the dead node to be removed", || !dead_child());
    eventually("the dead subscriber to leave the service", || {
        plans.send_copy(&plan(0)).unwrap();
        plans.subscriber_count() == 0
    });
    drop((plans, stage, _janitor));
    assert!(list_services(&ns).unwrap().is_empty(), "{:?}", list_services(&ns));
}

/// One-way hop between two processes, event-driven and busy-polling: run with
/// `cargo test --release -p model --test ipc_process -- --ignored --nocapture`.
#[test]
#[ignore = "a measurement, not a check; run in release"]
fn hop_latency_between_processes() {
    const ROUNDS: usize = 3000;
    for mode in [WaitMode::Event, WaitMode::Spin] {
        let ns = namespace("latency");
        let (stage, _) = Stage::open(&ns, "optimizer", mode).unwrap();
        let states = stage.inbox::<PlantStateMsg>().unwrap();
        let plans = stage.outbox::<PlanMsg>().unwrap();
        let mut child = spawn_child_in("echo", &ns, mode);
        eventually("the echo", || {
            plans.subscriber_count() == 1 && states.publisher_count() == 1
        });
        let waiter = stage.waiter().unwrap();
        let attached = waiter.attach(&[&states]).unwrap();
        let mut hops = Vec::with_capacity(2 * ROUNDS);
        for tick in 0..(ROUNDS + 200) as u64 {
            let mut loan = plans.loan().unwrap();
            loan.header.tick = tick;
            loan.send().unwrap();
            let reply = loop {
                assert_eq!(attached.wait(PATIENCE).unwrap(), Wake::Ready);
                if let Some(reply) = states.try_receive().unwrap() {
                    break reply;
                }
            };
            assert_eq!(reply.header.tick, tick);
            if tick >= 200 {
                hops.extend([reply.header.compute_time_ns, reply.hop_ns()]);
            }
        }
        signal(&child, libc::SIGTERM);
        assert!(wait_exit(&mut child).success());
        hops.sort_unstable();
        let at = |q: f64| hops[((hops.len() - 1) as f64 * q) as usize] as f64 / 1000.0;
        eprintln!(
            "{mode:?}: one-way hop over {} messages: p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            hops.len(),
            at(0.5),
            at(0.99),
            at(1.0)
        );
    }
}
