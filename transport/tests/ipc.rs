//! The shared-memory transport between stages on threads of one process; every test uses
//! its own namespace so the tests run in parallel. Cross-process behaviour is in `ipc_process.rs`.

use core::time::Duration;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use iceoryx2::config::Config;
use iceoryx2::prelude::{MessagingPattern, ServiceName, ZeroCopySend};
use iceoryx2::service::Service as _;
use model::CheckCounts;
use model::{Candidate, CandidateOrigin, Obstacle, Road, RoadConfig, Scene, Trajectory};
use msg::{CandidateBatchHeader, LAYOUT_VERSION, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use msg::{MAX_BATCHES_PER_TICK, Payload as Message, TelemetryMsg, Topic};
use transport::{
    BatchConfig, Endpoint as Stage, Inbox, IpcError, Namespace, REBUILD_ADVICE, WaitMode, Wake,
    list_services, locations, monotonic_ns, publisher_memory, qos_table_markdown,
};

const PATIENCE: Duration = Duration::from_secs(10);

fn namespace(tag: &str) -> Namespace {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Namespace::new(&format!("ipct{}/{n}-{tag}", std::process::id())).unwrap()
}

fn stage(ns: &Namespace, name: &str) -> Stage {
    Stage::open(ns, name, WaitMode::Event).unwrap().0
}

fn header(tick: u64) -> MsgHeader {
    MsgHeader {
        compute_time_ns: 1000 + tick,
        flags: 5,
        ..MsgHeader::new(tick)
    }
}

fn fill_candidate(c: &mut Candidate, i: usize) {
    c.index = i as u32;
    c.origin = if i.is_multiple_of(7) {
        CandidateOrigin::PreviousPlan as u32
    } else {
        CandidateOrigin::Sampled as u32
    };
    c.lateral_target = i as f64 * 0.01 - 2.0;
    c.duration = 1.0 + i as f64 * 1e-3;
    c.acceleration = -(i as f64) * 1e-2;
    c.trajectory.len = 50;
    for (k, x) in c.trajectory.states.iter_mut().enumerate() {
        for (j, v) in x.iter_mut().enumerate() {
            *v = (i * 10_000 + k * 10 + j) as f64 * 0.5;
        }
    }
    for (k, u) in c.trajectory.inputs.iter_mut().enumerate() {
        *u = [i as f64 + k as f64, -(k as f64)];
    }
}

fn candidate(i: usize) -> Candidate {
    let mut c = Candidate::zeroed();
    fill_candidate(&mut c, i);
    c
}

fn trajectory(seed: f64) -> Trajectory {
    let mut t = Trajectory::zeroed();
    t.len = 40;
    for (k, x) in t.states.iter_mut().enumerate() {
        *x = [seed + k as f64, 0.1, 0.2, 0.3, 15.0, -0.1];
    }
    for (k, u) in t.inputs.iter_mut().enumerate() {
        *u = [seed * 10.0 + k as f64, -500.0];
    }
    t
}

fn counts() -> CheckCounts {
    CheckCounts {
        total: 1009,
        feasible: 700,
        friction: 100,
        actuator: 50,
        off_road: 80,
        collision: 90,
        negative_speed: 3,
        malformed: 0,
    }
}

/// A message of all zeros, filled field by field below (so fields added to msg.rs stay zero here).
fn zeroed<T: Message>() -> T {
    // SAFETY: `Message` guarantees that all-zero bytes are a valid value.
    unsafe { core::mem::zeroed() }
}

fn plant_state(tick: u64) -> PlantStateMsg {
    let mut m: PlantStateMsg = zeroed();
    m.header = header(tick);
    m.time = tick as f64 * 0.05;
    m.state = [1.0, 0.2, 0.01, -0.02, 16.5, 0.3];
    m.last_command = [1200.0, -3000.0];
    m.actual_forces = [1100.0, 900.0, -1500.0, -1400.0];
    m.mu_act = 0.6;
    m.accident = 2;
    m
}

fn scene(tick: u64) -> SceneMsg {
    let road = Road::new(&RoadConfig::constant_curvature(1.0 / 15.0));
    let obstacles = [
        Obstacle {
            s: 25.0,
            d: 0.5,
            radius: 1.0,
        },
        Obstacle {
            s: 40.0,
            d: -1.0,
            radius: 0.7,
        },
    ];
    let mut m: SceneMsg = zeroed();
    m.header = header(tick);
    m.scene = Scene::new(road, &obstacles, 0.55, 3.0);
    m
}

fn warm_start(tick: u64) -> WarmStartMsg {
    let mut m: WarmStartMsg = zeroed();
    m.header = header(tick);
    m.candidate = candidate(321);
    m.cost = 12.5;
    m.feasible = 1;
    m.min_clearance = 0.8;
    m.counts = counts();
    m
}

fn plan(tick: u64) -> PlanMsg {
    let mut m: PlanMsg = zeroed();
    m.header = header(tick);
    m.input = [1500.0, -2500.0];
    m.mu = 0.55;
    m.trajectory = trajectory(tick as f64);
    m.status = 1;
    m.iterations = 12;
    m.qp_solver = 1;
    m.slack = [0.0, 0.01, 0.0];
    m.cost = 9.5;
    m
}

/// Waits (event-driven) until `inbox` has a message.
fn wait_for<T: Message>(stage: &Stage, inbox: &Inbox<T>) {
    let waiter = stage.waiter().unwrap();
    let attached = waiter.attach(&[inbox]).unwrap();
    assert_eq!(
        attached.wait(PATIENCE).unwrap(),
        Wake::Ready,
        "no message on {}",
        inbox.service()
    );
}

/// Sends `value` through its topic (loaned in place) and checks what arrives.
fn round_trip<T: Message + PartialEq>(value: T, tag: &str) {
    let ns = namespace(tag);
    let writer = stage(&ns, "writer");
    let reader = stage(&ns, "reader");
    let inbox = reader.inbox::<T>().unwrap();
    let outbox = writer.outbox::<T>().unwrap();
    assert_eq!(inbox.service(), ns.service_name(T::TOPIC));
    assert_eq!(outbox.subscriber_count(), 1);

    let before = monotonic_ns();
    let mut loan = outbox.loan().unwrap();
    assert_eq!(
        loan.header().layout_version,
        LAYOUT_VERSION,
        "a loan comes stamped with the layout"
    );
    *loan = value;
    assert_eq!(loan.send().unwrap(), 1);

    wait_for(&reader, &inbox);
    let received = inbox.try_receive().unwrap().expect("a message");
    let mut expected = value;
    expected.header_mut().publish_time_ns = received.header().publish_time_ns;
    expected.header_mut().layout_version = LAYOUT_VERSION;
    assert!(*received == expected, "{tag}: received {:?}", *received);
    let published = received.header().publish_time_ns;
    assert!(published >= before, "publish time is stamped at send");
    assert!(received.received_ns() >= published, "hop latency is non-negative");
    assert_eq!(received.hop_ns(), received.received_ns() - published);
    assert!(received.hop_ns() < 1_000_000_000);
    assert!(inbox.try_receive().unwrap().is_none());
    drop(received);

    // The same through a copy.
    let mut second = value;
    second.header_mut().tick += 1;
    outbox.send_copy(&second).unwrap();
    wait_for(&reader, &inbox);
    let received = inbox.try_receive().unwrap().unwrap();
    assert_eq!(received.header().tick, value.header().tick + 1);
    assert_eq!(received.header().compute_time_ns, value.header().compute_time_ns);
}

#[test]
fn every_payload_round_trips_through_its_service() {
    round_trip(plant_state(3), "state");
    round_trip(scene(4), "scene");
    round_trip(warm_start(5), "warm");
    round_trip(plan(6), "plan");
}

#[test]
fn a_message_crosses_threads_each_with_its_own_node() {
    let ns = namespace("threads");
    let reader = stage(&ns, "plant");
    let inbox = reader.inbox::<PlanMsg>().unwrap();
    let writer_ns = ns.clone();
    let writer = std::thread::spawn(move || {
        let writer = stage(&writer_ns, "optimizer");
        let outbox = writer.outbox::<PlanMsg>().unwrap();
        for tick in 0..20 {
            let mut loan = outbox.loan().unwrap();
            *loan = plan(tick);
            loan.send().unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    let waiter = reader.waiter().unwrap();
    let attached = waiter.attach(&[&inbox]).unwrap();
    let mut ticks = Vec::new();
    let mut hops = Vec::new();
    while ticks.len() < 20 {
        assert_eq!(attached.wait(PATIENCE).unwrap(), Wake::Ready);
        while let Some(m) = inbox.try_receive().unwrap() {
            ticks.push(m.header.tick);
            hops.push(m.hop_ns());
            assert_eq!(m.trajectory, trajectory(m.header.tick as f64));
        }
    }
    writer.join().unwrap();
    assert_eq!(ticks, (0..20).collect::<Vec<_>>());
    hops.sort_unstable();
    eprintln!(
        "in-process event-driven hop, PlanMsg: median {} ns, max {} ns",
        hops[10], hops[19]
    );
}

/// The file a virtual address of this process is mapped from (from /proc/self/maps).
fn mapping_of(ptr: *const u8) -> Option<String> {
    let addr = ptr as usize;
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    maps.lines().find_map(|line| {
        let mut fields = line.split_whitespace();
        let (start, end) = fields.next()?.split_once('-')?;
        let (start, end) = (
            usize::from_str_radix(start, 16).ok()?,
            usize::from_str_radix(end, 16).ok()?,
        );
        (start <= addr && addr < end).then(|| fields.nth(4).unwrap_or("").to_owned())
    })
}

#[test]
fn a_slice_of_1024_candidates_is_written_and_read_in_place() {
    let ns = namespace("slice");
    let sampler = stage(&ns, "sampler");
    let checker = stage(&ns, "checker");
    let inbox = checker.batch_inbox().unwrap();
    let outbox = sampler
        .batch_outbox(BatchConfig {
            max_slice_len: 1024,
            max_loaned: 1,
        })
        .unwrap();
    let segment = format!("_{}.data", outbox.__publisher_id());

    let mut loan = outbox.loan(1024).unwrap();
    assert_eq!(loan.len(), 1024);
    assert!(loan.iter().all(|c| *c == Candidate::zeroed()), "a loan is zeroed");
    assert_eq!(loan.header().header.layout_version, LAYOUT_VERSION);
    let written_at = mapping_of(loan.as_ptr().cast()).expect("loan is mapped");
    assert!(
        written_at.starts_with("/dev/shm/iox2_") && written_at.ends_with(&segment),
        "the loan lies in the publisher's data segment, not {written_at}"
    );
    for (i, c) in loan.iter_mut().enumerate() {
        fill_candidate(c, i);
    }
    *loan.header_mut() = CandidateBatchHeader {
        header: MsgHeader::new(42),
        batch: 0,
        batch_count: 1,
        first_index: 0,
        total_candidates: 1024,
    };
    assert_eq!(loan.send().unwrap(), 1);

    let waiter = checker.waiter().unwrap();
    let attached = waiter.attach(&[&inbox]).unwrap();
    assert_eq!(attached.wait(PATIENCE).unwrap(), Wake::Ready);
    let batch = inbox.try_receive().unwrap().expect("the batch");
    assert_eq!(batch.len(), 1024);
    let read_at = mapping_of(batch.as_ptr().cast()).expect("sample is mapped");
    assert!(
        read_at.starts_with("/dev/shm/iox2_") && read_at.ends_with(&segment),
        "the reader sees the publisher's data segment in place, not {read_at}"
    );
    for (i, c) in batch.iter().enumerate() {
        assert!(*c == candidate(i), "candidate {i} differs");
    }
    let h = batch.header();
    assert_eq!(
        (h.header.tick, h.batch, h.batch_count, h.total_candidates),
        (42, 0, 1, 1024)
    );
    assert_eq!(h.header.layout_version, LAYOUT_VERSION);
    assert!(batch.received_ns() >= h.header.publish_time_ns);
    eprintln!(
        "1024 candidates ({} MB): hop {} ns",
        (1024 * size_of::<Candidate>()) >> 20,
        batch.hop_ns()
    );
    drop(batch);

    // Without zeroing: every slot written by the initialiser.
    let loan = outbox.loan_uninit(3).unwrap().write_from_fn(|i| candidate(i + 7));
    loan.send().unwrap();
    let batch = inbox.try_receive().unwrap().unwrap();
    assert_eq!(batch.iter().map(|c| c.index).collect::<Vec<_>>(), [7, 8, 9]);
    drop(batch);

    match outbox.loan(1025) {
        Err(IpcError::Batch { service, detail }) => {
            assert_eq!(service, ns.service_name(Topic::Candidates));
            assert!(detail.contains("1025") && detail.contains("1024"), "{detail}");
        }
        other => panic!("expected a batch error, got {:?}", other.err()),
    }
}

#[test]
fn a_tick_in_four_batches_is_held_whole_by_the_checker() {
    let ns = namespace("batches");
    let sampler = stage(&ns, "sampler");
    let checker = stage(&ns, "checker");
    let inbox = checker.batch_inbox().unwrap();
    let config = BatchConfig::split(1009, 4);
    assert_eq!(config.max_slice_len, 253);
    let outbox = sampler.batch_outbox(config).unwrap();
    let total: usize = 1009;
    let count = total.div_ceil(config.max_slice_len);
    // The sampler may hold all batches of the tick at once (fill in parallel, then send).
    let mut loans = Vec::new();
    for b in 0..count {
        let first = b * config.max_slice_len;
        let len = config.max_slice_len.min(total - first);
        let mut loan = outbox.loan(len).unwrap();
        for (i, c) in loan.iter_mut().enumerate() {
            fill_candidate(c, first + i);
        }
        *loan.header_mut() = CandidateBatchHeader {
            header: MsgHeader::new(9),
            batch: b as u32,
            batch_count: count as u32,
            first_index: first as u32,
            total_candidates: total as u32,
        };
        loans.push(loan);
    }
    for loan in loans {
        loan.send().unwrap();
    }
    // The checker holds the whole tick in place.
    let held: Vec<_> = (0..count)
        .map(|_| inbox.try_receive().unwrap().expect("batch"))
        .collect();
    let mut next = 0;
    for batch in &held {
        assert_eq!(batch.header().first_index as usize, next);
        for c in batch.iter() {
            assert_eq!(c.index as usize, next);
            next += 1;
        }
    }
    assert_eq!(next, total);
    assert!(count <= MAX_BATCHES_PER_TICK);
}

#[test]
fn two_namespaces_do_not_see_each_other() {
    let (a, b) = (namespace("iso-a"), namespace("iso-b"));
    let (stage_a, stage_b) = (stage(&a, "both"), stage(&b, "both"));
    let (in_a, in_b) = (
        stage_a.inbox::<PlanMsg>().unwrap(),
        stage_b.inbox::<PlanMsg>().unwrap(),
    );
    let (out_a, out_b) = (
        stage_a.outbox::<PlanMsg>().unwrap(),
        stage_b.outbox::<PlanMsg>().unwrap(),
    );
    assert_eq!((out_a.subscriber_count(), out_b.subscriber_count()), (1, 1));
    out_a.send_copy(&plan(1)).unwrap();
    out_b.send_copy(&plan(2)).unwrap();
    out_b.send_copy(&plan(3)).unwrap();
    wait_for(&stage_a, &in_a);
    wait_for(&stage_b, &in_b);
    let ticks = |inbox: &Inbox<PlanMsg>| {
        let mut t = Vec::new();
        while let Some(m) = inbox.try_receive().unwrap() {
            t.push(m.header.tick);
        }
        t
    };
    assert_eq!(ticks(&in_a), [1]);
    assert_eq!(ticks(&in_b), [2, 3]);
    for (ns, other) in [(&a, &b), (&b, &a)] {
        let services = list_services(ns).unwrap();
        assert!(!services.is_empty());
        assert!(
            services
                .iter()
                .all(|s| ns.contains(&s.name) && !other.contains(&s.name))
        );
    }
}

#[test]
fn late_slow_and_dropped_subscribers_never_block_the_publisher() {
    let ns = namespace("overflow");
    let writer = stage(&ns, "plant");
    let outbox = writer.outbox::<PlantStateMsg>().unwrap();
    let mut slowest_send = Duration::ZERO;
    let mut send = |tick: u64| {
        let t = Instant::now();
        let mut loan = outbox.loan().unwrap();
        *loan = plant_state(tick);
        loan.send().unwrap();
        slowest_send = slowest_send.max(t.elapsed());
    };
    for tick in 0..50 {
        send(tick); // nobody listens
    }
    let readers = stage(&ns, "readers");
    let slow = readers.inbox::<PlantStateMsg>().unwrap(); // never reads until the end
    let dropped = readers.inbox::<PlantStateMsg>().unwrap();
    for tick in 50..53 {
        send(tick);
    }
    assert!(dropped.try_receive().unwrap().is_some());
    drop(dropped); // mid-stream, holding queued samples
    for tick in 53..300 {
        send(tick);
    }
    let late = readers.inbox::<PlantStateMsg>().unwrap();
    assert_eq!(outbox.subscriber_count(), 2);
    let drain = |inbox: &Inbox<PlantStateMsg>| {
        let mut t = Vec::new();
        while let Some(m) = inbox.try_receive().unwrap() {
            t.push(m.header.tick);
        }
        t
    };
    // The late reader is handed the history (the newest messages that fit both the history and its queue)
    // once the publisher looks for new subscribers (iceoryx2 does that on send or update_connections, not
    // when the subscriber connects); the slow one kept the newest samples that fit its queue, the older ones
    // were overwritten (safe overflow).
    let qos = Topic::PlantState.qos();
    assert_eq!(drain(&late), [] as [u64; 0]);
    outbox.update_connections().unwrap();
    let handed = qos.history.min(qos.subscriber_buffer) as u64;
    assert_eq!(drain(&late), (300 - handed..300).collect::<Vec<_>>());
    assert_eq!(
        drain(&slow),
        (300 - qos.subscriber_buffer as u64..300).collect::<Vec<_>>()
    );
    assert!(
        slowest_send < Duration::from_millis(50),
        "a send took {slowest_send:?}"
    );
    eprintln!("slowest of 300 sends with slow/dropped readers: {slowest_send:?}");
}

#[test]
fn receive_latest_skips_to_the_newest() {
    let ns = namespace("latest");
    let s = stage(&ns, "plant");
    let inbox = s.inbox::<PlanMsg>().unwrap();
    let outbox = s.outbox::<PlanMsg>().unwrap();
    for tick in 0..3 {
        outbox.send_copy(&plan(tick)).unwrap();
    }
    let latest = inbox.receive_latest().unwrap().unwrap();
    assert_eq!((latest.header.tick, latest.skipped()), (2, 2));
    assert!(inbox.receive_latest().unwrap().is_none());
}

#[test]
fn a_second_writer_of_a_topic_is_refused() {
    let ns = namespace("twowriters");
    let first = stage(&ns, "optimizer");
    let _outbox = first.outbox::<PlanMsg>().unwrap();
    let second = stage(&ns, "impostor");
    match second.outbox::<PlanMsg>() {
        Err(e @ IpcError::PortsExhausted { .. }) => {
            assert!(e.to_string().contains(&ns.service_name(Topic::Plan)), "{e}");
        }
        other => panic!("expected PortsExhausted, got {:?}", other.err()),
    }
}

/// Same type name as `PlanMsg` but another size: what a process built from changed source without a
/// version bump would bring.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("saarti::PlanMsg::v2")]
struct PlanWithOtherSize {
    header: MsgHeader,
    input: [f64; 2],
}
// SAFETY: repr(C), plain numbers, header first.
unsafe impl Message for PlanWithOtherSize {
    const TOPIC: Topic = Topic::Plan;
    fn validate(&self) -> Result<(), msg::Invalid> {
        Ok(())
    }
}

/// Same size as `PlanMsg`, another type name: another layout version.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("saarti::PlanMsg::v0")]
struct PlanOfAnotherVersion {
    header: MsgHeader,
    rest: [u64; (size_of::<PlanMsg>() - size_of::<MsgHeader>()) / 8],
}
// SAFETY: as above.
unsafe impl Message for PlanOfAnotherVersion {
    const TOPIC: Topic = Topic::Plan;
    fn validate(&self) -> Result<(), msg::Invalid> {
        Ok(())
    }
}

fn assert_layout_error(result: Result<impl Sized, IpcError>, ns: &Namespace, found: &str, expected: &str) {
    let Err(error) = result else {
        panic!(
            "opening {} with another payload must fail",
            ns.service_name(Topic::Plan)
        )
    };
    let text = error.to_string();
    eprintln!("{text}");
    match error {
        IpcError::PayloadLayout {
            service,
            found: f,
            expected: e,
        } => {
            assert_eq!(service, ns.service_name(Topic::Plan));
            assert!(f.contains(found), "found: {f}");
            assert!(e.contains(expected), "expected: {e}");
        }
        other => panic!("expected PayloadLayout, got {other:?}"),
    }
    assert!(text.contains("carries another payload layout") && text.contains(REBUILD_ADVICE));
}

#[test]
fn another_payload_layout_is_refused_with_a_clear_error() {
    let plan_size = format!("saarti::PlanMsg::v{LAYOUT_VERSION}, {} B", size_of::<PlanMsg>());
    let ns = namespace("layout");
    let optimizer = stage(&ns, "optimizer");
    let _outbox = optimizer.outbox::<PlanMsg>().unwrap();
    let stranger = stage(&ns, "stranger");
    let other_size = format!(
        "saarti::PlanMsg::v{LAYOUT_VERSION}, {} B",
        size_of::<PlanWithOtherSize>()
    );
    assert_layout_error(
        stranger.inbox::<PlanWithOtherSize>(),
        &ns,
        &plan_size,
        &other_size,
    );
    assert_layout_error(
        stranger.outbox::<PlanOfAnotherVersion>(),
        &ns,
        &plan_size,
        "saarti::PlanMsg::v0",
    );

    // The other way round: the stranger created the service first.
    let ns = namespace("layout-rev");
    let stranger = stage(&ns, "stranger");
    let _inbox = stranger.inbox::<PlanOfAnotherVersion>().unwrap();
    let plant = stage(&ns, "plant");
    assert_layout_error(plant.inbox::<PlanMsg>(), &ns, "saarti::PlanMsg::v0", &plan_size);
}

#[test]
fn a_message_of_another_layout_version_is_refused_on_receive() {
    let ns = namespace("version");
    let s = stage(&ns, "plant");
    let inbox = s.inbox::<PlanMsg>().unwrap();
    let outbox = s.outbox::<PlanMsg>().unwrap();
    let mut loan = outbox.loan().unwrap();
    *loan = plan(1);
    loan.__send_with_layout_version(LAYOUT_VERSION + 1).unwrap();
    outbox.send_copy(&plan(2)).unwrap();
    match inbox.try_receive() {
        Err(e @ IpcError::LayoutVersion { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains(&ns.service_name(Topic::Plan)) && text.contains(REBUILD_ADVICE),
                "{text}"
            );
            assert_eq!(
                e,
                IpcError::LayoutVersion {
                    service: ns.service_name(Topic::Plan),
                    found: LAYOUT_VERSION + 1,
                    expected: LAYOUT_VERSION
                }
            );
        }
        other => panic!(
            "expected LayoutVersion, got {:?}",
            other.map(|m| m.map(|m| m.header))
        ),
    }
    assert_eq!(
        inbox.try_receive().unwrap().unwrap().header.tick,
        2,
        "the next message is fine"
    );

    let batches = s.batch_inbox().unwrap();
    let out = s.batch_outbox(BatchConfig::new(4)).unwrap();
    out.loan(2).unwrap().__send_with_layout_version(0).unwrap();
    assert!(matches!(
        batches.try_receive(),
        Err(IpcError::LayoutVersion { found: 0, .. })
    ));
}

/// Opens every port of the pipeline in `ns`, as the five stages would.
fn whole_pipeline(ns: &Namespace) -> Vec<Box<dyn std::any::Any>> {
    let mut keep: Vec<Box<dyn std::any::Any>> = Vec::new();
    let plant = stage(ns, "plant");
    let publisher = stage(ns, "publisher");
    let sampler = stage(ns, "sampler");
    let checker = stage(ns, "checker");
    let optimizer = stage(ns, "optimizer");
    keep.push(Box::new(plant.outbox::<PlantStateMsg>().unwrap()));
    keep.push(Box::new(plant.inbox::<PlanMsg>().unwrap()));
    keep.push(Box::new(publisher.inbox::<PlantStateMsg>().unwrap()));
    keep.push(Box::new(publisher.outbox::<SceneMsg>().unwrap()));
    keep.push(Box::new(sampler.inbox::<PlantStateMsg>().unwrap()));
    keep.push(Box::new(sampler.inbox::<SceneMsg>().unwrap()));
    keep.push(Box::new(sampler.batch_outbox(BatchConfig::default()).unwrap()));
    keep.push(Box::new(checker.inbox::<SceneMsg>().unwrap()));
    keep.push(Box::new(checker.batch_inbox().unwrap()));
    keep.push(Box::new(checker.inbox::<PlanMsg>().unwrap()));
    keep.push(Box::new(checker.outbox::<WarmStartMsg>().unwrap()));
    keep.push(Box::new(optimizer.inbox::<SceneMsg>().unwrap()));
    keep.push(Box::new(optimizer.inbox::<WarmStartMsg>().unwrap()));
    keep.push(Box::new(optimizer.outbox::<PlanMsg>().unwrap()));
    keep.push(Box::new(optimizer.outbox::<TelemetryMsg>().unwrap()));
    keep.push(Box::new(plant.inbox::<TelemetryMsg>().unwrap()));
    for s in [plant, publisher, sampler, checker, optimizer] {
        keep.push(Box::new(s));
    }
    keep
}

fn data_segment(publisher_id: u128) -> Option<PathBuf> {
    let suffix = format!("_{publisher_id}.data");
    let shm = locations().shm;
    std::fs::read_dir(&shm)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(&suffix))
        })
}

#[test]
fn nothing_of_a_namespace_remains_after_its_nodes_are_dropped() {
    let ns = namespace("hygiene");
    let where_ = locations();
    assert_eq!(where_.root, PathBuf::from("/tmp/iceoryx2/"));
    assert_eq!(where_.prefix, "iox2_");
    let writer = stage(&ns, "optimizer");
    let outbox = writer.outbox::<PlanMsg>().unwrap();
    let segment = data_segment(outbox.__publisher_id()).expect("the publisher's data segment is in /dev/shm");
    let pipeline = whole_pipeline(&namespace("hygiene-pipeline"));
    drop(pipeline);

    let ns = namespace("hygiene-full");
    let pipeline = whole_pipeline(&ns);
    let services = list_services(&ns).unwrap();
    let mut expected: Vec<(String, &str)> = Topic::ALL
        .iter()
        .flat_map(|t| {
            [
                (ns.service_name(*t), "event"),
                (ns.service_name(*t), "publish_subscribe"),
            ]
        })
        .collect();
    expected.sort();
    assert_eq!(
        services
            .iter()
            .map(|s| (s.name.clone(), s.pattern))
            .collect::<Vec<_>>(),
        expected,
        "each topic is a publish-subscribe and an event service of the same name"
    );
    for s in &services {
        assert!(
            where_.service_file(&s.hash).exists(),
            "{} has its static config file",
            s.name
        );
    }
    drop(pipeline);
    assert!(list_services(&ns).unwrap().is_empty(), "{:?}", list_services(&ns));
    for s in &services {
        assert!(
            !where_.service_file(&s.hash).exists(),
            "{} left its file behind",
            s.name
        );
    }

    drop(outbox);
    drop(writer);
    assert!(
        !segment.exists(),
        "the data segment is removed with its publisher"
    );
}

#[test]
fn the_waiter_wakes_on_a_message_and_times_out_without_one() {
    for mode in [WaitMode::Event, WaitMode::Spin] {
        let ns = namespace("wait");
        let (reader, _) = Stage::open(&ns, "plant", mode).unwrap();
        let plans = reader.inbox::<PlanMsg>().unwrap();
        let states = reader.inbox::<PlantStateMsg>().unwrap();
        let waiter = reader.waiter().unwrap();
        assert_eq!(waiter.mode(), mode);
        let attached = waiter.attach(&[&plans, &states]).unwrap();

        let cpu_before = thread_cpu();
        let t = Instant::now();
        assert_eq!(attached.wait(Duration::from_millis(300)).unwrap(), Wake::Timeout);
        let (waited, cpu) = (t.elapsed(), thread_cpu() - cpu_before);
        assert!(
            waited >= Duration::from_millis(300) && waited < Duration::from_secs(5),
            "{waited:?}"
        );
        if mode == WaitMode::Event {
            assert!(
                cpu < Duration::from_millis(50),
                "an idle event wait used {cpu:?} of CPU"
            );
        }

        // The writer stays until the message was read: a subscriber that has not yet connected to a
        // publisher misses what that publisher sent if it is gone before the subscriber looks.
        let (done, done_rx) = std::sync::mpsc::channel::<()>();
        let writer_ns = ns.clone();
        let writer = std::thread::spawn(move || {
            let s = stage(&writer_ns, "optimizer");
            let outbox = s.outbox::<PlanMsg>().unwrap();
            std::thread::sleep(Duration::from_millis(50));
            outbox.send_copy(&plan(8)).unwrap();
            done_rx.recv_timeout(PATIENCE).unwrap();
        });
        let t = Instant::now();
        assert_eq!(attached.wait(PATIENCE).unwrap(), Wake::Ready, "{mode:?}");
        assert!(t.elapsed() < PATIENCE);
        assert_eq!(plans.try_receive().unwrap().unwrap().header.tick, 8);
        done.send(()).unwrap();
        writer.join().unwrap();
        // The notification was consumed with the message: no false wake-up.
        assert_eq!(
            attached.wait(Duration::from_millis(30)).unwrap(),
            Wake::Timeout,
            "{mode:?}"
        );
        eprintln!("{mode:?}: idle wait of 300 ms used {cpu:?} CPU");
    }
}

fn thread_cpu() -> Duration {
    let mut usage: libc::rusage = unsafe { core::mem::zeroed() };
    // SAFETY: valid out-pointer.
    assert_eq!(unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) }, 0);
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

#[test]
fn each_service_has_the_documented_qos_and_memory() {
    let ns = namespace("qos");
    let s = stage(&ns, "all");
    let batch = BatchConfig::split(1009, 4);
    let keep = (
        s.outbox::<PlantStateMsg>().unwrap(),
        s.outbox::<SceneMsg>().unwrap(),
        s.outbox::<WarmStartMsg>().unwrap(),
        s.outbox::<PlanMsg>().unwrap(),
        s.batch_outbox(batch).unwrap(),
        s.outbox::<TelemetryMsg>().unwrap(),
    );
    let ids = [
        (Topic::PlantState, keep.0.__publisher_id()),
        (Topic::Scene, keep.1.__publisher_id()),
        (Topic::WarmStart, keep.2.__publisher_id()),
        (Topic::Plan, keep.3.__publisher_id()),
        (Topic::Candidates, keep.4.__publisher_id()),
        (Topic::Telemetry, keep.5.__publisher_id()),
    ];
    for (topic, id) in ids {
        let q = topic.qos();
        let details = iceoryx2::service::ipc::Service::details(
            &ServiceName::new(&ns.service_name(topic)).unwrap(),
            Config::global_config(),
            MessagingPattern::PublishSubscribe,
        )
        .unwrap()
        .expect("service exists");
        let live = details.static_details.publish_subscribe();
        assert_eq!(
            (
                live.max_publishers(),
                live.max_subscribers(),
                live.max_nodes(),
                live.subscriber_max_buffer_size(),
                live.history_size(),
                live.subscriber_max_borrowed_samples(),
                live.has_safe_overflow()
            ),
            (
                q.max_publishers,
                q.max_subscribers,
                q.max_nodes,
                q.subscriber_max_buffer,
                q.history,
                q.subscriber_max_borrowed,
                true
            ),
            "{topic}"
        );
        let memory = publisher_memory(topic, batch);
        let file = data_segment(id).expect("data segment");
        let bytes = std::fs::metadata(&file).unwrap().len() as usize;
        assert!(
            bytes >= memory.bytes && bytes <= memory.bytes + 1024 + 16 * memory.chunks,
            "{topic}: segment file {bytes} B, computed {memory:?}"
        );
    }
    assert!(Topic::ALL.iter().all(|t| t.qos().safe_overflow));
    // the pipeline's readers, the recorder and at least one observer
    assert!(Topic::PlantState.qos().max_subscribers > 3 + 1 && Topic::Plan.qos().max_subscribers > 2 + 1);
    eprintln!("{}", qos_table_markdown(batch));
    eprintln!("{}", qos_table_markdown(BatchConfig::new(1024)));
}

#[test]
fn names_are_validated_and_spelled_in_one_place() {
    for good in ["saarti", "ci/run-17", "a_b-C9", "x"] {
        assert_eq!(Namespace::new(good).unwrap().as_str(), good);
    }
    for (bad, why) in [
        ("", "must not be empty"),
        ("a b", "' ' at byte 1"),
        ("/x", "'/' only separates"),
        ("x/", "'/' only separates"),
        ("a//b", "'/' only separates"),
        ("grün", "'ü'"),
        ("iox2://x", "':'"),
    ] {
        let e = Namespace::new(bad).unwrap_err();
        assert!(
            matches!(
                &e,
                IpcError::InvalidName {
                    what: "namespace",
                    ..
                }
            ) && e.to_string().contains(why),
            "{bad:?}: {e}"
        );
    }
    let long = "n".repeat(65);
    assert!(
        Namespace::new(&long)
            .unwrap_err()
            .to_string()
            .contains("at most 64")
    );
    assert!(matches!(
        Stage::open(&namespace("names"), "bad/stage", WaitMode::Event),
        Err(IpcError::InvalidName {
            what: "stage name",
            ..
        })
    ));

    let ns = Namespace::default();
    assert_eq!(ns.as_str(), "saarti");
    let names: Vec<_> = Topic::ALL.iter().map(|t| ns.service_name(*t)).collect();
    assert_eq!(
        names,
        [
            "saarti/plant/state",
            "saarti/scene",
            "saarti/sampler/candidates",
            "saarti/checker/warm_start",
            "saarti/optimizer/plan",
            "saarti/telemetry"
        ]
    );
    assert!(ns.contains("saarti/scene") && !ns.contains("saarti2/scene") && !ns.contains("saarti"));
    assert_eq!(
        "ci/x".parse::<Namespace>().unwrap(),
        Namespace::new("ci/x").unwrap()
    );
}

#[test]
fn every_type_name_carries_the_layout_version() {
    // SAFETY (all): reading a type name is harmless.
    let names = unsafe {
        [
            <PlantStateMsg as ZeroCopySend>::type_name(),
            <SceneMsg as ZeroCopySend>::type_name(),
            <CandidateBatchHeader as ZeroCopySend>::type_name(),
            <WarmStartMsg as ZeroCopySend>::type_name(),
            <PlanMsg as ZeroCopySend>::type_name(),
        ]
    };
    let suffix = format!("::v{LAYOUT_VERSION}");
    for name in names {
        assert!(
            name.starts_with("saarti::") && name.ends_with(&suffix),
            "{name}: a layout change must bump LAYOUT_VERSION and every type name with it"
        );
    }
}

/// `BatchOutbox::prefault` makes every page of the candidate publisher's segment resident (`mincore` over
/// its mapping, `BatchOutbox::segment_mapping`: none resident but the few the allocator wrote before, all
/// after), and a batch still goes through afterwards.
#[test]
fn prefault_makes_the_candidate_segment_resident() {
    let ns = namespace("prefault");
    let sampler = stage(&ns, "sampler");
    let checker = stage(&ns, "checker");
    let inbox = checker.batch_inbox().unwrap();
    let outbox = sampler.batch_outbox(BatchConfig::new(64)).unwrap();
    let resident = |outbox: &transport::BatchOutbox| -> (usize, usize) {
        let range = outbox.segment_mapping().unwrap();
        let (lo, hi) = (range.start, range.end);
        let page = 4096;
        let mut pages = vec![0u8; (hi - lo).div_ceil(page)];
        // SAFETY: [lo, hi) is a mapping of this process; `pages` has one byte per page of it.
        let rc = unsafe { libc::mincore(lo as *mut libc::c_void, hi - lo, pages.as_mut_ptr()) };
        assert_eq!(rc, 0);
        (pages.iter().filter(|&&p| p & 1 != 0).count(), pages.len())
    };
    let (before, total) = resident(&outbox);
    assert!(total > 100, "a segment of {total} pages");
    assert!(before < total / 2, "{before} of {total} pages resident before");
    let bytes = outbox.prefault().unwrap();
    assert_eq!(bytes.div_ceil(4096), total);
    let (after, _) = resident(&outbox);
    assert_eq!(after, total, "every page resident after");
    let mut loan = outbox.loan(3).unwrap();
    loan.header_mut().header.tick = 7;
    loan.send().unwrap();
    assert_eq!(inbox.try_receive().unwrap().unwrap().header().header.tick, 7);
}
