//! `saarti`: the command-line front end. Parsing happens in two stages (raw flags, then validated
//! settings); errors in flags or scenario files end the program with exit code 2 and a message naming what
//! is wrong. Progress and logs go to stderr through tracing; stdout holds the result (with `--json`, the last
//! line is one JSON object).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use saarti::run::{Clock, Mode, RunOptions};
use saarti::scenario::Scenario;
use saarti::strategy::Strategy;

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
    /// The QoS of every service and the shared memory each publisher preallocates, for a scenario.
    Shm(ShmArgs),
    /// Print a scenario (a preset or a file) with every number, as TOML to start a scenario file from.
    Scenario(ScenarioArgs),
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
    #[arg(long, default_value_t = 100)]
    runs: usize,
    #[arg(long, default_value_t = 2019)]
    seed: u64,
    /// The initial condition and road (a preset or a TOML file); the obstacle is drawn per run.
    #[arg(long, default_value = "curve-15")]
    scenario: String,
    /// True road friction, uniform (default: the scenario's).
    #[arg(long)]
    mu_act: Option<f64>,
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Write runs.csv and summary.json into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct LocalMinimaArgs {
    /// Write summary.json and local_minima.svg into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct MonteCarloArgs {
    /// Obstacle draws per cell (initial condition x road x strategy).
    #[arg(long, default_value_t = 100)]
    runs_per_cell: usize,
    #[arg(long, default_value_t = 2019)]
    seed: u64,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Run only slice K of N of the draws (1-based), e.g. 2/4; combine the outputs with `saarti merge`.
    #[arg(long)]
    shard: Option<String>,
    /// A TOML scenario whose weights, vehicle and Monte Carlo ranges replace the defaults (the initial
    /// conditions, roads and obstacles are the study's).
    #[arg(long)]
    base: Option<String>,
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
    #[arg(long, default_value_t = 100)]
    runs_per_cell: usize,
    #[arg(long, default_value_t = 2019)]
    seed: u64,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum StrategyArg {
    SaaRti,
    NonAdaptive,
    SssMpc,
}

impl From<StrategyArg> for Strategy {
    fn from(s: StrategyArg) -> Self {
        match s {
            StrategyArg::SaaRti => Strategy::SaaRti,
            StrategyArg::NonAdaptive => Strategy::NonAdaptive,
            StrategyArg::SssMpc => Strategy::SssMpc,
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum ModeArg {
    Inproc,
    Ipc,
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum ClockArg {
    Lockstep,
    Realtime,
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// A named initial condition (straight-20, curve-15, tight-10) or a TOML scenario file.
    #[arg(long, default_value = "curve-15")]
    scenario: String,
    /// True road friction, uniform along the road (wet 0.55, dry 0.95); overrides the scenario's map.
    #[arg(long)]
    mu_act: Option<f64>,
    #[arg(long, value_enum, default_value = "saa-rti")]
    strategy: StrategyArg,
    /// Distance of the obstacle ahead of the start, m (replaces the scenario's obstacles by one).
    #[arg(long)]
    obstacle_ds: Option<f64>,
    /// Lateral offset of that obstacle, m (positive left).
    #[arg(long)]
    obstacle_d: Option<f64>,
    #[arg(long, value_enum, default_value = "inproc")]
    mode: ModeArg,
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// iceoryx2 namespace of the pipeline's services (ipc mode).
    #[arg(long, default_value = "saarti")]
    namespace: String,
    /// Busy-poll instead of waiting on events (for isolated cores; ipc mode).
    #[arg(long)]
    spin: bool,
    /// Wait for this many extra readers of optimizer/plan (e.g. the Python example) before starting (ipc mode).
    #[arg(long, default_value_t = 0)]
    observers: usize,
    /// Write the per-tick records, timings, the summary and a picture of the run into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object on the last line of stdout.
    #[arg(long)]
    json: bool,
}

/// An error that ends the program, with its exit code.
struct Failure {
    code: u8,
    message: String,
}

impl Failure {
    fn usage(message: impl Into<String>) -> Self {
        Self {
            code: 2,
            message: message.into(),
        }
    }

    fn runtime(message: impl Into<String>) -> Self {
        Self {
            code: 1,
            message: message.into(),
        }
    }
}

fn main() -> ExitCode {
    saarti::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(args),
        Command::Montecarlo(args) => montecarlo(args),
        Command::Merge(args) => merge(args),
        Command::CompareSss(args) => compare_sss(args),
        Command::LocalMinima(args) => local_minima(args),
        Command::Shm(args) => shm(args),
        Command::Scenario(args) => scenario(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("saarti: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// Turn raw flags into a validated scenario and options.
fn run_settings(args: &RunArgs) -> Result<(Scenario, RunOptions), Failure> {
    let mut scenario = Scenario::load(&args.scenario).map_err(|e| Failure::usage(e.to_string()))?;
    if let Some(mu) = args.mu_act {
        model::error::check::friction("--mu-act", mu).map_err(|e| Failure::usage(e.to_string()))?;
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
        model::error::check::non_negative("--obstacle-ds", ds).map_err(|e| Failure::usage(e.to_string()))?;
        model::error::check::finite("--obstacle-d", d).map_err(|e| Failure::usage(e.to_string()))?;
        let radius = scenario.obstacles.first().map_or(1.0, |o| o.radius);
        scenario.obstacles = vec![saarti::scenario::ObstacleSpec { ds, d, radius }];
    }
    scenario
        .validate()
        .map_err(|e| Failure::usage(format!("scenario: {e}")))?;
    let namespace = model::ipc::Namespace::new(&args.namespace)
        .map_err(|e| Failure::usage(format!("--namespace: {e}")))?;
    // the plan service keeps two reader slots beyond the plant and the sampler
    let free_slots = model::ipc::Topic::Plan.qos().max_subscribers - 2;
    if args.observers > free_slots {
        return Err(Failure::usage(format!(
            "--observers: the plan service has room for {free_slots} observers, asked for {}",
            args.observers
        )));
    }
    let options = RunOptions {
        strategy: args.strategy.into(),
        mode: match args.mode {
            ModeArg::Inproc => Mode::Inproc,
            ModeArg::Ipc => Mode::Ipc,
        },
        clock: match args.clock {
            ClockArg::Lockstep => Clock::Lockstep,
            ClockArg::Realtime => Clock::Realtime,
        },
        namespace,
        spin: args.spin,
        observers: args.observers,
    };
    Ok((scenario, options))
}

fn run(args: RunArgs) -> Result<(), Failure> {
    let (scenario, options) = run_settings(&args)?;
    let outcome = saarti::run::run(&scenario, &options).map_err(|e| match e {
        // a scenario whose numbers pass validation but describe no steady cornering is still bad input
        saarti::run::RunError::Stage(_) => Failure::usage(format!("scenario: {e}")),
        other => Failure::runtime(other.to_string()),
    })?;
    if let Some(dir) = &args.out {
        saarti::output::write_run(dir, &scenario, &options, &outcome)
            .map_err(|e| Failure::runtime(e.to_string()))?;
        tracing::info!(dir = %dir.display(), "wrote records, timings, summary and picture");
    }
    let summary = &outcome.summary;
    println!("{}", summary.human());
    if args.json {
        println!(
            "{}",
            serde_json::to_string(summary).map_err(|e| Failure::runtime(e.to_string()))?
        );
    }
    Ok(())
}

fn base_scenario(base: Option<&str>) -> Result<Scenario, Failure> {
    match base {
        Some(path) => Scenario::load(path).map_err(|e| Failure::usage(e.to_string())),
        None => Ok(Scenario::default()),
    }
}

fn print_table(table: &saarti::montecarlo::Table, json: bool) -> Result<(), Failure> {
    print!("{}", table.render());
    if json {
        println!(
            "{}",
            serde_json::to_string(table).map_err(|e| Failure::runtime(e.to_string()))?
        );
    }
    Ok(())
}

fn montecarlo(args: MonteCarloArgs) -> Result<(), Failure> {
    use saarti::montecarlo::{Shard, execute_all, table_specs, tabulate, write_study};
    if args.runs_per_cell == 0 {
        return Err(Failure::usage("--runs-per-cell must be at least 1"));
    }
    let shard = args
        .shard
        .as_deref()
        .map(Shard::parse)
        .transpose()
        .map_err(Failure::usage)?;
    let base = base_scenario(args.base.as_deref())?;
    let specs = table_specs(&base, args.runs_per_cell, args.seed, shard);
    tracing::info!(runs = specs.len(), jobs = args.jobs, "Monte Carlo study");
    let started = std::time::Instant::now();
    let rows = execute_all(&base, &specs, args.jobs).map_err(Failure::runtime)?;
    tracing::info!(seconds = started.elapsed().as_secs_f64(), "runs done");
    let table = tabulate(&rows, args.runs_per_cell, args.seed);
    if let Some(dir) = &args.out {
        write_study(dir, &rows, &table).map_err(|e| Failure::runtime(e.to_string()))?;
    }
    print_table(&table, args.json)
}

fn merge(args: MergeArgs) -> Result<(), Failure> {
    use saarti::montecarlo::{read_rows, tabulate, write_study};
    let dirs: Vec<&std::path::Path> = args.dirs.iter().map(|d| d.as_path()).collect();
    let rows = read_rows(&dirs).map_err(Failure::usage)?;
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
        write_study(dir, &rows, &table).map_err(|e| Failure::runtime(e.to_string()))?;
    }
    print_table(&table, args.json)
}

fn write_json(dir: &std::path::Path, name: &str, value: &impl serde::Serialize) -> Result<(), Failure> {
    saarti::output::ensure_dir(dir).map_err(|e| Failure::runtime(e.to_string()))?;
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::runtime(e.to_string()))?;
    saarti::output::write_text(&dir.join(name), &(text + "\n")).map_err(|e| Failure::runtime(e.to_string()))
}

fn compare_sss(args: CompareArgs) -> Result<(), Failure> {
    if args.runs == 0 {
        return Err(Failure::usage("--runs must be at least 1"));
    }
    let mut base = Scenario::load(&args.scenario).map_err(|e| Failure::usage(e.to_string()))?;
    if let Some(mu) = args.mu_act {
        model::error::check::friction("--mu-act", mu).map_err(|e| Failure::usage(e.to_string()))?;
        base.friction = plant::FrictionMap::uniform(mu);
    }
    let (comparison, rows) =
        saarti::experiments::compare_sss(&base, args.runs, args.seed, args.jobs).map_err(Failure::runtime)?;
    if let Some(dir) = &args.out {
        write_json(dir, "summary.json", &comparison)?;
        saarti::output::write_csv(&dir.join("runs.csv"), &rows)
            .map_err(|e| Failure::runtime(e.to_string()))?;
    }
    print!("{}", comparison.render());
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&comparison).map_err(|e| Failure::runtime(e.to_string()))?
        );
    }
    Ok(())
}

fn local_minima(args: LocalMinimaArgs) -> Result<(), Failure> {
    let scenario = saarti::experiments::local_minima_scenario();
    let outcome = saarti::experiments::local_minima(&scenario).map_err(Failure::runtime)?;
    if let Some(dir) = &args.out {
        write_json(dir, "summary.json", &outcome.result)?;
        saarti::output::write_text(&dir.join("local_minima.svg"), &outcome.picture)
            .map_err(|e| Failure::runtime(e.to_string()))?;
    }
    print!("{}", outcome.result.render());
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&outcome.result).map_err(|e| Failure::runtime(e.to_string()))?
        );
    }
    Ok(())
}

fn shm(args: ShmArgs) -> Result<(), Failure> {
    let scenario = Scenario::load(&args.scenario).map_err(|e| Failure::usage(e.to_string()))?;
    let batch = saarti::process::batch_config(&scenario);
    println!(
        "QoS and preallocated shared memory per publisher, {} candidates per tick in batches of {} (namespace <ns>):\n",
        scenario.sampler.grid_size() + 1,
        batch.max_slice_len
    );
    print!("{}", model::ipc::qos_table_markdown(batch));
    let total: usize = model::ipc::memory_table(batch).iter().map(|(_, m)| m.bytes).sum();
    println!(
        "\ntotal per pipeline: {total} B ({:.1} MiB)",
        total as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

fn scenario(args: ScenarioArgs) -> Result<(), Failure> {
    let scenario = Scenario::load(&args.scenario).map_err(|e| Failure::usage(e.to_string()))?;
    let text = toml::to_string(&scenario).map_err(|e| Failure::runtime(e.to_string()))?;
    print!("{text}");
    Ok(())
}
