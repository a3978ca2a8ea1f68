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

impl SceneMsg {
    fn check(&self) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("SceneMsg");
        c.header(&self.header)?;
        if self.header.run_over() {
            // the last scene of a run only says so
            return Ok(());
        }
        let s = &self.scene;
        c.finite("scene.mu, s_ref", &[s.mu, s.s_ref])?;
        c.count(
            "scene.obstacle_count",
            u64::from(s.obstacle_count),
            0,
            model::MAX_OBSTACLES as u64,
        )?;
        for (i, o) in s.obstacles().iter().enumerate() {
            c.finite(format_args!("scene.obstacles[{i}]"), &[o.s, o.d, o.radius])?;
        }
        let road = &s.road;
        c.count(
            "scene.road.segment_count",
            u64::from(road.segment_count),
            1,
            road.segments.len() as u64,
        )?;
        c.finite("scene.road.d_min, d_max", &[road.d_min, road.d_max])?;
        for (i, p) in road.segments[..road.segment_count as usize].iter().enumerate() {
            c.finite(
                format_args!("scene.road.segments[{i}]"),
                &[p.s_start, p.curvature, p.x_start, p.y_start, p.heading_start],
            )?;
        }
        let u = &self.input_set;
        c.count(
            "input_set.friction_rows",
            u64::from(u.friction_rows),
            4,
            model::polytope::MAX_FRICTION_FACETS as u64,
        )?;
        c.finite("input_set.mu", &[u.mu, u.semi_axis_fyf, u.semi_axis_fx])?;
        for i in 0..u.rows() {
            let (n, h) = u.row(i);
            c.finite(format_args!("input_set.row[{i}]"), &[n[0], n[1], h])?;
        }
        Ok(())
    }
}
