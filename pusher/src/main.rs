//! `cpe-pusher`: the pushing controller as a Zenoh service.
//!
//! Thin: set up tracing, parse the arguments, hand over to the library (`service::run_cli`).
//! Ctrl-C and SIGTERM stop the robot (a zero twist) and end the service.

use clap::{Parser, Subcommand};
use tokio_util::sync::CancellationToken;

#[derive(Debug, Parser)]
#[command(
    name = "cpe-pusher",
    version,
    about = "Push a box along a path, steering on cpe's own contact and pose estimates"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Subscribe to pose, contact and path; command the wheels on `cmd`; report on `push`.
    Run(cpe_pusher::service::RunArgs),
}

fn main() -> std::process::ExitCode {
    cpe_runtime::app::init_logging();
    cpe_runtime::app::exit_code(real_main(Cli::parse()))
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => {
            use anyhow::Context;
            tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()
                .context("cannot start the async runtime")?
                .block_on(async {
                    let cancel = CancellationToken::new();
                    cpe_runtime::app::cancel_on_signals(cancel.clone());
                    cpe_pusher::service::run_cli(args, cancel).await
                })
        }
    }
}
