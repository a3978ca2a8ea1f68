//! The simulated vehicle of saarti (DESIGN section 2), deliberately richer than the controller model:
//!
//! - [`friction`]: the true friction map mu_act(s), piecewise constant along the road;
//! - [`actuator`]: the low-level force control that turns `(Fyf_cmd, Fx_cmd)` into a steering angle (by
//!   inverting the front Fiala tyre with the controller's mu) and per-axle longitudinal forces;
//! - [`vehicle`]: the plant dynamics with steering geometry and per-axle tyre forces from mu_act, RK4 with
//!   1 ms substeps under a zero-order hold, and its ground truth (commanded vs actual forces, sideslip,
//!   collision and off-road flags);
//! - [`trim`]: steady-state cornering, the initial state of every run.

pub mod actuator;
pub mod friction;
pub mod trim;
pub mod vehicle;

pub use actuator::{ActuatorSetpoint, setpoint};
pub use friction::{FrictionMap, FrictionPiece};
pub use trim::{Trim, TrimError, steady_cornering};
pub use vehicle::{DEFAULT_SUBSTEP, Plant, PlantSample, TyreForces, plant_derivative, safety_margins};
