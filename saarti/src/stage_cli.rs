//! The command line of the five stage binaries (`plant`, `publisher`, `sampler`, `checker`, `optimizer`):
//! parse the flags the runner passes, build the settings, run the stage, map errors to exit codes (2 for
//! bad flags or a bad scenario, 1 for a failure of the run). Each binary is `stage_cli::main(StageId::..)`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use msg::StageId;
use runtime::options::{Clock, Strategy, Waiting};
use runtime::process::{StageSettings, run_stage};
use runtime::scenario::Scenario;
use transport::Namespace;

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
    /// Extra readers of `optimizer/plan` (observers such as the Python example) to wait for before starting.
    #[arg(long, default_value_t = 0)]
    observers: usize,
}

fn parse<T: std::str::FromStr>(text: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    text.parse().map_err(|e: T::Err| e.to_string())
}

/// `main` of a stage binary.
pub fn main(stage: StageId) -> ExitCode {
    init_logging();
    let args = match StageArgs::try_parse() {
        Ok(args) => args,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(2);
        }
    };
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
        observers: args.observers,
    };
    match run_stage(stage, &settings) {
        Ok(()) => ExitCode::SUCCESS,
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
