//! Faults a run can be told to inject (`--inject`), and the corrupt messages a stage sends for
//! `corrupt:SERVICE@T`: one message with non-finite numbers, a wrong tick and out-of-range lengths, sent
//! before the stage's real message of that tick, so every reader must refuse it and carry on.

use core::fmt;
use core::str::FromStr;

use model::Candidate;
use msg::{CandidateBatchHeader, MsgHeader, Payload, StageId, Topic};

/// How far ahead of the real tick a corrupt message claims to be.
const WRONG_TICK_OFFSET: u64 = 1_000_000_000;

/// A quiet NaN's bits in every 8-byte word; 4-byte fields read it as 0x7ff80000 or 0.
const NAN_WORD: [u8; 8] = 0x7ff8_0000_7ff8_0000_u64.to_le_bytes();

/// Fill every byte of `value` past its first `skip` bytes with the NaN pattern.
///
/// # Safety
///
/// `T` must be plain data for which every bit pattern is a valid value (`msg::Payload`'s contract,
/// `Candidate`'s plain `u32`/`f64` fields).
unsafe fn poison<T>(value: &mut T, skip: usize) {
    let bytes = (value as *mut T).cast::<u8>();
    for i in skip..size_of::<T>() {
        // SAFETY: `i` is within the value; the caller guarantees any byte pattern is valid.
        unsafe { *bytes.add(i) = NAN_WORD[i % 8] };
    }
}

/// A corrupt message of `T`'s topic claiming to belong to `tick`'s stream.
pub fn corrupted<T: Payload>(tick: u64) -> T {
    let mut message = T::zeroed();
    // SAFETY: Payload's contract: plain numbers only, every bit pattern valid; the header is kept.
    unsafe { poison(&mut message, size_of::<MsgHeader>()) };
    message.header_mut().tick = tick.saturating_add(WRONG_TICK_OFFSET);
    message
}

/// Turn a batch about to be sent into a corrupt one: a header whose counts are out of range and whose tick
/// is wrong, candidates of NaN.
pub fn corrupt_batch(header: &mut CandidateBatchHeader, candidates: &mut [Candidate]) {
    *header = CandidateBatchHeader {
        header: MsgHeader::new(header.header.tick.saturating_add(WRONG_TICK_OFFSET)),
        batch: u32::MAX,
        batch_count: u32::MAX,
        first_index: u32::MAX,
        total_candidates: 0,
    };
    for candidate in candidates {
        // SAFETY: Candidate holds plain u32/f64 fields only.
        unsafe { poison(candidate, 0) };
    }
}

/// The ticks at which a stage sends a corrupt message before its real one (`corrupt:SERVICE@T`, once per
/// tick listed; a soak lists one per repetition). Each goes out on the first tick at or after it that the
/// stage publishes: the same tick in lockstep, the next one in realtime if the stage skipped that tick.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CorruptTicks {
    /// Still to send, latest first.
    pending: Vec<u64>,
}

impl CorruptTicks {
    pub fn new(ticks: impl IntoIterator<Item = u64>) -> Self {
        let mut pending: Vec<u64> = ticks.into_iter().collect();
        pending.sort_unstable_by(|a, b| b.cmp(a));
        Self { pending }
    }

    /// Whether to send a corrupt message before the real one of `tick` (then it is sent: not again for the
    /// same listed tick).
    pub fn due(&mut self, tick: u64) -> bool {
        if self.pending.last().is_some_and(|&next| next <= tick) {
            self.pending.pop();
            return true;
        }
        false
    }
}

/// What a fault does to its target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL the stage.
    Kill,
    /// SIGTERM the stage (it ends cleanly, but mid-run).
    Term,
    /// SIGSTOP the stage for a while, then SIGCONT (unless it was restarted first).
    Stall,
    /// The stage publishing the service sends one corrupt message.
    Corrupt,
}

impl FaultKind {
    pub const fn name(self) -> &'static str {
        match self {
            FaultKind::Kill => "kill",
            FaultKind::Term => "term",
            FaultKind::Stall => "stall",
            FaultKind::Corrupt => "corrupt",
        }
    }
}

/// One fault to inject: `kill:STAGE@T`, `term:STAGE@T`, `stall:STAGE@T+D` or `corrupt:SERVICE@T`, with T and
/// D in seconds of run time (tick x Ts), so a lockstep and a realtime run inject at the same tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// The stage it hits (for `corrupt`, the stage that publishes the service).
    pub stage: StageId,
    /// For `corrupt`, the service.
    pub topic: Option<Topic>,
    /// When, s of run time.
    pub at: f64,
    /// For `stall`, how long, s.
    pub duration: f64,
}

/// A fault specification that cannot be used, naming what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--inject `{spec}`: {reason}")]
pub struct FaultSpecError {
    pub spec: String,
    pub reason: String,
}

impl Fault {
    /// The tick of run time `at` for a tick of `ts` seconds.
    pub fn tick(&self, ts: f64) -> u64 {
        (self.at / ts).round().max(0.0) as u64
    }

    /// Parse a comma-separated list.
    pub fn parse_list(text: &str) -> Result<Vec<Fault>, FaultSpecError> {
        text.split(',')
            .filter(|s| !s.trim().is_empty())
            .map(|s| s.trim().parse())
            .collect()
    }
}

/// The stage that publishes a control topic.
pub fn writer_of(topic: Topic) -> Option<StageId> {
    match topic {
        Topic::PlantState => Some(StageId::Plant),
        Topic::Scene => Some(StageId::Publisher),
        Topic::Candidates => Some(StageId::Sampler),
        Topic::WarmStart => Some(StageId::Checker),
        Topic::Plan => Some(StageId::Optimizer),
        Topic::Telemetry => None,
    }
}

impl FromStr for Fault {
    type Err = FaultSpecError;

    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let refuse = |reason: String| FaultSpecError {
            spec: spec.to_owned(),
            reason,
        };
        let (kind, rest) = spec
            .split_once(':')
            .ok_or_else(|| refuse("expected KIND:TARGET@T (kill, term, stall, corrupt)".into()))?;
        let (target, when) = rest
            .rsplit_once('@')
            .ok_or_else(|| refuse("expected @T after the target (seconds of run time)".into()))?;
        let seconds = |text: &str, what: &str| -> Result<f64, FaultSpecError> {
            let v: f64 = text
                .trim()
                .parse()
                .map_err(|_| refuse(format!("{what} `{text}` is not a number of seconds")))?;
            if !v.is_finite() || !(0.0..=3600.0).contains(&v) {
                return Err(refuse(format!("{what} {v} s is outside 0..=3600 s")));
            }
            Ok(v)
        };
        let stage = |name: &str| -> Result<StageId, FaultSpecError> { name.parse().map_err(refuse) };
        match kind {
            "kill" | "term" => Ok(Fault {
                kind: if kind == "kill" {
                    FaultKind::Kill
                } else {
                    FaultKind::Term
                },
                stage: stage(target)?,
                topic: None,
                at: seconds(when, "T")?,
                duration: 0.0,
            }),
            "stall" => {
                let (at, duration) = when
                    .split_once('+')
                    .ok_or_else(|| refuse("stall needs @T+D (D: how long, s)".into()))?;
                let duration = seconds(duration, "D")?;
                if duration <= 0.0 {
                    return Err(refuse("the stall's duration D must be positive".into()));
                }
                Ok(Fault {
                    kind: FaultKind::Stall,
                    stage: stage(target)?,
                    topic: None,
                    at: seconds(at, "T")?,
                    duration,
                })
            }
            "corrupt" => {
                let topic = Topic::CONTROL
                    .into_iter()
                    .find(|t| t.path() == target)
                    .ok_or_else(|| {
                        refuse(format!(
                            "unknown service `{target}` (plant/state, scene, sampler/candidates, \
                             checker/warm_start, optimizer/plan)"
                        ))
                    })?;
                Ok(Fault {
                    kind: FaultKind::Corrupt,
                    stage: writer_of(topic).ok_or_else(|| refuse("no stage writes it".into()))?,
                    topic: Some(topic),
                    at: seconds(when, "T")?,
                    duration: 0.0,
                })
            }
            other => Err(refuse(format!(
                "unknown fault kind `{other}` (kill, term, stall, corrupt)"
            ))),
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.kind, self.topic) {
            (FaultKind::Corrupt, Some(topic)) => write!(f, "corrupt:{topic}@{}", self.at),
            (FaultKind::Stall, _) => write!(f, "stall:{}@{}+{}", self.stage, self.at, self.duration),
            (kind, _) => write!(f, "{}:{}@{}", kind.name(), self.stage, self.at),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg::PlanMsg;

    #[test]
    fn fault_specs_parse_and_bad_ones_name_the_problem() {
        let faults = Fault::parse_list("kill:optimizer@1.5,stall:sampler@2+0.5,corrupt:scene@0.3").unwrap();
        assert_eq!(faults.len(), 3);
        assert_eq!(
            (faults[0].kind, faults[0].stage, faults[0].at),
            (FaultKind::Kill, StageId::Optimizer, 1.5)
        );
        assert_eq!((faults[1].kind, faults[1].duration), (FaultKind::Stall, 0.5));
        assert_eq!(
            (faults[2].stage, faults[2].topic),
            (StageId::Publisher, Some(Topic::Scene))
        );
        assert_eq!(faults[2].tick(0.1), 3);
        for bad in [
            "kill:optimizer",
            "boom:plant@1",
            "kill:planner@1",
            "stall:checker@1",
            "corrupt:x@1",
            "term:plant@-1",
        ] {
            let e = bad.parse::<Fault>().unwrap_err();
            assert!(e.to_string().starts_with(&format!("--inject `{bad}`")), "{e}");
        }
    }

    #[test]
    fn corrupt_ticks_go_out_once_each_at_or_after_their_tick() {
        let mut ticks = CorruptTicks::new([30, 10]);
        let sent: Vec<u64> = (0..40).filter(|&t| ticks.due(t)).collect();
        assert_eq!(sent, [10, 30]);
        // a stage that skipped tick 10 sends it on the next tick it publishes
        let mut skipped = CorruptTicks::new([10]);
        assert!(!skipped.due(9));
        assert!(skipped.due(12));
        assert!(!skipped.due(13));
    }

    #[test]
    fn a_corrupt_message_is_refused_by_its_reader() {
        let plan: PlanMsg = corrupted(7);
        assert!(plan.validate().is_err());
        assert!(plan.input[0].is_nan());
        assert_eq!(plan.header.tick, 7 + WRONG_TICK_OFFSET);
        assert!(plan.trajectory.len as usize > model::MAX_HORIZON);
        let mut header = CandidateBatchHeader::default();
        let mut batch = vec![Candidate::zeroed(); 2];
        corrupt_batch(&mut header, &mut batch);
        assert!(header.validate(batch.len()).is_err());
        assert!(batch[1].trajectory.states[0][0].is_nan());
    }
}
