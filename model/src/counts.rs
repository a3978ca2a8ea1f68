//! The checker's verdict over a tick's candidates, as counts: produced by the checker (`sampler` crate),
//! carried by the warm-start payload and written to the records. It lives here, beside [`crate::Candidate`],
//! because both the checker and the payload crate need it and neither may depend on the other.

#[cfg(feature = "zero-copy")]
use crate::zero_copy::ZeroCopySend;

/// How many candidates the checker checked and why it pruned them. The checker's fast path (`Checker::screen`)
/// gives first-failure counts: each pruned candidate counts once, under the reason of its first violation,
/// scanning step by step from k = 0 and within a step: non-finite state (malformed), `vx < 0`, non-finite
/// input (malformed), outside the actuator box, outside the friction polygon, off the road, touching an
/// obstacle (in scene order); so the reason counts add up to `total - feasible`. The reference full check
/// (`Checker::check_full`) counts a candidate under every reason it fails.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct CheckCounts {
    pub total: u32,
    pub feasible: u32,
    /// Some input outside the friction polygon U1(mu).
    pub friction: u32,
    /// Some input outside the actuator box U2.
    pub actuator: u32,
    /// Some footprint pose off the road.
    pub off_road: u32,
    /// Some footprint pose touching an obstacle.
    pub collision: u32,
    /// Some `vx < 0`.
    pub negative_speed: u32,
    /// Not assessable: length 0 or above the capacity, or a non-finite value.
    pub malformed: u32,
}

impl CheckCounts {
    /// Candidates pruned for at least one reason.
    pub fn infeasible(&self) -> u32 {
        self.total.saturating_sub(self.feasible)
    }

    /// Add another set of counts (of other candidates of the same tick).
    pub fn merge(&mut self, other: &CheckCounts) {
        self.total = self.total.saturating_add(other.total);
        self.feasible = self.feasible.saturating_add(other.feasible);
        self.friction = self.friction.saturating_add(other.friction);
        self.actuator = self.actuator.saturating_add(other.actuator);
        self.off_road = self.off_road.saturating_add(other.off_road);
        self.collision = self.collision.saturating_add(other.collision);
        self.negative_speed = self.negative_speed.saturating_add(other.negative_speed);
        self.malformed = self.malformed.saturating_add(other.malformed);
    }
}
