//! Files a run leaves under `--out DIR`: `records.csv` (one row per tick, deterministic), `timing.csv` (wall
//! clock per tick), `summary.json` (the `--json` object), `run.svg` (the picture); `run.mcap` (the
//! recording) is [`crate::recording::write_run_mcap`]'s.

use std::path::Path;

use crate::render::run_picture;
use runtime::scenario::Scenario;
use runtime::{RunOptions, RunOutcome};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Write rows of a serde record type as CSV.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<(), OutputError> {
    let mut writer = csv::Writer::from_path(path).map_err(|e| write_err(path, e))?;
    for row in rows {
        writer.serialize(row).map_err(|e| write_err(path, e))?;
    }
    writer.flush().map_err(|e| write_err(path, e))
}

pub fn write_text(path: &Path, text: &str) -> Result<(), OutputError> {
    std::fs::write(path, text).map_err(|e| write_err(path, e))
}

/// Write `path` through a temporary file beside it that is then renamed over it, so a reader, or a task
/// that is retried after being killed mid-write, never finds half a file.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), OutputError>,
) -> Result<(), OutputError> {
    let name = path
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    write(&tmp).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        write_err(path, e)
    })
}

pub fn ensure_dir(dir: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))
}

/// `records.csv` written as the run goes: each record appended and flushed as soon as the recorder has it,
/// so a run that fails or is interrupted leaves every tick before its end on disk.
pub struct CsvRecordSink {
    writer: csv::Writer<std::fs::File>,
}

impl runtime::record::RecordSink for CsvRecordSink {
    fn record(&mut self, record: &runtime::record::TickRecord) -> std::io::Result<()> {
        self.writer.serialize(record).map_err(std::io::Error::other)?;
        self.writer.flush()
    }
}

/// Check before a run that `dir` can hold its files: create it and `records.csv` (empty), and return the
/// sink that appends to it. A folder that cannot be written is refused here, not after the run.
pub fn prepare_run_dir(dir: &Path) -> Result<CsvRecordSink, OutputError> {
    prepare_dir(dir, &["timing.csv", "summary.json", "run.svg"])
}

/// [`prepare_run_dir`] for `saarti soak`, which writes `records.csv` and `summary.json` only.
pub fn prepare_soak_dir(dir: &Path) -> Result<CsvRecordSink, OutputError> {
    prepare_dir(dir, &["summary.json"])
}

fn prepare_dir(dir: &Path, others: &[&str]) -> Result<CsvRecordSink, OutputError> {
    ensure_dir(dir)?;
    let path = dir.join("records.csv");
    let file = std::fs::File::create(&path).map_err(|e| write_err(&path, e))?;
    // the other files too, so a read-only file among them is found now
    for name in others {
        let other = dir.join(name);
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .append(true)
            .open(&other)
            .map_err(|e| write_err(&other, e))?;
    }
    Ok(CsvRecordSink {
        writer: csv::Writer::from_writer(file),
    })
}

/// Everything of one run into `dir`; `records.csv` was written as the run went (see [`prepare_run_dir`]).
pub fn write_run(
    dir: &Path,
    scenario: &Scenario,
    options: &RunOptions,
    outcome: &RunOutcome,
) -> Result<(), OutputError> {
    ensure_dir(dir)?;
    write_csv(&dir.join("timing.csv"), &outcome.timings)?;
    let json = serde_json::to_string_pretty(&outcome.summary)
        .map_err(|e| write_err(&dir.join("summary.json"), e))?;
    write_text(&dir.join("summary.json"), &(json + "\n"))?;
    let s = &outcome.summary;
    let title = format!(
        "{} | {} | mu_act {:.2} | J_cl = {:.2}{}",
        scenario.name,
        options.strategy.name(),
        s.mu_act,
        s.j_cl,
        if s.collision {
            " | collision"
        } else if s.off_road {
            " | off road"
        } else {
            ""
        }
    );
    // the friction the controller assumed at the end of the run: mu_asm when not adapting, the converged
    // estimate when adapting
    let mu_assumed = outcome
        .records
        .last()
        .map_or(scenario.estimator.mu_asm, |r| r.mu_t);
    let picture = run_picture(
        &title,
        &model::Road::new(&scenario.road),
        &scenario.vehicle,
        &scenario.obstacles(),
        &outcome.records,
        s.mu_act,
        mu_assumed,
    );
    write_text(&dir.join("run.svg"), &picture)
}
