//! `cpe-estimator`: contact position estimation, online (Zenoh) or offline (files).

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "cpe-estimator", version, about = "Reaction torques, pose and contact position from raw MBED samples")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the estimation over a recorded capture, one JSON line per sample.
    Offline(cpe_estimator::offline::OfflineArgs),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Offline(args) => cpe_estimator::offline::run(args),
    }
}
