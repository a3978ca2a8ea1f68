//! The `plant` process of the pipeline: a thin wrapper around the stage code that `--mode inproc` runs.

fn main() -> std::process::ExitCode {
    saarti::process::stage_main("plant", saarti::process::plant_main)
}
