//! `saarti`: the command-line front end. Parsing happens in two stages (raw flags, then validated
//! settings); errors in flags or scenario files end the program with exit code 2 and a message naming what
//! is wrong. Progress and logs go to stderr through tracing; stdout holds the result (with `--json`, the last
//! line is one JSON object).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use runtime::options::{Clock, Mode, OnFailure, RunOptions, Strategy, Waiting};
use runtime::scenario::Scenario;
use runtime::summary::End;
use transport::Namespace;

/// Print on stdout. A reader that went away (a closed pipe: `saarti layouts | head`) ends the program quietly
/// with the shell's code for SIGPIPE, as Unix tools do, instead of a panic; any other write error is named.
/// (Everything a command writes to files is written before it prints.)
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout().lock(), $($arg)*) {
            stdout_failed(e)
        }
    }};
}

/// [`out!`] with a newline.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($arg)*) {
            stdout_failed(e)
        }
    }};
}

fn stdout_failed(error: std::io::Error) -> ! {
    if error.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(128 + 13);
    }
    eprintln!("saarti: cannot write to stdout: {error}");
    std::process::exit(1)
}

#[path = "stage_cli.rs"]
#[allow(dead_code)] // the stage binaries use its `main`; this binary shares its logging set-up
mod stage_cli;

#[derive(Parser, Debug)]
#[command(
    name = "saarti",
    version,
    about = "SAA-RTI: sampling augmented adaptive RTI for emergency evasion at the limits of handling"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one scenario in closed loop.
    Run(RunArgs),
    /// The Monte Carlo study of the paper's Table II.
    Montecarlo(MonteCarloArgs),
    /// Combine the outputs of `montecarlo --shard` runs into the table a single run gives.
    Merge(MergeArgs),
    /// SAA-RTI against state-space sampling with MPC tracking, over random obstacles.
    CompareSss(CompareArgs),
    /// Converged SQP from a guess on either side of the obstacle vs SAA-RTI in closed loop.
    LocalMinima(LocalMinimaArgs),
    /// For every tick of a run without a feasible candidate: does a feasible trajectory exist (the converged
    /// SQP from several sampled guesses ends without slack), or did the sampler miss it?
    Feasibility(FeasibilityArgs),
    /// The QoS of every service and the shared memory each publisher preallocates, for a scenario.
    Shm(ShmArgs),
    /// Print a scenario (a preset or a file) with every number, as TOML to start a scenario file from.
    Scenario(ScenarioArgs),
    /// The byte layout of every payload (offset, size, C type, units of each field) and the attributes
    /// every service carries: what a reader in C, C++ or Python builds its structs from (Markdown).
    Layouts,
    /// Record a live pipeline (another process's `run --mode ipc`) into an MCAP file, as an iceoryx2 reader.
    Record(RecordArgs),
    /// Run the planner again on a recording's states and scenes; check every tick's plan bit for bit.
    Replay(ReplayArgs),
    /// Episodes back to back on one long-lived multi-process pipeline, with faults injected again and again.
    #[command(
        mut_arg("out", |a| a.help("Write records.csv (every tick, as the soak goes) and summary.json (the soak's summary) here")),
        mut_arg("spin", |a| a.help("Busy-poll instead of waiting on events (for isolated cores)"))
    )]
    Soak(SoakArgs),
    /// A busy neighbour for soak tests: flood an iceoryx2 service of its own (not a run's) with 4 KiB
    /// messages and read them back.
    #[command(hide = true)]
    Flood(FloodArgs),
}

#[derive(clap::Args, Debug)]
struct SoakArgs {
    /// Soak time, s of run time (ticks x Ts).
    #[arg(long, allow_negative_numbers = true)]
    seconds: f64,
    /// The initial condition and road (a preset or a TOML file); each episode draws its obstacle and road
    /// condition as the Monte Carlo study does.
    #[arg(long, default_value = "curve-15")]
    scenario: String,
    /// The control tick, s (replaces the scenario's `discretization.ts`).
    #[arg(long, allow_negative_numbers = true)]
    ts: Option<f64>,
    /// Seed of the episodes' draws: the same seed gives the same episode sequence.
    #[arg(long, default_value_t = 2019)]
    seed: u64,
    /// Faults, comma-separated, cycled through, one every --fault-every seconds: kill:STAGE, term:STAGE,
    /// stall:STAGE+D, corrupt:SERVICE (no @T: the soak times them).
    #[arg(long)]
    inject: Option<String>,
    /// Seconds of run time between faults.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    fault_every: f64,
    #[arg(long, default_value = "saa-rti", value_parser = enum_parser::<Strategy>(Strategy::NAMES))]
    strategy: Strategy,
    #[arg(long, default_value = "realtime", value_parser = enum_parser::<Clock>(Clock::NAMES))]
    clock: Clock,
    #[command(flatten)]
    qp: QpSolverFlag,
    #[command(flatten)]
    pipeline: PipelineFlags,
}

/// The flags `run` and `soak` share: the multi-process pipeline's namespace, waiting and failure policy, and
/// where the results go. (`soak` words --out and --spin for itself: see [`Command::Soak`].)
#[derive(clap::Args, Debug)]
struct PipelineFlags {
    /// iceoryx2 namespace of the pipeline's services (ipc mode).
    #[arg(long, default_value = "saarti", value_parser = namespace_parser)]
    namespace: Namespace,
    /// Busy-poll instead of waiting on events (for isolated cores; ipc mode).
    #[arg(long)]
    spin: bool,
    /// What to do when a stage dies or stalls (ipc mode): restart it (any stage but the plant) or stop the run.
    #[arg(long, default_value = "restart", value_parser = enum_parser::<OnFailure>(OnFailure::NAMES))]
    on_failure: OnFailure,
    /// Write the per-tick records (as the run goes), timings, the summary, a picture and the MCAP recording
    /// into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object on the last line of stdout.
    #[arg(long)]
    json: bool,
}

impl PipelineFlags {
    fn waiting(&self) -> Waiting {
        if self.spin { Waiting::Spin } else { Waiting::Event }
    }
}

#[derive(clap::Args, Debug)]
struct FloodArgs {
    /// The neighbour's own namespace (its service is `<namespace>/neighbour/flood`).
    #[arg(long, value_parser = namespace_parser)]
    namespace: Namespace,
    /// Messages a second.
    #[arg(long, default_value_t = 10_000)]
    rate: u64,
    /// How long, s (SIGINT / SIGTERM end it earlier).
    #[arg(long)]
    seconds: f64,
}

#[derive(clap::Args, Debug)]
struct RecordArgs {
    /// iceoryx2 namespace of the pipeline to record.
    #[arg(long, default_value = "saarti", value_parser = namespace_parser)]
    namespace: Namespace,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// The pipeline's scenario: the same flags as its `saarti run` (the recorder checks the road, the
    /// obstacles and the friction against what the pipeline publishes).
    #[command(flatten)]
    scenario: ScenarioFlags,
    #[arg(long, default_value = "saa-rti", value_parser = enum_parser::<Strategy>(Strategy::NAMES))]
    strategy: Strategy,
    #[arg(long, default_value = "lockstep", value_parser = enum_parser::<Clock>(Clock::NAMES))]
    clock: Clock,
    /// Longest wait for the pipeline's services and for its first writer, s.
    #[arg(long, default_value_t = 60)]
    timeout: u64,
}

#[derive(clap::Args, Debug)]
struct ReplayArgs {
    /// A recording (`run.mcap` of `saarti run --out`, or a file of `saarti record`).
    file: PathBuf,
    /// Print the result as one JSON object on the last line of stdout.
    #[arg(long)]
    json: bool,
}

/// Whether `saarti run --out` also writes `run.mcap`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum OnOff {
    On,
    Off,
}

/// The flags that choose and shape a run's scenario (`run` and `record`).
#[derive(clap::Args, Debug)]
struct ScenarioFlags {
    /// A named initial condition (straight-20, curve-15, tight-10) or a TOML scenario file.
    #[arg(long, default_value = "curve-15")]
    scenario: String,
    /// True road friction, uniform along the road (wet 0.55, dry 0.95); overrides the scenario's map.
    #[arg(long, allow_negative_numbers = true)]
    mu_act: Option<f64>,
    /// Distance of the obstacle ahead of the start, m (replaces the scenario's obstacles by one).
    #[arg(long, allow_negative_numbers = true)]
    obstacle_ds: Option<f64>,
    /// Lateral offset of that obstacle, m (positive left).
    #[arg(long, allow_negative_numbers = true)]
    obstacle_d: Option<f64>,
    #[command(flatten)]
    qp: QpSolverFlag,
}

/// The QP solver of the optimizer (replaces the scenario's `optimizer.qp_solver`).
#[derive(clap::Args, Debug, Clone, Copy)]
struct QpSolverFlag {
    /// The QP solver: riccati (the structured interior point, default) or clarabel (the reference).
    #[arg(long, value_parser = qp_solver_parser)]
    qp_solver: Option<optimizer::QpSolverKind>,
}

impl QpSolverFlag {
    fn apply(self, scenario: &mut Scenario) {
        if let Some(kind) = self.qp_solver {
            scenario.optimizer.qp_solver = kind;
        }
    }
}

fn qp_solver_parser(text: &str) -> Result<optimizer::QpSolverKind, String> {
    optimizer::QpSolverKind::from_name(text).ok_or_else(|| {
        let names: Vec<&str> = optimizer::QpSolverKind::ALL.iter().map(|k| k.name()).collect();
        format!("`{text}` is not a QP solver; one of: {}", names.join(", "))
    })
}

#[derive(clap::Args, Debug)]
struct ScenarioArgs {
    /// A preset (straight-20, curve-15, tight-10) or a TOML file.
    #[arg(default_value = "curve-15")]
    scenario: String,
}

#[derive(clap::Args, Debug)]
struct ShmArgs {
    #[arg(long, default_value = "curve-15")]
    scenario: String,
}

#[derive(clap::Args, Debug)]
struct CompareArgs {
    /// Obstacle draws.
    #[arg(long, default_value_t = DEFAULT_DRAWS)]
    runs: usize,
    #[arg(long, default_value_t = DEFAULT_STUDY_SEED)]
    seed: u64,
    /// The initial condition and road (a preset or a TOML file); the obstacle is drawn per run.
    #[arg(long, default_value = "curve-15")]
    scenario: String,
    /// True road friction, uniform (default: the scenario's).
    #[arg(long)]
    mu_act: Option<f64>,
    #[command(flatten)]
    qp: QpSolverFlag,
    #[arg(long, default_value_t = DEFAULT_JOBS)]
    jobs: usize,
    /// Write runs.csv and summary.json into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
// the draws choose the study's runs only: given without --study they are a usage error, not ignored (clap
// counts a flag as given only when it is on the command line, not when it holds its default)
#[command(group(
    clap::ArgGroup::new("study_draws")
        .args(["runs_per_cell", "seed", "jobs"])
        .multiple(true)
        .requires("study")
))]
struct FeasibilityArgs {
    #[command(flatten)]
    scenario: ScenarioFlags,
    #[arg(long, default_value = "saa-rti", value_parser = enum_parser::<Strategy>(Strategy::NAMES))]
    strategy: Strategy,
    /// Diagnose every run of the default Monte Carlo study instead of one run: the split per road and
    /// strategy; --runs-per-cell, --seed and --jobs choose its draws, --qp-solver applies, and the one
    /// run's flags (--scenario, --mu-act, --obstacle-ds, --obstacle-d, --strategy) are refused with it.
    #[arg(long, conflicts_with_all = ["scenario", "mu_act", "obstacle_ds", "obstacle_d", "strategy"])]
    study: bool,
    #[command(flatten)]
    draws: StudyDrawFlags,
    /// Print the diagnosis as one JSON object on the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct LocalMinimaArgs {
    #[command(flatten)]
    qp: QpSolverFlag,
    /// Obstacle distance ahead, m (default: the paper's 14).
    #[arg(long)]
    obstacle_ds: Option<f64>,
    /// Obstacle lateral offset, m (default: the paper's 0.5).
    #[arg(long, allow_hyphen_values = true)]
    obstacle_d: Option<f64>,
    /// Scan obstacle offsets and distances by the rule of `studies::experiments::local_minima_scan` for the
    /// nearest situation where the converged SQP from each side ends without slack, and run the experiment
    /// there; the JSON then also holds `scan` (every point looked at).
    #[arg(long, conflicts_with_all = ["obstacle_ds", "obstacle_d"])]
    scan: bool,
    /// Write summary.json and local_minima.svg into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// Obstacle draws of a study when not given: per cell for `montecarlo`, `merge` and `feasibility --study`,
/// in all for `compare-sss`.
const DEFAULT_DRAWS: usize = 100;
/// Seed of a study's draws when not given.
const DEFAULT_STUDY_SEED: u64 = 2019;
/// Worker threads of a study when not given (0: all cores).
const DEFAULT_JOBS: usize = 0;

/// The draws of the Monte Carlo study and the threads that run them (`montecarlo`, `feasibility --study`).
#[derive(clap::Args, Debug)]
struct StudyDrawFlags {
    /// Obstacle draws per cell (initial condition x road x strategy).
    #[arg(long, default_value_t = DEFAULT_DRAWS)]
    runs_per_cell: usize,
    /// Seed of the draws.
    #[arg(long, default_value_t = DEFAULT_STUDY_SEED)]
    seed: u64,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = DEFAULT_JOBS)]
    jobs: usize,
}

impl StudyDrawFlags {
    /// The flags, or a usage error when they describe no study.
    fn checked(&self) -> Result<&Self, Failure> {
        if self.runs_per_cell == 0 {
            return Err(Failure::usage("--runs-per-cell must be at least 1"));
        }
        Ok(self)
    }
}

#[derive(clap::Args, Debug)]
struct MonteCarloArgs {
    #[command(flatten)]
    draws: StudyDrawFlags,
    /// Run only slice K of N of the draws (1-based), e.g. 2/4, or `auto`: K from the scheduler
    /// (SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX) and N from --shards; combine with `saarti merge`.
    #[arg(long)]
    shard: Option<String>,
    /// N of `--shard auto`: the number of tasks of the array job.
    #[arg(long)]
    shards: Option<usize>,
    /// A TOML scenario whose settings replace the defaults: weights, vehicle, discretization, sampler,
    /// checker, optimizer, Monte Carlo ranges and the rest (the initial conditions, roads and obstacles
    /// are the study's; scenarios/montecarlo/ has examples).
    #[arg(long)]
    base: Option<String>,
    #[command(flatten)]
    qp: QpSolverFlag,
    /// Write runs.csv, summary.json and table.txt into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct MergeArgs {
    /// Output folders of the shards (each holds runs.csv).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Draws per cell of the full study (checked against what the shards hold).
    #[arg(long, default_value_t = DEFAULT_DRAWS)]
    runs_per_cell: usize,
    #[arg(long, default_value_t = DEFAULT_STUDY_SEED)]
    seed: u64,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// An enum flag parsed by the enum's own `FromStr` (the names serde and the summaries use), with the names
/// listed in `--help`.
fn enum_parser<T>(names: &'static [&'static str]) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(names).try_map(|s: String| s.parse::<T>())
}

fn namespace_parser(text: &str) -> Result<Namespace, String> {
    Namespace::new(text).map_err(|e| e.to_string())
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioFlags,
    #[arg(long, default_value = "saa-rti", value_parser = enum_parser::<Strategy>(Strategy::NAMES))]
    strategy: Strategy,
    #[arg(long, default_value = "inproc", value_parser = enum_parser::<Mode>(Mode::NAMES))]
    mode: Mode,
    #[arg(long, default_value = "lockstep", value_parser = enum_parser::<Clock>(Clock::NAMES))]
    clock: Clock,
    #[command(flatten)]
    pipeline: PipelineFlags,
    /// Real-time options of a vehicle computer: each stage (in process: each tick-pool worker) pinned to a
    /// core and SCHED_FIFO where permitted (a warning where not), and a bounded spin before blocking on a
    /// wake-up.
    #[arg(long)]
    rt: bool,
    /// Wait for this many extra readers of optimizer/plan (e.g. the Python example) before starting (ipc mode).
    #[arg(long, default_value_t = 0)]
    observers: usize,
    /// Faults to inject (ipc mode), comma-separated: kill:STAGE@T, term:STAGE@T, stall:STAGE@T+D,
    /// corrupt:SERVICE@T (T, D in seconds of run time; STAGE plant, publisher, sampler, checker, optimizer).
    #[arg(long, value_parser = parse_faults)]
    inject: Option<FaultList>,
    /// Whether --out also writes run.mcap (the recording for Foxglove and `saarti replay`).
    #[arg(long, value_enum, default_value = "on")]
    mcap: OnOff,
}

/// The faults of one `--inject` flag (one value for clap, a list for the run).
#[derive(Debug, Clone)]
struct FaultList(Vec<runtime::fault::Fault>);

fn parse_faults(text: &str) -> Result<FaultList, String> {
    runtime::fault::Fault::parse_list(text)
        .map(FaultList)
        .map_err(|e| e.to_string())
}

/// An error that ends the program; [`Failure::code`] is its exit code.
#[derive(Debug, thiserror::Error)]
enum Failure {
    /// Bad flags or bad input files: exit code 2.
    #[error("{0}")]
    Usage(String),
    #[error("scenario: {0}")]
    Scenario(#[from] runtime::scenario::ScenarioError),
    #[error("scenario: {0}")]
    Config(#[from] model::ConfigError),
    #[error(transparent)]
    Run(#[from] runtime::RunError),
    #[error(transparent)]
    Study(#[from] studies::StudyError),
    #[error(transparent)]
    Output(#[from] studies::output::OutputError),
    #[error("record: {0}")]
    Live(#[from] studies::live::LiveError),
    #[error("replay: {0}")]
    Recording(#[from] studies::recording::read::ReadError),
    #[error("replay: {0}")]
    Replay(#[from] studies::replay::ReplayError),
    /// A replay that ran and found a tick whose plan differs: exit code 1.
    #[error("replay: {0}")]
    Differs(String),
    #[error("cannot encode the result as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl Failure {
    fn usage(message: impl Into<String>) -> Self {
        Failure::Usage(message.into())
    }

    fn code(&self) -> u8 {
        match self {
            Failure::Usage(_) | Failure::Scenario(_) | Failure::Config(_) => 2,
            Failure::Recording(_) | Failure::Replay(_) => 2,
            Failure::Live(e) if e.is_bad_input() => 2,
            Failure::Study(e) if e.is_bad_input() => 2,
            // a scenario whose numbers pass validation but describe no steady cornering is still bad input
            Failure::Run(e) if e.is_bad_scenario() => 2,
            _ => 1,
        }
    }
}

fn main() -> ExitCode {
    stage_cli::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => match run(args) {
            // a run that ended early still printed its summary; its end is the exit code
            Ok(Some(code)) => return ExitCode::from(code),
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        },
        Command::Montecarlo(args) => montecarlo(args),
        Command::Merge(args) => merge(args),
        Command::CompareSss(args) => compare_sss(args),
        Command::LocalMinima(args) => local_minima(args),
        Command::Feasibility(args) => feasibility(args),
        Command::Shm(args) => shm(args),
        Command::Scenario(args) => scenario(args),
        Command::Layouts => layouts(),
        Command::Record(args) => record(args),
        Command::Replay(args) => replay(args),
        Command::Soak(args) => match soak(args) {
            Ok(Some(code)) => return ExitCode::from(code),
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        },
        Command::Flood(args) => flood(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("saarti: {f}");
            ExitCode::from(f.code())
        }
    }
}

/// The scenario the flags describe, validated.
fn scenario_of(args: &ScenarioFlags) -> Result<Scenario, Failure> {
    use model::error::check;
    let mut scenario = Scenario::load(&args.scenario)?;
    args.qp.apply(&mut scenario);
    if let Some(mu) = args.mu_act {
        check::friction("--mu-act", mu)?;
        scenario.friction = plant::FrictionMap::uniform(mu);
    }
    if args.obstacle_ds.is_some() || args.obstacle_d.is_some() {
        let ds = args
            .obstacle_ds
            .or(scenario.obstacles.first().map(|o| o.ds))
            .unwrap_or(15.0);
        let d = args
            .obstacle_d
            .or(scenario.obstacles.first().map(|o| o.d))
            .unwrap_or(0.0);
        check::non_negative("--obstacle-ds", ds)?;
        check::finite("--obstacle-d", d)?;
        let radius = scenario.obstacles.first().map_or(1.0, |o| o.radius);
        scenario.obstacles = vec![runtime::scenario::ObstacleSpec { ds, d, radius }];
    }
    scenario.validate()?;
    Ok(scenario)
}

/// Turn raw flags into a validated scenario and options.
fn run_settings(args: &RunArgs) -> Result<(Scenario, RunOptions), Failure> {
    let scenario = scenario_of(&args.scenario)?;
    // the plan service keeps spare reader slots beyond the plant, the sampler and the recorder
    let free_slots = msg::Topic::Plan.qos().max_subscribers - 3;
    if args.observers > free_slots {
        return Err(Failure::usage(format!(
            "--observers: the plan service has room for {free_slots} observers, asked for {}",
            args.observers
        )));
    }
    let faults = args.inject.clone().map(|f| f.0).unwrap_or_default();
    if !faults.is_empty() && args.mode != Mode::Ipc {
        return Err(Failure::usage(
            "--inject needs --mode ipc: faults hit stage processes",
        ));
    }
    let horizon = scenario.termination.max_time;
    if let Some(f) = faults.iter().find(|f| f.at > horizon) {
        return Err(Failure::usage(format!(
            "--inject `{f}`: at {} s is after the scenario's end ({horizon} s)",
            f.at
        )));
    }
    let options = RunOptions {
        strategy: args.strategy,
        mode: args.mode,
        clock: args.clock,
        namespace: args.pipeline.namespace.clone(),
        waiting: args.pipeline.waiting(),
        observers: args.observers,
        faults,
        on_failure: args.pipeline.on_failure,
        rt: args.rt,
        soak: None,
    };
    Ok((scenario, options))
}

/// Run one scenario. `Some(code)` when the run ended early (failed: 1, interrupted: 130 / 143) after its
/// summary and files were written.
fn run(args: RunArgs) -> Result<Option<u8>, Failure> {
    let (scenario, options) = run_settings(&args)?;
    let sink = records_sink(args.pipeline.out.as_deref(), studies::output::prepare_run_dir)?;
    let outcome = runtime::run_with(&scenario, &options, sink)?;
    if let Some(dir) = &args.pipeline.out {
        studies::output::write_run(dir, &scenario, &options, &outcome)?;
        if args.mcap == OnOff::On {
            studies::recording::write_run_mcap(dir, &scenario, &options, &outcome)?;
        }
        tracing::info!(dir = %dir.display(), "wrote records, timings, summary, picture and recording");
    }
    let summary = &outcome.summary;
    outln!("{}", summary.human());
    if args.pipeline.json {
        outln!("{}", serde_json::to_string(summary)?);
    }
    Ok(early_end_code(
        summary.end,
        summary.signal,
        &summary.failure,
        "run",
    ))
}

/// The sink of `records.csv` in `dir`, prepared by `prepare` before the run (the folder is checked and the
/// file opened first, so a finished run cannot lose its files), and the SIGINT / SIGTERM handler that ends
/// the run cleanly with what was recorded.
fn records_sink(
    dir: Option<&std::path::Path>,
    prepare: fn(&std::path::Path) -> Result<studies::output::CsvRecordSink, studies::output::OutputError>,
) -> Result<Option<Box<dyn runtime::record::RecordSink>>, Failure> {
    let sink = match dir {
        Some(dir) => Some(prepare(dir).map_err(|e| Failure::usage(e.to_string()))?),
        None => None,
    };
    transport::install_termination_handler();
    Ok(sink.map(|s| Box::new(s) as Box<dyn runtime::record::RecordSink>))
}

/// The exit code of a run or soak that ended early: 1 when it failed, 128 + the signal (130 for SIGINT, 143
/// for SIGTERM) when it was interrupted; `None` otherwise.
fn early_end_code(end: End, signal: Option<i32>, failure: &str, what: &str) -> Option<u8> {
    match end {
        End::Failed => {
            eprintln!("saarti: the {what} failed: {failure}");
            Some(1)
        }
        End::Interrupted => Some(128 + signal.unwrap_or(2).clamp(1, 64) as u8),
        _ => None,
    }
}

fn base_scenario(base: Option<&str>) -> Result<Scenario, Failure> {
    match base {
        Some(path) => Ok(Scenario::load(path)?),
        None => Ok(Scenario::default()),
    }
}

fn print_table(table: &studies::montecarlo::Table, json: bool) -> Result<(), Failure> {
    out!("{}", table.render());
    if json {
        outln!("{}", serde_json::to_string(table)?);
    }
    Ok(())
}

fn montecarlo(args: MonteCarloArgs) -> Result<(), Failure> {
    use studies::montecarlo::{Shard, execute_all, table_specs, tabulate, write_study};
    let draws = args.draws.checked()?;
    let shard = match (args.shard.as_deref(), args.shards) {
        (Some("auto"), Some(n)) => Some(Shard::from_scheduler(n, |name| std::env::var(name).ok())?),
        (Some("auto"), None) => return Err(Failure::usage("--shard auto needs --shards N")),
        (_, Some(_)) => return Err(Failure::usage("--shards goes with --shard auto")),
        (Some(text), None) => Some(Shard::parse(text)?),
        (None, None) => None,
    };
    if let Some(s) = shard {
        tracing::info!(shard = s.index, of = s.count, "Monte Carlo shard");
    }
    let mut base = base_scenario(args.base.as_deref())?;
    args.qp.apply(&mut base);
    let specs = table_specs(&base, draws.runs_per_cell, draws.seed, shard);
    tracing::info!(runs = specs.len(), jobs = draws.jobs, "Monte Carlo study");
    let started = std::time::Instant::now();
    let rows = execute_all(&base, &specs, draws.jobs)?;
    tracing::info!(seconds = started.elapsed().as_secs_f64(), "runs done");
    let table = tabulate(&rows, draws.runs_per_cell, draws.seed);
    if let Some(dir) = &args.out {
        write_study(dir, &rows, &table)?;
        let base_toml = toml::to_string(&base).map_err(|e| Failure::usage(format!("--base: {e}")))?;
        let part = shard.map_or((1, 1), |s| (s.index, s.count));
        studies::manifest::Manifest::new(&base_toml, draws.seed, draws.runs_per_cell, part).write(dir)?;
    }
    print_table(&table, args.json)
}

fn merge(args: MergeArgs) -> Result<(), Failure> {
    use studies::montecarlo::{read_rows, tabulate, write_study};
    let dirs: Vec<&std::path::Path> = args.dirs.iter().map(|d| d.as_path()).collect();
    // shards of one study only: the same seed, draws, base scenario and program
    studies::manifest::check_shards(&dirs, args.seed, args.runs_per_cell)?;
    let rows = read_rows(&dirs)?;
    // the merged table is the full study's only when the shards hold every draw of it exactly once
    if let Some(r) = rows.iter().find(|r| r.draw >= args.runs_per_cell) {
        return Err(Failure::usage(format!(
            "draw {} of {} / {} / {} is beyond --runs-per-cell {}",
            r.draw, r.initial_condition, r.road, r.strategy, args.runs_per_cell
        )));
    }
    let expected = 3 * 2 * 2 * args.runs_per_cell;
    if rows.len() != expected {
        return Err(Failure::usage(format!(
            "the shards hold {} runs, the study with --runs-per-cell {} has {expected}: a shard is missing",
            rows.len(),
            args.runs_per_cell
        )));
    }
    let table = tabulate(&rows, args.runs_per_cell, args.seed);
    if let Some(dir) = &args.out {
        write_study(dir, &rows, &table)?;
    }
    print_table(&table, args.json)
}

fn write_json(dir: &std::path::Path, name: &str, value: &impl serde::Serialize) -> Result<(), Failure> {
    studies::output::ensure_dir(dir)?;
    let text = serde_json::to_string_pretty(value)?;
    Ok(studies::output::write_text(&dir.join(name), &(text + "\n"))?)
}

fn compare_sss(args: CompareArgs) -> Result<(), Failure> {
    if args.runs == 0 {
        return Err(Failure::usage("--runs must be at least 1"));
    }
    let mut base = Scenario::load(&args.scenario)?;
    args.qp.apply(&mut base);
    if let Some(mu) = args.mu_act {
        model::error::check::friction("--mu-act", mu)?;
        base.friction = plant::FrictionMap::uniform(mu);
    }
    let (comparison, rows) = studies::experiments::compare_sss(&base, args.runs, args.seed, args.jobs)?;
    if let Some(dir) = &args.out {
        write_json(dir, "summary.json", &comparison)?;
        studies::output::write_csv(&dir.join("runs.csv"), &rows)?;
    }
    out!("{}", comparison.render());
    if args.json {
        outln!("{}", serde_json::to_string(&comparison)?);
    }
    Ok(())
}

fn feasibility(args: FeasibilityArgs) -> Result<(), Failure> {
    let scenario = scenario_of(&args.scenario)?;
    if args.study {
        let mut base = Scenario::default();
        args.scenario.qp.apply(&mut base);
        let draws = args.draws.checked()?;
        let cells = studies::feasibility::diagnose_study(&base, draws.runs_per_cell, draws.seed, draws.jobs)?;
        for c in &cells {
            outln!(
                "{} {}: {} ticks, {} without a feasible candidate: {} the sampler missed, {} none found ({} of \
                 them with a zero-slack SQP plan whose roll-out the checker refused); accident-free runs: {} \
                 ticks, {} without, {} missed",
                c.road,
                c.strategy,
                c.ticks,
                c.infeasible_ticks,
                c.sampler_missed,
                c.none_found,
                c.refused_rollouts,
                c.accident_free_ticks,
                c.accident_free_infeasible_ticks,
                c.accident_free_sampler_missed
            );
        }
        if args.json {
            outln!("{}", serde_json::json!({ "cells": cells }));
        }
        return Ok(());
    }
    let options = RunOptions::inproc(args.strategy);
    let diagnosis = studies::feasibility::diagnose_run(&scenario, &options)?;
    for t in &diagnosis.per_tick {
        outln!(
            "tick {:>3} ({:.1} s, {:.2} m/s): {} of {} candidates feasible; {} ({} guesses, smallest slack {:.4})",
            t.tick,
            t.time,
            t.vx,
            t.feasible_candidates,
            t.candidates,
            if t.exists {
                "a feasible trajectory exists: the sampler missed it".to_string()
            } else if t.rollout_reasons != 0 {
                format!(
                    "none found (a zero-slack SQP plan's roll-out refused: {})",
                    studies::feasibility::reason_names(t.rollout_reasons)
                )
            } else {
                "none found".to_string()
            },
            t.guesses,
            t.smallest_slack
        );
    }
    outln!(
        "{} ({}): {} ticks, {} without a feasible candidate: {} the sampler missed, {} with none found ({} \
         with a zero-slack SQP plan whose roll-out the checker refused)",
        diagnosis.scenario,
        diagnosis.strategy,
        diagnosis.ticks,
        diagnosis.infeasible_ticks,
        diagnosis.sampler_missed,
        diagnosis.none_found,
        diagnosis.refused_rollouts
    );
    if args.json {
        outln!("{}", serde_json::to_string(&diagnosis)?);
    }
    Ok(())
}

fn local_minima(args: LocalMinimaArgs) -> Result<(), Failure> {
    let mut scenario = studies::experiments::local_minima_scenario();
    args.qp.apply(&mut scenario);
    for (value, field) in [
        (args.obstacle_ds, "--obstacle-ds"),
        (args.obstacle_d, "--obstacle-d"),
    ] {
        if value.is_some_and(|v| !v.is_finite()) {
            return Err(Failure::usage(format!("{field} must be a finite number")));
        }
    }
    if let Some(ds) = args.obstacle_ds {
        scenario.obstacles[0].ds = ds;
    }
    if let Some(d) = args.obstacle_d {
        scenario.obstacles[0].d = d;
    }
    let (scan, outcome) = if args.scan {
        let (points, chosen) = studies::experiments::local_minima_scan(&scenario)?;
        for p in &points {
            outln!(
                "scan: obstacle {:.0} m ahead at d = {:.2} m: SQP left J = {:.3} (slack {:.4}), right J = {:.3} (slack {:.4})",
                p.obstacle_ds,
                p.obstacle_d,
                p.sqp_left,
                p.sqp_left_slack,
                p.sqp_right,
                p.sqp_right_slack
            );
        }
        let Some(outcome) = chosen else {
            return Err(Failure::usage(
                "the scan found no situation where the converged SQP from both sides ends without slack"
                    .to_string(),
            ));
        };
        (Some(points), outcome)
    } else {
        (None, studies::experiments::local_minima(&scenario)?)
    };
    if let Some(dir) = &args.out {
        write_json(dir, "summary.json", &outcome.result)?;
        studies::output::write_text(&dir.join("local_minima.svg"), &outcome.picture)?;
    }
    out!("{}", outcome.result.render());
    if args.json {
        let mut json = serde_json::to_value(&outcome.result)?;
        if let (Some(points), Some(object)) = (scan, json.as_object_mut()) {
            object.insert("scan".into(), serde_json::to_value(points)?);
        }
        outln!("{}", serde_json::to_string(&json)?);
    }
    Ok(())
}

fn layouts() -> Result<(), Failure> {
    outln!(
        "# saarti payload layouts (msg::LAYOUT_VERSION {})\n\nEvery struct is `#[repr(C)]`, little endian on \
         the machines saarti runs on; bytes between fields are padding.\n",
        msg::LAYOUT_VERSION
    );
    out!("{}", msg::layout::layouts_markdown());
    outln!("# Service attributes (`<run id>`: the run's random id)\n");
    out!("{}", transport::service_attributes_markdown());
    Ok(())
}

fn shm(args: ShmArgs) -> Result<(), Failure> {
    let scenario = Scenario::load(&args.scenario)?;
    let batches = runtime::stages::BatchPlan::of(&scenario);
    let batch = transport::BatchConfig::new(batches.per_batch);
    outln!(
        "QoS and preallocated shared memory per publisher, {} candidates per tick in batches of {} (namespace <ns>):\n",
        batches.total,
        batch.max_slice_len
    );
    out!("{}", transport::qos_table_markdown(batch));
    let total = transport::pipeline_memory(batch);
    outln!(
        "\ntotal per pipeline (telemetry has one publisher per stage): {total} B ({:.1} MiB)",
        total as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

fn scenario(args: ScenarioArgs) -> Result<(), Failure> {
    let scenario = Scenario::load(&args.scenario)?;
    let text =
        toml::to_string(&scenario).map_err(|e| Failure::usage(format!("cannot print the scenario: {e}")))?;
    out!("{text}");
    Ok(())
}

fn record(args: RecordArgs) -> Result<(), Failure> {
    let scenario = scenario_of(&args.scenario)?;
    let timeout = std::time::Duration::from_secs(args.timeout);
    tracing::info!(namespace = %args.namespace, "waiting for the pipeline's services");
    let recording = studies::live::record_live(&scenario, &args.namespace, timeout)?;
    let info = studies::recording::RunInfo {
        strategy: args.strategy,
        mode: Mode::Ipc,
        clock: args.clock,
        namespace: args.namespace.to_string(),
        source: "saarti record".into(),
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        studies::output::ensure_dir(dir)?;
    }
    studies::output::write_atomically(&args.out, |tmp| {
        studies::recording::write_mcap(
            tmp,
            &studies::recording::RunData {
                scenario: &scenario,
                info: &info,
                records: &recording.records,
                timings: &recording.timings,
                messages: &recording.messages,
            },
        )
    })?;
    outln!(
        "recorded {} ticks of namespace {} into {}",
        recording.records.len(),
        args.namespace,
        args.out.display()
    );
    Ok(())
}

fn replay(args: ReplayArgs) -> Result<(), Failure> {
    let recorded = studies::recording::read::read_recording(&args.file)?;
    let report = studies::replay::replay(&recorded)?;
    let file = args.file.display();
    match &report.first_difference {
        None => outln!(
            "{file}: {} ticks replayed, every warm start and plan reproduced bit for bit{}",
            report.checked,
            if report.unchecked.is_empty() {
                String::new()
            } else {
                format!(
                    " ({} realtime ticks after a late plan left unchecked: {:?})",
                    report.unchecked.len(),
                    report.unchecked
                )
            }
        ),
        Some(d) => outln!("{file}: tick {} differs: {}", d.tick, d.what),
    }
    if args.json {
        let value = serde_json::json!({
            "file": args.file.display().to_string(),
            "checked": report.checked,
            "unchecked": report.unchecked,
            "reproduced": report.first_difference.is_none(),
            "first_difference": report.first_difference.as_ref().map(|d| serde_json::json!({
                "tick": d.tick,
                "what": d.what,
            })),
        });
        outln!("{}", serde_json::to_string(&value)?);
    }
    match report.first_difference {
        None => Ok(()),
        Some(d) => Err(Failure::Differs(format!(
            "tick {} of {file} is not reproduced: {}",
            d.tick, d.what
        ))),
    }
}

/// The soak's scenario and options from its flags, validated (exit 2 naming the flag otherwise).
fn soak_settings(args: &SoakArgs) -> Result<(Scenario, runtime::soak::SoakOptions), Failure> {
    use runtime::soak::SoakOptions;
    let mut scenario = Scenario::load(&args.scenario)?;
    args.qp.apply(&mut scenario);
    if let Some(ts) = args.ts {
        model::error::check::in_range("--ts", ts, 1e-3, 1.0)?;
        scenario.discretization.ts = ts;
    }
    scenario.validate()?;
    let faults = match &args.inject {
        Some(text) => SoakOptions::parse_faults(text).map_err(|e| Failure::usage(e.to_string()))?,
        None => Vec::new(),
    };
    let options = SoakOptions {
        seconds: args.seconds,
        fault_every: args.fault_every,
        faults,
        seed: args.seed,
        run: RunOptions {
            clock: args.clock,
            waiting: args.pipeline.waiting(),
            on_failure: args.pipeline.on_failure,
            ..RunOptions::ipc(args.strategy, args.pipeline.namespace.clone())
        },
    };
    options
        .validate(scenario.discretization.ts)
        .map_err(|e| Failure::usage(e.to_string()))?;
    Ok((scenario, options))
}

/// `saarti soak`. `Some(code)` when it ended early (failed: 1, interrupted: 130 / 143) after its summary
/// was written.
fn soak(args: SoakArgs) -> Result<Option<u8>, Failure> {
    let (scenario, options) = soak_settings(&args)?;
    let sink = records_sink(args.pipeline.out.as_deref(), studies::output::prepare_soak_dir)?;
    let summary = runtime::soak::run_soak(&scenario, &options, sink)?;
    if let Some(dir) = &args.pipeline.out {
        write_json(dir, "summary.json", &summary)?;
    }
    outln!("{}", summary.human());
    if args.pipeline.json {
        outln!("{}", serde_json::to_string(&summary)?);
    }
    Ok(early_end_code(
        summary.end,
        summary.signal,
        &summary.failure,
        "soak",
    ))
}

fn flood(args: FloodArgs) -> Result<(), Failure> {
    if !args.seconds.is_finite() || args.seconds <= 0.0 || args.seconds > runtime::soak::MAX_SECONDS {
        return Err(Failure::usage(format!(
            "--seconds {}: expected a duration in (0, {}] s",
            args.seconds,
            runtime::soak::MAX_SECONDS
        )));
    }
    if args.rate == 0 || args.rate > 1_000_000 {
        return Err(Failure::usage(format!(
            "--rate {}: expected 1..=1000000 messages a second",
            args.rate
        )));
    }
    let report = transport::flood(
        &args.namespace,
        args.rate,
        std::time::Duration::from_secs_f64(args.seconds),
    )
    .map_err(|e| Failure::usage(format!("flood: {e}")))?;
    outln!(
        "flood {}/{}: sent {} messages of 4 KiB, read {}",
        args.namespace,
        transport::FLOOD_SERVICE,
        report.sent,
        report.received
    );
    Ok(())
}
