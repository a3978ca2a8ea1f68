//! A busy neighbour: another application on the same machine that floods an iceoryx2 service of its own (not
//! one of a run's: its namespace and name are its own) with one writer and one reader, as fast as asked.
//! The soak test and `scripts/soak_10min.sh` run it beside a pipeline (`saarti flood`) to show that the
//! pipeline is undisturbed by a busy neighbour sharing /dev/shm, the iceoryx2 root and the cores.

use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ServiceName, ZeroCopySend};

use crate::error::IpcError;
use crate::names::Namespace;
use crate::service::Ipc;
use crate::signal::shutdown_requested;

/// The neighbour's service, under its own namespace: `<namespace>/neighbour/flood`. Deliberately not a
/// `msg::Topic`: it belongs to no pipeline.
pub const FLOOD_SERVICE: &str = "neighbour/flood";

/// One message of the flood: 4 KiB of counters.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("saarti::neighbour::Flood")]
pub struct FloodMsg {
    pub sequence: u64,
    pub words: [u64; 511],
}

/// What a flood did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FloodReport {
    pub sent: u64,
    pub received: u64,
}

/// Messages the reader's queue holds; the writer overwrites the oldest when it is full.
const QUEUE: usize = 64;

/// Publish `rate` messages a second on `<namespace>/neighbour/flood` and read them back, for `duration` or
/// until SIGINT / SIGTERM.
pub fn flood(namespace: &Namespace, rate: u64, duration: Duration) -> Result<FloodReport, IpcError> {
    let failed = |detail: String| IpcError::Node {
        node: format!("{namespace}/neighbour"),
        detail,
    };
    crate::signal::install_termination_handler();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let node = NodeBuilder::new()
        .create::<Ipc>()
        .map_err(|e| failed(format!("{e:?}")))?;
    let name = format!("{namespace}/{FLOOD_SERVICE}");
    let service_name: ServiceName = name.as_str().try_into().map_err(|e| failed(format!("{e:?}")))?;
    let service = node
        .service_builder(&service_name)
        .publish_subscribe::<FloodMsg>()
        .subscriber_max_buffer_size(QUEUE)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| failed(format!("{name}: {e:?}")))?;
    let publisher = service
        .publisher_builder()
        .create()
        .map_err(|e| failed(format!("{name}: {e:?}")))?;
    let subscriber = service
        .subscriber_builder()
        .buffer_size(QUEUE)
        .create()
        .map_err(|e| failed(format!("{name}: {e:?}")))?;
    let started = Instant::now();
    let mut report = FloodReport { sent: 0, received: 0 };
    // one burst a millisecond
    let per_burst = rate.div_ceil(1000).max(1);
    while started.elapsed() < duration && !shutdown_requested() {
        let due = (started.elapsed().as_secs_f64() * rate as f64) as u64;
        let burst = due.saturating_sub(report.sent).min(per_burst * 4);
        for _ in 0..burst {
            let sample = publisher
                .loan_uninit()
                .map_err(|e| failed(format!("loan: {e:?}")))?;
            let sample = sample.write_payload(FloodMsg {
                sequence: report.sent,
                words: [report.sent; 511],
            });
            sample.send().map_err(|e| failed(format!("send: {e:?}")))?;
            report.sent += 1;
        }
        while let Some(sample) = subscriber
            .receive()
            .map_err(|e| failed(format!("receive: {e:?}")))?
        {
            // read it, as a real reader would
            std::hint::black_box(sample.payload().words[510]);
            report.received += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(report)
}
