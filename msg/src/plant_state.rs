//! `plant/state`: the measured state and the plant's ground truth of the tick that just ended.

use crate::header::{MsgHeader, payload};
use crate::topic::Topic;
use crate::zero_copy::ZeroCopySend;

/// Where the command the plant applied over a tick came from (DESIGN sections 9 and 12), as it travels in
/// [`PlantStateMsg::command_source`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandSource {
    /// `u*_0` of the tick's own plan (always, in lockstep).
    Plan = 0,
    /// The plan was late (realtime): the newest plan's input for this tick (its step `tick - plan tick`).
    PreviousPlan = 1,
    /// No plan had arrived yet: the command held so far.
    Held = 2,
    /// The newest plan had run out or was older than the hold time: a controlled stop in the lane
    /// (DESIGN section 12).
    ControlledStop = 3,
}

impl CommandSource {
    /// The source of a number read from shared memory, or `None` for a value no writer produces.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Plan),
            1 => Some(Self::PreviousPlan),
            2 => Some(Self::Held),
            3 => Some(Self::ControlledStop),
            _ => None,
        }
    }

    /// Whether the tick was commanded by anything but its own plan.
    pub fn degraded(self) -> bool {
        self != Self::Plan
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::PlantStateMsg::v2")]
pub struct PlantStateMsg {
    /// `header.tick` is the tick that starts with this state; [`crate::FLAG_RUN_OVER`] on the last state of
    /// a run (stopped, out of time or accident): the stages shut down.
    pub header: MsgHeader,
    /// Simulation time, s.
    pub time: f64,
    /// Measured state `[s, d, dpsi, psidot, vx, vy]` (m, m, rad, rad/s, m/s, m/s).
    pub state: [f64; 6],
    /// Command `(Fyf, Fx)` applied over the tick that ended here, N (the trim command at tick 0).
    pub last_command: [f64; 2],
    /// Tyre forces the road delivered for it `(Fyf, Fyr, Fxf, Fxr)`, N.
    pub actual_forces: [f64; 4],
    /// Steering angle the actuator held over that tick, rad.
    pub steer: f64,
    /// Smallest footprint margin inside the road during that tick, m.
    pub min_road_margin: f64,
    /// Smallest footprint clearance from the obstacles during that tick, m.
    pub min_obstacle_clearance: f64,
    /// True friction under the vehicle.
    pub mu_act: f64,
    /// Friction the applied command's plan assumed (its `mu`; for a held command, the assumed `mu_asm`).
    pub command_mu: f64,
    /// Tick of the plan the applied command came from (`header.tick - 1` in lockstep; unused at tick 0).
    pub command_plan_tick: u64,
    /// [`CommandSource`] of the applied command, as a number.
    pub command_source: u32,
    /// 1 when the footprint touched an obstacle, 2 when it left the road, 3 both; 0 otherwise.
    pub accident: u32,
}

payload!(PlantStateMsg, Topic::PlantState);

impl PlantStateMsg {
    fn check(&self) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("PlantStateMsg");
        c.header(&self.header)?;
        c.finite("time", &[self.time])?;
        c.finite("state", &self.state)?;
        c.finite("last_command", &self.last_command)?;
        c.finite("actual_forces", &self.actual_forces)?;
        c.finite(
            "steer, mu_act, command_mu",
            &[self.steer, self.mu_act, self.command_mu],
        )?;
        c.not_nan("margins", &[self.min_road_margin, self.min_obstacle_clearance])?;
        c.count("command_source", u64::from(self.command_source), 0, 3)?;
        c.count("accident", u64::from(self.accident), 0, 3)
    }

    /// Where the applied command came from (`None` for a value no writer produces).
    pub fn command_source(&self) -> Option<CommandSource> {
        CommandSource::from_code(self.command_source)
    }
}
