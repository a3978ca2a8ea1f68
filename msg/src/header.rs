//! The header every message starts with, the layout version and the [`Payload`] contract.

use core::fmt::{Debug, Display};

use crate::topic::Topic;
use crate::zero_copy::ZeroCopySend;

/// Bumped whenever any payload changes its layout; part of every `type_name` (`saarti::PlanMsg::v2`).
///
/// - 1: the first pipeline.
/// - 2: telemetry on its own topic instead of relayed through the control messages (the checker's counts
///   and the upstream compute times left `PlanMsg` and `WarmStartMsg`); U(mu_t) in the scene; the plant's
///   state says which command it applied; the run's end is a header flag.
pub const LAYOUT_VERSION: u32 = 2;

/// `header.flags` bit of the last message of a run on a topic: the run is over, readers stop.
pub const FLAG_RUN_OVER: u32 = 1;

/// Common first field of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
pub struct MsgHeader {
    /// Control tick the message belongs to (0 at the detection of the obstacle).
    pub tick: u64,
    /// CLOCK_MONOTONIC at publication, ns (stamped by the transport when the message is sent).
    pub publish_time_ns: u64,
    /// Compute time the writing stage spent on this message, ns (0 where not meaningful).
    pub compute_time_ns: u64,
    /// [`LAYOUT_VERSION`] of the writer.
    pub layout_version: u32,
    /// Flags: [`FLAG_RUN_OVER`].
    pub flags: u32,
}

impl MsgHeader {
    pub fn new(tick: u64) -> Self {
        Self {
            tick,
            publish_time_ns: 0,
            compute_time_ns: 0,
            layout_version: LAYOUT_VERSION,
            flags: 0,
        }
    }

    /// Whether the message is the last of the run on its topic.
    pub fn run_over(&self) -> bool {
        self.flags & FLAG_RUN_OVER != 0
    }
}

/// A fixed-size payload of one topic.
///
/// # Safety
///
/// Implement only for `#[repr(C)]` types with a `ZeroCopySend` type name that carries the layout version,
/// made of plain numbers only (every all-zero value is a valid value: [`Payload::zeroed`] and the
/// transport's zeroed loans rely on it), whose first field is a [`MsgHeader`] (the `header` accessors rely
/// on it).
pub unsafe trait Payload: ZeroCopySend + Debug + Copy + Send + Sync + 'static {
    /// The topic whose service carries this type.
    const TOPIC: Topic;

    #[inline]
    fn header(&self) -> &MsgHeader {
        // SAFETY: the trait's contract puts a MsgHeader at offset 0 of a repr(C) type.
        unsafe { &*(self as *const Self).cast::<MsgHeader>() }
    }

    #[inline]
    fn header_mut(&mut self) -> &mut MsgHeader {
        // SAFETY: as above.
        unsafe { &mut *(self as *mut Self).cast::<MsgHeader>() }
    }

    /// Whether the message is one a stage can use: the layout version and flags, finite numbers where a stage
    /// computes with them, lengths and counts within their capacity. Readers refuse what fails.
    fn validate(&self) -> Result<(), Invalid>;

    /// The all-zero message with this build's layout version in its header.
    fn zeroed() -> Self {
        // SAFETY: the trait's contract makes all-zero bytes a valid value.
        let mut message: Self = unsafe { core::mem::zeroed() };
        message.header_mut().layout_version = LAYOUT_VERSION;
        message
    }
}

/// `unsafe impl Payload` for a message type of a topic, with the compile-time check that its header is
/// first.
macro_rules! payload {
    ($ty:ty, $topic:expr) => {
        // SAFETY: repr(C) with plain f64/u32/u64 fields and nested repr(C) structs of them (see the type),
        // `header: MsgHeader` first (checked at compile time below), versioned `#[type_name]`.
        unsafe impl $crate::header::Payload for $ty {
            const TOPIC: $crate::topic::Topic = $topic;
            fn validate(&self) -> Result<(), $crate::header::Invalid> {
                <$ty>::check(self)
            }
        }
        const _: () = assert!(core::mem::offset_of!($ty, header) == 0);
    };
}
pub(crate) use payload;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PlanMsg, PlantStateMsg, SceneMsg, TelemetryMsg, WarmStartMsg};

    #[test]
    fn zeroed_messages_carry_the_layout_version() {
        assert_eq!(PlanMsg::zeroed().header.layout_version, LAYOUT_VERSION);
        assert_eq!(PlantStateMsg::zeroed().header().layout_version, LAYOUT_VERSION);
        assert_eq!(SceneMsg::zeroed().header.tick, 0);
        assert_eq!(WarmStartMsg::zeroed().cost, 0.0);
        assert!(!TelemetryMsg::zeroed().header.run_over());
    }

    #[test]
    fn type_names_carry_the_layout_version() {
        let names = [
            // SAFETY (each): reading a type name is harmless; the unsafe is about implementing it.
            unsafe { <PlanMsg as ZeroCopySend>::type_name() },
            unsafe { <PlantStateMsg as ZeroCopySend>::type_name() },
            unsafe { <SceneMsg as ZeroCopySend>::type_name() },
            unsafe { <WarmStartMsg as ZeroCopySend>::type_name() },
            unsafe { <TelemetryMsg as ZeroCopySend>::type_name() },
            unsafe { <crate::CandidateBatchHeader as ZeroCopySend>::type_name() },
        ];
        for name in names {
            assert!(name.ends_with(&format!("::v{LAYOUT_VERSION}")), "{name}");
            assert!(name.starts_with("saarti::"), "{name}");
        }
    }
}

/// Why a message read from shared memory was refused: any bit pattern is a valid value of a payload's plain
/// fields, but not every one is a message a stage can use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    /// The payload type.
    pub payload: &'static str,
    /// What is wrong, naming the field.
    pub reason: String,
}

impl core::fmt::Display for Invalid {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.payload, self.reason)
    }
}

impl std::error::Error for Invalid {}

/// Checks of the fields of a message, each naming the field it refuses. Field names are `Display` (pass
/// `format_args!` for a composed one), formatted only when a check refuses: a valid message is checked
/// without allocating (the tick path reads every message through these checks).
pub(crate) struct Checks {
    payload: &'static str,
}

impl Checks {
    pub fn new(payload: &'static str) -> Self {
        Self { payload }
    }

    fn refuse(&self, reason: String) -> Result<(), Invalid> {
        Err(Invalid {
            payload: self.payload,
            reason,
        })
    }

    /// Every value finite.
    pub fn finite(&self, field: impl Display, values: &[f64]) -> Result<(), Invalid> {
        match values.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => self.refuse(format!("{field}[{i}] is {}", values[i])),
        }
    }

    /// Every value finite and above zero (a friction level, a semi-axis the checker divides by).
    pub fn positive(&self, field: impl Display, values: &[f64]) -> Result<(), Invalid> {
        match values.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            None => Ok(()),
            Some(i) => self.refuse(format!("{field}[{i}] is {}, not a positive number", values[i])),
        }
    }

    /// No value NaN (infinities allowed: an infinite clearance means no obstacle).
    pub fn not_nan(&self, field: impl Display, values: &[f64]) -> Result<(), Invalid> {
        match values.iter().position(|v| v.is_nan()) {
            None => Ok(()),
            Some(i) => self.refuse(format!("{field}[{i}] is NaN")),
        }
    }

    /// `value` in `lo..=hi`.
    pub fn count(&self, field: impl Display, value: u64, lo: u64, hi: u64) -> Result<(), Invalid> {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            self.refuse(format!("{field} is {value}, outside {lo}..={hi}"))
        }
    }

    pub fn header(&self, header: &MsgHeader) -> Result<(), Invalid> {
        if header.layout_version != LAYOUT_VERSION {
            return self.refuse(format!(
                "layout version {} (this build has {LAYOUT_VERSION})",
                header.layout_version
            ));
        }
        if header.flags & !FLAG_RUN_OVER != 0 {
            return self.refuse(format!("unknown flags {:#x}", header.flags));
        }
        Ok(())
    }

    /// The used part of a trajectory: its length in `1..=MAX_HORIZON` and, with `finite`, finite numbers.
    pub fn trajectory(
        &self,
        field: impl Display,
        t: &model::Trajectory,
        finite: bool,
    ) -> Result<(), Invalid> {
        self.count(
            format_args!("{field}.len"),
            u64::from(t.len),
            1,
            model::MAX_HORIZON as u64,
        )?;
        if finite {
            let n = t.len as usize;
            for (k, x) in t.states[..=n].iter().enumerate() {
                self.finite(format_args!("{field}.states[{k}]"), x)?;
            }
            for (k, u) in t.inputs[..n].iter().enumerate() {
                self.finite(format_args!("{field}.inputs[{k}]"), u)?;
            }
        }
        Ok(())
    }
}
