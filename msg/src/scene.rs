//! `scene`: what the planner knows of the world at a tick.

use model::{InputPolytope, Scene};

use crate::header::{MsgHeader, payload};
use crate::topic::Topic;
use crate::zero_copy::ZeroCopySend;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::SceneMsg::v2")]
pub struct SceneMsg {
    /// [`crate::FLAG_RUN_OVER`] on the scene that answers the last state of a run.
    pub header: MsgHeader,
    /// Road, obstacles, friction estimate `mu_t` and the cost's reference arc length.
    pub scene: Scene,
    /// `U(mu_t) = {u : H u <= h}` for the scene's `mu`, built once by the publisher: the one definition the
    /// checker and the optimizer share (DESIGN section 3).
    pub input_set: InputPolytope,
}

payload!(SceneMsg, Topic::Scene);
