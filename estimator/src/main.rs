//! `cpe-estimator`: contact position estimation, online (Zenoh) or offline (files).
//!
//! Thin: set up tracing, parse the arguments, hand over to the library (`offline::run`,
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
    /// Serve robots over Zenoh: raw → torque, pose, contact, status, and the `latest` queryable.
    Run(cpe_estimator::service::RunArgs),
    /// Ask the running estimators for `cpe/<robot>/latest` and print the JSON.
    Query(cpe_estimator::query::QueryArgs),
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
        Command::Run(args) => runtime()?.block_on(async {
            let cancel = CancellationToken::new();
            tokio::spawn(cancel_on_signal(cancel.clone()));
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

/// Cancel on the first Ctrl-C or SIGTERM.
async fn cancel_on_signal(cancel: CancellationToken) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(e) => {
                tracing::warn!(cause = %e, "cannot watch SIGTERM; only Ctrl-C stops the service");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("shutdown requested");
    cancel.cancel();
}
