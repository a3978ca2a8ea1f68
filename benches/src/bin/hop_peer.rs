//! The peer process of the hop benchmark (`cargo bench -p benches --bench hops`), which starts it with a
//! `UnixStream` as its stdin; see `benches::hop` for the protocol. Not meant to be run by hand.

use core::time::Duration;
use std::io::{BufReader, Write};
use std::os::fd::AsFd;
use std::os::unix::net::UnixStream;
use std::process::ExitCode;

use benches::hop::wire::{BatchW, PlanW, PlantStateW, SceneW, WarmStartW, Wire, batch_checksum_w};
use benches::hop::{
    Command, HopStats, Payload, Reply, STOP_TICK, Transport, batch_checksum, decode, read_frame,
    read_frame_bytes, sample_plant_state, write_frame,
};
use msg::Payload as Message;
use msg::{PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use transport::{Endpoint as Stage, IpcError, Namespace, WaitMode, Wake, monotonic_ns};

/// How long a wait may last before the peer checks that the bench is still alive.
const PATIENCE: Duration = Duration::from_secs(1);

/// Most pings whose hop is recorded per case (preallocated so recording never reallocates mid-run).
const MAX_RECORDED: usize = 1 << 22;

struct Control {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
    buf: Vec<u8>,
    /// Whose child this process is: when the bench dies the peer is re-parented and leaves.
    parent: u32,
}

impl Control {
    fn reply(&mut self, reply: &Reply) -> std::io::Result<()> {
        write_frame(&mut self.writer, &mut self.buf, reply)
    }

    fn bench_alive(&self) -> bool {
        std::os::unix::process::parent_id() == self.parent
    }
}

fn main() -> ExitCode {
    let socket = match std::io::stdin().as_fd().try_clone_to_owned() {
        Ok(fd) => UnixStream::from(fd),
        Err(e) => return usage(&e.to_string()),
    };
    if let Err(e) = socket.local_addr() {
        return usage(&format!("stdin is not a unix socket ({e})"));
    }
    let writer = match socket.try_clone() {
        Ok(w) => w,
        Err(e) => return usage(&e.to_string()),
    };
    let mut control = Control {
        reader: BufReader::with_capacity(1 << 16, socket),
        writer,
        buf: Vec::new(),
        parent: std::os::unix::process::parent_id(),
    };
    let mut hops = Vec::with_capacity(MAX_RECORDED);
    loop {
        let command: Command = match read_frame(&mut control.reader, &mut control.buf) {
            Ok(c) => c,
            // The bench is gone.
            Err(_) => return ExitCode::SUCCESS,
        };
        let Command::Setup {
            payload,
            transport,
            ping_namespace,
            pong_namespace,
        } = command
        else {
            return ExitCode::SUCCESS;
        };
        hops.clear();
        let outcome = match transport {
            Transport::Iceoryx2 { spin } => {
                let mode = if spin { WaitMode::Spin } else { WaitMode::Event };
                serve_iceoryx2(
                    payload,
                    mode,
                    &ping_namespace,
                    &pong_namespace,
                    &mut control,
                    &mut hops,
                )
                .map_err(|e| e.to_string())
            }
            Transport::Socket => serve_socket(payload, &mut control, &mut hops).map_err(|e| e.to_string()),
        };
        let reply = match outcome {
            Ok(true) => Reply::Done(HopStats::from_hops(&mut hops)),
            Ok(false) => return ExitCode::SUCCESS, // the bench went away mid-case
            Err(e) => Reply::Failed(e),
        };
        if control.reply(&reply).is_err() {
            return ExitCode::SUCCESS;
        }
    }
}

fn usage(detail: &str) -> ExitCode {
    eprintln!(
        "hop_peer: {detail}\nhop_peer is started by the hop benchmark (cargo bench -p benches --bench hops) \
         with a unix socket as its stdin; it is not meant to be run by hand"
    );
    ExitCode::from(2)
}

fn record(hops: &mut Vec<u64>, hop: u64) {
    if hops.len() < hops.capacity() {
        hops.push(hop);
    }
}

/// Runs one iceoryx2 case; `Ok(false)` when the bench died.
fn serve_iceoryx2(
    payload: Payload,
    mode: WaitMode,
    ping_namespace: &str,
    pong_namespace: &str,
    control: &mut Control,
    hops: &mut Vec<u64>,
) -> Result<bool, IpcError> {
    let ping_ns = Namespace::new(ping_namespace)?;
    let pong_ns = Namespace::new(pong_namespace)?;
    let (ping, _) = Stage::open(&ping_ns, "peer", mode)?;
    let (pong, _) = Stage::open(&pong_ns, "peer", mode)?;
    match payload {
        Payload::PlantState => echo::<PlantStateMsg>(&ping, &pong, control, hops),
        Payload::Scene => echo::<SceneMsg>(&ping, &pong, control, hops),
        Payload::WarmStart => echo::<WarmStartMsg>(&ping, &pong, control, hops),
        Payload::Plan => echo::<PlanMsg>(&ping, &pong, control, hops),
        Payload::Batch(_) => answer_batches(&ping, &pong, control, hops),
    }
}

/// Outcome of one wait of the peer.
enum Next {
    Read,
    Again,
    Leave,
}

fn next(wake: Wake, control: &Control) -> Next {
    match wake {
        Wake::Ready => Next::Read,
        Wake::Timeout if control.bench_alive() => Next::Again,
        Wake::Timeout | Wake::Shutdown => Next::Leave,
    }
}

/// Answers every `T` with a copy of it, written into its own loan on the pong side.
fn echo<T: Message>(
    ping: &Stage,
    pong: &Stage,
    control: &mut Control,
    hops: &mut Vec<u64>,
) -> Result<bool, IpcError> {
    let inbox = ping.inbox::<T>()?;
    let outbox = pong.outbox::<T>()?;
    let waiter = ping.waiter()?;
    let attached = waiter.attach(&[&inbox])?;
    if control.reply(&Reply::Ready).is_err() {
        return Ok(false);
    }
    loop {
        match next(attached.wait(PATIENCE)?, control) {
            Next::Read => {}
            Next::Again => continue,
            Next::Leave => return Ok(false),
        }
        while let Some(message) = inbox.try_receive()? {
            record(hops, message.hop_ns());
            if message.header().tick == STOP_TICK {
                return Ok(true);
            }
            outbox.send_copy(&*message)?;
        }
    }
}

/// Reads every batch in place and answers with a small message.
fn answer_batches(
    ping: &Stage,
    pong: &Stage,
    control: &mut Control,
    hops: &mut Vec<u64>,
) -> Result<bool, IpcError> {
    let inbox = ping.batch_inbox()?;
    let outbox = pong.outbox::<PlantStateMsg>()?;
    let waiter = ping.waiter()?;
    let attached = waiter.attach(&[&inbox])?;
    if control.reply(&Reply::Ready).is_err() {
        return Ok(false);
    }
    loop {
        match next(attached.wait(PATIENCE)?, control) {
            Next::Read => {}
            Next::Again => continue,
            Next::Leave => return Ok(false),
        }
        while let Some(batch) = inbox.try_receive()? {
            record(hops, batch.hop_ns());
            let header = *batch.header();
            if header.header.tick == STOP_TICK {
                return Ok(true);
            }
            let checksum = match (batch.first(), batch.last()) {
                (Some(first), Some(last)) => batch_checksum(&header, first, last),
                _ => f64::NAN,
            };
            drop(batch);
            let mut answer = outbox.loan()?;
            answer.header.tick = header.header.tick;
            answer.state[0] = checksum;
            answer.send()?;
        }
    }
}

/// Runs one socket case: deserialise every ping, answer with a serialised message.
fn serve_socket(payload: Payload, control: &mut Control, hops: &mut Vec<u64>) -> std::io::Result<bool> {
    control.reply(&Reply::Ready)?;
    match payload {
        Payload::PlantState => socket_loop::<PlantStateW, _>(control, hops, |m| m),
        Payload::Scene => socket_loop::<SceneW, _>(control, hops, |m| m),
        Payload::WarmStart => socket_loop::<WarmStartW, _>(control, hops, |m| m),
        Payload::Plan => socket_loop::<PlanW, _>(control, hops, |m| m),
        Payload::Batch(_) => {
            let template = PlantStateW::from(&sample_plant_state(0));
            socket_loop::<BatchW, _>(control, hops, move |batch| {
                let mut answer = template.clone();
                answer.header.tick = batch.header.header.tick;
                answer.state[0] = batch_checksum_w(&batch);
                answer
            })
        }
    }
}

fn socket_loop<P: Wire, R: Wire>(
    control: &mut Control,
    hops: &mut Vec<u64>,
    mut answer: impl FnMut(P) -> R,
) -> std::io::Result<bool> {
    let mut input = Vec::new();
    let mut output = Vec::new();
    loop {
        match read_frame_bytes(&mut control.reader, &mut input) {
            Ok(true) => {}
            Ok(false) => return Ok(true),
            Err(_) => return Ok(false),
        }
        let ping: P = decode(&input)?;
        let now = monotonic_ns();
        record(hops, now.saturating_sub(ping.header().publish_time_ns));
        let mut reply = answer(ping);
        reply.header_mut().publish_time_ns = monotonic_ns();
        write_frame(&mut control.writer, &mut output, &reply)?;
        control.writer.flush()?;
    }
}
