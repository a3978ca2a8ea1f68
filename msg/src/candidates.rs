//! `sampler/candidates`: a tick's candidates in batches, each a slice of [`model::Candidate`] with a
//! [`CandidateBatchHeader`], written in place by the sampler and read in place by the checker.

use crate::header::MsgHeader;
use crate::zero_copy::ZeroCopySend;

/// User header of a `sampler/candidates` sample, whose payload is a slice of [`CandidatePayload`]s.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("saarti::CandidateBatchHeader::v2")]
pub struct CandidateBatchHeader {
    /// `header.compute_time_ns` is the sampler's compute time for the tick up to and including this batch.
    pub header: MsgHeader,
    /// Index of this batch in the tick, `0..batch_count`.
    pub batch: u32,
    /// Number of batches of the tick.
    pub batch_count: u32,
    /// Index of the first candidate of the slice in the tick's set.
    pub first_index: u32,
    /// Number of candidates of the whole tick.
    pub total_candidates: u32,
}

impl CandidateBatchHeader {
    /// Whether a batch of `len` candidates with this header is one the checker can use.
    pub fn validate(&self, len: usize) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("CandidateBatchHeader");
        c.header(&self.header)?;
        c.count(
            "batch_count",
            u64::from(self.batch_count),
            1,
            crate::MAX_BATCHES_PER_TICK as u64,
        )?;
        c.count("batch", u64::from(self.batch), 0, u64::from(self.batch_count) - 1)?;
        c.count(
            "total_candidates",
            u64::from(self.total_candidates),
            1,
            (crate::MAX_CANDIDATES_PER_BATCH * crate::MAX_BATCHES_PER_TICK) as u64,
        )?;
        c.count(
            "first_index + slice length",
            u64::from(self.first_index) + len as u64,
            1,
            u64::from(self.total_candidates),
        )
    }
}

/// The element type of the `sampler/candidates` slices (its type name `saarti::Candidate::v2` is the
/// candidate's own version: v1, the same layout, had no fallback origin, and a v1 checker would rank a
/// fallback like any other candidate).
pub type CandidatePayload = model::Candidate;
