//! `cpe-viewer`: thin main. Sets up logging, parses the args, wires Ctrl-C/SIGTERM to a
//! cancellation token and calls [`cpe_demo::cli::run`].

use anyhow::Context;
use clap::Parser;
use cpe_demo::cli::{Cli, Command};
use cpe_viewer::cli::ViewerCommand;
use tokio_util::sync::CancellationToken;

/// The demo's console is its status line and its final table: the simulated firmware's debug
/// prints (firmware text, INFO in the bridge) stay out of it (`RUST_LOG` brings them back).
const DEMO_LOG_FILTER: &str = "info,zenoh=error,re_=warn,cpe_bridge::outlet=warn";

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    // Ctrl-C/SIGTERM end the live commands through `cancel`; `offline` and `blueprint` keep
    // the default handling (the process ends at once).
    let live = matches!(
        cli.command,
        Command::Demo(_) | Command::Viewer(ViewerCommand::Log(_))
    );
    match cli.command {
        Command::Demo(_) => cpe_runtime::app::init_logging_with(DEMO_LOG_FILTER),
        Command::Viewer(_) => cpe_runtime::app::init_logging(),
    }
    let cancel = CancellationToken::new();
    let result = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
        .and_then(|rt| {
            rt.block_on(async {
                if live {
                    cpe_runtime::app::cancel_on_signals(cancel.clone());
                }
                cpe_demo::cli::run(cli, cancel).await
            })
        });
    cpe_runtime::app::exit_code(result)
}
