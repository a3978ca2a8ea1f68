//! The episodes of a soak (`saarti soak`, [`crate::soak`]) as the stages see them: which draw an episode
//! has, and which episode a state belongs to. Episode `k` is the study's obstacle draw `k / 2` on the wet
//! road for even `k`, on the dry road for odd `k` ([`crate::draws`]: the study runs every draw on both
//! roads). The ticks go on across episodes while the time restarts at 0, so a state tells the tick its
//! episode began at ([`episode_start`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use model::Obstacle;
use msg::PlantStateMsg;

use crate::draws::{RoadCondition, obstacle_draw, with_draw};
use crate::scenario::{Preset, Scenario};

/// The episodes of a soak: episode `k` is the study's obstacle draw `k / 2` on the wet road for even `k`,
/// on the dry road for odd `k` (the study runs every draw on both roads).
#[derive(Debug, Clone)]
pub struct Episodes {
    base: Scenario,
    seed: u64,
    /// The study's index of the scenario's initial condition (its draws' stream); 0 for a scenario file.
    preset_index: usize,
}

impl Episodes {
    pub fn new(base: &Scenario, seed: u64) -> Self {
        let preset_index = Preset::ALL
            .iter()
            .position(|p| p.name() == base.name)
            .unwrap_or(0);
        Self {
            base: base.clone(),
            seed,
            preset_index,
        }
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Tick length, s.
    pub fn ts(&self) -> f64 {
        self.base.discretization.ts
    }

    pub fn road(&self, episode: u64) -> RoadCondition {
        RoadCondition::ALL[(episode % 2) as usize]
    }

    /// The scenario of episode `episode`.
    pub fn scenario(&self, episode: u64) -> Scenario {
        let draw = obstacle_draw(&self.base, self.seed, self.preset_index, (episode / 2) as usize);
        with_draw(&self.base, self.road(episode), draw)
    }

    /// The obstacles of episode `episode`, in the road frame.
    pub fn obstacles(&self, episode: u64) -> Vec<Obstacle> {
        self.scenario(episode).obstacles()
    }
}

/// The tick at which the episode of `state` began: the time restarts at 0 with every episode while the
/// ticks go on (0 for every state of a plain run).
pub fn episode_start(state: &PlantStateMsg, ts: f64) -> u64 {
    state
        .header
        .tick
        .saturating_sub((state.time / ts).round().max(0.0) as u64)
}

/// What the plant and the publisher of a soak are told (`--soak SEED:TICKS`, and for a restarted publisher
/// `--episode K@START`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoakStage {
    pub seed: u64,
    /// The soak ends with the state of this tick.
    pub ticks: u64,
    /// The episode under way and the tick it began at (0 and 0 at the start).
    pub episode: u64,
    pub start_tick: u64,
}

impl SoakStage {
    /// `SEED:TICKS`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (seed, ticks) = text
            .split_once(':')
            .ok_or_else(|| format!("`{text}`: expected SEED:TICKS"))?;
        Ok(Self {
            seed: seed.parse().map_err(|_| format!("`{seed}` is not a seed"))?,
            ticks: ticks
                .parse()
                .map_err(|_| format!("`{ticks}` is not a tick count"))?,
            episode: 0,
            start_tick: 0,
        })
    }

    /// `K@START`: the episode a restarted stage takes up.
    pub fn with_episode(mut self, text: &str) -> Result<Self, String> {
        let (episode, start) = text
            .split_once('@')
            .ok_or_else(|| format!("`{text}`: expected EPISODE@START_TICK"))?;
        self.episode = episode
            .parse()
            .map_err(|_| format!("`{episode}` is not an episode"))?;
        self.start_tick = start.parse().map_err(|_| format!("`{start}` is not a tick"))?;
        Ok(self)
    }
}

/// The newest episode the runner has seen begin (from the records), for a stage it restarts.
#[derive(Debug, Default)]
pub struct EpisodeTracker {
    episode: AtomicU64,
    start_tick: AtomicU64,
}

impl EpisodeTracker {
    /// `(episode, start tick)`.
    pub fn current(&self) -> (u64, u64) {
        // the start is stored first and read last: a reader never pairs an episode with an older start
        let episode = self.episode.load(Ordering::Acquire);
        (episode, self.start_tick.load(Ordering::Acquire))
    }

    pub(crate) fn begin(&self, episode: u64, start_tick: u64) {
        self.start_tick.store(start_tick, Ordering::Release);
        self.episode.store(episode, Ordering::Release);
    }
}

/// The soak part of a run's options: the runner passes it to the plant and the publisher.
#[derive(Debug, Clone)]
pub struct SoakRun {
    pub seed: u64,
    pub ticks: u64,
    pub tracker: Arc<EpisodeTracker>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg::Payload;

    #[test]
    fn episodes_follow_the_study_draws_and_the_seed() {
        let base = Scenario::preset(Preset::Tight10);
        let a = Episodes::new(&base, 7);
        let b = Episodes::new(&base, 7);
        // draw 0 on the wet road, then on the dry one, then draw 1
        assert_eq!(a.scenario(0).obstacles, a.scenario(1).obstacles);
        assert_ne!(a.scenario(0).friction, a.scenario(1).friction);
        assert_ne!(a.scenario(1).obstacles, a.scenario(2).obstacles);
        for k in 0..6 {
            assert_eq!(a.scenario(k), b.scenario(k));
        }
        let study = obstacle_draw(&base, 7, 2, 1);
        assert_eq!(a.scenario(3).obstacles[0].ds, study.ds);
        assert_ne!(Episodes::new(&base, 8).scenario(0), a.scenario(0));
    }

    #[test]
    fn a_state_tells_its_episode_start() {
        let mut state = PlantStateMsg::zeroed();
        state.header.tick = 250;
        state.time = 0.3;
        assert_eq!(episode_start(&state, 0.01), 220);
        state.time = 2.5;
        assert_eq!(episode_start(&state, 0.01), 0);
    }
}
