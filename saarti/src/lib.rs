//! saarti: the runner that drives the SAA-RTI stages in one process or across processes, and the tools
//! around it (scenarios, records, pictures).

pub mod experiments;
pub mod montecarlo;
pub mod output;
pub mod pipeline;
pub mod process;
pub mod record;
pub mod render;
pub mod run;
pub mod scenario;
pub mod stages;
pub mod stats;
pub mod strategy;
pub mod summary;
pub mod svg;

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
