//! The logger's own subcommands of `cpe-viewer` (clap derive), their mapping to the library's
//! option structs, and [`run`], which carries one out. The `cpe-viewer` binary (the app crate
//! `cpe-demo`) flattens [`ViewerCommand`] beside its `demo` subcommand. `--connect` is the Zenoh
//! endpoint, as for every service; a Rerun viewer URL goes to `--rerun` (one given to
//! `--connect` is an error that says so).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::{RobotId, RobotPattern};
use cpe_runtime::{StatusArgs, ZenohArgs};
use tokio_util::sync::CancellationToken;

use crate::logger::LogOptions;
use crate::sinks::{Rotation, ServeSpec};
use crate::web::{WebOptions, DEFAULT_WEB_PORT};
use crate::writer::{Geometry, WriterOptions};

/// The logger's subcommands.
// Parsed once per process: the size of `LogArgs` beside the others costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum ViewerCommand {
    /// Stream cpe/<robot>/** into Rerun (file, remote viewer and/or gRPC server).
    Log(LogArgs),
    /// Write the viewer layout as a .rbl file.
    Blueprint(BlueprintArgs),
    /// A recorded capture (and its truth) straight to a .rrd: the estimator in-process, no Zenoh.
    Offline(crate::offline::OfflineArgs),
}

/// Carry out one of the logger's subcommands. `log` runs until `cancel` (the binary wires
/// Ctrl-C/SIGTERM to it).
pub async fn run(command: ViewerCommand, cancel: CancellationToken) -> anyhow::Result<()> {
    match command {
        ViewerCommand::Log(args) => {
            let mut opts = args.options()?;
            // Every server port first: a busy one is an error before anything else starts.
            if let Some(s) = &opts.serve {
                crate::sinks::check_serve_port("--serve", &s.bind_ip, s.port)?;
            }
            let web = match args.web_options() {
                Some(w) => {
                    let viewer = crate::web::WebViewer::start(&w).await.context("--web")?;
                    opts.rerun.push(viewer.grpc_url());
                    tracing::info!(grpc = %viewer.grpc_url(), "{}", viewer.invitation());
                    Some(viewer)
                }
                None => None,
            };
            // A client waits here for its router; Ctrl-C/SIGTERM still ends it.
            let Some(session) = args.zenoh().open_until_cancelled(&cancel).await? else {
                return Ok(());
            };
            let report = crate::logger::run(session, opts, cancel).await?;
            tracing::info!(
                received = report.counts.received,
                dropped = report.dropped(),
                decode_errors = report.counts.decode_errors,
                missed = report.counts.missed,
                out_of_order = report.counts.out_of_order,
                files = ?report.files(),
                "logger stopped"
            );
            if let Some(web) = web {
                web.stop().await;
            }
        }
        ViewerCommand::Blueprint(args) => {
            // Written beside --out and renamed: an existing file needs --force, a missing
            // folder is an error, a failure leaves nothing.
            let out = cpe_estimator::output::AtomicOutput::new(&args.out, "--out", args.force)?;
            let n = crate::blueprint_file::write(out.temp(), &args.robots)?;
            out.commit()?;
            println!("wrote {} ({n} blueprint messages)", args.out.display());
        }
        ViewerCommand::Offline(args) => {
            tokio::task::spawn_blocking(move || crate::offline::run_cli(&args))
                .await
                .context("the offline run panicked")??;
        }
    }
    Ok(())
}

/// `cpe-viewer log`.
#[derive(Debug, Args)]
pub struct LogArgs {
    /// Robot id, or '*' for every robot (each under its own entity root).
    #[arg(long)]
    pub robot: RobotPattern,
    /// Save to this .rrd file (its folder must exist; with rotation, the first file is
    /// FILE-0001.rrd).
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Overwrite an existing --save file (without it, an existing file is an error).
    #[arg(long, requires = "save")]
    pub force: bool,
    /// Stream to this Rerun viewer (rerun+http://HOST:9876/proxy; repeatable).
    #[arg(long, value_name = "URL")]
    pub rerun: Vec<String>,
    /// Serve a gRPC server that viewers connect to (`rerun --connect`).
    #[arg(long)]
    pub serve: bool,
    /// Address of the --serve server (with --web, use --web-bind).
    #[arg(long, default_value = "127.0.0.1", conflicts_with = "web")]
    pub serve_bind: String,
    /// Port of the --serve server (and of the gRPC server the --web page reads).
    #[arg(long, default_value_t = 9876)]
    pub serve_port: u16,
    /// Memory the --serve (or --web) server keeps for late viewers, MB.
    #[arg(long, default_value_t = 1024)]
    pub serve_memory_mb: u64,
    /// Serve the Rerun web viewer: a browser that opens http://HOST:WEB_PORT sees the live
    /// layout, with nothing installed. Implies --serve (the page reads that gRPC server).
    #[arg(long)]
    pub web: bool,
    /// Where the --web page listens.
    #[command(flatten)]
    pub web_flags: WebFlags,
    /// Keep 1 in N per-sample messages (torque, pose, contact, truth).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub decimate: u32,
    /// Record torque, pose and contact from the estimator's batches (cpe/<robot>/batch/…:
    /// every sample, a fraction of the bytes on the link), and leave raw out. Needs an
    /// estimator with batches (its default); see docs/interface.md, "Batches".
    #[arg(long)]
    pub lean: bool,
    /// Start a new numbered .rrd file (name-0001.rrd, …) every N minutes.
    #[arg(long, value_name = "N")]
    pub rotate_minutes: Option<f64>,
    /// Start a new numbered .rrd file once the current one reaches N MB.
    #[arg(long, value_name = "N")]
    pub rotate_mb: Option<f64>,
    /// At start, fetch this many seconds of contact and pose history from the estimator's
    /// cache (it keeps 30 s at 1 kHz by default); 0: none.
    #[arg(long = "history-s", value_name = "S", default_value = "30", value_parser = cpe_runtime::flags::non_negative_seconds)]
    pub history: std::time::Duration,
    /// Events each sink may queue before the oldest are dropped.
    #[arg(long, default_value_t = 200_000)]
    pub queue: usize,
    /// Robot config (for the track width and bumper offset of the drawing; default: the
    /// reference robot).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The Zenoh flags, as every networked command has them.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// How often the viewer's own status is published.
    #[command(flatten)]
    pub status: StatusArgs,
}

/// `--web-port` and `--web-bind`, shared by `log` and the demo.
#[derive(Debug, Args)]
pub struct WebFlags {
    /// Port of the --web page.
    #[arg(long, default_value_t = DEFAULT_WEB_PORT, requires = "web")]
    pub web_port: u16,
    /// Address of the --web page and of the gRPC server it reads. The default keeps both on
    /// this machine; 0.0.0.0 opens them to the lab.
    #[arg(
        long,
        default_value = "127.0.0.1",
        value_name = "ADDR",
        requires = "web"
    )]
    pub web_bind: String,
}

impl WebFlags {
    /// The web viewer's options, its gRPC server on `grpc_port`.
    pub fn options(&self, grpc_port: u16, memory_limit_bytes: u64) -> WebOptions {
        WebOptions {
            bind_ip: self.web_bind.clone(),
            web_port: self.web_port,
            grpc_port,
            memory_limit_bytes,
        }
    }
}

/// Whether a value looks like a Rerun viewer URL (not a Zenoh endpoint).
pub fn is_viewer_url(s: &str) -> bool {
    let lower = s.to_ascii_lowercase();
    lower.starts_with("rerun") || lower.starts_with("http://") || lower.starts_with("https://")
}

impl LogArgs {
    /// The `--web` viewer's options (`None` without `--web`). The logger writes to its gRPC
    /// server, which takes the place of `--serve`'s.
    pub fn web_options(&self) -> Option<WebOptions> {
        self.web.then(|| {
            self.web_flags.options(
                self.serve_port,
                self.serve_memory_mb.saturating_mul(1_000_000),
            )
        })
    }

    /// The Zenoh flags; with none, a peer connecting to the robot's router (the bridge) on
    /// `tcp/127.0.0.1:7447`.
    pub fn zenoh(&self) -> ZenohArgs {
        self.zenoh
            .clone()
            .or_default_for(cpe_runtime::zenoh_args::Role::ConnectsToRouter)
    }

    /// Logger options.
    pub fn options(&self) -> anyhow::Result<LogOptions> {
        let geometry = match &self.config {
            Some(p) => Geometry::from_config(&RobotConfig::load(p)?),
            None => Geometry::default(),
        };
        anyhow::ensure!(
            self.save.is_some() || !self.rerun.is_empty() || self.serve || self.web,
            "no sink: give --save FILE.rrd, --rerun URL, --serve and/or --web"
        );
        if let Some(url) = self.zenoh.connect.iter().find(|c| is_viewer_url(c)) {
            anyhow::bail!(
                "--connect {url} is a Rerun viewer URL: --connect takes the Zenoh endpoint; \
                 give the viewer to --rerun {url}"
            );
        }
        for (flag, v) in [
            ("--rotate-minutes", self.rotate_minutes),
            ("--rotate-mb", self.rotate_mb),
        ] {
            if let Some(v) = v {
                anyhow::ensure!(
                    v.is_finite() && v > 0.0,
                    "{flag} must be a positive number, got {v}"
                );
            }
        }
        let rotation = Rotation {
            max_age: self
                .rotate_minutes
                .map(|m| std::time::Duration::from_secs_f64(m * 60.0)),
            max_bytes: self.rotate_mb.map(|mb| (mb * 1e6) as u64),
        };
        anyhow::ensure!(
            !rotation.is_enabled() || self.save.is_some(),
            "--rotate-minutes/--rotate-mb need --save FILE.rrd"
        );
        if let Some(path) = &self.save {
            // With rotation the first file is the numbered one: that is the one that may not
            // be overwritten.
            let first = if rotation.is_enabled() {
                crate::sinks::numbered_path(path, 1)
            } else {
                path.clone()
            };
            crate::sinks::check_writable(&first, self.force)?;
        }
        crate::sinks::check_viewer_urls(&self.rerun)?;
        Ok(LogOptions {
            robot: self.robot.clone(),
            save: self.save.clone(),
            rerun: self.rerun.clone(),
            // With --web, the web viewer's gRPC server is the one viewers connect to.
            serve: (self.serve && !self.web).then(|| ServeSpec {
                bind_ip: self.serve_bind.clone(),
                port: self.serve_port,
                memory_limit_bytes: self.serve_memory_mb.saturating_mul(1_000_000),
            }),
            rotation,
            decimate: self.decimate,
            queue_capacity: self.queue.max(1),
            writer: WriterOptions {
                geometry,
                ..WriterOptions::default()
            },
            status_interval: Some(self.status.status_interval),
            history: (!self.history.is_zero()).then_some(self.history),
            lean: self.lean,
        })
    }
}

/// `cpe-viewer blueprint`.
#[derive(Debug, Args)]
pub struct BlueprintArgs {
    /// Output .rbl file.
    #[arg(long, value_name = "FILE.rbl")]
    pub out: PathBuf,
    /// Overwrite an existing --out.
    #[arg(long)]
    pub force: bool,
    /// Robots to lay out (repeatable).
    #[arg(long = "robot", default_value = "r1")]
    pub robots: Vec<RobotId>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// The logger's subcommands as a command line of their own.
    #[derive(Debug, Parser)]
    #[command(name = "cpe-viewer")]
    struct Cli {
        #[command(subcommand)]
        command: ViewerCommand,
    }
    use ViewerCommand as Command;

    #[test]
    fn connect_is_zenoh_and_rerun_is_the_viewer() {
        let dir = tempfile::tempdir().expect("temp dir");
        let save = dir.path().join("x.rrd");
        let save = save.to_str().expect("utf-8 path");
        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "log",
            "--robot",
            "r1",
            "--rerun",
            "rerun+http://10.0.0.2:9876/proxy",
            "--connect",
            "tcp/127.0.0.1:7447",
            "--save",
            save,
            "--rotate-mb",
            "100",
        ])
        .expect("parse");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        assert_eq!(args.zenoh().connect, vec!["tcp/127.0.0.1:7447".to_owned()]);
        assert!(!args.zenoh().scout, "scouting stays off by default");
        let opts = args.options().expect("options");
        assert_eq!(
            opts.rerun,
            vec!["rerun+http://10.0.0.2:9876/proxy".to_owned()]
        );
        assert_eq!(opts.rotation.max_bytes, Some(100_000_000));
        assert!(opts.serve.is_none());

        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "log",
            "--robot",
            "r1",
            "--serve",
            "--connect",
            "rerun+http://10.0.0.2:9876/proxy",
        ])
        .expect("parse");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        let err = format!(
            "{:#}",
            args.options().expect_err("a viewer URL to --connect")
        );
        assert!(err.contains("--rerun"), "{err}");
    }

    #[test]
    fn rotation_without_save_and_zero_decimate_are_rejected() {
        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "log",
            "--robot",
            "r1",
            "--serve",
            "--rotate-minutes",
            "5",
        ])
        .expect("parse");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        assert!(args.options().is_err());
        assert!(
            Cli::try_parse_from(["cpe-viewer", "log", "--robot", "r1", "--decimate", "0"]).is_err()
        );
    }

    #[test]
    fn web_serves_grpc_in_place_of_serve_and_binds_to_loopback_unless_told() {
        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "log",
            "--robot",
            "r1",
            "--web",
            "--serve",
            "--serve-port",
            "9000",
        ])
        .expect("parse");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        let web = args.web_options().expect("--web");
        assert_eq!(web.bind_ip, "127.0.0.1");
        assert_eq!((web.web_port, web.grpc_port), (DEFAULT_WEB_PORT, 9000));
        assert!(
            args.options().expect("options").serve.is_none(),
            "one gRPC server"
        );

        for bad in [
            vec!["log", "--robot", "r1", "--web-port", "8080"],
            vec!["log", "--robot", "r1", "--web", "--serve-bind", "0.0.0.0"],
        ] {
            let argv = std::iter::once("cpe-viewer").chain(bad.iter().copied());
            assert!(Cli::try_parse_from(argv).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn robot_ids_are_checked_and_star_means_every_robot() {
        for bad in ["a/b", "r 1", "**"] {
            let err = Cli::try_parse_from(["cpe-viewer", "log", "--robot", bad, "--serve"])
                .expect_err(bad)
                .to_string();
            assert!(err.contains("letters, digits"), "{bad}: {err}");
        }
        let cli =
            Cli::try_parse_from(["cpe-viewer", "log", "--robot", "*", "--serve"]).expect("star");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        assert_eq!(args.robot, RobotPattern::All);
    }

    #[test]
    fn an_unwritable_save_path_is_one_error_before_anything_starts() {
        let dir = tempfile::tempdir().expect("temp dir");
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"x").expect("write");
        let save = blocker.join("sub").join("x.rrd");
        let cli = Cli::try_parse_from([
            "cpe-viewer",
            "log",
            "--robot",
            "r1",
            "--save",
            save.to_str().expect("utf-8"),
        ])
        .expect("parse");
        let Command::Log(args) = cli.command else {
            panic!("not log")
        };
        let err = format!("{:#}", args.options().expect_err("unwritable"));
        assert!(err.contains("x.rrd"), "{err}");
        assert_eq!(
            err.matches("Not a directory").count(),
            1,
            "said once: {err}"
        );
    }
}
