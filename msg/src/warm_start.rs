//! `checker/warm_start`: the chosen candidate and why.

use model::{Candidate, CheckCounts};

use crate::header::{MsgHeader, payload};
use crate::topic::Topic;
use crate::zero_copy::ZeroCopySend;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::WarmStartMsg::v2")]
pub struct WarmStartMsg {
    pub header: MsgHeader,
    /// The warm start `X^` with its index and origin in the tick's set.
    pub candidate: Candidate,
    /// J of the candidate.
    pub cost: f64,
    /// 1 when the candidate is feasible, 0 when it is the least-violating one.
    pub feasible: u32,
    pub _pad: u32,
    /// Smallest footprint-obstacle clearance along it, m.
    pub min_clearance: f64,
    /// The checker's counts over the tick's candidates.
    pub counts: CheckCounts,
}

payload!(WarmStartMsg, Topic::WarmStart);

impl WarmStartMsg {
    fn check(&self) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("WarmStartMsg");
        c.header(&self.header)?;
        // the least-violating candidate may hold a diverged state; the optimizer refuses it on its own
        c.trajectory("candidate.trajectory", &self.candidate.trajectory, false)?;
        c.not_nan("cost, min_clearance", &[self.cost, self.min_clearance])?;
        c.count("feasible", u64::from(self.feasible), 0, 1)?;
        c.count(
            "counts.feasible",
            u64::from(self.counts.feasible),
            0,
            u64::from(self.counts.total),
        )
    }
}
