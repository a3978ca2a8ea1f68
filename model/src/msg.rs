//! Every payload that crosses a process boundary in the pipeline (DESIGN section 9), defined once.
//!
//! Each type is `#[repr(C)]`, `ZeroCopySend` with an explicit `#[type_name]` that carries the layout version,
//! and has fixed capacities with the length in use inside. Every message starts with a [`MsgHeader`]: the
//! tick it belongs to, a monotonic publish time (CLOCK_MONOTONIC, shared by all processes of the machine) and
//! the layout version, so a reader can measure the hop and refuse a writer built from another layout.
//! In-process runs (`--mode inproc`) pass the very same structs by reference, which is what makes the two
//! modes give identical records.

use iceoryx2::prelude::ZeroCopySend;

use crate::scene::Scene;
use crate::trajectory::{Candidate, Trajectory};

/// Bumped whenever any payload below changes its layout; part of every `type_name`.
pub const LAYOUT_VERSION: u32 = 1;

/// Common first field of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
pub struct MsgHeader {
    /// Control tick the message belongs to (0 at the detection of the obstacle).
    pub tick: u64,
    /// CLOCK_MONOTONIC at publication, ns.
    pub publish_time_ns: u64,
    /// Compute time the writing stage spent on this message, ns (0 where not meaningful).
    pub compute_time_ns: u64,
    /// [`LAYOUT_VERSION`] of the writer.
    pub layout_version: u32,
    /// Message-specific flags (see each message).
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
}

/// `plant/state`: the measured state and the plant's ground truth of the tick that just ended.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::PlantStateMsg::v1")]
pub struct PlantStateMsg {
    pub header: MsgHeader,
    /// Simulation time, s.
    pub time: f64,
    /// Measured state `[s, d, dpsi, psidot, vx, vy]`.
    pub state: [f64; 6],
    /// Command `(Fyf, Fx)` applied over the tick that ended here, N (zero at tick 0).
    pub last_command: [f64; 2],
    /// Tyre forces the road delivered for it `(Fyf, Fyr, Fxf, Fxr)`, N.
    pub actual_forces: [f64; 4],
    /// Steering angle the actuator held over that tick, rad.
    pub steer: f64,
    /// Smallest footprint margin inside the road and clearance from the obstacles during that tick, m.
    pub min_road_margin: f64,
    pub min_obstacle_clearance: f64,
    /// True friction under the vehicle.
    pub mu_act: f64,
    /// 1 when the footprint touched an obstacle, 2 when it left the road, 3 both; 0 otherwise.
    pub accident: u32,
    /// 1 when the run is over (stopped, out of time or accident) and the stages should shut down.
    pub run_over: u32,
}

/// `scene`: what the planner knows of the world at the tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::SceneMsg::v1")]
pub struct SceneMsg {
    pub header: MsgHeader,
    pub scene: Scene,
}

/// User header of a `sampler/candidates` sample, whose payload is a slice of [`Candidate`]s.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("saarti::CandidateBatchHeader::v1")]
pub struct CandidateBatchHeader {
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

/// The element type of the `sampler/candidates` slices (its type name `saarti::Candidate::v1` carries the
/// layout version too).
pub type CandidatePayload = Candidate;

/// How many candidates the checker checked and why it pruned them, by every reason: a candidate that both
/// leaves the friction polygon and hits an obstacle adds one to `friction` and one to `collision`, so the
/// reason counts can add up to more than `total - feasible`. The checker accumulates it, the warm start and
/// the plan carry it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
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

/// `checker/warm_start`: the chosen candidate and why.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::WarmStartMsg::v1")]
pub struct WarmStartMsg {
    pub header: MsgHeader,
    pub candidate: Candidate,
    /// J of the candidate.
    pub cost: f64,
    /// 1 when the candidate is feasible, 0 when it is the least-violating one.
    pub feasible: u32,
    pub _pad: u32,
    /// Smallest footprint-obstacle clearance along it, m.
    pub min_clearance: f64,
    pub counts: CheckCounts,
    /// Compute time of the publisher and the sampler for this tick, ns (passed on to the plan).
    pub upstream_compute_ns: [u64; 2],
}

/// `optimizer/plan`: the input to apply, the plan it comes from, and what the checker chose to start from
/// (carried along so the plant can write the tick's complete record).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::PlanMsg::v1")]
pub struct PlanMsg {
    pub header: MsgHeader,
    /// Input to apply now `(Fyf, Fx)`, N: u*_0, or the warm start's first input when the solver failed.
    pub input: [f64; 2],
    /// Friction coefficient the plan assumed (mu_t).
    pub mu: f64,
    /// X*: the optimizer's predicted states and inputs.
    pub trajectory: Trajectory,
    /// Solver outcome code (see the optimizer's status enum).
    pub status: u32,
    /// Interior-point iterations.
    pub iterations: u32,
    /// 1 when the warm start's input was applied because the solver failed.
    pub fallback: u32,
    /// 1 when the warm start was feasible, 0 when it was the least-violating candidate.
    pub warm_start_feasible: u32,
    /// Slacks `(sigma_s, sigma_d, sigma_vx)`, m, m, m/s.
    pub slack: [f64; 3],
    /// J(X*) of the plan.
    pub cost: f64,
    /// J(X^) of the warm start.
    pub warm_start_cost: f64,
    /// Index and origin of the warm start in the tick's candidate set.
    pub warm_start_index: u32,
    pub warm_start_origin: u32,
    /// Smallest footprint-obstacle clearance along the warm start, m.
    pub warm_start_clearance: f64,
    pub counts: CheckCounts,
    /// Compute time of the tick's upstream stages, ns: publisher, sampler, checker (the optimizer's own is in
    /// the header).
    pub upstream_compute_ns: [u64; 3],
}
