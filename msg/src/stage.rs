//! The five stages of the pipeline, as telemetry and the launcher name them.

use core::fmt;
use core::str::FromStr;

/// A stage of the pipeline; its number travels in [`crate::TelemetryMsg::stage`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StageId {
    Plant = 0,
    Publisher = 1,
    Sampler = 2,
    Checker = 3,
    Optimizer = 4,
}

impl StageId {
    /// In pipeline order.
    pub const ALL: [StageId; 5] = [
        StageId::Plant,
        StageId::Publisher,
        StageId::Sampler,
        StageId::Checker,
        StageId::Optimizer,
    ];

    /// The stage's name: its binary, its iceoryx2 node (`<namespace>/<name>`) and its key in timing
    /// summaries (`stages_us.<name>`).
    pub const fn name(self) -> &'static str {
        match self {
            StageId::Plant => "plant",
            StageId::Publisher => "publisher",
            StageId::Sampler => "sampler",
            StageId::Checker => "checker",
            StageId::Optimizer => "optimizer",
        }
    }

    /// The stage of a number read from shared memory, or `None` for a value no writer produces.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

impl fmt::Display for StageId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for StageId {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|stage| stage.name() == s)
            .ok_or_else(|| format!("unknown stage `{s}` (plant, publisher, sampler, checker, optimizer)"))
    }
}
