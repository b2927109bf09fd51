//! What every cpe binary does the same way: logging, shutdown signals and the exit status.
//!
//! * [`init_logging`]: logs go to stderr (stdout carries data: JSON lines, summaries). The
//!   default filter is cpe's INFO with zenoh at ERROR and rerun at WARN (their per-retry and
//!   start-up chatter would repeat what cpe already reports once). `RUST_LOG` overrides it.
//! * [`cancel_on_signals`]: the first Ctrl-C or SIGTERM cancels a token; services drain and
//!   return.
//! * [`exit_code`]: an error is printed as one line with its whole cause chain (no backtrace)
//!   and the process exits with status 1.

use std::process::ExitCode;

use tokio_util::sync::CancellationToken;

/// The default log filter when `RUST_LOG` is not set.
pub const DEFAULT_LOG_FILTER: &str = "info,zenoh=error,re_=warn";

/// Install the global tracing subscriber (stderr, colours only on a terminal). Binaries only:
/// it needs the `logging` feature, so that libraries never pull in a subscriber.
#[cfg(feature = "logging")]
pub fn init_logging() {
    init_logging_with(DEFAULT_LOG_FILTER);
}

/// [`init_logging`] with another default filter (`RUST_LOG` still overrides it).
#[cfg(feature = "logging")]
pub fn init_logging_with(default_filter: &str) {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter)),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// Cancel `cancel` on the first Ctrl-C or SIGTERM. Call from inside a tokio runtime.
pub fn cancel_on_signals(cancel: CancellationToken) {
    tokio::spawn(async move {
        wait_for_signal().await;
        tracing::info!("shutdown requested");
        cancel.cancel();
    });
}

async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
                return;
            }
            Err(e) => {
                tracing::warn!(cause = %e, "cannot watch SIGTERM; only Ctrl-C stops the service");
            }
        }
    }
    if let Err(e) = tokio::signal::ctrl_c().await {
        tracing::warn!(cause = %e, "cannot watch Ctrl-C; stop the process with a signal");
        std::future::pending::<()>().await;
    }
}

/// The process exit status for `result`, printing an error as one `error: …` line.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
