//! The one vehicle model of saarti and the definitions every stage shares.
//!
//! - [`params`]: vehicle parameters and the actuator box, with units and defaults from DESIGN section 2;
//! - [`tyre`]: the Fiala brush tyre and its inverse;
//! - [`math`]: the model's `sin_cos`, the same bits in every build and in every vector lane;
//! - [`dynamics`]: the controller model (the paper's eq. 1), its Euler step and analytic Jacobians;
//! - [`polytope`]: the adaptive input set U(mu) = {u : H u <= h};
//! - [`road`]: the reference line, the footprint, off-road and obstacle tests;
//! - [`cost`]: the cost J shared by the checker, the optimizer and the closed-loop metric;
//! - [`scene`]: road, obstacles, friction estimate and cost reference of a tick;
//! - [`trajectory`]: fixed-capacity trajectories and candidates laid out for shared memory;
//! - [`msg`]: every payload of the shared-memory pipeline.

pub mod cost;
pub mod dynamics;
pub mod error;
pub mod ipc;
pub mod math;
pub mod msg;
pub mod params;
pub mod polytope;
pub mod road;
pub mod scene;
pub mod trajectory;
pub mod tyre;

pub use cost::CostWeights;
pub use dynamics::{ControllerModel, Discretization, Input, Linearization, MAX_HORIZON, State, idx};
pub use error::ConfigError;
pub use params::{ActuatorLimits, VehicleParams};
pub use polytope::{InputPolytope, InputViolation, PolytopeConfig};
pub use road::{Obstacle, Pose, Road, RoadConfig, SegmentConfig};
pub use scene::{MAX_OBSTACLES, Scene};
pub use trajectory::{Candidate, CandidateOrigin, Trajectory};
