//! The `sampler` process of the pipeline: a thin wrapper around the node that `--mode inproc` runs.

#[path = "../stage_cli.rs"]
mod stage_cli;

fn main() -> std::process::ExitCode {
    stage_cli::main(msg::StageId::Sampler)
}
