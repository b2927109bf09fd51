//! `cpe-viewer`: thin main. Sets up logging, parses the args, wires Ctrl-C/SIGTERM to a
//! cancellation token and calls the library's `run`.

use anyhow::Context;
use clap::Parser;
use cpe_viewer::cli::{Cli, Command};
use tokio_util::sync::CancellationToken;

fn shutdown_on_signals(cancel: CancellationToken) {
    tokio::spawn(async move {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{signal, SignalKind};
            let mut term = match signal(SignalKind::terminate()) {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!(cause = %e, "no SIGTERM handler");
                    let _ = tokio::signal::ctrl_c().await;
                    cancel.cancel();
                    return;
                }
            };
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        tracing::info!("shutting down");
        cancel.cancel();
    });
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn,re_=warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let cancel = CancellationToken::new();
    match cli.command {
        Command::Log(args) => {
            let opts = args.options()?;
            let session = args.zenoh().open().await?;
            shutdown_on_signals(cancel.clone());
            let report = cpe_viewer::logger::run(session, opts, cancel).await?;
            tracing::info!(
                received = report.received,
                dropped = report.dropped(),
                decode_errors = report.decode_errors,
                files = ?report.files(),
                "logger stopped"
            );
        }
        Command::Blueprint(args) => {
            let n = cpe_viewer::blueprint_file::write(&args.out, &args.robots)?;
            println!("wrote {} ({n} blueprint messages)", args.out.display());
        }
        Command::Demo(args) => {
            shutdown_on_signals(cancel.clone());
            let opts = cpe_viewer::demo::DemoOptions {
                seconds: args.seconds,
                scenario: args.scenario,
                save: args.save,
                connect: args.connect,
                seed: args.seed,
                ..cpe_viewer::demo::DemoOptions::default()
            };
            cpe_viewer::demo::run(opts, cancel)
                .await
                .context("demo failed")?;
        }
    }
    Ok(())
}
