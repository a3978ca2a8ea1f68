//! What a run records: one [`TickRecord`] per control tick (deterministic: the same seed and scenario give
//! the same records, in one process or across processes) and one [`TickTiming`] per tick (wall-clock, not
//! reproducible). The recorder ([`crate::node::Recorder`]) assembles both from what the stages publish.

use model::{Obstacle, Road, State, Trajectory, VehicleParams};
use serde::{Deserialize, Serialize};

/// Everything known about one control tick except wall-clock timings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    pub tick: u64,
    /// Time at the start of the tick, s.
    pub time: f64,
    /// Measured state at the start of the tick.
    pub s: f64,
    pub d: f64,
    pub dpsi: f64,
    pub psidot: f64,
    pub vx: f64,
    pub vy: f64,
    /// Friction the controller assumed (mu_t) and the true friction under the vehicle.
    pub mu_t: f64,
    pub mu_act: f64,
    /// Applied command `(Fyf, Fx)`, N.
    pub fyf_cmd: f64,
    pub fx_cmd: f64,
    /// What the road delivered for it, N (front lateral, rear lateral, front and rear longitudinal).
    pub fyf_act: f64,
    pub fyr_act: f64,
    pub fxf_act: f64,
    pub fxr_act: f64,
    /// Steering angle the actuator held, rad.
    pub steer: f64,
    /// Body sideslip at the start of the tick, rad.
    pub sideslip: f64,
    /// Candidates: total, feasible, pruned by the reason of their first violation (scanning from k = 0;
    /// within a step: negative speed, actuator box, friction polygon, road, obstacles; the reasons add up to
    /// `candidates - feasible`; see `model::CheckCounts`).
    pub candidates: u32,
    pub feasible: u32,
    pub pruned_friction: u32,
    pub pruned_actuator: u32,
    pub pruned_off_road: u32,
    pub pruned_collision: u32,
    pub pruned_reverse: u32,
    /// The warm start: index in the tick's set, 1 when it was the previous plan, its cost, feasibility.
    pub warm_start_index: u32,
    pub warm_start_previous_plan: bool,
    pub warm_start_feasible: bool,
    pub warm_start_cost: f64,
    /// Where the applied command came from (`msg::CommandSource`: 0 the tick's plan, 1 a late tick's newest
    /// plan, 2 a held command) and whether that was anything but the tick's own plan.
    pub command_source: u32,
    pub degraded: bool,
    /// Solver outcome (`msg::QpStatusCode`), the QP solver (`msg::QpSolverCode`), interior-point
    /// iterations, whether the warm start's input was applied instead, the plan's cost; for a tick whose
    /// plan never arrived (realtime), status 255 and NaN.
    pub solver_status: u32,
    pub qp_solver: u32,
    pub solver_iterations: u32,
    pub fallback: bool,
    pub plan_cost: f64,
    pub slack_s: f64,
    pub slack_d: f64,
    pub slack_vx: f64,
    /// This tick's share of J_cl: q(x_t, u_t) + sigma' beta sigma.
    pub stage_cost: f64,
    /// The slack part of it, sigma' beta sigma.
    pub slack_cost: f64,
    /// Footprint margins during the tick, m: inside the road, clear of the obstacles.
    pub road_margin: f64,
    pub obstacle_clearance: f64,
    /// The same along the tick's plan (the optimizer's predicted trajectory, or the warm start it fell back
    /// to), by the plant's geometry, m: negative where the plan itself leaves the road or overlaps an
    /// obstacle. The plan's footprint is what the QP's bounds approximate; this shows how well they did.
    pub plan_road_margin: f64,
    pub plan_obstacle_clearance: f64,
    pub collision: bool,
    pub off_road: bool,
}

/// Wall-clock timings of one tick, µs, from the stages' telemetry; NaN where a stage did not work on the
/// tick (a realtime stage that skipped it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickTiming {
    pub tick: u64,
    pub publisher_us: f64,
    pub sampler_us: f64,
    pub checker_us: f64,
    pub optimizer_us: f64,
    /// The whole tick, from the publication of the state to the publication of its plan (or to the deadline
    /// when the plan was late).
    pub cycle_us: f64,
}

impl TickTiming {
    /// A tick with nothing measured yet.
    pub fn unmeasured(tick: u64) -> Self {
        Self {
            tick,
            publisher_us: f64::NAN,
            sampler_us: f64::NAN,
            checker_us: f64::NAN,
            optimizer_us: f64::NAN,
            cycle_us: f64::NAN,
        }
    }
}

/// p50 / p99 / max of a latency or compute time, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of the finite samples (all zero when there are none; NaN marks a value that
    /// was not measured).
    pub fn of(samples: &[f64]) -> Self {
        let mut sorted: Vec<f64> = samples.iter().copied().filter(|v| v.is_finite()).collect();
        if sorted.is_empty() {
            return Self::default();
        }
        sorted.sort_by(f64::total_cmp);
        let value_at = |p: f64| sorted[nearest_rank(p, sorted.len() as u64) as usize - 1];
        Self {
            p50: value_at(0.50),
            p99: value_at(0.99),
            max: sorted[sorted.len() - 1],
        }
    }
}

/// The nearest rank (1-based) of percentile `p` (0..=1) among `n >= 1` sorted samples: `ceil(p n)`, at
/// least 1 and at most `n`.
fn nearest_rank(p: f64, n: u64) -> u64 {
    ((p * n as f64).ceil() as u64).clamp(1, n)
}

/// Nearest-rank p50 / p99 / max of a stream of latencies or compute times (µs) in bounded memory, for runs
/// of any length (a soak): a count per whole µs below [`StreamingPercentiles::BINS`] µs, and the rarer
/// longer values kept as they are. A percentile that falls in a bin is reported as the bin's upper edge
/// (for samples of 0 µs and more, at most 1 µs above the sample [`Percentiles::of`] gives; never above
/// the maximum); one above the bins and the maximum are exact. Times are never negative; a negative
/// sample counts in bin 0. Non-finite samples (not measured) are left out, as by [`Percentiles::of`].
#[derive(Debug, Clone)]
pub struct StreamingPercentiles {
    /// `counts[i]`: samples in `[i, i + 1)` µs (negative ones in bin 0).
    counts: Vec<u64>,
    /// Samples of `BINS` µs and more, exactly.
    above: Vec<f64>,
    samples: u64,
    max: f64,
}

impl Default for StreamingPercentiles {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamingPercentiles {
    /// Whole-µs bins: 65.5 ms, six ticks at the shortest Ts a scenario runs (0.01 s), in 512 KiB.
    pub const BINS: usize = 65_536;

    pub fn new() -> Self {
        Self {
            counts: vec![0; Self::BINS],
            above: Vec::new(),
            samples: 0,
            max: f64::NEG_INFINITY,
        }
    }

    pub fn add(&mut self, us: f64) {
        if !us.is_finite() {
            return;
        }
        self.samples += 1;
        self.max = self.max.max(us);
        if us < Self::BINS as f64 {
            // saturating cast: a negative sample falls in bin 0
            let bin = us as usize;
            self.counts[bin] += 1;
        } else {
            self.above.push(us);
        }
    }

    pub fn percentiles(&self) -> Percentiles {
        if self.samples == 0 {
            return Percentiles::default();
        }
        let mut above = self.above.clone();
        above.sort_by(f64::total_cmp);
        let value_at = |p: f64| -> f64 {
            let rank = nearest_rank(p, self.samples);
            let mut seen = 0u64;
            for (bin, &count) in self.counts.iter().enumerate() {
                seen += count;
                if seen >= rank {
                    return ((bin + 1) as f64).min(self.max);
                }
            }
            // every sample not in a bin is in `above`, so the rank is within it
            above[(rank - seen - 1) as usize]
        };
        Percentiles {
            p50: value_at(0.50),
            p99: value_at(0.99),
            max: self.max,
        }
    }
}

/// Where the recorder puts each tick's record as soon as it is complete (`saarti run --out` appends it to
/// records.csv and flushes), so a run that fails or is interrupted keeps every tick before it.
pub trait RecordSink: Send {
    fn record(&mut self, record: &TickRecord) -> std::io::Result<()>;

    /// After the last record: anything still to be written is written (a sink that writes at once has
    /// nothing left).
    fn finish(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Records a [`RecordSink`] writer thread can be behind by before the recorder waits for it (about 0.4 MB).
pub const WRITER_QUEUE: usize = 1024;

/// A [`RecordSink`] that hands each record to a thread of its own, which passes it on to the sink it wraps:
/// file writes and flushes stay off the tick's path (issue 12), the records still reach the sink in order
/// and as they come. A write error of the inner sink stops the writer and is returned once, by the next
/// `record` (or by `finish`); `record` fails from then on.
pub struct WriterThread {
    queue: Option<std::sync::mpsc::SyncSender<TickRecord>>,
    writer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl WriterThread {
    /// Start the writer thread for `sink`.
    pub fn spawn(mut sink: Box<dyn RecordSink>) -> std::io::Result<Self> {
        let (queue, records) = std::sync::mpsc::sync_channel::<TickRecord>(WRITER_QUEUE);
        let writer = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || {
                for record in records {
                    sink.record(&record)?;
                }
                sink.finish()
            })?;
        Ok(Self {
            queue: Some(queue),
            writer: Some(writer),
        })
    }

    /// Close the queue and wait for the writer: its result (`Ok` once it was collected).
    fn join(&mut self) -> std::io::Result<()> {
        self.queue = None;
        match self.writer.take() {
            Some(writer) => writer
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("the record writer thread panicked"))),
            None => Ok(()),
        }
    }
}

impl RecordSink for WriterThread {
    fn record(&mut self, record: &TickRecord) -> std::io::Result<()> {
        if let Some(queue) = &self.queue
            && queue.send(*record).is_ok()
        {
            return Ok(());
        }
        // the writer ended, which only an error of its sink does before the queue closes
        self.join()?;
        Err(std::io::Error::other(
            "the record writer stopped at an earlier error",
        ))
    }

    fn finish(&mut self) -> std::io::Result<()> {
        self.join()
    }
}

impl Drop for WriterThread {
    /// Every record sent is written before the sink goes (an error after the run's end is lost here; the
    /// recorder calls `finish`, which reports it).
    fn drop(&mut self) {
        let _ = self.join();
    }
}

/// The smallest road margin and obstacle clearance of the footprint along `plan`, m, by the plant's geometry
/// (negative: the plan itself leaves the road or overlaps an obstacle). A length beyond `MAX_HORIZON` (a
/// malformed message) is cut to it; states that are not finite are skipped.
pub fn plan_margins(
    vehicle: &VehicleParams,
    road: &Road,
    obstacles: &[Obstacle],
    plan: &Trajectory,
) -> (f64, f64) {
    let steps = (plan.len as usize).min(model::MAX_HORIZON);
    plan.states[..=steps]
        .iter()
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .map(|x| plant::safety_margins(vehicle, road, obstacles, &State::from(*x)))
        .fold((f64::INFINITY, f64::INFINITY), |(m, c), (dm, dc)| {
            (m.min(dm), c.min(dc))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streaming percentiles are the exact ones rounded up to the next whole µs (never past the
    /// maximum), exact above the bins, and leave out what was not measured.
    #[test]
    fn streaming_percentiles_are_the_nearest_rank_ones_to_a_microsecond() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        assert_eq!(StreamingPercentiles::new().percentiles(), Percentiles::default());
        for trial in 0..200 {
            let n = rng.random_range(1..3000);
            let samples: Vec<f64> = (0..n)
                .map(|_| match rng.random_range(0..20) {
                    0 => f64::NAN,
                    1 => rng.random_range(60_000.0..200_000.0),
                    2 => -rng.random_range(0.0..5.0),
                    _ => rng.random_range(0.0..12_000.0),
                })
                .collect();
            let mut stream = StreamingPercentiles::new();
            for &s in &samples {
                stream.add(s);
            }
            let (exact, got) = (Percentiles::of(&samples), stream.percentiles());
            assert_eq!(got.max.to_bits(), exact.max.to_bits(), "trial {trial}");
            for (g, e) in [(got.p50, exact.p50), (got.p99, exact.p99)] {
                if e >= StreamingPercentiles::BINS as f64 {
                    assert_eq!(g.to_bits(), e.to_bits(), "trial {trial}");
                } else {
                    assert!(
                        g >= e && g <= e.max(0.0).floor() + 1.0 && g <= exact.max,
                        "trial {trial}: {g} for {e}"
                    );
                }
            }
        }
        let mut nothing = StreamingPercentiles::new();
        nothing.add(f64::NAN);
        nothing.add(f64::INFINITY);
        assert_eq!(nothing.percentiles(), Percentiles::default());
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let samples: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = Percentiles::of(&samples);
        assert_eq!((p.p50, p.p99, p.max), (50.0, 99.0, 100.0));
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
        assert_eq!(Percentiles::of(&[3.0]).p99, 3.0);
    }
}
