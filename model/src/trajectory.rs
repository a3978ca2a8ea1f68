//! Fixed-capacity trajectories and candidates, laid out for shared memory: the sampler writes candidates
//! straight into a loaned iceoryx2 slice, the checker reads them in place, the optimizer's plan carries one.

#[cfg(feature = "zero-copy")]
use crate::zero_copy::ZeroCopySend;

use crate::dynamics::{Input, MAX_HORIZON, State};

/// `x_0..x_N` and `u_0..u_{N-1}` of the controller model, `N = len <= MAX_HORIZON`; entries past `len`
/// are unused (zero after [`Trajectory::zeroed`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct Trajectory {
    /// Number of steps N.
    pub len: u32,
    _pad: u32,
    /// States `[s, d, dpsi, psidot, vx, vy]` (m, m, rad, rad/s, m/s, m/s), `len + 1` in use.
    pub states: [[f64; 6]; MAX_HORIZON + 1],
    /// Inputs `[Fyf, Fx]` (N), `len` in use.
    pub inputs: [[f64; 2]; MAX_HORIZON],
}

impl Trajectory {
    pub const fn zeroed() -> Self {
        Self {
            len: 0,
            _pad: 0,
            states: [[0.0; 6]; MAX_HORIZON + 1],
            inputs: [[0.0; 2]; MAX_HORIZON],
        }
    }

    /// Number of steps N.
    #[inline]
    pub fn steps(&self) -> usize {
        self.len as usize
    }

    #[inline]
    pub fn state(&self, k: usize) -> State {
        State::from(self.states[k])
    }

    #[inline]
    pub fn input(&self, k: usize) -> Input {
        Input::from(self.inputs[k])
    }

    #[inline]
    pub fn set_state(&mut self, k: usize, x: &State) {
        self.states[k] = (*x).into();
    }

    #[inline]
    pub fn set_input(&mut self, k: usize, u: &Input) {
        self.inputs[k] = (*u).into();
    }
}

impl Default for Trajectory {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// Where a candidate came from.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CandidateOrigin {
    /// Sampled from the terminal-state grid.
    Sampled = 0,
    /// The optimizer's previous solution, shifted one step and re-rolled from the measured state.
    PreviousPlan = 1,
    /// Sampled by a fallback family (braking with the front tyre free): the checker ranks it after every
    /// other feasible candidate, so it is the warm start only where nothing that steers is feasible.
    SampledFallback = 2,
}

/// One candidate trajectory with the grid point it was sampled from.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "zero-copy",
    derive(ZeroCopySend),
    type_name("saarti::Candidate::v2")
)]
pub struct Candidate {
    /// Position of the candidate in this tick's set (grid index; the previous plan comes last).
    pub index: u32,
    /// [`CandidateOrigin`] as a number (kept a plain integer so any bit pattern read from shared memory is
    /// a valid value; see [`Candidate::origin`]).
    pub origin: u32,
    /// Lateral target d_T, m (NaN for the previous plan; 0 for a fallback, which has no lateral manoeuvre).
    pub lateral_target: f64,
    /// Lateral manoeuvre duration T, s (NaN for the previous plan; 0 for a fallback).
    pub duration: f64,
    /// Longitudinal acceleration a of the speed profile, m/s^2 (NaN for the previous plan).
    pub acceleration: f64,
    pub trajectory: Trajectory,
}

impl Candidate {
    pub const fn zeroed() -> Self {
        Self {
            index: 0,
            origin: CandidateOrigin::Sampled as u32,
            lateral_target: 0.0,
            duration: 0.0,
            acceleration: 0.0,
            trajectory: Trajectory::zeroed(),
        }
    }

    /// The origin, or `None` for a value no writer produces.
    pub fn origin(&self) -> Option<CandidateOrigin> {
        match self.origin {
            0 => Some(CandidateOrigin::Sampled),
            1 => Some(CandidateOrigin::PreviousPlan),
            2 => Some(CandidateOrigin::SampledFallback),
            _ => None,
        }
    }
}

impl Default for Candidate {
    fn default() -> Self {
        Self::zeroed()
    }
}
