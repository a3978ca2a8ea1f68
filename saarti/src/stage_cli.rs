//! The command line of the five stage binaries (`plant`, `publisher`, `sampler`, `checker`, `optimizer`):
//! parse the flags the runner passes, build the settings, run the stage, map errors to exit codes (2 for
//! bad flags or a bad scenario, 1 for a failure of the run). Each binary is `stage_cli::main(StageId::..)`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use msg::StageId;
use runtime::options::{Clock, Strategy, Waiting};
use runtime::process::{ProcessError, StageSettings, die_with_parent, run_stage};
use runtime::scenario::Scenario;
use transport::{Namespace, RunIdentity};

/// Flags every stage process takes (the runner passes them).
#[derive(Parser, Debug)]
struct StageArgs {
    /// The resolved scenario, as TOML (the runner writes it).
    #[arg(long)]
    scenario: PathBuf,
    #[arg(long, default_value = "saa-rti", value_parser = parse::<Strategy>)]
    strategy: Strategy,
    #[arg(long, default_value = "saarti", value_parser = parse::<Namespace>)]
    namespace: Namespace,
    #[arg(long, default_value = "lockstep", value_parser = parse::<Clock>)]
    clock: Clock,
    #[arg(long)]
    spin: bool,
    /// Pin to a core, SCHED_FIFO where permitted, a bounded spin before blocking.
    #[arg(long)]
    rt: bool,
    /// Extra readers of `optimizer/plan` (observers such as the Python example) to wait for before starting.
    #[arg(long, default_value_t = 0)]
    observers: usize,
    /// The run whose services to open (the runner created them); without it the stage opens or creates
    /// whatever it finds (a stage started by hand).
    #[arg(long, value_parser = parse_run_id)]
    run_id: Option<RunIdentity>,
    /// The supervisor restarted this stage: take up the run from what the services hold.
    #[arg(long)]
    restart: bool,
    /// Send one corrupt message on the stage's output service at each of these ticks, comma-separated (fault
    /// injection).
    #[arg(long, value_delimiter = ',')]
    corrupt_at: Vec<u64>,
    /// The runner's pid: end when it is gone.
    #[arg(long)]
    parent_pid: Option<u32>,
    /// A soak (plant and publisher): SEED:TICKS, episodes back to back until tick TICKS.
    #[arg(long, value_parser = runtime::soak::SoakStage::parse)]
    soak: Option<runtime::soak::SoakStage>,
    /// With --soak, for a restarted stage: EPISODE@START_TICK, the episode under way.
    #[arg(long, requires = "soak")]
    episode: Option<String>,
}

fn parse_run_id(text: &str) -> Result<RunIdentity, String> {
    RunIdentity::new(text).map_err(|e| e.to_string())
}

fn parse<T: std::str::FromStr>(text: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    text.parse().map_err(|e: T::Err| e.to_string())
}

/// `main` of a stage binary. Exit codes: 0 at the run's end, 2 for bad flags or a bad scenario, 130 / 143
/// when SIGINT / SIGTERM stopped it, 1 for any other failure.
pub fn main(stage: StageId) -> ExitCode {
    init_logging();
    let args = match StageArgs::try_parse() {
        Ok(args) => args,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(2);
        }
    };
    // before anything else: a stage of a run never outlives its runner
    if let Some(parent) = args.parent_pid
        && let Err(e) = die_with_parent(parent)
    {
        eprintln!("{stage}: {e}");
        return ExitCode::from(1);
    }
    transport::install_termination_handler();
    let text = match std::fs::read_to_string(&args.scenario) {
        Ok(text) => text,
        Err(e) => {
            eprintln!("{stage}: cannot read {}: {e}", args.scenario.display());
            return ExitCode::from(2);
        }
    };
    let scenario = match Scenario::from_toml(&text) {
        Ok(scenario) => scenario,
        Err(e) => {
            eprintln!("{stage}: {e}");
            return ExitCode::from(2);
        }
    };
    let settings = StageSettings {
        scenario,
        strategy: args.strategy,
        namespace: args.namespace,
        clock: args.clock,
        waiting: if args.spin { Waiting::Spin } else { Waiting::Event },
        rt: args.rt,
        observers: args.observers,
        run: args.run_id,
        restart: args.restart,
        corrupt_at: args.corrupt_at,
        parent: args.parent_pid,
        soak: None,
    };
    let soak = match (args.soak, args.episode.as_deref()) {
        (Some(soak), Some(episode)) => match soak.with_episode(episode) {
            Ok(soak) => Some(soak),
            Err(e) => {
                eprintln!("{stage}: --episode {e}");
                return ExitCode::from(2);
            }
        },
        (soak, _) => soak,
    };
    let settings = StageSettings { soak, ..settings };
    match run_stage(stage, &settings) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ (ProcessError::Stopped | ProcessError::StoppedWhileConnecting { .. })) => {
            eprintln!("{stage}: {e}");
            match transport::shutdown_signal() {
                Some(signal) => ExitCode::from(128 + signal as u8),
                None => ExitCode::from(1),
            }
        }
        Err(e) => {
            eprintln!("{stage}: {e}");
            ExitCode::from(1)
        }
    }
}

/// Logs to stderr through tracing (`RUST_LOG` filters; default `info`).
pub fn init_logging() {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
}
