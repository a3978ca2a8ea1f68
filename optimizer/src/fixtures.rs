//! Scenes and warm starts for tests and benchmarks: steady-state cornering and a braking, evading roll-out
//! of the controller model. The roll-out satisfies the model exactly and keeps every input inside `U(mu)`,
//! as a feasible candidate of the sampler and checker does, so the optimizer can be exercised without them.

use model::tyre::fiala_inverse;
use model::{
    ControllerModel, Input, InputPolytope, Obstacle, Road, RoadConfig, Scene, State, Trajectory, idx,
};

/// Steady-state cornering on the reference line (`d = 0`) of a road of curvature `kappa` (1/m) at
/// longitudinal speed `vx` (m/s) with friction `mu`: the state and the input that hold it (`Fx = 0`,
/// `psidot = kappa sdot`, heading and lateral speed such that `ddot = 0`, yaw and lateral forces balanced).
/// Needs a curve the rear tyre can hold, `m vx^2 |kappa| lf / L < mu Fzr`.
pub fn steady_state_cornering(model: &ControllerModel, mu: f64, kappa: f64, vx: f64) -> (State, Input) {
    let p = &model.vehicle;
    let wheelbase = p.wheelbase();
    let capacity = model.rear_capacity(0.0, mu);
    let mut vy = 0.0_f64;
    let mut fyf = 0.0;
    // sdot = |v| when ddot = 0; iterate vy <- rear slip of the force the curve needs (a contraction: vy
    // changes |v| only at second order).
    for _ in 0..50 {
        let speed = vx.hypot(vy);
        let r = kappa * speed;
        let lateral = p.mass * vx * r;
        fyf = lateral * p.lr / wheelbase;
        let fyr = lateral * p.lf / wheelbase;
        let alpha_r = fiala_inverse(fyr, p.cornering_stiffness_rear, capacity);
        vy = vx * alpha_r.tan() + p.lr * r;
    }
    let speed = vx.hypot(vy);
    let dpsi = (-vy).atan2(vx);
    (
        State::new(0.0, 0.0, dpsi, kappa * speed, vx, vy),
        Input::new(fyf, 0.0),
    )
}

/// A braking manoeuvre that steers to a lateral offset with a proportional lookahead law.
///
/// `Fx` brakes at a fixed fraction of `mu m g` until the vehicle stops (it never reverses).
/// `Fyf = Fyf_curve - gain (d - target_d + lookahead dpsi) - yaw_damping (psidot - kappa sdot)`, with
/// `Fyf_curve = m vx^2 kappa lr / L` the front share of the force that holds the curve, clipped into
/// `U(mu)` at that `Fx`.
///
/// Below about 11 m/s the controller model's rear-slip mode (`vy - lr psidot`) is unstable under forward
/// Euler at Ts = 0.1 s (multiplier -1.3 at 10 m/s, -27 at v_min) and `Fyf` barely reaches it
/// (`Iz ~ m lf lr`), so a roll-out that still has rear slip there settles into a small oscillation of `vy`
/// and `psidot` bounded by the rear tyre's saturation; `d` is hardly affected. That is a property of the
/// model every stage shares, not of this law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evasion {
    /// Lateral offset the manoeuvre steers the centre of mass to, m.
    pub target_d: f64,
    /// Braking force as a fraction of `mu m g`.
    pub brake_fraction: f64,
    /// Lateral gain, N/m.
    pub gain: f64,
    /// Lookahead distance that turns heading error into lateral error, m.
    pub lookahead: f64,
    /// Yaw-rate damping, N s/rad.
    pub yaw_damping: f64,
}

impl Evasion {
    /// Steer to `target_d` (m) while braking at `brake_fraction mu m g`.
    pub fn new(target_d: f64, brake_fraction: f64) -> Self {
        Self {
            target_d,
            brake_fraction,
            gain: 2500.0,
            lookahead: 14.0,
            yaw_damping: 4000.0,
        }
    }

    /// The law's input at `x`, clipped into `U(mu)` with 1 N to spare. `Fx` comes first (the braking
    /// demand); `Fyf` is then clipped to the interval the polytope leaves at that `Fx`.
    pub fn input(
        &self,
        model: &ControllerModel,
        road: &Road,
        mu: f64,
        polytope: &InputPolytope,
        x: &State,
    ) -> Input {
        let p = &model.vehicle;
        let vx = x[idx::VX];
        let brake = self.brake_fraction * mu * p.weight();
        let fx = -brake.min(p.mass * vx.max(0.0) / model.ts);
        let kappa = road.curvature_at(x[idx::S]);
        let (sin, cos) = x[idx::DPSI].sin_cos();
        let sdot = (vx * cos - x[idx::VY] * sin) / (1.0 - x[idx::D] * kappa);
        let curve = p.mass * vx * vx * kappa * p.lr / p.wheelbase();
        let wanted = curve
            - self.gain * (x[idx::D] - self.target_d + self.lookahead * x[idx::DPSI])
            - self.yaw_damping * (x[idx::PSIDOT] - kappa * sdot);

        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..polytope.rows() {
            let ([n_fyf, n_fx], h) = polytope.row(i);
            let room = h - 1.0 - n_fx * fx;
            if n_fyf > 1e-12 {
                hi = hi.min(room / n_fyf);
            } else if n_fyf < -1e-12 {
                lo = lo.max(room / n_fyf);
            }
        }
        Input::new(wanted.clamp(lo, hi.max(lo)), fx)
    }

    /// Roll the controller model forward `horizon` steps from `x0` under this law. The result satisfies
    /// `x_{k+1} = model.step(x_k, u_k, mu, kappa(s_k))` exactly and every `u_k` is in `polytope`.
    pub fn roll_out(
        &self,
        model: &ControllerModel,
        scene: &Scene,
        polytope: &InputPolytope,
        x0: &State,
        horizon: usize,
    ) -> Trajectory {
        let mut t = Trajectory::zeroed();
        t.len = horizon as u32;
        let mut x = *x0;
        t.set_state(0, &x);
        for k in 0..horizon {
            let u = self.input(model, &scene.road, scene.mu, polytope, &x);
            t.set_input(k, &u);
            x = model.step(&x, &u, scene.mu, scene.road.curvature_at(x[idx::S]));
            t.set_state(k + 1, &x);
        }
        t
    }
}

/// A scene of the closed-loop experiments: a road of constant curvature `kappa` (1/m, 0 for straight) with
/// the default drivable band `[-3.5, 3.5]` m, friction `mu`, and at most one obstacle of radius 1 m.
/// The cost reference `s_ref` is 0, where the vehicle starts.
pub fn scene(kappa: f64, mu: f64, obstacle: Option<(f64, f64)>) -> Scene {
    let road = Road::new(&RoadConfig::constant_curvature(kappa));
    match obstacle {
        Some((s, d)) => Scene::new(road, &[Obstacle { s, d, radius: 1.0 }], mu, 0.0),
        None => Scene::new(road, &[], mu, 0.0),
    }
}

/// One closed-loop tick's QP as test data: the optimizer's step inputs (measured state, warm start,
/// scene, objective), from which the test rebuilds the QP through the optimizer's own builder, so the data
/// survive later changes of the QP's rows. Written by `benches/src/bin/qp_fixtures.rs`.
#[derive(Debug, Clone, PartialEq)]
pub struct QpFixture {
    /// Where the tick came from: initial condition (0 straight-20, 1 curve-15, 2 tight-10), true friction,
    /// strategy (0 saa-rti, 1 non-adaptive, 2 sss-mpc) and tick.
    pub initial_condition: u8,
    pub mu_act: f64,
    pub strategy: u8,
    pub tick: u32,
    pub objective: crate::Objective,
    /// The measured state `x_t`.
    pub x0: [f64; 6],
    pub warm: Trajectory,
    /// The scene: road band and pieces `(length, curvature)`, obstacles, friction the controller assumed,
    /// the cost's reference arc length.
    pub road: model::RoadConfig,
    pub obstacles: Vec<Obstacle>,
    pub mu: f64,
    pub s_ref: f64,
}

/// First bytes of a fixture file, with the format version.
const FIXTURE_MAGIC: &[u8; 8] = b"SAAQP\0v1";

impl QpFixture {
    /// The scene, rebuilt.
    pub fn scene(&self) -> Scene {
        Scene::new(Road::new(&self.road), &self.obstacles, self.mu, self.s_ref)
    }

    /// Little-endian binary: magic, count, then per fixture its tags, the scene and the trajectory.
    pub fn encode(fixtures: &[QpFixture]) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(FIXTURE_MAGIC);
        out.extend_from_slice(&(fixtures.len() as u32).to_le_bytes());
        let f64s = |out: &mut Vec<u8>, values: &[f64]| {
            for v in values {
                out.extend_from_slice(&v.to_le_bytes());
            }
        };
        for f in fixtures {
            let objective = match f.objective {
                crate::Objective::MinimizeCost => 0u8,
                crate::Objective::TrackWarmStart => 1,
            };
            out.extend_from_slice(&[
                f.initial_condition,
                f.strategy,
                objective,
                f.obstacles.len() as u8,
                f.road.segments.len() as u8,
            ]);
            out.extend_from_slice(&f.tick.to_le_bytes());
            out.extend_from_slice(&f.warm.len.to_le_bytes());
            f64s(&mut out, &[f.mu_act, f.mu, f.s_ref, f.road.d_min, f.road.d_max]);
            for seg in &f.road.segments {
                f64s(&mut out, &[seg.length, seg.curvature]);
            }
            for o in &f.obstacles {
                f64s(&mut out, &[o.s, o.d, o.radius]);
            }
            f64s(&mut out, &f.x0);
            let n = f.warm.steps();
            for x in &f.warm.states[..=n] {
                f64s(&mut out, x);
            }
            for u in &f.warm.inputs[..n] {
                f64s(&mut out, u);
            }
        }
        out
    }

    /// The fixtures of [`QpFixture::encode`]'s format; `Err` names what is wrong with the bytes.
    pub fn decode(bytes: &[u8]) -> Result<Vec<QpFixture>, String> {
        let mut r = Reader { bytes, at: 0 };
        if r.take(8)? != FIXTURE_MAGIC {
            return Err("not a QP fixture file (or another version)".into());
        }
        let count = r.u32()? as usize;
        let mut out = Vec::with_capacity(count.min(100_000));
        for _ in 0..count {
            let tags = r.take(5)?;
            let (initial_condition, strategy, objective, obstacles, segments) =
                (tags[0], tags[1], tags[2], tags[3], tags[4]);
            let tick = r.u32()?;
            let len = r.u32()?;
            if len as usize > model::MAX_HORIZON {
                return Err(format!("horizon {len} beyond the capacity"));
            }
            let [mu_act, mu, s_ref, d_min, d_max] = r.f64s::<5>()?;
            let mut road = model::RoadConfig {
                d_min,
                d_max,
                segments: Vec::new(),
            };
            for _ in 0..segments {
                let [length, curvature] = r.f64s::<2>()?;
                road.segments.push(model::SegmentConfig { length, curvature });
            }
            let mut obs = Vec::new();
            for _ in 0..obstacles {
                let [s, d, radius] = r.f64s::<3>()?;
                obs.push(Obstacle { s, d, radius });
            }
            let x0 = r.f64s::<6>()?;
            let mut warm = Trajectory::zeroed();
            warm.len = len;
            for k in 0..=len as usize {
                warm.states[k] = r.f64s::<6>()?;
            }
            for k in 0..len as usize {
                warm.inputs[k] = r.f64s::<2>()?;
            }
            out.push(QpFixture {
                initial_condition,
                mu_act,
                strategy,
                tick,
                objective: if objective == 0 {
                    crate::Objective::MinimizeCost
                } else {
                    crate::Objective::TrackWarmStart
                },
                x0,
                warm,
                road,
                obstacles: obs,
                mu,
                s_ref,
            });
        }
        Ok(out)
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.at + n;
        let slice = self.bytes.get(self.at..end).ok_or("truncated fixture file")?;
        self.at = end;
        Ok(slice)
    }

    fn u32(&mut self) -> Result<u32, String> {
        let mut b = [0u8; 4];
        b.copy_from_slice(self.take(4)?);
        Ok(u32::from_le_bytes(b))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], String> {
        let mut out = [0.0; N];
        for v in &mut out {
            let mut b = [0u8; 8];
            b.copy_from_slice(self.take(8)?);
            *v = f64::from_le_bytes(b);
        }
        Ok(out)
    }
}

/// An optimizer of the default vehicle, limits, weights and `Ts = 0.1` s with the given QP solver, objective
/// and Clarabel settings: the one the QP fixtures were recorded with.
pub fn default_optimizer(
    solver: crate::QpSolverKind,
    objective: crate::Objective,
    settings: crate::SolverSettings,
) -> crate::Optimizer {
    let config = crate::OptimizerConfig {
        qp_solver: solver,
        objective,
        ..crate::OptimizerConfig::default()
    };
    let model = ControllerModel::new(model::VehicleParams::default(), 0.1);
    crate::Optimizer::new(
        config,
        settings,
        model,
        model::ActuatorLimits::default(),
        model::CostWeights::default(),
    )
    .expect("the default configuration is valid")
}
