//! `cpe-estimator`: contact position estimation, online (Zenoh) or offline (files).
//!
//! Thin: set up tracing, parse the arguments, hand over to the library (`offline::run`, `calibrate::run`,
//! `service::run_cli`, `query::run`). Ctrl-C and SIGTERM cancel the service, which drains.

use clap::{Parser, Subcommand};
use tokio_util::sync::CancellationToken;

#[derive(Debug, Parser)]
#[command(
    name = "cpe-estimator",
    version,
    about = "Reaction torques, pose and contact position from raw MBED samples"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the estimation over a recorded capture, one JSON line per sample.
    Offline(cpe_estimator::offline::OfflineArgs),
    /// Identify a robot's drive parameters from a free-motion capture; write a calibrated config.
    Calibrate(cpe_estimator::calibrate::CalibrateArgs),
    /// Serve robots over Zenoh: raw → torque, pose, contact, status, and the `latest` queryable.
    Run(cpe_estimator::service::RunArgs),
    /// Ask the running estimators for `cpe/<robot>/latest` and print the JSON.
    Query(cpe_estimator::query::QueryArgs),
}

fn main() -> std::process::ExitCode {
    cpe_runtime::app::init_logging();
    cpe_runtime::app::exit_code(real_main(Cli::parse()))
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Offline(args) => cpe_estimator::offline::run(args),
        Command::Calibrate(args) => cpe_estimator::calibrate::run(args),
        Command::Run(args) => runtime()?.block_on(async {
            let cancel = CancellationToken::new();
            cpe_runtime::app::cancel_on_signals(cancel.clone());
            cpe_estimator::service::run_cli(args, cancel).await
        }),
        Command::Query(args) => runtime()?.block_on(cpe_estimator::query::run(args)),
    }
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    use anyhow::Context;
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}
