//! The `cpe-viewer` command line: the logger's subcommands, flattened, and `demo`.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use cpe_viewer::cli::{ViewerCommand, WebFlags};
use cpe_viewer::web::WebOptions;
use tokio_util::sync::CancellationToken;

/// Rerun logger, viewer layout and one-command demo for cpe.
#[derive(Debug, Parser)]
#[command(name = "cpe-viewer", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
// Parsed once per process: the size of the enum does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The logger's own subcommands.
    #[command(flatten)]
    Viewer(ViewerCommand),
    /// The whole pipeline on a simulated robot, in one process; saves cpe-demo.rrd.
    Demo(DemoArgs),
}

/// `cpe-viewer demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Stop after N seconds (default: when the scenario ends).
    #[arg(long, value_parser = cpe_runtime::flags::positive_number, allow_negative_numbers = true)]
    pub seconds: Option<f64>,
    /// Simulator scenario (default: `demo`, else `straight_paper`; with --push
    /// `commanded_box`).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Close the loop: the pusher pushes the box along a line and an arc, steering on the
    /// estimates, with its commands going down the serial line; the demo ends with the push.
    #[arg(long)]
    pub push: bool,
    /// Output recording (overwritten: the demo rewrites its own recording on every run; its
    /// folder must exist).
    #[arg(long, default_value = "cpe-demo.rrd")]
    pub save: PathBuf,
    /// Also stream live to a Rerun viewer (rerun+http://HOST:9876/proxy).
    #[arg(long, value_name = "URL", alias = "connect")]
    pub rerun: Option<String>,
    /// Simulator seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Serve the Rerun web viewer: open http://127.0.0.1:9090 in a browser to watch the robot,
    /// with nothing installed. After the scenario the page stays up until Ctrl-C.
    #[arg(long)]
    pub web: bool,
    /// Where the --web page listens.
    #[command(flatten)]
    pub web_flags: WebFlags,
    /// Port of the gRPC server the --web page reads.
    #[arg(long, default_value_t = 9876, requires = "web")]
    pub serve_port: u16,
}

impl DemoArgs {
    /// The `--web` viewer's options (`None` without `--web`).
    pub fn web_options(&self) -> Option<WebOptions> {
        self.web
            .then(|| self.web_flags.options(self.serve_port, 1024 * 1_000_000))
    }
}

/// Carry out a command line; `cancel` ends a live command (the binary wires Ctrl-C/SIGTERM to
/// it).
pub async fn run(cli: Cli, cancel: CancellationToken) -> anyhow::Result<()> {
    match cli.command {
        Command::Viewer(command) => cpe_viewer::cli::run(command, cancel).await,
        Command::Demo(args) => {
            let opts = crate::demo::DemoOptions {
                seconds: args.seconds,
                web: args.web_options(),
                scenario: args.scenario,
                save: args.save,
                rerun: args.rerun,
                seed: args.seed,
                push: args.push,
                ..crate::demo::DemoOptions::default()
            };
            crate::demo::run(opts, cancel)
                .await
                .map(drop)
                .context("demo failed")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_and_the_logger_share_one_command_line() {
        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "demo",
            "--web",
            "--web-bind",
            "0.0.0.0",
            "--web-port",
            "8080",
        ])
        .expect("parse");
        let Command::Demo(args) = cli.command else {
            panic!("not demo")
        };
        let web = args.web_options().expect("--web");
        assert_eq!((web.bind_ip.as_str(), web.web_port), ("0.0.0.0", 8080));
        assert!(
            Cli::try_parse_from(["cpe-viewer", "demo", "--serve-port", "9000"]).is_err(),
            "--serve-port without --web accepted"
        );
        let cli = Cli::try_parse_from(["cpe-viewer", "log", "--robot", "r1", "--serve"])
            .expect("the logger's own subcommand");
        assert!(matches!(
            cli.command,
            Command::Viewer(ViewerCommand::Log(_))
        ));
    }
}
