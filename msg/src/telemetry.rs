//! `telemetry`: what each stage measured while it worked on a tick (compute time, the hop of every input it
//! used), on its own topic so the control messages carry control only. The recorder reads it.

use crate::header::{MsgHeader, payload};
use crate::topic::{MAX_BATCHES_PER_TICK, Topic};
use crate::zero_copy::ZeroCopySend;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::TelemetryMsg::v2")]
pub struct TelemetryMsg {
    /// `header.tick` is the tick worked on, `header.compute_time_ns` the stage's compute time for it.
    pub header: MsgHeader,
    /// The stage, a [`crate::StageId`] as a number.
    pub stage: u32,
    /// Entries of `batch_hops_ns` in use (the checker's batches of the tick).
    pub batches: u32,
    /// One-way latency of the input of each topic the stage used for the tick, ns, by
    /// [`crate::Topic::index`] (0 for a topic it does not read; candidates in `batch_hops_ns`).
    pub hops_ns: [u64; 6],
    /// One-way latency of each candidate batch of the tick, ns (checker).
    pub batch_hops_ns: [u64; MAX_BATCHES_PER_TICK],
    /// The whole tick as the plant saw it, from publishing the state to the publication of the plan (or the
    /// deadline), ns (plant; 0 for the others).
    pub cycle_ns: u64,
    /// Messages the stage has refused so far in the run (invalid: non-finite values, lengths out of range,
    /// implausible ticks).
    pub refused: u32,
    pub _pad: u32,
}

payload!(TelemetryMsg, Topic::Telemetry);

impl TelemetryMsg {
    fn check(&self) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("TelemetryMsg");
        c.header(&self.header)?;
        c.count("stage", u64::from(self.stage), 0, 4)?;
        c.count("batches", u64::from(self.batches), 0, MAX_BATCHES_PER_TICK as u64)
    }
}

const _: () = assert!(Topic::ALL.len() == 6);
