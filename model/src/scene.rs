//! What the stages know of the world at a tick: the road, the obstacles, the friction estimate and the
//! reference arc length of the cost. Laid out for shared memory (it is the payload of the `scene` service).

#[cfg(feature = "zero-copy")]
use crate::zero_copy::ZeroCopySend;

use crate::road::{Obstacle, Road};

/// Largest number of obstacles a scene holds.
pub const MAX_OBSTACLES: usize = 8;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct Scene {
    /// Friction coefficient the controller assumes this tick (mu_t when adaptive, mu_asm when not).
    pub mu: f64,
    /// Arc length s_0 where the critical situation was detected: the `s` of `x_ref` in the cost, m.
    pub s_ref: f64,
    pub road: Road,
    /// Number of obstacles in use.
    pub obstacle_count: u32,
    _pad: u32,
    pub obstacles: [Obstacle; MAX_OBSTACLES],
}

impl Scene {
    /// A scene with the given obstacles (at most [`MAX_OBSTACLES`]; more is a caller error and is cut).
    pub fn new(road: Road, obstacles: &[Obstacle], mu: f64, s_ref: f64) -> Self {
        let mut slots = [Obstacle::default(); MAX_OBSTACLES];
        let n = obstacles.len().min(MAX_OBSTACLES);
        slots[..n].copy_from_slice(&obstacles[..n]);
        Self {
            mu,
            s_ref,
            road,
            obstacle_count: n as u32,
            _pad: 0,
            obstacles: slots,
        }
    }

    /// The obstacles in use (an out-of-range count read from shared memory is clamped to the capacity).
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles[..(self.obstacle_count as usize).min(MAX_OBSTACLES)]
    }
}
