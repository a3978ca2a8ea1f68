//! The scene stage of saarti: what the planner is told about the world each tick (DESIGN sections 8, 9).
//!
//! It owns the road and the obstacles (static and known from detection on), the cost reference `s_0` (where
//! the critical situation was detected) and the friction estimate `identifyFrictionCoefficient` of the paper:
//! the adaptive strategy uses `mu_asm` until the estimator has converged (100 ms by default) and from then on
//! the true friction under the vehicle one delay earlier; the non-adaptive strategy uses `mu_asm` throughout.
//! The estimate reads the true friction map because the paper assumes a state-of-the-art estimator and
//! models only its convergence time.

use serde::{Deserialize, Serialize};

use model::error::{ConfigError, check};
use model::{Obstacle, Road, Scene, State, idx};

/// How the controller learns the friction coefficient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrictionAdaptation {
    /// Re-estimate mu every tick and adapt U(mu) to it (SAA-RTI).
    Adaptive,
    /// Assume `mu_asm` throughout.
    Fixed,
}

/// The friction estimator's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Friction assumed before the estimate converges, and always by the non-adaptive strategy. Default 0.8.
    pub mu_asm: f64,
    /// Convergence time of the estimator, s. Default 0.1.
    pub delay: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            mu_asm: 0.8,
            delay: 0.1,
        }
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::friction("mu_asm", self.mu_asm)?;
        check::in_range("delay", self.delay, 0.0, 10.0)?;
        Ok(())
    }
}

/// Past positions kept beyond the delay, for ticks a realtime stage skipped.
const HISTORY_SPARE: usize = 8;

/// Builds the [`Scene`] of each tick from the measured state.
#[derive(Debug, Clone)]
pub struct ScenePublisher<F> {
    road: Road,
    obstacles: Vec<Obstacle>,
    adaptation: FrictionAdaptation,
    estimator: EstimatorConfig,
    /// True friction mu_act(s), the estimator's source.
    true_friction: F,
    /// Arc length where the situation was detected, m.
    s_ref: f64,
    /// `(tick, arc length in m)` of the vehicle at past ticks, newest last; kept as long as the delay needs.
    positions: std::collections::VecDeque<(u64, f64)>,
    delay_ticks: usize,
}

impl<F: Fn(f64) -> f64> ScenePublisher<F> {
    /// `ts` is the control tick, s; the delay is rounded to whole ticks.
    pub fn new(
        road: Road,
        obstacles: &[Obstacle],
        adaptation: FrictionAdaptation,
        estimator: EstimatorConfig,
        true_friction: F,
        s_ref: f64,
        ts: f64,
    ) -> Self {
        let delay_ticks = (estimator.delay / ts).round() as usize;
        Self {
            road,
            obstacles: obstacles.to_vec(),
            adaptation,
            estimator,
            true_friction,
            s_ref,
            positions: std::collections::VecDeque::with_capacity(delay_ticks + HISTORY_SPARE),
            delay_ticks,
        }
    }

    /// The friction estimate mu_t for the state measured at `tick` (ticks in increasing order; a stage that
    /// falls behind in realtime may skip some). Before the estimator has converged (`tick < delay`) it is
    /// `mu_asm`; then the true friction where the vehicle was at `tick - delay`, or at the newest tick before
    /// that which was seen.
    pub fn estimate_friction(&mut self, tick: u64, x: &State) -> f64 {
        self.observe(tick, x);
        self.estimate(tick)
    }

    /// Remember where the vehicle was at `tick` (ticks in increasing order; a tick seen again is ignored).
    /// A restarted publisher rebuilds its delay line by observing the states the plant's service kept.
    pub fn observe(&mut self, tick: u64, x: &State) {
        if self.positions.back().is_some_and(|(t, _)| *t >= tick) {
            return;
        }
        if self.positions.len() == self.delay_ticks + HISTORY_SPARE {
            self.positions.pop_front();
        }
        self.positions.push_back((tick, x[idx::S]));
    }

    /// Positions the estimate needs before `tick`: the delay in whole ticks.
    pub fn delay_ticks(&self) -> usize {
        self.delay_ticks
    }

    /// The friction estimate mu_t at `tick` from the positions observed so far (see
    /// [`ScenePublisher::estimate_friction`]).
    pub fn estimate(&self, tick: u64) -> f64 {
        match self.adaptation {
            FrictionAdaptation::Fixed => self.estimator.mu_asm,
            FrictionAdaptation::Adaptive => {
                let Some(then) = tick.checked_sub(self.delay_ticks as u64) else {
                    return self.estimator.mu_asm;
                };
                match self.positions.iter().rev().find(|(t, _)| *t <= then) {
                    Some((_, s)) => (self.true_friction)(*s),
                    None => self.estimator.mu_asm,
                }
            }
        }
    }

    /// The scene for the state measured at `tick`.
    pub fn scene(&mut self, tick: u64, x: &State) -> Scene {
        self.observe(tick, x);
        self.scene_at(tick)
    }

    /// The scene at `tick` from the positions observed so far.
    pub fn scene_at(&self, tick: u64) -> Scene {
        Scene::new(self.road, &self.obstacles, self.estimate(tick), self.s_ref)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::RoadConfig;

    fn at(s: f64) -> State {
        State::new(s, 0.0, 0.0, 0.0, 10.0, 0.0)
    }

    fn publisher(adaptation: FrictionAdaptation) -> ScenePublisher<impl Fn(f64) -> f64> {
        let map = |s: f64| if s < 1.5 { 0.55 } else { 0.95 };
        ScenePublisher::new(
            Road::new(&RoadConfig::default()),
            &[Obstacle {
                s: 15.0,
                d: 0.0,
                radius: 1.0,
            }],
            adaptation,
            EstimatorConfig::default(),
            map,
            0.0,
            0.1,
        )
    }

    #[test]
    fn adaptive_uses_the_assumption_for_the_delay_then_the_delayed_truth() {
        let mut p = publisher(FrictionAdaptation::Adaptive);
        // t = 0: not converged yet
        assert_eq!(p.scene(0, &at(0.0)).mu, 0.8);
        // t = 0.1: the true friction at the position of t = 0
        assert_eq!(p.scene(1, &at(1.0)).mu, 0.55);
        // t = 0.2: position at t = 0.1 (1.0 m) is still wet, although the vehicle is on dry road now
        assert_eq!(p.scene(2, &at(2.0)).mu, 0.55);
        assert_eq!(p.scene(3, &at(3.0)).mu, 0.95);
        // a skipped tick (realtime): tick 6 looks back to tick 5, which was not seen, so to tick 3's position
        assert_eq!(p.scene(6, &at(0.5)).mu, 0.95);
    }

    #[test]
    fn fixed_never_adapts() {
        let mut p = publisher(FrictionAdaptation::Fixed);
        for (tick, s) in [(0, 0.0), (1, 1.0), (2, 2.0), (3, 3.0)] {
            assert_eq!(p.scene(tick, &at(s)).mu, 0.8);
        }
    }

    #[test]
    fn scene_carries_road_obstacles_and_reference() {
        let mut p = publisher(FrictionAdaptation::Adaptive);
        let scene = p.scene(0, &at(0.0));
        assert_eq!(scene.obstacles().len(), 1);
        assert_eq!(scene.s_ref, 0.0);
        assert_eq!(scene.road.d_max, 3.5);
    }

    #[test]
    fn bad_estimator_settings_are_refused() {
        let c = EstimatorConfig {
            mu_asm: 0.0,
            ..EstimatorConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "mu_asm");
        let c = EstimatorConfig {
            delay: f64::NAN,
            ..EstimatorConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "delay");
    }
}
