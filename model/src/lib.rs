//! The one vehicle model of saarti and the definitions every stage shares. No transport: with the opt-in
//! `zero-copy` feature (which the payload crate `msg` enables) the types that travel in shared memory also
//! derive iceoryx2's zero-copy marker, and nothing else changes.
//!
//! - [`params`]: vehicle parameters and the actuator box, with units and defaults from DESIGN section 2;
//! - [`tyre`]: the Fiala brush tyre and its inverse;
//! - [`math`]: the model's `sin_cos`, the same bits in every build and in every vector lane;
//! - [`dynamics`]: the controller model (the paper's eq. 1), its Euler step and analytic Jacobians;
//! - [`polytope`]: the adaptive input set U(mu) = {u : H u <= h};
//! - [`road`]: the reference line, the footprint, off-road and obstacle tests;
//! - [`cost`]: the cost J shared by the checker, the optimizer and the closed-loop metric;
//! - [`scene`]: road, obstacles, friction estimate and cost reference of a tick;
//! - [`trajectory`]: fixed-capacity trajectories and candidates, `#[repr(C)]` so payloads can carry them;
//! - [`counts`]: the checker's verdict over a tick's candidates.

pub mod cost;
pub mod counts;
pub mod dynamics;
pub mod error;
pub mod math;
pub mod params;
pub mod polytope;
pub mod road;
pub mod scene;
pub mod trajectory;
pub mod tyre;

pub use cost::CostWeights;
pub use counts::CheckCounts;
pub use dynamics::{ControllerModel, Discretization, Input, Linearization, MAX_HORIZON, State, idx};
pub use error::ConfigError;
pub use params::{ActuatorLimits, VehicleParams};
pub use polytope::{InputPolytope, InputViolation, PolytopeConfig};
pub use road::{Obstacle, Pose, Road, RoadConfig, SegmentConfig};
pub use scene::{MAX_OBSTACLES, Scene};
pub use trajectory::{Candidate, CandidateOrigin, Trajectory};

/// The derive and the trait of iceoryx2's zero-copy marker under one name, as iceoryx2's prelude has them.
#[cfg(feature = "zero-copy")]
mod zero_copy {
    pub use iceoryx2_bb_derive_macros::ZeroCopySend;
    pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
}
