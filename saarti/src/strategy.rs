//! The control strategies compared in the paper.

use serde::{Deserialize, Serialize};

/// Which controller drives the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// SAA-RTI with the friction estimate adapting U(mu) (the paper's "adaptive").
    SaaRti,
    /// SAA-RTI assuming mu_asm throughout (the paper's "non-adaptive").
    NonAdaptive,
    /// State-space sampling with MPC tracking of the sampled plan (planning + tracking), adaptive.
    SssMpc,
}

impl Strategy {
    pub const ALL: [Strategy; 3] = [Strategy::SaaRti, Strategy::NonAdaptive, Strategy::SssMpc];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::SaaRti => "saa-rti",
            Strategy::NonAdaptive => "non-adaptive",
            Strategy::SssMpc => "sss-mpc",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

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
