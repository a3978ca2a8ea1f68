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
        c.positive("scene.mu", &[s.mu])?;
        c.finite("scene.s_ref", &[s.s_ref])?;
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
        // the checker measures input excess in units of the semi-axes (a zero or negative one would turn
        // its ranking of violations around)
        c.positive(
            "input_set.mu, semi_axis_fyf, semi_axis_fx",
            &[u.mu, u.semi_axis_fyf, u.semi_axis_fx],
        )?;
        for i in 0..u.rows() {
            let (n, h) = u.row(i);
            c.finite(format_args!("input_set.row[{i}]"), &[n[0], n[1], h])?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Payload;
    use model::{ActuatorLimits, Obstacle, Road, RoadConfig, VehicleParams};

    fn scene(mu: f64) -> SceneMsg {
        let obstacles = [Obstacle {
            s: 40.0,
            d: 0.0,
            radius: 1.5,
        }];
        SceneMsg {
            header: crate::MsgHeader::new(3),
            scene: Scene::new(Road::new(&RoadConfig::default()), &obstacles, mu, 0.0),
            input_set: InputPolytope::new(&VehicleParams::default(), &ActuatorLimits::default(), mu, 16),
        }
    }

    #[test]
    fn a_scene_without_positive_friction_or_semi_axes_is_refused_by_name() {
        assert_eq!(scene(0.55).validate(), Ok(()));
        for (field, forge) in [
            (
                "scene.mu",
                (|m: &mut SceneMsg| m.scene.mu = 0.0) as fn(&mut SceneMsg),
            ),
            ("semi_axis_fyf", |m| m.input_set.semi_axis_fyf = -1.0),
            ("semi_axis_fx", |m| m.input_set.semi_axis_fx = 0.0),
            ("semi_axis_fx", |m| m.input_set.semi_axis_fx = f64::NAN),
            ("input_set.mu", |m| m.input_set.mu = -0.5),
        ] {
            let mut forged = scene(0.55);
            forge(&mut forged);
            let refused = forged.validate().expect_err(field);
            assert!(refused.reason.contains(field), "{field}: {refused}");
        }
    }
}
