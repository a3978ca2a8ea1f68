//! `saarti soak`: scenario episodes back to back on one long-lived multi-process pipeline, with faults
//! injected again and again, to show that the pipeline keeps commanding the vehicle for as long as it runs.
//!
//! An episode is one run of the scenario with its own draw (the obstacle and the road condition, drawn as
//! the Monte Carlo study draws them: [`crate::draws`]). When an episode ends (stopped, accident, time
//! limit) the plant spends the next tick resetting the vehicle to the initial condition of the next
//! episode's draw instead of applying that tick's command; ticks keep counting across episodes, the time
//! restarts at 0. Only the plant, the publisher and the recorder know the draws (the other stages see the
//! obstacles and the friction estimate in the scene); each tells the episode of a state from the state
//! alone ([`episode_start`]), so a restarted publisher needs only the episode the runner knew of last.
//!
//! The same seed gives the same episode sequence; in lockstep the same records.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use crate::episodes::{EpisodeTracker, Episodes, SoakRun, SoakStage, episode_start};
use crate::error::RunError;
use crate::fault::Fault;
use crate::options::{Clock, RunOptions, Strategy};
use crate::record::{Percentiles, RecordSink, StreamingPercentiles, TickRecord};
use crate::scenario::Scenario;
use crate::summary::{End, FaultReport};

/// What `saarti soak` is asked to do.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Soak time, s (ticks x Ts).
    pub seconds: f64,
    /// One fault of the list every this many seconds, s.
    pub fault_every: f64,
    /// The faults, cycled through (their times are the soak's: see [`SoakOptions::schedule`]).
    pub faults: Vec<Fault>,
    pub seed: u64,
    /// Strategy, clock, namespace, waiting, what to do on a failure (mode ipc).
    pub run: RunOptions,
}

/// A soak that cannot be run as asked, naming the flag.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SoakSpecError(pub String);

/// Longest soak, s (a day).
pub const MAX_SECONDS: f64 = 86_400.0;

impl SoakOptions {
    /// Parse `--inject` for a soak: faults without `@T` (`kill:STAGE`, `term:STAGE`, `stall:STAGE+D`,
    /// `corrupt:SERVICE`), since `--fault-every` times them.
    pub fn parse_faults(text: &str) -> Result<Vec<Fault>, SoakSpecError> {
        let mut faults = Vec::new();
        for spec in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let refuse = |why: &str| SoakSpecError(format!("--inject `{spec}`: {why}"));
            if spec.contains('@') {
                return Err(refuse(
                    "a soak times its faults by --fault-every: drop the @T (kill:STAGE, term:STAGE, \
                     stall:STAGE+D, corrupt:SERVICE)",
                ));
            }
            // the run's syntax with T = 0: stall:STAGE+D becomes stall:STAGE@0+D
            let timed = match spec.split_once('+') {
                Some((target, duration)) => format!("{target}@0+{duration}"),
                None => format!("{spec}@0"),
            };
            // corrupt:SERVICE: the stage that publishes SERVICE sends one corrupt message each time it comes
            // round, as `saarti run --inject corrupt:SERVICE@T` does once
            let fault: Fault = timed
                .parse()
                .map_err(|e: crate::fault::FaultSpecError| refuse(&e.reason))?;
            faults.push(fault);
        }
        Ok(faults)
    }

    /// Ticks of the soak.
    pub fn ticks(&self, ts: f64) -> u64 {
        (self.seconds / ts).round() as u64
    }

    /// Check the numbers against the scenario.
    pub fn validate(&self, ts: f64) -> Result<(), SoakSpecError> {
        let bad = |m: String| Err(SoakSpecError(m));
        if !self.seconds.is_finite() || self.seconds <= 0.0 || self.seconds > MAX_SECONDS {
            return bad(format!(
                "--seconds {}: expected a soak time in (0, {MAX_SECONDS}] s",
                self.seconds
            ));
        }
        if self.ticks(ts) < 2 {
            return bad(format!(
                "--seconds {}: less than two ticks of {ts} s",
                self.seconds
            ));
        }
        if !self.fault_every.is_finite() || self.fault_every <= 0.0 {
            return bad(format!(
                "--fault-every {}: expected a positive number of seconds",
                self.fault_every
            ));
        }
        if !self.faults.is_empty() && self.fault_every >= self.seconds {
            return bad(format!(
                "--fault-every {} s: no fault would happen within --seconds {} s",
                self.fault_every, self.seconds
            ));
        }
        if let Some(f) = self.faults.iter().find(|f| f.duration >= self.fault_every) {
            return bad(format!(
                "--inject `{f}`: a stall of {} s does not end before the next fault (--fault-every {} s)",
                f.duration, self.fault_every
            ));
        }
        Ok(())
    }

    /// Every fault of the soak: the `j`-th (from 0) is the list's `j mod n`-th, at `(j + 1) F` s, as long as
    /// that is before the end.
    pub fn schedule(&self) -> Vec<Fault> {
        if self.faults.is_empty() {
            return Vec::new();
        }
        (0..)
            .map(|j: usize| (j, (j + 1) as f64 * self.fault_every))
            .take_while(|(_, at)| *at < self.seconds)
            .map(|(j, at)| Fault {
                at,
                ..self.faults[j % self.faults.len()]
            })
            .collect()
    }
}

/// Resident memory of one process, KiB.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessMemory {
    /// `saarti` for the runner, the stage's name for a stage.
    pub process: String,
    pub pid: u32,
    pub rss_kib: u64,
}

/// The runner's and its stages' memory at one tick.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MemorySnapshot {
    pub tick: u64,
    pub processes: Vec<ProcessMemory>,
}

/// A fault of the soak and what became of it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SoakFault {
    #[serde(flatten)]
    pub report: FaultReport,
    /// Ticks from the injection to the stage's working again.
    pub recovery_ticks: Option<u64>,
}

/// How the soak's episodes ended.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeEnds {
    pub stopped: u64,
    pub accident: u64,
    pub horizon: u64,
    /// The one under way when the soak's time ran out.
    pub unfinished: u64,
}

/// The soak's JSON summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakSummary {
    pub scenario: String,
    pub strategy: Strategy,
    pub clock: Clock,
    pub seed: u64,
    /// Tick, s.
    pub ts: f64,
    /// Soak time asked for, s.
    pub seconds: f64,
    pub fault_every_s: f64,
    /// `horizon` when the soak ran its time; `failed` or `interrupted` otherwise.
    pub end: End,
    #[serde(skip_serializing_if = "String::is_empty", default)]
    pub failure: String,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub signal: Option<i32>,
    /// Ticks recorded (every one, from 0, each with a finite command).
    pub ticks: u64,
    /// Ticks whose record is missing or whose applied command is not finite (must be 0).
    pub uncommanded_ticks: u64,
    pub episodes: u64,
    pub episode_ends: EpisodeEnds,
    /// Realtime: ticks whose plan was late while no fault was under way (load, not faults).
    pub deadline_misses: u64,
    /// Ticks commanded by anything but the tick's own plan (the degraded-command policy), faults included.
    pub degraded_ticks: u64,
    pub restarts: u32,
    pub faults: Vec<SoakFault>,
    /// How many of the faults were of each kind (kill, term, stall, corrupt).
    pub faults_by_kind: BTreeMap<String, u64>,
    /// Ticks from injection to recovery over the faults that recovered.
    pub recovery_ticks: Percentiles,
    /// Faults that never recovered.
    pub unrecovered_faults: u64,
    /// The whole tick, state to plan, µs.
    pub cycle_us: Percentiles,
    /// About a second into the soak and about a second before its end.
    pub memory_start: Option<MemorySnapshot>,
    pub memory_end: Option<MemorySnapshot>,
    /// Services of the soak's namespace left after it (0: its shared memory is gone with them).
    pub services_left: usize,
    /// Wall time of the soak, s.
    pub wall_s: f64,
}

impl SoakSummary {
    /// One line for people.
    pub fn human(&self) -> String {
        format!(
            "soak {} {} [{}]: {} after {} ticks ({:.0} s wall), {} episodes, {} restarts, {} faults \
             ({}; recovery p50 {:.0} max {:.0} ticks), {} degraded ticks, {} deadline misses, {} services left",
            self.scenario,
            self.strategy,
            self.clock,
            match self.end {
                End::Horizon => "completed".to_string(),
                End::Failed => format!("FAILED ({})", self.failure),
                End::Interrupted => "INTERRUPTED".to_string(),
                other => format!("{other:?}"),
            },
            self.ticks,
            self.wall_s,
            self.episodes,
            self.restarts,
            self.faults.len(),
            self.faults_by_kind
                .iter()
                .map(|(kind, n)| format!("{n} {kind}"))
                .collect::<Vec<_>>()
                .join(", "),
            self.recovery_ticks.p50,
            self.recovery_ticks.max,
            self.degraded_ticks,
            self.deadline_misses,
            self.services_left
        )
    }
}

/// What the soak's sink counts as the records go by.
#[derive(Debug, Default)]
struct Tally {
    ticks: u64,
    uncommanded: u64,
    episode: u64,
    episode_start: u64,
    ends: EpisodeEnds,
    /// Degraded ticks, for telling faults from load afterwards.
    degraded: Vec<u64>,
    /// The episode under way had a collision or left the road.
    accident: bool,
    /// Speed at the start of the newest tick, m/s (at an episode's reset tick: its final speed).
    last_vx: f64,
}

/// Counts the records and follows the episodes, then hands each record on.
struct SoakSink {
    tally: Arc<Mutex<Tally>>,
    tracker: Arc<EpisodeTracker>,
    ts: f64,
    stop_speed: f64,
    next: Option<Box<dyn RecordSink>>,
}

impl RecordSink for SoakSink {
    fn record(&mut self, record: &TickRecord) -> std::io::Result<()> {
        {
            let mut tally = self.tally.lock().unwrap_or_else(|e| e.into_inner());
            if record.tick != tally.ticks || !record.fyf_cmd.is_finite() || !record.fx_cmd.is_finite() {
                tally.uncommanded += 1;
            }
            let start = record.tick.saturating_sub((record.time / self.ts).round() as u64);
            if start > tally.episode_start {
                // a new episode: the record before was the last one's reset tick, whose state is its final one
                if tally.accident {
                    tally.ends.accident += 1;
                } else if tally.last_vx < self.stop_speed {
                    tally.ends.stopped += 1;
                } else {
                    tally.ends.horizon += 1;
                }
                tally.episode += 1;
                tally.episode_start = start;
                tally.accident = false;
                self.tracker.begin(tally.episode, start);
            }
            tally.accident |= record.collision || record.off_road;
            tally.last_vx = record.vx;
            if record.degraded {
                tally.degraded.push(record.tick);
            }
            tally.ticks += 1;
        }
        match &mut self.next {
            Some(next) => next.record(record),
            None => Ok(()),
        }
    }
}

/// The pids of the processes whose parent is `parent`, from /proc.
pub fn children_of(parent: u32) -> Vec<u32> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return found;
    };
    for entry in entries.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so read after the last ')'
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) {
            found.push(pid);
        }
    }
    found
}

/// Resident memory of this process and its children (the stages), from /proc.
fn memory_snapshot(tick: u64) -> MemorySnapshot {
    let me = std::process::id();
    let rss = |pid: u32| -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
    };
    let mut processes = vec![ProcessMemory {
        process: "saarti".into(),
        pid: me,
        rss_kib: rss(me).unwrap_or(0),
    }];
    for pid in children_of(me) {
        let name = std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default();
        if let Some(kib) = rss(pid) {
            processes.push(ProcessMemory {
                process: name.trim().to_string(),
                pid,
                rss_kib: kib,
            });
        }
    }
    processes.sort_by(|a, b| (&a.process, a.pid).cmp(&(&b.process, b.pid)));
    MemorySnapshot { tick, processes }
}

/// Run the soak: one pipeline, `options.seconds` of episodes, the faults of [`SoakOptions::schedule`];
/// every record goes to `sink` as soon as it is complete.
pub fn run_soak(
    scenario: &Scenario,
    options: &SoakOptions,
    sink: Option<Box<dyn RecordSink>>,
) -> Result<SoakSummary, RunError> {
    let ts = scenario.discretization.ts;
    let ticks = options.ticks(ts);
    let episodes = Episodes::new(scenario, options.seed);
    let first = episodes.scenario(0);
    let tracker = Arc::new(EpisodeTracker::default());
    let mut run = options.run.clone();
    run.faults = options.schedule();
    run.soak = Some(SoakRun {
        seed: options.seed,
        ticks,
        tracker: Arc::clone(&tracker),
    });
    let tally = Arc::new(Mutex::new(Tally::default()));
    let soak_sink = SoakSink {
        tally: Arc::clone(&tally),
        tracker,
        ts,
        stop_speed: scenario.termination.stop_speed,
        next: sink,
    };

    // memory about a second in, then every second and about a second before the end (the last one taken is
    // the end's)
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let monitor = {
        let (tally, done) = (Arc::clone(&tally), Arc::clone(&done));
        let settle = ((1.0 / ts).round() as u64).min(ticks / 4);
        std::thread::spawn(move || {
            let (mut start, mut end) = (None, None);
            let mut last = std::time::Instant::now();
            let mut final_taken = false;
            while !done.load(Ordering::Relaxed) {
                let tick = tally.lock().map_or(0, |t| t.ticks);
                if start.is_none() {
                    if tick >= settle {
                        start = Some(memory_snapshot(tick));
                        last = std::time::Instant::now();
                    }
                } else if !final_taken && (tick + settle >= ticks || last.elapsed() >= Duration::from_secs(1))
                {
                    // the one about a second before the end is the last: after it the stages begin to exit
                    final_taken = tick + settle >= ticks;
                    end = Some(memory_snapshot(tick));
                    last = std::time::Instant::now();
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            (start, end)
        })
    };
    let wall = std::time::Instant::now();
    let result = crate::launcher::run_pipeline(&first, &run, Some(Box::new(soak_sink)));
    done.store(true, Ordering::Relaxed);
    let (memory_start, memory_end) = monitor.join().unwrap_or((None, None));
    let pipeline = result?;
    let wall_s = wall.elapsed().as_secs_f64();
    let services_left = transport::list_services(&run.namespace).map_or(0, |s| s.len());

    let tally = std::mem::take(&mut *tally.lock().unwrap_or_else(|e| e.into_inner()));
    let ending = pipeline.ending;
    // the faults whose time came (an interrupted soak did not reach the others)
    let faults: Vec<SoakFault> = ending
        .faults
        .into_iter()
        .filter(|report| report.at_tick < tally.ticks)
        .map(|report| SoakFault {
            recovery_ticks: report.recovered_tick.map(|r| r.saturating_sub(report.at_tick)),
            report,
        })
        .collect();
    // a late plan between a fault's injection and its recovery is the fault's; any other is a deadline miss
    let windows: Vec<(u64, u64)> = faults
        .iter()
        .filter(|f| f.report.at_tick < u64::MAX)
        .map(|f| (f.report.at_tick, f.report.recovered_tick.unwrap_or(u64::MAX)))
        .collect();
    let deadline_misses = if run.clock == Clock::Realtime {
        tally
            .degraded
            .iter()
            .filter(|t| !windows.iter().any(|(a, r)| (*a..=*r).contains(*t)))
            .count() as u64
    } else {
        0
    };
    let recovered: Vec<f64> = faults
        .iter()
        .filter_map(|f| f.recovery_ticks.map(|t| t as f64))
        .collect();
    let (end, failure) = match ending.abort {
        Some((end, why)) => (end, why),
        None => (End::Horizon, String::new()),
    };
    let mut ends = tally.ends.clone();
    if tally.ticks > 0 {
        ends.unfinished = 1;
    }
    let mut by_stage: BTreeMap<String, u64> = BTreeMap::new();
    let mut faults_by_kind: BTreeMap<String, u64> = BTreeMap::new();
    for f in &faults {
        *by_stage.entry(f.report.stage.clone()).or_default() += 1;
        *faults_by_kind.entry(f.report.kind.clone()).or_default() += 1;
    }
    tracing::info!(faults = ?by_stage, "soak faults by stage");
    Ok(SoakSummary {
        scenario: scenario.name.clone(),
        strategy: run.strategy,
        clock: run.clock,
        seed: options.seed,
        ts,
        seconds: options.seconds,
        fault_every_s: options.fault_every,
        end,
        failure,
        signal: ending.signal,
        ticks: tally.ticks,
        uncommanded_ticks: tally.uncommanded
            + ticks.saturating_sub(tally.ticks) * u64::from(end == End::Horizon),
        episodes: tally.episode + u64::from(tally.ticks > 0),
        episode_ends: ends,
        deadline_misses,
        degraded_ticks: tally.degraded.len() as u64,
        restarts: ending.restarts,
        unrecovered_faults: faults.iter().filter(|f| f.recovery_ticks.is_none()).count() as u64,
        recovery_ticks: Percentiles::of(&recovered),
        faults,
        faults_by_kind,
        cycle_us: pipeline
            .recording
            .streamed_cycle_us
            .as_ref()
            .map_or_else(Percentiles::default, StreamingPercentiles::percentiles),
        memory_start,
        memory_end,
        services_left,
        wall_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fault::FaultKind;

    #[test]
    fn soak_faults_are_cycled_every_f_seconds_and_bad_ones_are_named() {
        let faults =
            SoakOptions::parse_faults("kill:publisher,stall:sampler+0.5,term:optimizer,corrupt:scene")
                .unwrap();
        let options = SoakOptions {
            seconds: 20.0,
            fault_every: 4.0,
            faults,
            seed: 1,
            run: RunOptions::ipc(Strategy::SaaRti, transport::Namespace::default()),
        };
        options.validate(0.01).unwrap();
        let schedule = options.schedule();
        let at: Vec<f64> = schedule.iter().map(|f| f.at).collect();
        assert_eq!(at, [4.0, 8.0, 12.0, 16.0]);
        assert_eq!((schedule[1].kind, schedule[1].duration), (FaultKind::Stall, 0.5));
        // a corrupt scene comes from the publisher
        assert_eq!(
            (schedule[3].kind, schedule[3].stage, schedule[3].topic),
            (
                FaultKind::Corrupt,
                msg::StageId::Publisher,
                Some(msg::Topic::Scene)
            )
        );
        for bad in [
            "kill:publisher@3",
            "corrupt:scene@3",
            "corrupt:nowhere",
            "stall:sampler",
            "kill:nobody",
        ] {
            let e = SoakOptions::parse_faults(bad).unwrap_err();
            assert!(e.0.contains(bad), "{e}");
        }
        let long_stall = SoakOptions {
            faults: SoakOptions::parse_faults("stall:checker+5").unwrap(),
            ..options.clone()
        };
        assert!(long_stall.validate(0.01).unwrap_err().0.contains("does not end"));
        let never = SoakOptions {
            fault_every: 30.0,
            ..options.clone()
        };
        assert!(never.validate(0.01).is_err());
        assert!(
            SoakOptions {
                seconds: -1.0,
                ..options
            }
            .validate(0.01)
            .is_err()
        );
    }
}
