//! What a run is asked to do: the strategy compared in the paper, where the stages run, how the plant's
//! ticks are paced, and the options of the multi-process pipeline.
//!
//! Each choice is one enum, named once: [`Strategy::ALL`], `name()`, `FromStr`, `Display` and serde all go
//! through the same table (the `named_enum!` macro), so the CLI (through `FromStr`), scenario files and JSON
//! summaries (through serde) cannot disagree on a spelling.

use core::fmt;
use core::str::FromStr;

use transport::Namespace;

/// An enum whose variants have one kebab-case name each, used by `FromStr`, `Display` and serde alike.
macro_rules! named_enum {
    ($(#[$meta:meta])* pub enum $name:ident { $($(#[$vmeta:meta])* $variant:ident => $text:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The variant's name on the command line, in scenario files and in JSON.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }

            /// Every name, in declaration order (for help texts and error messages).
            pub const NAMES: &'static [&'static str] = &[$($text,)+];
        }

        impl FromStr for $name {
            type Err = UnknownName;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| UnknownName {
                    what: stringify!($name),
                    given: s.to_owned(),
                    expected: Self::NAMES,
                })
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                let text = <std::borrow::Cow<'de, str> as serde::Deserialize>::deserialize(deserializer)?;
                text.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

/// A name that is none of an enum's variants.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{given}` (expected one of: {})", expected.join(", "))]
pub struct UnknownName {
    pub what: &'static str,
    pub given: String,
    pub expected: &'static [&'static str],
}

named_enum! {
    /// Which controller drives the run.
    pub enum Strategy {
        /// SAA-RTI with the friction estimate adapting U(mu) (the paper's "adaptive").
        SaaRti => "saa-rti",
        /// SAA-RTI assuming mu_asm throughout (the paper's "non-adaptive").
        NonAdaptive => "non-adaptive",
        /// State-space sampling with MPC tracking of the sampled plan (planning + tracking), adaptive.
        SssMpc => "sss-mpc",
    }
}

impl Strategy {
    /// What the optimizer minimises: J for SAA-RTI, tracking of the sampled plan for SSS-MPC.
    pub fn objective(self) -> optimizer::Objective {
        match self {
            Strategy::SssMpc => optimizer::Objective::TrackWarmStart,
            _ => optimizer::Objective::MinimizeCost,
        }
    }

    /// Whether the friction estimate adapts U(mu).
    pub fn adapts(self) -> bool {
        !matches!(self, Strategy::NonAdaptive)
    }
}

named_enum! {
    /// Where the stages run.
    pub enum Mode {
        /// All stages in this process, polled in pipeline order over the in-memory link.
        Inproc => "inproc",
        /// One process per stage over iceoryx2 shared memory.
        Ipc => "ipc",
    }
}

named_enum! {
    /// How the plant's ticks are paced.
    pub enum Clock {
        /// The plant waits for the plan of each tick: deterministic, bit-identical across modes.
        Lockstep => "lockstep",
        /// The plant ticks on the wall clock and uses the newest plan.
        Realtime => "realtime",
    }
}

named_enum! {
    /// What the supervisor does when a stage dies or stalls (ipc mode).
    pub enum OnFailure {
        /// Restart any stage but the plant; the pipeline resumes (the plant's degraded commands cover the gap
        /// in realtime).
        Restart => "restart",
        /// End the run, with every tick so far recorded.
        Stop => "stop",
    }
}

/// How a stage process waits for its inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Waiting {
    /// Sleep until a publisher's notification arrives (an idle stage uses no CPU).
    #[default]
    Event,
    /// Busy-poll the queues (for isolated cores).
    Spin,
}

impl From<Waiting> for transport::WaitMode {
    fn from(waiting: Waiting) -> Self {
        match waiting {
            Waiting::Event => transport::WaitMode::Event,
            Waiting::Spin => transport::WaitMode::Spin,
        }
    }
}

/// Everything a run is asked to do besides the scenario.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub strategy: Strategy,
    pub mode: Mode,
    pub clock: Clock,
    /// iceoryx2 namespace of the pipeline's services (ipc mode).
    pub namespace: Namespace,
    pub waiting: Waiting,
    /// Extra readers of `optimizer/plan` to wait for before the run starts (ipc mode).
    pub observers: usize,
    /// Faults to inject (ipc mode).
    pub faults: Vec<crate::fault::Fault>,
    pub on_failure: OnFailure,
    /// `--rt`: each stage pinned to a core and SCHED_FIFO where permitted (a warning where not), and a
    /// bounded spin before blocking on a wake-up ([`crate::threads`]).
    pub rt: bool,
    /// Episodes back to back on one pipeline (`saarti soak`, ipc mode; see [`crate::soak`]).
    pub soak: Option<crate::episodes::SoakRun>,
}

impl RunOptions {
    /// In this process, lockstep.
    pub fn inproc(strategy: Strategy) -> Self {
        Self {
            strategy,
            mode: Mode::Inproc,
            clock: Clock::Lockstep,
            namespace: Namespace::default(),
            waiting: Waiting::Event,
            observers: 0,
            faults: Vec::new(),
            on_failure: OnFailure::Restart,
            rt: false,
            soak: None,
        }
    }

    /// Across processes in `namespace`, lockstep.
    pub fn ipc(strategy: Strategy, namespace: Namespace) -> Self {
        Self {
            mode: Mode::Ipc,
            namespace,
            ..Self::inproc(strategy)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_through_from_str_and_serde() {
        for &s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>(), Ok(s));
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{}\"", s.name()));
            assert_eq!(serde_json::from_str::<Strategy>(&json).unwrap(), s);
        }
        for &m in Mode::ALL {
            assert_eq!(m.to_string().parse::<Mode>(), Ok(m));
        }
        for &c in Clock::ALL {
            assert_eq!(c.to_string().parse::<Clock>(), Ok(c));
        }
        let err = "fast".parse::<Clock>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown Clock `fast` (expected one of: lockstep, realtime)"
        );
    }
}
