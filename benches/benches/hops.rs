//! Hops (issue 6, DESIGN section 11): a cross-process ping-pong for every payload type of the pipeline,
//! through the transport crate (iceoryx2 shared memory) waiting event-driven and busy-polling, against the baseline
//! of the same content serialised with serde (postcard) and sent over a Unix domain socket between the
//! same two processes.
//!
//! `cargo bench -p benches --bench hops` (about 2 minutes). Cargo builds the `hop_peer` binary of this
//! package for the benchmark (`CARGO_BIN_EXE_hop_peer`); the benchmark starts it once with one end of a
//! `UnixStream` pair as its stdin (control channel and baseline data channel) and drives it case by case
//! (see `benches::hop`). Each criterion group `hops/<payload>` has three functions: `iceoryx2_event`,
//! `iceoryx2_spin` and `uds_postcard`; criterion times round trips (`iter_custom`), one-way is half of
//! that. Services live under the namespace `hops<pid>/...`, one pair of namespaces per case, and are gone
//! when the case ends; the benchmark checks that nothing of it remains at the end.
//!
//! What one round trip is:
//! - fixed-size messages: the bench copies a complete sample message into a loan and sends it; the peer
//!   copies what it received into its own loan and sends it back; the bench takes it;
//! - candidate batches: the bench loans a slice of n candidates in place, writes the header and the first
//!   and last candidate (the sampler's filling of the rest is its compute, not the hop) and sends it; the
//!   peer reads header, first and last candidate in place and answers with a `PlantStateMsg`;
//! - socket baseline: the bench serialises the serde mirror of the same content (trajectories cut to
//!   N = 50), writes it length-prefixed, the peer reads and deserialises it completely, serialises its
//!   answer (the same message, or a `PlantStateMsg` for batches) and the bench reads and deserialises that.
//!
//! After criterion's output the benchmark prints a table and the budget checks: criterion's medians (of
//! per-sample means), the median and p99 of single round trips timed for a second after criterion, the
//! medians of the one-way hops each receiver measured from the publish stamps (pings at the peer, answers at
//! the bench; for a batch case these are the batch hop and the small-message hop under the same conditions),
//! the shared memory of the candidate publishers, and how much CPU the machine's other processes used
//! during each case.
//!
//! Reading the numbers on a shared virtual machine: an event-driven hop is a wake-up of a sleeping process.
//! When the vCPU it wakes on is halted (an otherwise idle guest; on the 2-core VM `guest_halt_poll_ns` is 0,
//! so an idle vCPU halts at once) the wake-up goes through the hypervisor and costs tens of µs; when other
//! work keeps the vCPUs running it costs a few µs. Busy-polling on two cores shared with other work gets
//! preempted for whole time slices, which inflates criterion's per-sample means; the single round trips'
//! median and the receivers' hop medians show the hop itself.

use core::cell::RefCell;
use core::time::Duration;
use std::io::{BufReader, Write};
use std::os::fd::OwnedFd;
use std::os::unix::fs::MetadataExt;
use std::os::unix::net::UnixStream;
use std::process::{Child, Stdio};
use std::time::Instant;

use benches::hop::wire::{
    BatchW, PlanW, PlantStateW, SceneW, WarmStartW, Wire, batch_checksum_w, sample_batch,
};
use benches::hop::{
    Command, HopStats, Payload, Reply, STOP_TICK, Transport, batch_checksum, batch_header, read_frame,
    sample_candidate, sample_plan, sample_plant_state, sample_scene, sample_warm_start, write_frame,
    write_stop_frame,
};
use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode};
use msg::PlantStateMsg;
use msg::{Payload as Message, Topic};
use transport::{
    Attached, BatchConfig, Endpoint as Stage, Inbox, Namespace, Received, WaitMode, Wake, list_services,
    monotonic_ns,
};

/// The small message and the largest batch run first and back to back, so that their ratio (a budget)
/// compares two measurements under the same load of the machine; the table lists `Payload::ALL` order.
const RUN_ORDER: [Payload; 8] = [
    Payload::PlantState,
    Payload::Batch(4096),
    Payload::Scene,
    Payload::WarmStart,
    Payload::Plan,
    Payload::Batch(64),
    Payload::Batch(256),
    Payload::Batch(1024),
];

/// Longest wait for an answer before the benchmark gives up on the peer.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

const SAMPLE_SIZE: usize = 20;
const WARM_UP: Duration = Duration::from_millis(800);
const MEASUREMENT: Duration = Duration::from_secs(2);
/// The socket baseline of the large batches: a round trip takes milliseconds.
const SLOW_SAMPLE_SIZE: usize = 10;
const SLOW_MEASUREMENT: Duration = Duration::from_secs(3);
/// After criterion, single round trips are timed for this long (at most [`DISTRIBUTION_MAX`]) to give a
/// per-message median and p99, which a few preempted iterations cannot shift the way they shift the mean of
/// a criterion sample.
const DISTRIBUTION_TIME: Duration = Duration::from_secs(1);
const DISTRIBUTION_MAX: usize = 200_000;

fn main() {
    let mut criterion = Criterion::default().nresamples(20_000).configure_from_args();
    let base = format!("hops{}", std::process::id());
    let shm_at_start = shm_bytes();
    let mut peer = Peer::start();
    let mut rows = Vec::new();
    for (case, payload) in RUN_ORDER.into_iter().enumerate() {
        let mut group = criterion.benchmark_group(format!("hops/{}", payload.name()));
        group
            .sample_size(SAMPLE_SIZE)
            .warm_up_time(WARM_UP)
            .measurement_time(MEASUREMENT);
        for (t, transport) in [
            Transport::Iceoryx2 { spin: false },
            Transport::Iceoryx2 { spin: true },
            Transport::Socket,
        ]
        .into_iter()
        .enumerate()
        {
            let slow = transport == Transport::Socket && matches!(payload, Payload::Batch(n) if n >= 1024);
            let sample_size = if slow { SLOW_SAMPLE_SIZE } else { SAMPLE_SIZE };
            if slow {
                group
                    .sample_size(sample_size)
                    .measurement_time(SLOW_MEASUREMENT)
                    .sampling_mode(SamplingMode::Flat);
            }
            let namespaces = (
                format!("{base}/c{case}t{t}/ping"),
                format!("{base}/c{case}t{t}/pong"),
            );
            let mut row = run_case(&mut group, &mut peer, payload, transport, &namespaces);
            row.sample_size = sample_size;
            rows.push(row);
        }
        group.finish();
    }
    peer.exit();
    let leftovers = Namespace::new(&base)
        .ok()
        .and_then(|ns| list_services(&ns).ok())
        .map_or(0, |services| services.len());
    criterion.final_summary();
    summary(&rows, leftovers, shm_at_start);
}

/// One benchmark function's outcome.
struct Row {
    payload: Payload,
    transport: Transport,
    sample_size: usize,
    /// (iterations, elapsed) of every `iter_custom` call, warm-up first.
    samples: Vec<(u64, Duration)>,
    /// One-way hops of the pings as the peer measured them from their publish stamps.
    peer: HopStats,
    /// For batches: what the candidate publisher's data segment costs.
    shm: Option<ShmUse>,
    /// For the socket baseline: bytes of the serialised ping.
    wire_bytes: Option<usize>,
    /// Single round trips timed after criterion.
    round_trips: HopStats,
    /// One-way hops of the answers as the bench measured them from their publish stamps.
    pong: HopStats,
    /// CPU time other processes of the machine used during the case, in cores (of 2 on the target
    /// machine): the event-driven hop is a wake-up, and a busy machine delays it.
    others_cores: f64,
}

/// The shared memory of a candidate publisher, bytes.
#[derive(Debug, Clone, Copy)]
struct ShmUse {
    /// Its data segment as the transport crate sizes it (`transport::publisher_memory`).
    predicted: u64,
    /// Growth of the iceoryx2 files' sizes in `/dev/shm` when it was created.
    file_growth: u64,
    /// Growth of their allocated blocks (resident memory) when it was created and after the run.
    resident_at_creation: u64,
    resident_after_run: u64,
}

impl Row {
    /// Median over criterion's measurement samples (the last `sample_size` calls) of the time per
    /// round trip, ns: criterion's median estimate.
    fn median_round_trip_ns(&self) -> f64 {
        let k = self.sample_size.min(self.samples.len());
        let mut per_iter: Vec<f64> = self.samples[self.samples.len() - k..]
            .iter()
            .map(|(n, d)| d.as_nanos() as f64 / *n as f64)
            .collect();
        per_iter.sort_by(f64::total_cmp);
        match per_iter.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => per_iter[n / 2],
            n => 0.5 * (per_iter[n / 2 - 1] + per_iter[n / 2]),
        }
    }
}

fn run_case(
    group: &mut BenchmarkGroup<'_, WallTime>,
    peer: &mut Peer,
    payload: Payload,
    transport: Transport,
    (ping_ns, pong_ns): &(String, String),
) -> Row {
    let id = match transport {
        Transport::Iceoryx2 { spin: false } => "iceoryx2_event",
        Transport::Iceoryx2 { spin: true } => "iceoryx2_spin",
        Transport::Socket => "uds_postcard",
    };
    let load_at_start = CpuSnapshot::take(peer.pid());
    let mut case = Case {
        group,
        id,
        peer,
        samples: RefCell::new(Vec::new()),
        shm: None,
        wire_bytes: None,
        round_trips: HopStats::default(),
        pong_hops: Vec::with_capacity(MAX_RECORDED),
    };
    case.peer.send(&Command::Setup {
        payload,
        transport,
        ping_namespace: ping_ns.clone(),
        pong_namespace: pong_ns.clone(),
    });
    let namespaces = || {
        (
            Namespace::new(ping_ns).expect("valid namespace"),
            Namespace::new(pong_ns).expect("valid namespace"),
        )
    };
    match transport {
        Transport::Iceoryx2 { spin } => {
            let mode = if spin { WaitMode::Spin } else { WaitMode::Event };
            let (ping, pong) = namespaces();
            match payload {
                Payload::PlantState => case.iceoryx2_fixed(&ping, &pong, mode, sample_plant_state),
                Payload::Scene => case.iceoryx2_fixed(&ping, &pong, mode, sample_scene),
                Payload::WarmStart => case.iceoryx2_fixed(&ping, &pong, mode, sample_warm_start),
                Payload::Plan => case.iceoryx2_fixed(&ping, &pong, mode, sample_plan),
                Payload::Batch(n) => case.iceoryx2_batch(&ping, &pong, mode, n),
            }
        }
        Transport::Socket => match payload {
            Payload::PlantState => case.socket_echo(PlantStateW::from(&sample_plant_state(0))),
            Payload::Scene => case.socket_echo(SceneW::from(&sample_scene(0))),
            Payload::WarmStart => case.socket_echo(WarmStartW::from(&sample_warm_start(0))),
            Payload::Plan => case.socket_echo(PlanW::from(&sample_plan(0))),
            Payload::Batch(n) => {
                let batch = sample_batch(0, n);
                let expected = batch_checksum_w(&batch);
                case.socket::<BatchW, PlantStateW>(batch, |answer: &PlantStateW| answer.state[0] == expected)
            }
        },
    }
    let pong = HopStats::from_hops(&mut case.pong_hops);
    let peer_pid = case.peer.pid();
    let peer = case.peer.expect_done();
    let others_cores = CpuSnapshot::take(peer_pid).others_cores_since(&load_at_start);
    Row {
        payload,
        transport,
        sample_size: SAMPLE_SIZE,
        samples: case.samples.into_inner(),
        peer,
        shm: case.shm,
        wire_bytes: case.wire_bytes,
        round_trips: case.round_trips,
        pong,
        others_cores,
    }
}

struct Case<'g, 'c, 'p> {
    group: &'g mut BenchmarkGroup<'c, WallTime>,
    id: &'static str,
    peer: &'p mut Peer,
    samples: RefCell<Vec<(u64, Duration)>>,
    shm: Option<ShmUse>,
    wire_bytes: Option<usize>,
    round_trips: HopStats,
    /// One-way hops of the answers, from the peer's publish stamp to the bench having the answer.
    pong_hops: Vec<u64>,
}

impl Case<'_, '_, '_> {
    fn iceoryx2_fixed<T: Message>(
        &mut self,
        ping_ns: &Namespace,
        pong_ns: &Namespace,
        mode: WaitMode,
        sample: fn(u64) -> T,
    ) {
        let (ping, _) = Stage::open(ping_ns, "bench", mode).expect("ping stage");
        let (pong, _) = Stage::open(pong_ns, "bench", mode).expect("pong stage");
        let outbox = ping.outbox::<T>().expect("ping outbox");
        let inbox = pong.inbox::<T>().expect("pong inbox");
        self.peer.expect_ready();
        let waiter = pong.waiter().expect("waiter");
        let attached = waiter.attach(&[&inbox]).expect("attach");
        let mut message = sample(0);
        self.round_trips = measure(self.group, self.id, &self.samples, |tick| {
            message.header_mut().tick = tick;
            outbox.send_copy(&message).expect("send");
            let answer = wait_for(&attached, &inbox);
            assert_eq!(answer.header().tick, tick, "hop_peer answered another ping");
            record(&mut self.pong_hops, answer.hop_ns());
        });
        message.header_mut().tick = STOP_TICK;
        outbox.send_copy(&message).expect("send the stop ping");
    }

    fn iceoryx2_batch(&mut self, ping_ns: &Namespace, pong_ns: &Namespace, mode: WaitMode, n: u32) {
        let len = n as usize;
        let (ping, _) = Stage::open(ping_ns, "bench", mode).expect("ping stage");
        let (pong, _) = Stage::open(pong_ns, "bench", mode).expect("pong stage");
        // One loan at a time: the least memory the transport lets a candidate publisher preallocate.
        let config = BatchConfig {
            max_slice_len: len,
            max_loaned: 1,
        };
        let before = shm_bytes();
        let outbox = ping.batch_outbox(config).expect("batch outbox");
        let created = shm_bytes();
        let inbox = pong.inbox::<PlantStateMsg>().expect("pong inbox");
        self.peer.expect_ready();
        let waiter = pong.waiter().expect("waiter");
        let attached = waiter.attach(&[&inbox]).expect("attach");
        let (first, last) = (sample_candidate(0), sample_candidate(n - 1));
        let send = |tick: u64| {
            let mut loan = outbox.loan_uninit(len).expect("loan");
            *loan.header_mut() = batch_header(tick, n);
            let slots = loan.candidates_mut();
            slots[0].write(first);
            slots[len - 1].write(last);
            // SAFETY: every byte of the slice holds a valid Candidate although only two slots were
            // written here: the data segment is a fresh POSIX shared-memory object, whose bytes read as
            // zero until written (iceoryx2 creates it for this publisher), all-zero bytes are a valid
            // Candidate (plain u32/f64 fields), and everything written into the segment since is a
            // Candidate. Filling all slots would time the sampler's writing (up to 17 MB per batch), not
            // the hop.
            let loan = unsafe { loan.assume_init() };
            loan.send().expect("send");
        };
        let expected = batch_checksum(&batch_header(0, n), &first, &last);
        self.round_trips = measure(self.group, self.id, &self.samples, |tick| {
            send(tick);
            let answer = wait_for(&attached, &inbox);
            assert_eq!(answer.header.tick, tick, "hop_peer answered another batch");
            assert_eq!(answer.state[0], expected, "hop_peer read another batch content");
            record(&mut self.pong_hops, answer.hop_ns());
        });
        let after_run = shm_bytes();
        self.shm = Some(ShmUse {
            predicted: transport::publisher_memory(Topic::Candidates, config).bytes as u64,
            file_growth: created.0.saturating_sub(before.0),
            resident_at_creation: created.1.saturating_sub(before.1),
            resident_after_run: after_run.1.saturating_sub(before.1),
        });
        send(STOP_TICK);
    }

    fn socket_echo<W: Wire + Clone>(&mut self, message: W) {
        self.socket::<W, W>(message, |_| true);
    }

    fn socket<P: Wire, R: Wire>(&mut self, mut message: P, check: impl Fn(&R) -> bool) {
        self.peer.expect_ready();
        let mut write_buf = Vec::new();
        let mut read_buf = Vec::new();
        let peer = &mut *self.peer;
        self.round_trips = measure(self.group, self.id, &self.samples, |tick| {
            message.header_mut().tick = tick;
            message.header_mut().publish_time_ns = monotonic_ns();
            write_frame(&mut peer.writer, &mut write_buf, &message).expect("write to hop_peer");
            let answer: R = read_frame(&mut peer.reader, &mut read_buf).expect("read from hop_peer");
            let hop = monotonic_ns().saturating_sub(answer.header().publish_time_ns);
            record(&mut self.pong_hops, hop);
            assert_eq!(answer.header().tick, tick, "hop_peer answered another ping");
            assert!(check(&answer), "hop_peer's answer does not match the ping");
        });
        self.wire_bytes = write_buf.len().checked_sub(4);
        write_stop_frame(&mut peer.writer).expect("write to hop_peer");
    }
}

/// Runs criterion on `round_trip` (given the tick, does one round trip) and records its samples, then times
/// single round trips for up to [`DISTRIBUTION_TIME`] outside criterion and returns their distribution.
fn measure(
    group: &mut BenchmarkGroup<'_, WallTime>,
    id: &str,
    samples: &RefCell<Vec<(u64, Duration)>>,
    mut round_trip: impl FnMut(u64),
) -> HopStats {
    // Connect both directions before timing anything.
    let mut tick = 0;
    for _ in 0..10 {
        tick += 1;
        round_trip(tick);
    }
    group.bench_function(id, |b| {
        b.iter_custom(|iters| {
            let start = Instant::now();
            for _ in 0..iters {
                tick += 1;
                round_trip(tick);
            }
            let elapsed = start.elapsed();
            samples.borrow_mut().push((iters, elapsed));
            elapsed
        })
    });
    if samples.borrow().is_empty() {
        // Filtered out (or `--list`): criterion did not run it.
        return HopStats::default();
    }
    let benchmarking = std::env::args().any(|a| a == "--bench");
    let budget = if benchmarking {
        DISTRIBUTION_TIME
    } else {
        Duration::from_millis(20)
    };
    let mut round_trips = Vec::with_capacity(DISTRIBUTION_MAX);
    let start = Instant::now();
    while round_trips.len() < DISTRIBUTION_MAX && start.elapsed() < budget {
        tick += 1;
        let t0 = monotonic_ns();
        round_trip(tick);
        round_trips.push(monotonic_ns() - t0);
    }
    HopStats::from_hops(&mut round_trips)
}

/// Most hops recorded per case and direction (preallocated so recording never reallocates mid-run).
const MAX_RECORDED: usize = 1 << 22;

fn record(hops: &mut Vec<u64>, hop: u64) {
    if hops.len() < hops.capacity() {
        hops.push(hop);
    }
}

/// Waits for the answer to the last ping.
fn wait_for<T: Message>(attached: &Attached<'_, '_>, inbox: &Inbox<T>) -> Received<T> {
    loop {
        match attached.wait(ANSWER_TIMEOUT).expect("wait") {
            Wake::Ready => {
                if let Some(answer) = inbox.try_receive().expect("receive") {
                    return answer;
                }
            }
            Wake::Timeout => panic!("hop_peer did not answer within {ANSWER_TIMEOUT:?}"),
            Wake::Shutdown => panic!("interrupted"),
        }
    }
}

/// The peer process and the control socket to it.
struct Peer {
    child: Option<Child>,
    reader: BufReader<UnixStream>,
    writer: UnixStream,
    buf: Vec<u8>,
}

impl Peer {
    fn start() -> Self {
        let (ours, theirs) = UnixStream::pair().expect("socket pair");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_hop_peer"))
            .stdin(Stdio::from(OwnedFd::from(theirs)))
            .stdout(Stdio::null())
            .spawn()
            .expect("start hop_peer");
        let writer = ours.try_clone().expect("clone the socket");
        Self {
            child: Some(child),
            reader: BufReader::with_capacity(1 << 16, ours),
            writer,
            buf: Vec::new(),
        }
    }

    fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    fn send(&mut self, command: &Command) {
        write_frame(&mut self.writer, &mut self.buf, command).expect("write to hop_peer");
        self.writer.flush().expect("write to hop_peer");
    }

    fn receive(&mut self) -> Reply {
        read_frame(&mut self.reader, &mut self.buf).expect("read from hop_peer")
    }

    fn expect_ready(&mut self) {
        match self.receive() {
            Reply::Ready => {}
            other => panic!("hop_peer could not set up the case: {other:?}"),
        }
    }

    fn expect_done(&mut self) -> HopStats {
        match self.receive() {
            Reply::Done(stats) => stats,
            other => panic!("hop_peer did not end the case cleanly: {other:?}"),
        }
    }

    /// Tells the peer to leave and waits for it.
    fn exit(mut self) {
        self.send(&Command::Exit);
        let Some(mut child) = self.child.take() else {
            return;
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    assert!(status.success(), "hop_peer ended with {status}");
                    return;
                }
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("hop_peer did not leave within 10 s and was killed");
                }
            }
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Sizes and allocated blocks (resident memory) of the iceoryx2 files in `/dev/shm`, bytes; every iceoryx2
/// user of the machine counts.
fn shm_bytes() -> (u64, u64) {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return (0, 0);
    };
    dir.flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("iox2_"))
        .filter_map(|e| e.metadata().ok())
        .fold((0, 0), |(size, resident), m| {
            (size + m.len(), resident + m.blocks() * 512)
        })
}

/// CPU time of the machine and of the benchmark's two processes, clock ticks.
struct CpuSnapshot {
    busy: u64,
    total: u64,
    own: u64,
}

impl CpuSnapshot {
    fn take(peer: Option<u32>) -> Self {
        let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
        let cpu: Vec<u64> = stat
            .lines()
            .next()
            .unwrap_or_default()
            .split_whitespace()
            .skip(1)
            .map(|v| v.parse().unwrap_or(0))
            .collect();
        let at = |i: usize| cpu.get(i).copied().unwrap_or(0);
        // user nice system idle iowait irq softirq steal
        let busy = at(0) + at(1) + at(2) + at(5) + at(6) + at(7);
        let total = busy + at(3) + at(4);
        let process = |path: String| {
            let stat = std::fs::read_to_string(path).unwrap_or_default();
            let fields: Vec<&str> = stat
                .rsplit_once(')')
                .map_or("", |(_, rest)| rest)
                .split_whitespace()
                .collect();
            // utime and stime are fields 14 and 15 of proc_pid_stat(5); `fields` starts at field 3.
            let field = |i: usize| fields.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
            field(11) + field(12)
        };
        let own =
            process("/proc/self/stat".into()) + peer.map_or(0, |pid| process(format!("/proc/{pid}/stat")));
        Self { busy, total, own }
    }

    /// Cores other processes kept busy since `start`.
    fn others_cores_since(&self, start: &Self) -> f64 {
        let cores = std::thread::available_parallelism().map_or(1, usize::from) as f64;
        let total = self.total.saturating_sub(start.total).max(1) as f64;
        let others = self
            .busy
            .saturating_sub(start.busy)
            .saturating_sub(self.own.saturating_sub(start.own)) as f64;
        others / total * cores
    }
}

fn summary(rows: &[Row], leftovers: usize, shm_at_start: (u64, u64)) {
    let us = |ns: f64| ns / 1000.0;
    let event = Transport::Iceoryx2 { spin: false };
    let spin = Transport::Iceoryx2 { spin: true };
    let socket = Transport::Socket;

    println!("\n## Hops: one-way = round trip / 2, µs\n");
    println!(
        "criterion: median over its samples of the mean round trip of each sample. single: median and p99 of \
         single round trips timed for 1 s after criterion. ping / answer: medians of the one-way hops \
         measured from the publish stamps (CLOCK_MONOTONIC) by the receiver, to it having the message \
         (deserialised, for the socket), over all messages of the case; a batch's answer is a \
         PlantStateMsg. bytes: the ping's payload in shared memory (fixed capacity, user header included) \
         or its postcard serialisation. others' CPU: CPU time of the machine's other processes during the \
         case (/proc/stat minus the benchmark's two processes), in cores.\n"
    );
    println!(
        "| payload | transport | bytes | criterion round trip | criterion one-way | single one-way | \
         single round trip p99 | ping one-way | answer one-way | others' CPU, cores |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut listed: Vec<&Row> = rows.iter().collect();
    listed.sort_by_key(|r| Payload::ALL.iter().position(|p| *p == r.payload));
    for row in listed {
        let transport = match row.transport {
            Transport::Iceoryx2 { spin: false } => "iceoryx2 event",
            Transport::Iceoryx2 { spin: true } => "iceoryx2 spin",
            Transport::Socket => "uds + postcard",
        };
        let rt = row.median_round_trip_ns();
        println!(
            "| {} | {transport} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} |",
            row.payload.name(),
            row.wire_bytes.unwrap_or(row.payload.shm_bytes()),
            us(rt),
            us(rt / 2.0),
            us(row.round_trips.median_ns as f64 / 2.0),
            us(row.round_trips.p99_ns as f64),
            us(row.peer.median_ns as f64),
            us(row.pong.median_ns as f64),
            row.others_cores,
        );
    }

    println!("\n## Budgets (DESIGN section 11)\n");
    let idle: Vec<String> = rows
        .iter()
        .filter(|r| r.transport != spin && r.others_cores < 0.2)
        .map(|r| {
            format!(
                "{} {}",
                r.payload.name(),
                if r.transport == event { "event" } else { "uds" }
            )
        })
        .collect();
    if !idle.is_empty() {
        println!(
            "- note: the machine was otherwise idle (others' CPU < 0.2 cores) during {}: their wake-ups are \
             wake-ups of halted vCPUs (see the benchmark's documentation)",
            idle.join(", ")
        );
    }
    let find = |payload: Payload, transport: Transport| {
        rows.iter()
            .find(|r| r.payload == payload && r.transport == transport)
    };
    let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
    let small = Payload::PlantState;
    let big = Payload::Batch(4096);
    for transport in [event, spin] {
        let name = if transport == event {
            "event-driven"
        } else {
            "busy-poll"
        };
        let (Some(s), Some(b), Some(u)) = (find(small, transport), find(big, transport), find(big, socket))
        else {
            continue;
        };
        let (s_crit, s_single) = (
            s.median_round_trip_ns() / 2.0,
            s.round_trips.median_ns as f64 / 2.0,
        );
        let (b_crit, b_single) = (
            b.median_round_trip_ns() / 2.0,
            b.round_trips.median_ns as f64 / 2.0,
        );
        let (u_crit, u_single) = (
            u.median_round_trip_ns() / 2.0,
            u.round_trips.median_ns as f64 / 2.0,
        );
        println!(
            "- {name}: small-message hop (PlantStateMsg) one-way {:.2} µs by criterion, {:.2} µs single \
             (others' CPU {:.1} cores){}",
            us(s_crit),
            us(s_single),
            s.others_cores,
            if transport == event {
                format!(" -> budget <= 20 µs {}", verdict(s_crit <= 20_000.0))
            } else {
                String::new()
            }
        );
        println!(
            "- {name}: 4096-candidate hop / small-message hop, across the two cases: {:.2}x by criterion, \
             {:.2}x single (others' CPU {:.1} and {:.1} cores) -> budget <= 2x {}",
            b_crit / s_crit,
            b_single / s_single,
            s.others_cores,
            b.others_cores,
            verdict(b_crit / s_crit <= 2.0)
        );
        let in_case = b.peer.median_ns as f64 / b.pong.median_ns as f64;
        println!(
            "- {name}: within the 4096 case, batch ping {:.2} µs vs its PlantStateMsg answer {:.2} µs: {:.2}x \
             -> budget <= 2x {}",
            us(b.peer.median_ns as f64),
            us(b.pong.median_ns as f64),
            in_case,
            verdict(in_case <= 2.0)
        );
        println!(
            "- {name}: serialise + Unix socket / iceoryx2 for the 4096 batch: {:.0}x by criterion, {:.0}x single \
             -> budget >= 50x {}",
            u_crit / b_crit,
            u_single / b_single,
            verdict(u_crit / b_crit >= 50.0)
        );
    }
    for row in rows {
        if let (Some(shm), Transport::Iceoryx2 { spin: false }) = (row.shm, row.transport) {
            println!(
                "- {} (event case): candidate publisher segment {:.1} MB (Topic::publisher_memory), iceoryx2 \
                 files in /dev/shm grew by {:.1} MB in size and {:.0} kB resident when it was created, \
                 {:.0} kB resident after the run",
                row.payload.name(),
                shm.predicted as f64 / 1e6,
                shm.file_growth as f64 / 1e6,
                shm.resident_at_creation as f64 / 1e3,
                shm.resident_after_run as f64 / 1e3
            );
        }
    }
    let shm_now = shm_bytes();
    println!(
        "- cleanup: {leftovers} services of the benchmark's namespace left; iceoryx2 files in /dev/shm \
         (all users): {:.1} MB in size, {:.0} kB resident at start; {:.1} MB, {:.0} kB at the end",
        shm_at_start.0 as f64 / 1e6,
        shm_at_start.1 as f64 / 1e3,
        shm_now.0 as f64 / 1e6,
        shm_now.1 as f64 / 1e3
    );
}
