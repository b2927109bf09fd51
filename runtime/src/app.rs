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
///
/// The handlers are in place when this returns (not once a task gets to run): a signal that
/// comes after the process's first log line is always a clean shutdown, never the default
/// "terminate at once".
pub fn cancel_on_signals(cancel: CancellationToken) {
    let signalled = install_signal_handlers();
    tokio::spawn(async move {
        signalled.await;
        tracing::info!("shutdown requested");
        cancel.cancel();
    });
}

/// Register the Ctrl-C and SIGTERM handlers now; the future resolves on the first of them.
#[cfg(unix)]
fn install_signal_handlers() -> impl std::future::Future<Output = ()> {
    use tokio::signal::unix::{signal, SignalKind};
    let interrupt = signal(SignalKind::interrupt());
    let terminate = signal(SignalKind::terminate());
    async move {
        match (interrupt, terminate) {
            (Ok(mut interrupt), Ok(mut terminate)) => {
                tokio::select! {
                    _ = interrupt.recv() => {}
                    _ = terminate.recv() => {}
                }
            }
            (Ok(mut interrupt), Err(e)) => {
                tracing::warn!(cause = %e, "cannot watch SIGTERM; only Ctrl-C stops the service");
                interrupt.recv().await;
            }
            (Err(e), Ok(mut terminate)) => {
                tracing::warn!(cause = %e, "cannot watch Ctrl-C; SIGTERM stops the service");
                terminate.recv().await;
            }
            (Err(e), Err(_)) => {
                tracing::warn!(cause = %e, "cannot watch Ctrl-C; stop the process with a signal");
                std::future::pending::<()>().await;
            }
        }
    }
}

/// Register the Ctrl-C handler (on its first poll); the future resolves on Ctrl-C.
#[cfg(not(unix))]
fn install_signal_handlers() -> impl std::future::Future<Output = ()> {
    async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::warn!(cause = %e, "cannot watch Ctrl-C; stop the process with a signal");
            std::future::pending::<()>().await;
        }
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
