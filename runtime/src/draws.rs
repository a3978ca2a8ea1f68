//! The random draws of a run: the obstacle and the road condition as the Monte Carlo study draws them
//! (`studies::montecarlo`), here so that a long-lived pipeline (`saarti soak`) draws its episodes the same
//! way. Each obstacle draw comes from its own ChaCha8 stream seeded by `(seed, initial condition, draw)`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::scenario::{ObstacleSpec, Scenario};

/// Road condition of a Monte Carlo cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RoadCondition {
    Wet,
    Dry,
}

impl RoadCondition {
    pub const ALL: [RoadCondition; 2] = [RoadCondition::Wet, RoadCondition::Dry];

    pub fn name(self) -> &'static str {
        match self {
            RoadCondition::Wet => "wet",
            RoadCondition::Dry => "dry",
        }
    }

    pub fn mu(self, scenario: &Scenario) -> f64 {
        match self {
            RoadCondition::Wet => scenario.montecarlo.mu_wet,
            RoadCondition::Dry => scenario.montecarlo.mu_dry,
        }
    }
}

/// One obstacle draw, in the frame of the run (ahead of the start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleDraw {
    pub ds: f64,
    pub d: f64,
}

/// The obstacle of draw `draw` for initial condition `preset`: its own random stream, so any subset of draws
/// (a shard) reproduces exactly what the full study draws.
pub fn obstacle_draw(base: &Scenario, seed: u64, preset_index: usize, draw: usize) -> ObstacleDraw {
    let stream = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((preset_index as u64) << 32)
        .wrapping_add(draw as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(stream);
    let mc = &base.montecarlo;
    let ds = if mc.obstacle_ds[0] < mc.obstacle_ds[1] {
        rng.random_range(mc.obstacle_ds[0]..mc.obstacle_ds[1])
    } else {
        mc.obstacle_ds[0]
    };
    let d = if mc.obstacle_d[0] < mc.obstacle_d[1] {
        rng.random_range(mc.obstacle_d[0]..mc.obstacle_d[1])
    } else {
        mc.obstacle_d[0]
    };
    ObstacleDraw { ds, d }
}

/// `base` with the draw applied: the road condition's friction, uniform, and the one obstacle.
pub fn with_draw(base: &Scenario, road: RoadCondition, obstacle: ObstacleDraw) -> Scenario {
    let mut sc = base.clone();
    sc.friction = plant::FrictionMap::uniform(road.mu(base));
    sc.obstacles = vec![ObstacleSpec {
        ds: obstacle.ds,
        d: obstacle.d,
        radius: base.montecarlo.obstacle_radius,
    }];
    sc
}
