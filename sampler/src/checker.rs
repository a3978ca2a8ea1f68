//! The checker of DESIGN section 6: feasibility of each candidate, its cost J, and the running selection of
//! a tick accumulated over several batches.

use model::polytope::{BOX_ROWS, MAX_FRICTION_FACETS};
use model::road::MAX_ROAD_SEGMENTS;
use model::{
    Candidate, CandidateOrigin, ConfigError, CostWeights, Input, InputPolytope, MAX_HORIZON, Obstacle, Pose,
    Road, Scene, State, Trajectory, VehicleParams, idx,
};
use rayon::prelude::*;

use crate::config::CheckerConfig;

/// Bits of [`Choice::reasons`]: why a candidate was pruned. In the reference's verdict
/// ([`Checker::assess_full`]) a candidate carries every reason it fails; in the fast path's
/// ([`Checker::screen_one`]) only the reason of its first violation.
pub mod reasons {
    /// Some `u_k` lies outside the friction polygon U1(mu_t).
    pub const FRICTION: u32 = 1 << 0;
    /// Some `u_k` lies outside the actuator box U2.
    pub const ACTUATOR: u32 = 1 << 1;
    /// Some footprint pose leaves the drivable band.
    pub const OFF_ROAD: u32 = 1 << 2;
    /// Some footprint pose touches or overlaps an obstacle (clearance <= 0).
    pub const COLLISION: u32 = 1 << 3;
    /// Some `vx_k < 0`.
    pub const NEGATIVE_SPEED: u32 = 1 << 4;
    /// The candidate cannot be assessed: its length is 0 or above `MAX_HORIZON`, or it holds a value that
    /// is not finite. Such a candidate is never chosen over one that can be assessed.
    pub const MALFORMED: u32 = 1 << 5;

    /// Every reason bit with its name, in bit order.
    pub const NAMED: [(u32, &str); 6] = [
        (FRICTION, "friction"),
        (ACTUATOR, "actuator"),
        (OFF_ROAD, "off road"),
        (COLLISION, "collision"),
        (NEGATIVE_SPEED, "negative speed"),
        (MALFORMED, "malformed"),
    ];

    /// The names of the reason bits in `bits`, comma-separated, in bit order.
    pub fn names(bits: u32) -> String {
        NAMED
            .iter()
            .filter(|(bit, _)| bits & bit != 0)
            .map(|(_, name)| *name)
            .collect::<Vec<_>>()
            .join(", ")
    }
}

pub use model::CheckCounts;

/// Count one candidate that failed the reasons `failed` (bits of [`reasons`]; 0 when feasible).
fn count(counts: &mut CheckCounts, failed: u32) {
    counts.total = counts.total.saturating_add(1);
    if failed == 0 {
        counts.feasible = counts.feasible.saturating_add(1);
    }
    for (bit, slot) in [
        (reasons::FRICTION, &mut counts.friction),
        (reasons::ACTUATOR, &mut counts.actuator),
        (reasons::OFF_ROAD, &mut counts.off_road),
        (reasons::COLLISION, &mut counts.collision),
        (reasons::NEGATIVE_SPEED, &mut counts.negative_speed),
        (reasons::MALFORMED, &mut counts.malformed),
    ] {
        if failed & bit != 0 {
            *slot = slot.saturating_add(1);
        }
    }
}

/// The verdict on one candidate.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// [`Candidate::index`].
    pub index: u32,
    /// Why it was pruned, bits of [`reasons`]; 0 when feasible.
    pub reasons: u32,
    /// Cost J (`CostWeights::trajectory` with `s_ref = scene.s_ref`); infinite when malformed.
    pub cost: f64,
    /// Violation measure (see the crate documentation); 0 when feasible, infinite when malformed.
    pub violation: f64,
    /// Smallest clearance between the footprint and any obstacle over the horizon, m (the model's
    /// `obstacle_clearance`, to 1e-12 m); taken over the poses within reach of an obstacle (a per-tick
    /// s-window that contains every pose `Road::obstacle_in_reach` accepts), `INFINITY` when none is, or
    /// there is no obstacle. `-INFINITY` for a malformed candidate.
    ///
    /// In a verdict of pass 1 ([`Checker::screen_one`]) on an infeasible, well-formed candidate, `cost`,
    /// `violation` and `min_clearance` are NaN: pass 1 stops at the first violation and computes none of
    /// them (such a verdict is counted, never ranked).
    pub min_clearance: f64,
    /// 1 when the candidate is feasible but comes nearer an obstacle than the checker's preferred
    /// clearance ([`Checker::with_preferred_clearance`]): among the feasible candidates that are no fallback
    /// (and among the fallbacks) it ranks after every one that keeps it. 0 otherwise (also for every
    /// infeasible candidate).
    pub within_margin: u32,
    /// 1 when the candidate is feasible and a fallback ([`CandidateOrigin::SampledFallback`]): it ranks
    /// after every other feasible candidate. 0 otherwise (also for every infeasible candidate).
    pub fallback: u32,
}

impl Choice {
    const NONE: Choice = Choice {
        index: 0,
        reasons: 0,
        cost: f64::INFINITY,
        violation: f64::INFINITY,
        min_clearance: f64::INFINITY,
        within_margin: 0,
        fallback: 0,
    };

    /// The verdict on a candidate that cannot be assessed.
    const fn malformed(index: u32) -> Choice {
        Choice {
            index,
            reasons: reasons::MALFORMED,
            cost: f64::INFINITY,
            violation: f64::INFINITY,
            min_clearance: f64::NEG_INFINITY,
            within_margin: 0,
            fallback: 0,
        }
    }

    pub fn feasible(&self) -> bool {
        self.reasons == 0
    }

    /// Feasible candidates rank by (fallback, within the margin, cost, index): the cheapest of those that
    /// are no fallback and keep the preferred clearance, else the cheapest of the others that are no
    /// fallback, and so on; the index breaks ties so the result does not depend on the order of checking.
    fn cheaper_than(&self, other: &Choice) -> bool {
        self.fallback
            .cmp(&other.fallback)
            .then(self.within_margin.cmp(&other.within_margin))
            .then(self.cost.total_cmp(&other.cost))
            .then(self.index.cmp(&other.index))
            .is_lt()
    }

    /// Infeasible candidates rank by (violation, index).
    fn less_violating_than(&self, other: &Choice) -> bool {
        self.violation
            .total_cmp(&other.violation)
            .then(self.index.cmp(&other.index))
            .is_lt()
    }
}

/// [`Choice::fallback`] of a feasible `candidate`.
fn fallback(candidate: &Candidate) -> u32 {
    u32::from(candidate.origin == CandidateOrigin::SampledFallback as u32)
}

/// Whether the tick has a warm start, and of which kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelectionStatus {
    /// No candidate was checked.
    Empty,
    /// A feasible candidate was chosen: of those that are no fallback (else of the fallbacks), the cheapest
    /// of those that keep the preferred clearance, else the cheapest of all
    /// ([`Checker::with_preferred_clearance`], [`Choice::fallback`]).
    Feasible,
    /// No candidate was feasible; the least-violating one was chosen.
    LeastViolating,
}

/// The running result of a tick, accumulated over batches with [`Checker::screen`] (then
/// [`Checker::finish`]) or [`Checker::check_full`], or by [`Selection::merge`]. Plain `#[repr(C)]` data with
/// no padding, so it can be copied into a shared-memory message.
///
/// The result is the same for any split into batches and any checking order: counts are sums, and each of
/// the two kept candidates is the minimum of a total order with the index as the last key. Filled by the
/// fast path, the counts are first-failure counts and `least_violating` is set only by `finish`, only when
/// nothing is feasible; filled by the reference, the counts are by every reason and `least_violating` is
/// the least-violating infeasible candidate whether or not one is feasible.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    pub counts: CheckCounts,
    /// 1 when `best_feasible` holds a candidate, else 0.
    pub has_feasible: u32,
    /// 1 when `least_violating` holds a candidate, else 0.
    pub has_infeasible: u32,
    /// Best feasible candidate so far, by (fallback, within the preferred clearance, J, index).
    pub best_feasible: Choice,
    /// Least-violating infeasible candidate so far.
    pub least_violating: Choice,
}

impl Default for Selection {
    fn default() -> Self {
        Self::new()
    }
}

impl Selection {
    /// Nothing checked yet.
    pub const fn new() -> Self {
        Self {
            counts: CheckCounts {
                total: 0,
                feasible: 0,
                friction: 0,
                actuator: 0,
                off_road: 0,
                collision: 0,
                negative_speed: 0,
                malformed: 0,
            },
            has_feasible: 0,
            has_infeasible: 0,
            best_feasible: Choice::NONE,
            least_violating: Choice::NONE,
        }
    }

    /// Add the verdict on one candidate.
    pub fn add(&mut self, choice: &Choice) {
        count(&mut self.counts, choice.reasons);
        if choice.feasible() {
            if self.has_feasible == 0 || choice.cheaper_than(&self.best_feasible) {
                self.best_feasible = *choice;
                self.has_feasible = 1;
            }
        } else if self.has_infeasible == 0 || choice.less_violating_than(&self.least_violating) {
            self.least_violating = *choice;
            self.has_infeasible = 1;
        }
    }

    /// Add the pass-1 verdict on one candidate ([`Checker::screen`]): counted by its first failure, and
    /// ranked when feasible; an infeasible one is not ranked (its violation is computed only by
    /// [`Checker::finish`], when nothing is feasible).
    pub fn add_screened(&mut self, choice: &Choice) {
        count(&mut self.counts, choice.reasons);
        if choice.feasible() && (self.has_feasible == 0 || choice.cheaper_than(&self.best_feasible)) {
            self.best_feasible = *choice;
            self.has_feasible = 1;
        }
    }

    /// Fold another partial selection of the same tick into this one.
    pub fn merge(&mut self, other: &Selection) {
        self.counts.merge(&other.counts);
        if other.has_feasible != 0
            && (self.has_feasible == 0 || other.best_feasible.cheaper_than(&self.best_feasible))
        {
            self.best_feasible = other.best_feasible;
            self.has_feasible = 1;
        }
        if other.has_infeasible != 0
            && (self.has_infeasible == 0 || other.least_violating.less_violating_than(&self.least_violating))
        {
            self.least_violating = other.least_violating;
            self.has_infeasible = 1;
        }
    }

    pub fn status(&self) -> SelectionStatus {
        if self.has_feasible != 0 {
            SelectionStatus::Feasible
        } else if self.has_infeasible != 0 {
            SelectionStatus::LeastViolating
        } else {
            SelectionStatus::Empty
        }
    }

    /// The warm start: the best feasible candidate by (fallback, within the preferred clearance, J, index),
    /// else the least-violating one.
    pub fn chosen(&self) -> Option<&Choice> {
        match self.status() {
            SelectionStatus::Feasible => Some(&self.best_feasible),
            SelectionStatus::LeastViolating => Some(&self.least_violating),
            SelectionStatus::Empty => None,
        }
    }

    /// The chosen candidate if it is in `batch` (to copy it out before the batch is released).
    pub fn chosen_in<'a>(&self, batch: &'a [Candidate]) -> Option<&'a Candidate> {
        let index = self.chosen()?.index;
        batch.iter().find(|c| c.index == index)
    }
}

/// The least-violating candidate of a part of pass 2: (violation, index) as [`Choice`] ranks it.
#[derive(Clone, Copy)]
struct LeastViolating<'b> {
    violation: f64,
    index: u32,
    candidate: Option<&'b Candidate>,
}

impl<'b> LeastViolating<'b> {
    fn none() -> Self {
        Self {
            violation: f64::INFINITY,
            index: u32::MAX,
            candidate: None,
        }
    }

    fn of(candidate: &'b Candidate, violation: f64) -> Self {
        Self {
            violation,
            index: candidate.index,
            candidate: Some(candidate),
        }
    }

    /// The smaller of two by (violation, index), the order of `Choice::less_violating_than`; one that
    /// holds no candidate always loses.
    fn less(a: Self, b: Self) -> Self {
        match (a.candidate, b.candidate) {
            (None, _) => b,
            (_, None) => a,
            _ => {
                let b_first = b
                    .violation
                    .total_cmp(&a.violation)
                    .then(b.index.cmp(&a.index))
                    .is_lt();
                if b_first { b } else { a }
            }
        }
    }
}

/// The step at which pass 1 ([`Checker::screen`]) found each candidate of a tick first violated, in the order
/// the candidates were screened, for pass 2 ([`Checker::finish`]). Before that step nothing but input excess
/// within the tolerance can add to a candidate's violation measure, so pass 2 ranks most candidates out
/// from that step on alone, and skips the state, road, obstacle and speed tests before it (pass 1 passed the
/// very same tests there) for those it measures whole.
///
/// Indexed by position in the tick (batch after batch as screened), never by a candidate's `index` field,
/// which a batch in shared memory could carry twice or out of range; a position with no step recorded is
/// walked from step 0. It assumes pass 2 sees the batches pass 1 saw, unchanged and in the same order (as
/// the checker stage holds them), with the same scene, input set and checker; if something changed in
/// between, pass 2 is still safe but its measure may then differ from the full check's on the changed data.
/// [`FirstFailures::clear`] it at the start of each tick; its capacity is kept, so a buffer made for the
/// largest tick never allocates again.
#[derive(Debug, Clone, Default)]
pub struct FirstFailures {
    steps: Vec<u8>,
}

// every step of a trajectory fits the buffer's u8
const _: () = assert!(MAX_HORIZON <= u8::MAX as usize);

impl FirstFailures {
    /// A buffer for ticks of up to `candidates` candidates.
    pub fn with_capacity(candidates: usize) -> Self {
        Self {
            steps: Vec::with_capacity(candidates),
        }
    }

    /// Forget the tick's steps (start of a tick).
    pub fn clear(&mut self) {
        self.steps.clear();
    }

    /// Candidates recorded this tick.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The slots of the next `n` candidates screened, zeroed.
    fn append(&mut self, n: usize) -> &mut [u8] {
        let start = self.steps.len();
        self.steps.resize(start + n, 0);
        &mut self.steps[start..]
    }

    /// The steps of `n` candidates from position `start` on; shorter (down to empty) where none were
    /// recorded.
    fn span(&self, start: usize, n: usize) -> &[u8] {
        let start = start.min(self.steps.len());
        &self.steps[start..(start + n).min(self.steps.len())]
    }
}

/// Checks candidates against U(mu_t), the road and the obstacles, and ranks them by J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checker {
    config: CheckerConfig,
    vehicle: VehicleParams,
    weights: CostWeights,
    footprint: Footprint,
    /// A feasible candidate nearer an obstacle than this ranks after those that are not, m.
    preferred_clearance: f64,
}

/// The rectangle of the vehicle relative to its centre of mass, m.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Footprint {
    /// Largest distance from the centre of mass to a point of the footprint.
    radius: f64,
    /// Largest distance along the vehicle's x axis from the centre of mass to the front or rear face.
    overhang: f64,
    /// Offset of the footprint's centre ahead of the centre of mass.
    center_offset: f64,
    half_length: f64,
    half_width: f64,
}

/// Clearances the road-frame formula gives further than this from zero (clear or penetrating) are
/// accepted without the model's Cartesian test, m. Far above the formula's error (about 1e-12 m), so the
/// verdict is the model's, and the value agrees with it to that error.
const FRENET_CLEARANCE_MARGIN: f64 = 1e-6;
/// Road margins `Checker::road_margin` gives further than this from zero are accepted without the model's
/// `road_margin`, m. Far above their difference (about 1e-14 m), so the verdict is the model's.
const ROAD_MARGIN_TOLERANCE: f64 = 1e-9;
/// The Frenet formula's series for `sin` and `cos` are used up to this angle along the arc, rad.
const FRENET_MAX_ANGLE: f64 = 0.2;

/// What is fixed for one scene and input set, computed once per batch rather than per candidate.
struct Tick<'a> {
    scene: &'a Scene,
    input_set: &'a InputPolytope,
    /// Inputs with `(Fyf/a)^2 + (Fx/b)^2` below this are inside every friction facet, so the facets need
    /// not be evaluated: the inscribed polygon contains the ellipse shrunk by `cos(pi / n)`.
    inner_ellipse_level: f64,
    inv_semi_axis_fyf: f64,
    inv_semi_axis_fx: f64,
    /// Friction budget `mu m g`, N: the unit of input excess in the violation measure.
    force_unit: f64,
    /// Largest |curvature| of the road, 1/m.
    kappa_max: f64,
    /// Bound on how far a footprint corner's offset from the line can differ from its offset along the
    /// normal through the centre of mass, m (see `Checker::surely_on_road`).
    sagitta: f64,
    obstacles: [ObstacleZone; model::MAX_OBSTACLES],
}

/// An obstacle with what the checker precomputes for it.
#[derive(Debug, Clone, Copy, Default)]
struct ObstacleZone {
    obstacle: Obstacle,
    /// Beyond this |s - s_obs| (m) `Road::obstacle_in_reach` is certainly false.
    window: f64,
    /// The constant-curvature piece that holds the obstacle: `[s_lo, s_hi)` (m) and its curvature (1/m).
    s_lo: f64,
    s_hi: f64,
    kappa: f64,
}

impl Checker {
    pub fn new(
        config: &CheckerConfig,
        vehicle: VehicleParams,
        weights: CostWeights,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        vehicle.validate().map_err(|e| e.within("vehicle"))?;
        weights.validate().map_err(|e| e.within("cost"))?;
        let center_offset = vehicle.footprint_center_offset();
        let half_length = 0.5 * vehicle.length;
        let half_width = 0.5 * vehicle.width;
        let overhang = center_offset.abs() + half_length;
        Ok(Self {
            config: *config,
            vehicle,
            weights,
            footprint: Footprint {
                radius: overhang.hypot(half_width),
                overhang,
                center_offset,
                half_length,
                half_width,
            },
            preferred_clearance: 0.0,
        })
    }

    /// Prefer feasible candidates that keep `clearance` (m, >= 0; 0 by default: every feasible candidate
    /// alike) from every obstacle: the cheapest of them is chosen, and the cheapest of the others only when
    /// none does. The feasible set and the counts do not change. A scenario's checker prefers the QP's
    /// obstacle margin (`Scenario::build_checker`, docs/CHOICES.md): a warm start nearer than that leaves
    /// the QP no margin (its rows then keep the warm start's own clearance, so that `Delta = 0` needs no
    /// slack), and the plant's state one tick later can be up to 0.07 m nearer than the plan's. A proxy for
    /// the QP's margin: this is the footprint's exact clearance, while the QP's band on a curve adds the
    /// footprint's sagitta.
    pub fn with_preferred_clearance(mut self, clearance: f64) -> Result<Self, ConfigError> {
        model::error::check::non_negative("preferred_clearance", clearance)?;
        self.preferred_clearance = clearance;
        Ok(self)
    }

    /// The clearance (m) a feasible candidate must keep to rank first (see
    /// [`Checker::with_preferred_clearance`]).
    pub fn preferred_clearance(&self) -> f64 {
        self.preferred_clearance
    }

    /// [`Choice::within_margin`] of a feasible candidate whose smallest clearance is `min_clearance`.
    fn within_margin(&self, min_clearance: f64) -> u32 {
        u32::from(min_clearance < self.preferred_clearance)
    }

    pub fn config(&self) -> &CheckerConfig {
        &self.config
    }

    pub fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    pub fn weights(&self) -> &CostWeights {
        &self.weights
    }

    /// Pass 1 of the fast path on one batch, in parallel on the rayon pool: each candidate is stopped at its
    /// first violation, feasible ones are ranked by (fallback, within the preferred clearance, J, index) into
    /// `selection`, and every candidate is counted by its first failure (see the crate documentation), and
    /// the step of its first violation is appended to `first_failures`. Call it on every batch of the tick
    /// as the batch arrives, then [`Checker::finish`] once. The feasible set, the best feasible candidate
    /// and its [`Choice`] are bit for bit those of [`Checker::check_full`].
    pub fn screen(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
        first_failures: &mut FirstFailures,
    ) {
        let tick = self.tick(scene, input_set);
        let part = batch
            .par_iter()
            .zip(first_failures.append(batch.len()).par_iter_mut())
            .with_min_len(16)
            .fold(Selection::new, |mut acc, (candidate, step)| {
                let choice;
                (choice, *step) = self.screen_in(&tick, candidate);
                acc.add_screened(&choice);
                acc
            })
            .reduce(Selection::new, |mut a, b| {
                a.merge(&b);
                a
            });
        selection.merge(&part);
    }

    /// As [`Checker::screen`], on the calling thread.
    pub fn screen_serial(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
        first_failures: &mut FirstFailures,
    ) {
        let tick = self.tick(scene, input_set);
        for (candidate, step) in batch.iter().zip(first_failures.append(batch.len())) {
            let choice;
            (choice, *step) = self.screen_in(&tick, candidate);
            selection.add_screened(&choice);
        }
    }

    /// The end of a tick screened with [`Checker::screen`]: when no candidate was feasible, pass 2 ranks
    /// every candidate in `batches` (all the tick's batches, still in place, in the order screened) by its
    /// violation measure, in parallel, and sets the least-violating one in `selection` with its full
    /// [`Choice`] ([`Checker::assess_full`]), exactly as [`Checker::check_full`] would have chosen it. When a candidate
    /// was feasible nothing is computed and `batches` is only searched for the chosen one, so a caller that
    /// copied it out already may pass no batches at all.
    ///
    /// Returns the chosen candidate when it is in `batches`; `None` when it is not, or when no candidate was
    /// screened. The counts are left as pass 1 made them. `first_failures` is what [`Checker::screen`]
    /// recorded over the same batches in the same order (see [`FirstFailures`]).
    pub fn finish<'b, I>(
        &self,
        batches: I,
        first_failures: &FirstFailures,
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) -> Option<&'b Candidate>
    where
        I: IntoIterator<Item = &'b [Candidate]>,
        I::IntoIter: Clone,
    {
        self.finish_with(
            batches,
            first_failures,
            scene,
            input_set,
            selection,
            |tick, batch, steps, start| {
                batch
                    .par_iter()
                    .enumerate()
                    .with_min_len(16)
                    .fold(
                        || start,
                        |best, (i, c)| self.least_violating(tick, best, c, steps.get(i).copied()),
                    )
                    .reduce(LeastViolating::none, LeastViolating::less)
            },
        )
    }

    /// As [`Checker::finish`], on the calling thread.
    pub fn finish_serial<'b, I>(
        &self,
        batches: I,
        first_failures: &FirstFailures,
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) -> Option<&'b Candidate>
    where
        I: IntoIterator<Item = &'b [Candidate]>,
        I::IntoIter: Clone,
    {
        self.finish_with(
            batches,
            first_failures,
            scene,
            input_set,
            selection,
            |tick, batch, steps, start| {
                batch.iter().enumerate().fold(start, |best, (i, c)| {
                    self.least_violating(tick, best, c, steps.get(i).copied())
                })
            },
        )
    }

    /// The less violating of `best` and `candidate`, computing the candidate's measure only as far as it
    /// can still win; `first_failure` is the step pass 1 recorded for it, if any.
    #[inline]
    fn least_violating<'b>(
        &self,
        tick: &Tick<'_>,
        best: LeastViolating<'b>,
        candidate: &'b Candidate,
        first_failure: Option<u8>,
    ) -> LeastViolating<'b> {
        let bound = best.candidate.map(|_| (best.violation, best.index));
        let first_failure = first_failure.map_or(0, usize::from);
        match self.violation_in(tick, candidate, bound, first_failure) {
            Some(v) => LeastViolating::less(best, LeastViolating::of(candidate, v)),
            None => best,
        }
    }

    fn finish_with<'b, I, F>(
        &self,
        batches: I,
        first_failures: &FirstFailures,
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
        least_in: F,
    ) -> Option<&'b Candidate>
    where
        I: IntoIterator<Item = &'b [Candidate]>,
        I::IntoIter: Clone,
        F: Fn(&Tick<'_>, &'b [Candidate], &[u8], LeastViolating<'b>) -> LeastViolating<'b>,
    {
        if selection.has_feasible != 0 {
            let index = selection.best_feasible.index;
            return batches
                .into_iter()
                .find_map(|batch| batch.iter().find(|c| c.index == index));
        }
        if selection.counts.total == 0 {
            return None;
        }
        let tick = self.tick(scene, input_set);
        let batches = batches.into_iter();
        // The bound prunes best when it is good from the start: the optimizer's previous plan is usually
        // the least violating candidate, or close to it, so its measure is taken first.
        let seed = batches
            .clone()
            .find_map(|batch| {
                batch
                    .iter()
                    .find(|c| c.origin == CandidateOrigin::PreviousPlan as u32)
            })
            .map_or(LeastViolating::none(), |c| {
                LeastViolating::of(c, self.violation_in(&tick, c, None, 0).unwrap_or(f64::INFINITY))
            });
        // Each batch starts from the best of the ones before, so that the bound prunes from the start.
        let mut position = 0;
        let least = batches.fold(seed, |best, batch| {
            let steps = first_failures.span(position, batch.len());
            position += batch.len();
            least_in(&tick, batch, steps, best)
        });
        let candidate = least.candidate?;
        // The full verdict of the one candidate kept: its cost, reasons and clearance as the reference
        // gives them (pass 2 computes only the measure, which is bit for bit the reference's).
        selection.least_violating = self.assess_in(&tick, candidate);
        selection.has_infeasible = 1;
        Some(candidate)
    }

    /// The pass-1 verdict on one candidate: as [`Checker::assess_full`] when it is feasible; otherwise the
    /// single reason bit of its first failure, with `cost`, `violation` and `min_clearance` NaN (not
    /// computed).
    pub fn screen_one(&self, candidate: &Candidate, scene: &Scene, input_set: &InputPolytope) -> Choice {
        self.screen_in(&self.tick(scene, input_set), candidate).0
    }

    /// Pass 2's violation measure of one candidate: [`Choice::violation`] of [`Checker::assess_full`], bit
    /// for bit, without its cost or reasons.
    pub fn violation_of(&self, candidate: &Candidate, scene: &Scene, input_set: &InputPolytope) -> f64 {
        self.violation_in(&self.tick(scene, input_set), candidate, None, 0)
            .unwrap_or(f64::INFINITY)
    }

    /// The reference check (one full pass per candidate, every reason, the violation measure of every
    /// candidate) of `batch`, in parallel on the rayon pool, folded into `selection`. The fast path
    /// ([`Checker::screen`] + [`Checker::finish`]) must choose what this chooses.
    pub fn check_full(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) {
        let tick = self.tick(scene, input_set);
        let part = batch
            .par_iter()
            .with_min_len(16)
            .fold(Selection::new, |mut acc, candidate| {
                acc.add(&self.assess_in(&tick, candidate));
                acc
            })
            .reduce(Selection::new, |mut a, b| {
                a.merge(&b);
                a
            });
        selection.merge(&part);
    }

    /// As [`Checker::check_full`], on the calling thread.
    pub fn check_full_serial(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) {
        let tick = self.tick(scene, input_set);
        for candidate in batch {
            selection.add(&self.assess_in(&tick, candidate));
        }
    }

    /// The reference verdict on one candidate: every reason it fails, its cost, its violation measure.
    pub fn assess_full(&self, candidate: &Candidate, scene: &Scene, input_set: &InputPolytope) -> Choice {
        self.assess_in(&self.tick(scene, input_set), candidate)
    }

    /// [`Checker::check_full`] under its former name, kept so that the runtime builds unchanged until it
    /// moves to [`Checker::screen`] + [`Checker::finish`].
    pub fn check(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) {
        self.check_full(batch, scene, input_set, selection);
    }

    /// [`Checker::check_full_serial`] under its former name (see [`Checker::check`]).
    pub fn check_serial(
        &self,
        batch: &[Candidate],
        scene: &Scene,
        input_set: &InputPolytope,
        selection: &mut Selection,
    ) {
        self.check_full_serial(batch, scene, input_set, selection);
    }

    /// [`Checker::assess_full`] under its former name (see [`Checker::check`]).
    pub fn assess(&self, candidate: &Candidate, scene: &Scene, input_set: &InputPolytope) -> Choice {
        self.assess_full(candidate, scene, input_set)
    }

    fn tick<'a>(&self, scene: &'a Scene, input_set: &'a InputPolytope) -> Tick<'a> {
        let n = input_set.friction_rows.max(1) as f64;
        // Shrink a little more than cos(pi/n) so rounding in the facet offsets cannot matter.
        let inner = (std::f64::consts::PI / n).cos() * (1.0 - 1e-9);
        let road = &scene.road;
        let pieces = &road.segments[..(road.segment_count as usize).clamp(1, MAX_ROAD_SEGMENTS)];
        let kappa_max = pieces.iter().map(|seg| seg.curvature.abs()).fold(0.0, f64::max);
        let mut obstacles = [ObstacleZone::default(); model::MAX_OBSTACLES];
        for (zone, obstacle) in obstacles.iter_mut().zip(scene.obstacles()) {
            // The piece `Road::segment_at` picks for the obstacle, and the s-range it picks it for.
            let i = pieces
                .iter()
                .rposition(|seg| seg.s_start <= obstacle.s)
                .unwrap_or(0);
            *zone = ObstacleZone {
                obstacle: *obstacle,
                window: self.reach_window(road, obstacle, kappa_max),
                s_lo: if i == 0 {
                    f64::NEG_INFINITY
                } else {
                    pieces[i].s_start
                },
                s_hi: pieces.get(i + 1).map_or(f64::INFINITY, |seg| seg.s_start),
                kappa: pieces[i].curvature,
            };
        }
        Tick {
            scene,
            input_set,
            inner_ellipse_level: inner * inner,
            inv_semi_axis_fyf: 1.0 / input_set.semi_axis_fyf,
            inv_semi_axis_fx: 1.0 / input_set.semi_axis_fx,
            force_unit: input_set.semi_axis_fx,
            kappa_max,
            sagitta: kappa_max * self.footprint.radius * self.footprint.radius,
            obstacles,
        }
    }

    /// `Road::obstacle_in_reach` is `|s - s_obs| (2/pi) shrink <= reach` with a shrink that only gets larger
    /// when the curvature is smaller; with the road's largest curvature this gives an s-window outside of
    /// which it is false for every s, so it need not be called there.
    fn reach_window(&self, road: &Road, obstacle: &Obstacle, kappa_max: f64) -> f64 {
        let v = &self.vehicle;
        let reach = 0.5 * v.length.hypot(v.width) + v.footprint_center_offset().abs() + obstacle.radius;
        let band = road.d_min.abs().max(road.d_max.abs()).max(obstacle.d.abs()) + reach;
        let shrink = (1.0 - kappa_max * band).max(0.05);
        // 1% wider than the bound, so rounding at the edge of the window cannot skip a pose in reach.
        1.01 * reach / (std::f64::consts::FRAC_2_PI * shrink)
    }

    fn assess_in(&self, tick: &Tick<'_>, candidate: &Candidate) -> Choice {
        let traj = &candidate.trajectory;
        let n = traj.len as usize;
        let malformed = Choice::malformed(candidate.index);
        if n == 0 || n > MAX_HORIZON {
            return malformed;
        }
        let scene = tick.scene;
        let road = &scene.road;
        let obstacles = &tick.obstacles[..scene.obstacles().len()];
        let tolerance = self.config.input_tolerance;
        let w = &self.config.violation_weights;
        let (mut input_excess, mut road_excess, mut penetration, mut reverse) = (0.0, 0.0, 0.0, 0.0);
        let mut failed = 0u32;
        let mut cost = 0.0;
        let mut min_clearance = f64::INFINITY;
        for k in 0..=n {
            let xs = &traj.states[k];
            if !xs.iter().all(|v| v.is_finite()) {
                return malformed;
            }
            let x = State::from(*xs);
            if x[idx::VX] < 0.0 {
                failed |= reasons::NEGATIVE_SPEED;
                reverse -= x[idx::VX];
            }
            let pose = Pose {
                s: x[idx::S],
                d: x[idx::D],
                dpsi: x[idx::DPSI],
            };
            if !self.surely_on_road(tick, road, &pose) {
                let margin = self.exact_road_margin(road, &pose);
                if margin < 0.0 {
                    failed |= reasons::OFF_ROAD;
                    road_excess -= margin;
                }
            }
            for zone in obstacles {
                if (pose.s - zone.obstacle.s).abs() > zone.window {
                    continue;
                }
                let clearance = self.exact_clearance(road, zone, &pose);
                min_clearance = min_clearance.min(clearance);
                if clearance <= 0.0 {
                    failed |= reasons::COLLISION;
                    penetration -= clearance;
                }
            }
            if k < n {
                let us = &traj.inputs[k];
                if !us.iter().all(|v| v.is_finite()) {
                    return malformed;
                }
                let u = Input::from(*us);
                let [friction, actuator] = self.input_excess(tick, &u);
                if friction > tolerance {
                    failed |= reasons::FRICTION;
                }
                if actuator > tolerance {
                    failed |= reasons::ACTUATOR;
                }
                input_excess += friction.max(0.0) + actuator.max(0.0);
                cost += self.weights.stage(&x, &u, scene.s_ref);
            } else {
                cost += self.weights.terminal(&x, scene.s_ref);
            }
        }
        let violation = if failed == 0 {
            0.0
        } else {
            w.input * input_excess / tick.force_unit
                + w.road * road_excess
                + w.collision * penetration
                + w.speed * reverse
        };
        Choice {
            index: candidate.index,
            reasons: failed,
            cost,
            violation,
            min_clearance,
            within_margin: if failed == 0 {
                self.within_margin(min_clearance)
            } else {
                0
            },
            fallback: if failed == 0 { fallback(candidate) } else { 0 },
        }
    }

    /// Pass 1 on one candidate: its first failure and the step of it (0 for a feasible or malformed one),
    /// or its cost and clearance when it has none.
    fn screen_in(&self, tick: &Tick<'_>, candidate: &Candidate) -> (Choice, u8) {
        let traj = &candidate.trajectory;
        let n = traj.len as usize;
        if n == 0 || n > MAX_HORIZON {
            return (Choice::malformed(candidate.index), 0);
        }
        let (failure, step) = self.first_failure(tick, traj, n);
        let choice = match failure {
            0 => {
                let (cost, min_clearance) = self.cost_and_clearance(tick, traj, n);
                Choice {
                    index: candidate.index,
                    reasons: 0,
                    cost,
                    violation: 0.0,
                    min_clearance,
                    within_margin: self.within_margin(min_clearance),
                    fallback: fallback(candidate),
                }
            }
            reasons::MALFORMED => Choice::malformed(candidate.index),
            failed => Choice {
                index: candidate.index,
                reasons: failed,
                cost: f64::NAN,
                violation: f64::NAN,
                min_clearance: f64::NAN,
                within_margin: 0,
                fallback: 0,
            },
        };
        let step = if choice.reasons & reasons::MALFORMED == 0 {
            step
        } else {
            0
        };
        // `step <= n <= MAX_HORIZON`, which fits (the assertion beside `FirstFailures`)
        (choice, step as u8)
    }

    /// The first violation of a trajectory of `n` steps (1..=MAX_HORIZON), as one bit of [`reasons`], and the
    /// step at which it occurs; `(0, 0)` when there is none.
    /// Step by step from k = 0, and within step k: a non-finite state, `vx_k < 0`, a non-finite input,
    /// `u_k` outside the actuator box, outside the friction polygon, the footprint off the road, touching
    /// an obstacle. Each test is the one `assess_in` makes (with a cheaper bound in front where one
    /// decides), so a candidate passes all of them exactly when the reference finds it feasible.
    #[inline]
    fn first_failure(&self, tick: &Tick<'_>, traj: &Trajectory, n: usize) -> (u32, usize) {
        let road = &tick.scene.road;
        let obstacles = &tick.obstacles[..tick.scene.obstacles().len()];
        for k in 0..=n {
            let xs = &traj.states[k];
            if !all_finite(xs) {
                return (reasons::MALFORMED, k);
            }
            if xs[idx::VX] < 0.0 {
                return (reasons::NEGATIVE_SPEED, k);
            }
            if k < n {
                let us = &traj.inputs[k];
                if !all_finite(us) {
                    return (reasons::MALFORMED, k);
                }
                let verdict = self.input_verdict(tick, us[idx::FYF], us[idx::FX]);
                if verdict != 0 {
                    return (verdict, k);
                }
            }
            let pose = Pose {
                s: xs[idx::S],
                d: xs[idx::D],
                dpsi: xs[idx::DPSI],
            };
            let reach = self.lateral_reach(tick, &pose);
            if !inside_band(reach, road, &pose) && self.exact_road_margin(road, &pose) < 0.0 {
                return (reasons::OFF_ROAD, k);
            }
            for zone in obstacles {
                if (pose.s - zone.obstacle.s).abs() > zone.window || surely_clear(reach, zone, &pose) {
                    continue;
                }
                if self.exact_clearance(road, zone, &pose) <= 0.0 {
                    return (reasons::COLLISION, k);
                }
            }
        }
        (0, 0)
    }

    /// J and the smallest clearance of a trajectory found feasible, by the very operations of `assess_in`
    /// in the same order, so both are its values bit for bit.
    #[inline]
    fn cost_and_clearance(&self, tick: &Tick<'_>, traj: &Trajectory, n: usize) -> (f64, f64) {
        let scene = tick.scene;
        let road = &scene.road;
        let obstacles = &tick.obstacles[..scene.obstacles().len()];
        let mut cost = 0.0;
        let mut min_clearance = f64::INFINITY;
        for k in 0..=n {
            let x = State::from(traj.states[k]);
            for zone in obstacles {
                if (x[idx::S] - zone.obstacle.s).abs() > zone.window {
                    continue;
                }
                let pose = Pose {
                    s: x[idx::S],
                    d: x[idx::D],
                    dpsi: x[idx::DPSI],
                };
                min_clearance = min_clearance.min(self.exact_clearance(road, zone, &pose));
            }
            if k < n {
                cost += self.weights.stage(&x, &Input::from(traj.inputs[k]), scene.s_ref);
            } else {
                cost += self.weights.terminal(&x, scene.s_ref);
            }
        }
        (cost, min_clearance)
    }

    /// Pass 2 on one candidate: the violation measure of `assess_in`, bit for bit (the same terms added in
    /// the same order; the terms a bound shows to be zero are not evaluated), without J or the reasons.
    ///
    /// With a `bound` (the violation and index of the least-violating candidate found so far), the
    /// measure stops as soon as it is certain to rank after it, and is then `None`: every term is >= 0, the
    /// four sums only grow, and rounding is monotonic, so the measure computed from the sums so far never
    /// exceeds the final one.
    ///
    /// `first_failure` is the step at which pass 1 found the candidate's first violation (0 when unknown).
    /// Before it the footprint is on the road and clear of every obstacle and the speed is not negative,
    /// so only the input terms are evaluated there. With a bound, the steps from `first_failure` on are
    /// measured first, alone: a sum over some of a sum's terms, in the same order, never exceeds the whole
    /// (rounding is monotonic and each term is >= 0), so when that partial measure already ranks after the
    /// bound the candidate is out without its first steps. That decides for most candidates of a tick; the
    /// others, which may become the least violating one, are then measured whole.
    fn violation_in(
        &self,
        tick: &Tick<'_>,
        candidate: &Candidate,
        bound: Option<(f64, u32)>,
        first_failure: usize,
    ) -> Option<f64> {
        let n = candidate.trajectory.len as usize;
        if n == 0 || n > MAX_HORIZON {
            return Some(f64::INFINITY);
        }
        let from = first_failure.min(n);
        if from > 0 && bound.is_some() && self.measure_walk(tick, candidate, n, from, from, bound).is_none() {
            return None;
        }
        self.measure_walk(tick, candidate, n, 0, from, bound)
    }

    /// The violation measure over steps `start..=n` of a candidate of `n` steps (1..=MAX_HORIZON), with only
    /// the input terms evaluated at steps before `inputs_only_until` (see [`Checker::violation_in`]); `None`
    /// once it is certain to rank after `bound`.
    #[inline]
    fn measure_walk(
        &self,
        tick: &Tick<'_>,
        candidate: &Candidate,
        n: usize,
        start: usize,
        inputs_only_until: usize,
        bound: Option<(f64, u32)>,
    ) -> Option<f64> {
        let traj = &candidate.trajectory;
        let w = &self.config.violation_weights;
        let measure = |input_excess: f64, road_excess: f64, penetration: f64, reverse: f64| {
            w.input * input_excess / tick.force_unit
                + w.road * road_excess
                + w.collision * penetration
                + w.speed * reverse
        };
        let road = &tick.scene.road;
        let obstacles = &tick.obstacles[..tick.scene.obstacles().len()];
        let tolerance = self.config.input_tolerance;
        let (mut input_excess, mut road_excess, mut penetration, mut reverse) = (0.0, 0.0, 0.0, 0.0);
        let mut failed = false;
        for k in start..=n {
            if k >= inputs_only_until {
                let xs = &traj.states[k];
                if !xs.iter().all(|v| v.is_finite()) {
                    return Some(f64::INFINITY);
                }
                if xs[idx::VX] < 0.0 {
                    failed = true;
                    reverse -= xs[idx::VX];
                }
                let pose = Pose {
                    s: xs[idx::S],
                    d: xs[idx::D],
                    dpsi: xs[idx::DPSI],
                };
                let reach = self.lateral_reach(tick, &pose);
                if !inside_band(reach, road, &pose) {
                    let margin = self.exact_road_margin(road, &pose);
                    if margin < 0.0 {
                        failed = true;
                        road_excess -= margin;
                    }
                }
                for zone in obstacles {
                    if (pose.s - zone.obstacle.s).abs() > zone.window || surely_clear(reach, zone, &pose) {
                        continue;
                    }
                    let clearance = self.exact_clearance(road, zone, &pose);
                    if clearance <= 0.0 {
                        failed = true;
                        penetration -= clearance;
                    }
                }
            }
            if k < n {
                let us = &traj.inputs[k];
                if !us.iter().all(|v| v.is_finite()) {
                    return Some(f64::INFINITY);
                }
                let [friction, actuator] = self.input_excess(tick, &Input::from(*us));
                failed |= friction > tolerance || actuator > tolerance;
                input_excess += friction.max(0.0) + actuator.max(0.0);
            }
            if let Some((least, index)) = bound
                && failed
                && measure(input_excess, road_excess, penetration, reverse)
                    .total_cmp(&least)
                    .then(candidate.index.cmp(&index))
                    .is_gt()
            {
                return None;
            }
        }
        if !failed {
            return Some(0.0);
        }
        Some(measure(input_excess, road_excess, penetration, reverse))
    }

    /// The reason `u = (fyf, fx)` (finite) is outside `U(mu)` beyond the tolerance, or 0: the verdict of
    /// `input_excess`, with the rows that can reject it soonest first. The four box rows cost least; the
    /// friction facets only matter outside the inner ellipse, and there, with `n` divisible by 4 (vertices
    /// on both axes), the facet that `u` is farthest past is one of the `n/4` of `u`'s quadrant of the
    /// `(Fyf, Fx)` plane, so those are tried before all of them.
    #[inline]
    fn input_verdict(&self, tick: &Tick<'_>, fyf: f64, fx: f64) -> u32 {
        let set = tick.input_set;
        let tolerance = self.config.input_tolerance;
        let n = (set.friction_rows as usize).min(MAX_FRICTION_FACETS);
        let actuator = largest_row_excess(
            &set.normals[n..n + BOX_ROWS],
            &set.offsets[n..n + BOX_ROWS],
            fyf,
            fx,
        );
        if actuator > tolerance {
            return reasons::ACTUATOR;
        }
        let (a, b) = (fyf * tick.inv_semi_axis_fyf, fx * tick.inv_semi_axis_fx);
        if a * a + b * b <= tick.inner_ellipse_level {
            return 0;
        }
        if n.is_multiple_of(4) {
            // Facets 0..n/4 face Fyf > 0, Fx > 0, the next quarter Fyf < 0, Fx > 0, and so on.
            let quadrant = match (fyf >= 0.0, fx >= 0.0) {
                (true, true) => 0,
                (false, true) => 1,
                (false, false) => 2,
                (true, false) => 3,
            };
            let rows = quadrant * n / 4..(quadrant + 1) * n / 4;
            if largest_row_excess(&set.normals[rows.clone()], &set.offsets[rows], fyf, fx) > tolerance {
                return reasons::FRICTION;
            }
        }
        if largest_row_excess(&set.normals[..n], &set.offsets[..n], fyf, fx) > tolerance {
            return reasons::FRICTION;
        }
        0
    }

    /// `Road::road_margin` at `pose`, m: the checker's formula where it is clearly away from zero, the
    /// model's function near it (so the sign is always the model's).
    #[inline]
    fn exact_road_margin(&self, road: &Road, pose: &Pose) -> f64 {
        match self.road_margin(road, pose) {
            m if m.abs() > ROAD_MARGIN_TOLERANCE => m,
            _ => road.road_margin(&self.vehicle, pose),
        }
    }

    /// `Road::obstacle_clearance` at `pose`, m: the road-frame formula where it is clearly away from zero
    /// and applies, the model's Cartesian function otherwise.
    #[inline]
    fn exact_clearance(&self, road: &Road, zone: &ObstacleZone, pose: &Pose) -> f64 {
        match self.frenet_clearance(zone, pose) {
            Some(c) if c.abs() > FRENET_CLEARANCE_MARGIN => c,
            _ => road.obstacle_clearance(&self.vehicle, pose, &zone.obstacle),
        }
    }

    /// How far from `d` (m) the road-frame offset of any point of the footprint at `pose` can be, or `None`
    /// when the bound does not apply (see `Checker::surely_on_road`): the spread of the corners along the
    /// normal through the centre of mass, plus the sagitta, plus 1e-9 m for rounding.
    #[inline]
    fn lateral_reach(&self, tick: &Tick<'_>, pose: &Pose) -> Option<f64> {
        let fp = &self.footprint;
        let spread = (fp.overhang * pose.dpsi.abs() + fp.half_width).min(fp.radius);
        if tick.kappa_max * (pose.d.abs() + spread) > 0.5 {
            return None;
        }
        Some(spread + tick.sagitta + 1e-9)
    }

    /// Whether `Road::road_margin` is certainly >= 0, without evaluating it: [`inside_band`] with the
    /// footprint's [`Checker::lateral_reach`]. A corner at `(lx, ly)` in the vehicle frame sits at
    /// `pn = d + lx sin dpsi + ly cos dpsi` along the normal through the centre of mass, so
    /// `|pn - d| <= overhang |dpsi| + width/2` (and at most the footprint radius). Its offset from the line
    /// differs from `pn` by less than the sagitta `|kappa| pt^2 / (2 (1 - |kappa| |pn|))` with `|pt|` <=
    /// radius, which is at most `kappa_max radius^2` while `kappa_max |pn| <= 1/2`. Inside both edges by
    /// more than that, no corner can be off the road.
    #[inline]
    fn surely_on_road(&self, tick: &Tick<'_>, road: &Road, pose: &Pose) -> bool {
        inside_band(self.lateral_reach(tick, pose), road, pose)
    }

    /// `Road::road_margin`, m: the same formula (`Road::footprint_corner_offsets`), with the heading's sine
    /// and cosine from the series of [`sin_cos`] instead of the library call; equal to it to about 1e-14 m.
    #[inline]
    fn road_margin(&self, road: &Road, pose: &Pose) -> f64 {
        let fp = &self.footprint;
        let kappa = road.curvature_at(pose.s);
        let (sin, cos) = sin_cos(pose.dpsi);
        let front = fp.center_offset + fp.half_length;
        let rear = fp.center_offset - fp.half_length;
        let corner = |lx: f64, ly: f64| {
            let pt = lx * cos - ly * sin;
            let pn = pose.d + lx * sin + ly * cos;
            let root = ((kappa * pt).powi(2) + (1.0 - kappa * pn).powi(2)).sqrt();
            (2.0 * pn - kappa * (pt * pt + pn * pn)) / (1.0 + root)
        };
        let mut margin = f64::INFINITY;
        for (lx, ly) in [
            (front, fp.half_width),
            (front, -fp.half_width),
            (rear, fp.half_width),
            (rear, -fp.half_width),
        ] {
            let d = corner(lx, ly);
            margin = margin.min(d - road.d_min).min(road.d_max - d);
        }
        margin
    }

    /// The footprint's clearance from the obstacle computed in the road frame, or `None` when the pose is
    /// not on the obstacle's constant-curvature piece (or too far along it for the series). On one arc of
    /// curvature `kappa`, with `theta = kappa (s_obs - s)`, the obstacle's centre seen from the centre of
    /// mass in the line's tangent/normal frame is `((1 - kappa d_obs) ds sin(theta)/theta,
    /// d_obs cos(theta) + ds (1 - cos(theta))/theta - d)` exactly; rotating by `dpsi` gives the vehicle frame
    /// and the rest is `Road::obstacle_clearance`'s box distance. The series truncation is below 1e-12 m.
    #[inline]
    fn frenet_clearance(&self, zone: &ObstacleZone, pose: &Pose) -> Option<f64> {
        if !(pose.s >= zone.s_lo && pose.s < zone.s_hi) {
            return None;
        }
        let obstacle = &zone.obstacle;
        let kappa = zone.kappa;
        let ds = obstacle.s - pose.s;
        let theta = kappa * ds;
        if theta.abs() > FRENET_MAX_ANGLE {
            return None;
        }
        // The series' coefficients as products with reciprocals (a division costs ten multiplications here).
        let t2 = theta * theta;
        let sinc = 1.0 - t2 * (1.0 / 6.0) * (1.0 - t2 * (1.0 / 20.0) * (1.0 - t2 * (1.0 / 42.0)));
        let versinc =
            0.5 * theta * (1.0 - t2 * (1.0 / 12.0) * (1.0 - t2 * (1.0 / 30.0) * (1.0 - t2 * (1.0 / 56.0))));
        let cos_theta = 1.0 - theta * versinc;
        let rx = (1.0 - kappa * obstacle.d) * ds * sinc;
        let ry = obstacle.d * cos_theta + ds * versinc - pose.d;
        let (sin, cos) = sin_cos(pose.dpsi);
        let fp = &self.footprint;
        let lx = cos * rx + sin * ry - fp.center_offset;
        let ly = -sin * rx + cos * ry;
        let (qx, qy) = (lx.abs() - fp.half_length, ly.abs() - fp.half_width);
        let (ox, oy) = (qx.max(0.0), qy.max(0.0));
        // sqrt rather than hypot: the terms are a few metres, far from overflow, and sqrt is much cheaper.
        let outside = (ox * ox + oy * oy).sqrt();
        let inside = qx.max(qy).min(0.0);
        Some(outside + inside - obstacle.radius)
    }

    /// `[friction, actuator]`: the largest signed distance past a facet of U1(mu) and past the actuator box,
    /// N, equal to `InputPolytope::violation` (a maximum does not depend on the order it is taken in, so
    /// splitting it over independent accumulators changes nothing but the speed). The friction facets are
    /// skipped inside the inner ellipse, where they cannot be active (-inf then stands for "inside").
    #[inline]
    fn input_excess(&self, tick: &Tick<'_>, u: &Input) -> [f64; 2] {
        let set = tick.input_set;
        let (fyf, fx) = (u[idx::FYF], u[idx::FX]);
        let (a, b) = (fyf * tick.inv_semi_axis_fyf, fx * tick.inv_semi_axis_fx);
        let n = (set.friction_rows as usize).min(MAX_FRICTION_FACETS);
        let friction = if a * a + b * b <= tick.inner_ellipse_level {
            f64::NEG_INFINITY
        } else {
            largest_row_excess(&set.normals[..n], &set.offsets[..n], fyf, fx)
        };
        let actuator = largest_row_excess(
            &set.normals[n..n + BOX_ROWS],
            &set.offsets[n..n + BOX_ROWS],
            fyf,
            fx,
        );
        [friction, actuator]
    }
}

/// `(sin a, cos a)`, a in rad: the controller model's [`model::math::sin_cos`] (within an ulp or two of the
/// library on every input, no division and no call). It replaced a Taylor series whose eleven divisions by
/// constants were a fifth of the checker's time; where a value is within `FRENET_CLEARANCE_MARGIN` or
/// `ROAD_MARGIN_TOLERANCE` of zero the model's own function decides, so the verdicts do not depend on it.
#[inline(always)]
fn sin_cos(a: f64) -> (f64, f64) {
    model::math::sin_cos(a)
}

/// Whether the footprint at `pose`, every point of it within `reach` (m, [`Checker::lateral_reach`]) of
/// `d` in road-frame offset, is certainly inside the drivable band.
#[inline]
fn inside_band(reach: Option<f64>, road: &Road, pose: &Pose) -> bool {
    reach.is_some_and(|half| pose.d - half > road.d_min && pose.d + half < road.d_max)
}

/// Whether the footprint at `pose` is certainly clear of the obstacle (the model's clearance above
/// `FRENET_CLEARANCE_MARGIN`), from the lateral offsets alone. On the obstacle's constant-curvature piece,
/// the offset from its arc (or line) `g(p)` is 1-Lipschitz in the plane (`1/kappa - |p - c|` about the arc's
/// centre `c`); every footprint point has `|g - d| <= reach` ([`Checker::lateral_reach`]), every point of the
/// obstacle `|g - d_obs| <= radius`, so their distance is at least `|d - d_obs| - reach - radius`. Cheaper
/// than the road-frame clearance by the rotation, the series and the box distance: most poses beside an
/// obstacle are decided here.
#[inline]
fn surely_clear(reach: Option<f64>, zone: &ObstacleZone, pose: &Pose) -> bool {
    if !(pose.s >= zone.s_lo && pose.s < zone.s_hi) {
        return false;
    }
    reach.is_some_and(|reach| {
        (pose.d - zone.obstacle.d).abs() - reach - zone.obstacle.radius > FRENET_CLEARANCE_MARGIN
    })
}

/// Whether every value is finite, without a branch per value: `v - v` is 0 for a finite `v` and NaN for
/// an infinite or NaN one, and a sum of zeros is 0.
// `v - v` is the point, not a slip.
#[allow(clippy::eq_op)]
#[inline]
fn all_finite<const N: usize>(values: &[f64; N]) -> bool {
    values.iter().fold(0.0, |sum, v| sum + (v - v)) == 0.0
}

/// `max_i (n_i . u - h_i)` over the given rows, four at a time.
#[inline]
fn largest_row_excess(normals: &[[f64; 2]], offsets: &[f64], fyf: f64, fx: f64) -> f64 {
    let mut acc = [f64::NEG_INFINITY; 4];
    let rows = normals.chunks_exact(4).zip(offsets.chunks_exact(4));
    for (nrm, off) in rows {
        for lane in 0..4 {
            acc[lane] = acc[lane].max(nrm[lane][0] * fyf + nrm[lane][1] * fx - off[lane]);
        }
    }
    let tail = normals.len() - normals.len() % 4;
    for (nrm, off) in normals[tail..].iter().zip(&offsets[tail..]) {
        acc[0] = acc[0].max(nrm[0] * fyf + nrm[1] * fx - off);
    }
    acc[0].max(acc[1]).max(acc[2].max(acc[3]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{ActuatorLimits, RoadConfig, SegmentConfig};

    fn checker() -> Checker {
        Checker::new(
            &CheckerConfig::default(),
            VehicleParams::default(),
            CostWeights::default(),
        )
        .unwrap()
    }

    /// A deterministic spread of numbers in [lo, hi) (a Weyl sequence; no RNG needed).
    fn spread(i: usize, salt: f64, lo: f64, hi: f64) -> f64 {
        let f = (i as f64 * 0.618_033_988_749_895 + salt).fract();
        lo + (hi - lo) * f
    }

    fn roads() -> Vec<Road> {
        let mut out: Vec<Road> = [0.0, 0.01, -0.025]
            .iter()
            .map(|k| Road::new(&RoadConfig::constant_curvature(*k)))
            .collect();
        out.push(Road::new(&RoadConfig {
            segments: vec![
                SegmentConfig {
                    length: 30.0,
                    curvature: 0.0,
                },
                SegmentConfig {
                    length: 40.0,
                    curvature: 0.02,
                },
                SegmentConfig {
                    length: 50.0,
                    curvature: -0.01,
                },
            ],
            ..RoadConfig::default()
        }));
        out
    }

    #[test]
    fn the_checkers_sine_and_cosine_match_the_library() {
        for i in -3000..=3000 {
            let a = 0.0007 * f64::from(i);
            let (s, c) = sin_cos(a);
            assert!((s - a.sin()).abs() < 5e-14 && (c - a.cos()).abs() < 5e-14, "{a}");
        }
    }

    #[test]
    fn the_road_frame_clearance_equals_the_models() {
        let c = checker();
        let vehicle = VehicleParams::default();
        for road in roads() {
            let scene = Scene::new(
                road,
                &[Obstacle {
                    s: 45.0,
                    d: 0.7,
                    radius: 1.0,
                }],
                0.8,
                0.0,
            );
            let polytope = InputPolytope::new(&vehicle, &ActuatorLimits::default(), 0.8, 16);
            let tick = c.tick(&scene, &polytope);
            let zone = &tick.obstacles[0];
            let mut compared = 0;
            for i in 0..4000 {
                let pose = Pose {
                    s: spread(i, 0.1, 35.0, 55.0),
                    d: spread(i, 0.3, -3.5, 3.5),
                    dpsi: spread(i, 0.7, -0.5, 0.5),
                };
                if let Some(fast) = c.frenet_clearance(zone, &pose) {
                    let exact = road.obstacle_clearance(&vehicle, &pose, &zone.obstacle);
                    assert!((fast - exact).abs() < 1e-9, "{pose:?}: {fast} vs {exact}");
                    compared += 1;
                }
            }
            assert!(compared > 1000, "only {compared} poses on the obstacle's piece");
        }
    }

    #[test]
    fn surely_on_road_implies_the_models_margin_is_not_negative() {
        let c = checker();
        let vehicle = VehicleParams::default();
        for road in roads() {
            let scene = Scene::new(road, &[], 0.8, 0.0);
            let polytope = InputPolytope::new(&vehicle, &ActuatorLimits::default(), 0.8, 16);
            let tick = c.tick(&scene, &polytope);
            let mut skipped = 0;
            for i in 0..20_000 {
                let pose = Pose {
                    s: spread(i, 0.2, 0.0, 150.0),
                    d: spread(i, 0.5, -3.0, 3.0),
                    dpsi: spread(i, 0.9, -0.6, 0.6),
                };
                if c.surely_on_road(&tick, &road, &pose) {
                    skipped += 1;
                    assert!(road.road_margin(&vehicle, &pose) >= 0.0, "{pose:?}");
                }
            }
            assert!(skipped > 3000, "the filter skipped only {skipped} poses");
        }
    }

    #[test]
    fn the_road_margin_equals_the_models() {
        let c = checker();
        let vehicle = VehicleParams::default();
        for road in roads() {
            for i in 0..20_000 {
                let pose = Pose {
                    s: spread(i, 0.2, 0.0, 150.0),
                    d: spread(i, 0.5, -3.6, 3.6),
                    dpsi: spread(i, 0.9, -0.8, 0.8),
                };
                let (fast, exact) = (c.road_margin(&road, &pose), road.road_margin(&vehicle, &pose));
                assert!((fast - exact).abs() < 1e-12, "{pose:?}: {fast} vs {exact}");
            }
        }
    }

    #[test]
    fn the_input_excess_equals_the_polytopes_violation() {
        let c = checker();
        let vehicle = VehicleParams::default();
        let scene = Scene::new(Road::new(&RoadConfig::default()), &[], 0.55, 0.0);
        for n in [4, 16, 33] {
            for mu in [0.3, 0.55, 0.95] {
                let polytope = InputPolytope::new(&vehicle, &ActuatorLimits::default(), mu, n);
                let tick = c.tick(&scene, &polytope);
                for i in 0..5000 {
                    let u = Input::new(
                        spread(i, 0.4, -14_000.0, 14_000.0),
                        spread(i, 0.8, -18_000.0, 6_000.0),
                    );
                    let [friction, actuator] = c.input_excess(&tick, &u);
                    let want = polytope.violation(&u);
                    assert_eq!(actuator, want.actuator);
                    if friction == f64::NEG_INFINITY {
                        assert!(want.friction < 0.0, "skipped an active facet at {u:?}");
                    } else {
                        assert_eq!(friction, want.friction);
                    }
                }
            }
        }
    }

    /// Pass 2 from pass 1's recorded step ranks every candidate as the walk from step 0 does, against bounds
    /// at, just below and just above its own measure and index (the ties the index breaks) and against
    /// other candidates'; given steps past a candidate's length it stays in bounds.
    #[test]
    fn pass_2_from_the_first_failure_ranks_as_the_walk_from_step_0() {
        use crate::{Sampler, SamplerConfig};
        use model::{Discretization, Obstacle};
        let checker = checker();
        let vehicle = VehicleParams::default();
        let mut sampler =
            Sampler::new(&SamplerConfig::default(), vehicle, Discretization::default()).unwrap();
        let (mut checked, mut from_later_steps) = (0, 0);
        for (road, (d0, ds)) in roads()
            .into_iter()
            .zip([(0.0, 15.0), (0.4, 12.0), (-0.3, 20.0), (0.0, 9.0)])
        {
            let obstacles = [Obstacle {
                s: ds,
                d: d0,
                radius: 1.0,
            }];
            let scene = Scene::new(road, &obstacles, 0.55, 0.0);
            let set = InputPolytope::new(&vehicle, &ActuatorLimits::default(), 0.55, 16);
            let x0 = State::new(0.0, d0, 0.02, 0.0, 15.0, 0.0);
            sampler.prepare(&x0, &Input::zeros(), &scene, None).unwrap();
            let mut candidates = vec![Candidate::zeroed(); sampler.candidate_count()];
            sampler.generate(0, &mut candidates).unwrap();
            let tick = checker.tick(&scene, &set);
            let measured: Vec<(f64, u32)> = candidates
                .iter()
                .map(|c| (checker.violation_in(&tick, c, None, 0).unwrap(), c.index))
                .collect();
            for (i, c) in candidates.iter().enumerate().step_by(7) {
                let (choice, step) = checker.screen_in(&tick, c);
                if choice.feasible() {
                    continue;
                }
                let step = usize::from(step);
                assert!(step <= c.trajectory.len as usize);
                from_later_steps += usize::from(step > 0);
                let (v, index) = measured[i];
                let other = measured[(i * 31 + 5) % measured.len()];
                for bound in [
                    (v, index.wrapping_sub(1)),
                    (v, index),
                    (v, index + 1),
                    (v.next_down(), index),
                    (v.next_up(), index),
                    other,
                ] {
                    let from_step = checker.violation_in(&tick, c, Some(bound), step);
                    let from_zero = checker.violation_in(&tick, c, Some(bound), 0);
                    assert_eq!(
                        from_step.map(f64::to_bits),
                        from_zero.map(f64::to_bits),
                        "candidate {index} from step {step}, bound {bound:?}"
                    );
                    checked += 1;
                }
                // a step past the trajectory (as forged data could give) stays in bounds
                for forged in [c.trajectory.len as usize + 3, usize::from(u8::MAX)] {
                    let _ = checker.violation_in(&tick, c, Some(other), forged);
                }
            }
        }
        assert!(checked > 300, "{checked} rankings compared");
        // pass 1 records steps past 0, so the shortcut is taken, not only equal to the walk when unused
        assert!(
            from_later_steps > 50,
            "{from_later_steps} candidates with a first failure after step 0"
        );
    }
}
