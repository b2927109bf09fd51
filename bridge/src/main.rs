//! `cpe-bridge`: serial port, replay or simulated robot → Zenoh.
//!
//! Thin main: set up tracing, parse the args, open the Zenoh session (racing Ctrl-C/SIGTERM),
//! and call the library's `run(…, cancel)`: [`cpe_bridge::serial::run_connecting`] (which
//! reads and records the port while the session is still opening),
//! [`cpe_bridge::replay::run`] or `cpe_bridge::live::run_summary`. `sim --output` writes a
//! capture file and needs no network; `sim` is there only with the default feature `sim`.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use cpe_bridge::serial::DEFAULT_BAUD;
use cpe_protocol::RobotId;
use cpe_runtime::flags::positive_number;
use cpe_runtime::zenoh_args::Role;
use cpe_runtime::{StatusArgs, ZenohArgs};
use tokio_util::sync::CancellationToken;

#[derive(Debug, Parser)]
#[command(
    name = "cpe-bridge",
    version,
    about = "MBED serial stream → Zenoh raw samples (cpe/<robot>/raw)",
    after_help = "Every networked command takes --connect/--listen (repeatable), --mode, \
                  --zenoh-config and --scout. With none of --connect/--listen/--mode/--zenoh-config \
                  the bridge is the robot's Zenoh router on tcp/127.0.0.1:7447, where the other \
                  services connect by default; any of them and the flags are used as given. \
                  Multicast scouting is off unless --scout is given."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Read the MBED serial port and publish every sample on cpe/<robot>/raw. Survives unplugs.
    Serial(SerialArgs),
    /// Publish a recorded capture on cpe/<robot>/raw with its original timing.
    Replay(ReplayArgs),
    /// The simulated robot: live on Zenoh (or to a serial device with --serial-out), or, with
    /// --output, write a capture file and exit.
    #[cfg(feature = "sim")]
    Sim(SimArgs),
}

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Use the stable /dev/serial/by-id/usb-… path of the MBED rather than \
                        /dev/ttyACM0: it survives replugging and does not change with the order \
                        devices appear. A port that is missing (not plugged in yet, or \
                        unplugged) is waited for with a backoff of 100 ms doubling to 2 s; the \
                        bridge never exits because of it."
)]
struct SerialArgs {
    /// Serial port path, preferably /dev/serial/by-id/usb-… (stable across replugs).
    #[arg(long, value_name = "PATH")]
    port: PathBuf,
    /// Baud rate of the MBED port (the reference firmware's; 1 kHz of lines needs > 650 kbit/s).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_BAUD)]
    baud: u32,
    /// Robot id (letters, digits, '-', '_'): samples go to cpe/<ID>/raw.
    #[arg(long, value_name = "ID")]
    robot: RobotId,
    /// Append the raw lines, exactly as received, to FILE (written through per line).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    #[command(flatten)]
    commands: CommandArgs,
    #[command(flatten)]
    status: StatusArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// The downlink's flags, shared by `serial` and `sim`.
#[derive(Debug, clap::Args)]
struct CommandArgs {
    /// The robot config (TOML): with it, commands on cpe/<ID>/cmd and cpe/<ID>/estop go down to
    /// the wheels within its [limits], with the bridge's own watchdog; without it the bridge
    /// only listens. Its robot.id must be --robot.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A commander allowed to drive (the `source` of its commands and the name of its liveliness
    /// token cpe/<ID>/alive/<NAME>), highest priority first (repeatable). Without any, every
    /// source may drive, at one priority.
    #[arg(long = "commander", value_name = "NAME", requires = "config")]
    commanders: Vec<String>,
    /// With --config, a firmware boot banner that contradicts it (its encoder counts per
    /// revolution) is a WARN instead of an error that stops the bridge.
    #[arg(long, requires = "config")]
    ignore_banner: bool,
}

impl CommandArgs {
    /// The banner check of `--config` (`--ignore-banner`), if given.
    fn banner(&self) -> anyhow::Result<Option<cpe_bridge::outlet::BannerCheck>> {
        let Some(path) = &self.config else {
            return Ok(None);
        };
        Ok(Some(cpe_bridge::outlet::BannerCheck {
            config: cpe_protocol::config::RobotConfig::load(path)?,
            ignore: self.ignore_banner,
        }))
    }

    /// The gate of `--config` for `robot`, if given.
    fn gate(&self, robot: &RobotId) -> anyhow::Result<Option<cpe_bridge::gate::GateConfig>> {
        let Some(path) = &self.config else {
            return Ok(None);
        };
        let config = cpe_protocol::config::RobotConfig::load(path)?;
        anyhow::ensure!(
            &config.robot.id == robot,
            "--config {} is robot {:?}, not --robot {robot}",
            path.display(),
            config.robot.id.as_str()
        );
        for name in &self.commanders {
            anyhow::ensure!(
                RobotId::new(name.clone()).is_ok(),
                "--commander {name:?}: a liveliness token name (letters, digits, '-', '_')"
            );
        }
        Ok(Some(cpe_bridge::gate::GateConfig::new(
            &config,
            self.commanders.clone(),
        )))
    }
}

#[derive(Debug, clap::Args)]
struct ReplayArgs {
    /// The capture: raw lines as they came off the port (e.g. a --record file).
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Robot id (letters, digits, '-', '_'): samples go to cpe/<ID>/raw.
    #[arg(long, value_name = "ID")]
    robot: RobotId,
    /// Time scale: 2 replays twice as fast as recorded.
    #[arg(long, value_name = "X", default_value = "1", conflicts_with = "max",
          value_parser = positive_number, allow_negative_numbers = true)]
    speed: f64,
    /// As fast as possible (no pacing, still no drops).
    #[arg(long)]
    max: bool,
    #[command(flatten)]
    status: StatusArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

#[cfg(feature = "sim")]
#[derive(Debug, clap::Args)]
struct SimArgs {
    /// Scenario name (see --list).
    #[arg(long, default_value = "straight_center")]
    scenario: String,
    /// Random seed; the same seed gives the same bytes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the wire lines here, exactly as the serial port would deliver them, and exit
    /// (no network). Without --output the simulator runs live.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Write ground truth here, one JSON object per sample.
    #[arg(long, requires = "output")]
    truth: Option<PathBuf>,
    /// Write the scenario's nominal robot config (TOML) here (then run live unless --output).
    #[arg(long)]
    config_out: Option<PathBuf>,
    /// Overwrite an existing --output, --truth or --config-out (without it, an existing file
    /// is an error; a missing folder always is).
    #[arg(long)]
    force: bool,
    /// Robot id (letters, digits, '-', '_'): live samples go to cpe/<ID>/raw and
    /// cpe/<ID>/truth.
    #[arg(long, default_value = "r1")]
    robot: RobotId,
    /// List the scenarios and exit.
    #[arg(long)]
    list: bool,
    /// Live: write the wire bytes (with firmware text and corrupted lines) to this serial
    /// device instead of publishing raw, e.g. one end of a pty pair
    /// (`socat -d -d pty,raw,echo=0,link=/tmp/mbed-sim pty,raw,echo=0,link=/tmp/mbed`).
    #[arg(long, value_name = "PATH", conflicts_with = "output")]
    serial_out: Option<PathBuf>,
    /// Live: baud rate set on --serial-out.
    #[arg(long, default_value_t = DEFAULT_BAUD)]
    baud: u32,
    /// Live, a commanded scenario: a commander allowed to drive, highest priority first
    /// (repeatable; as `serial --commander`). Without any, every source may drive.
    #[arg(long = "commander", value_name = "NAME")]
    commanders: Vec<String>,
    /// Live: real-time factor (2 = twice as fast).
    #[arg(long, value_name = "X", default_value = "1", value_parser = positive_number,
          allow_negative_numbers = true)]
    speed: f64,
    #[command(flatten)]
    status: StatusArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

fn main() -> std::process::ExitCode {
    cpe_runtime::app::init_logging();
    cpe_runtime::app::exit_code(real_main(Cli::parse()))
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    #[cfg(feature = "sim")]
    if let Command::Sim(args) = &cli.command {
        if sim_files(args)? {
            return Ok(());
        }
    }
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?
        .block_on(serve(cli.command))
}

async fn serve(mut command: Command) -> anyhow::Result<()> {
    let cancel = CancellationToken::new();
    cpe_runtime::app::cancel_on_signals(cancel.clone());
    // No Zenoh flag: the bridge is the robot's router on 127.0.0.1:7447, where every other
    // service connects by default (docs/interface.md §4).
    let zenoh = match &mut command {
        Command::Serial(a) => &mut a.zenoh,
        Command::Replay(a) => &mut a.zenoh,
        #[cfg(feature = "sim")]
        Command::Sim(a) => &mut a.zenoh,
    };
    *zenoh = std::mem::take(zenoh).or_default_for(Role::Router);
    match command {
        Command::Serial(a) => {
            // The port is read and recorded while the session opens (a client waits for its
            // router): nothing the robot sends before then is lost from the record.
            let opts = cpe_bridge::serial::SerialOptions {
                record: a.record,
                status_interval: a.status.status_interval,
                downlink: a.commands.gate(&a.robot)?,
                banner: a.commands.banner()?,
                ..cpe_bridge::serial::SerialOptions::new(a.port, a.baud, a.robot)
            };
            let stats = cpe_bridge::serial::run_connecting(
                a.zenoh.open_watched(cancel.clone()),
                opts,
                cancel,
            )
            .await?;
            print_json(&stats);
            Ok(())
        }
        Command::Replay(a) => {
            use cpe_bridge::replay::{Pace, ReplayOptions};
            let opts = ReplayOptions {
                pace: if a.max {
                    Pace::Max
                } else {
                    Pace::Speed(a.speed)
                },
                status_interval: a.status.status_interval,
                ..ReplayOptions::new(a.input, a.robot)
            };
            on_session(&a.zenoh, &cancel, |session| {
                cpe_bridge::replay::run(session, opts, cancel.clone())
            })
            .await
        }
        #[cfg(feature = "sim")]
        Command::Sim(a) => {
            let opts = cpe_bridge::live::LiveSimOptions {
                serial_out: a.serial_out,
                speed: a.speed,
                baud: a.baud,
                status_interval: a.status.status_interval,
                commanders: a.commanders,
                ..cpe_bridge::live::LiveSimOptions::new(a.scenario, a.seed, a.robot)
            };
            on_session(&a.zenoh, &cancel, |session| {
                cpe_bridge::live::run_summary(session, opts, cancel.clone())
            })
            .await
        }
    }
}

/// Open the session (nothing to do if Ctrl-C comes first), run `service` on it, print its
/// summary as JSON and close the session.
async fn on_session<T, F, Fut>(
    zenoh: &ZenohArgs,
    cancel: &CancellationToken,
    service: F,
) -> anyhow::Result<()>
where
    T: serde::Serialize,
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<T>>,
{
    let Some(session) = zenoh.open_until_cancelled(cancel).await? else {
        return Ok(());
    };
    let result = service(session.clone())
        .await
        .map(|summary| print_json(&summary));
    if let Err(e) = session.close().await {
        tracing::warn!(cause = %e, "zenoh session did not close cleanly");
    }
    result
}

/// The final counters, one JSON line on stdout.
fn print_json(value: &impl serde::Serialize) {
    match serde_json::to_string(value) {
        Ok(line) => println!("{line}"),
        Err(e) => tracing::warn!(cause = %e, "cannot encode the summary"),
    }
}

#[cfg(feature = "sim")]
/// The file side of `sim`: `--list`, `--config-out` and `--output`. True if nothing is left to
/// do (no live run).
fn sim_files(args: &SimArgs) -> anyhow::Result<bool> {
    use cpe_sim::{scenario::REGISTRY, write_capture, Simulator};
    if args.list {
        let width = REGISTRY.iter().map(|e| e.name.len()).max().unwrap_or(0);
        for e in REGISTRY {
            println!("{:width$}  {}", e.name, e.about);
        }
        return Ok(true);
    }
    // Every output is checked before any is written: a refusal writes nothing.
    let outputs = [
        ("--config-out", &args.config_out),
        ("--output", &args.output),
        ("--truth", &args.truth),
    ];
    for (flag, path) in outputs {
        if let Some(p) = path {
            check_output(p, flag, args.force)?;
        }
    }
    if let Some(path) = &args.config_out {
        let sim = Simulator::new(&args.scenario, args.seed)?;
        let text = sim
            .nominal_config(args.robot.clone())
            .to_toml_string()
            .context("cannot write the nominal config")?;
        let header = format!(
            "# The nominal config of the simulated scenario `{}`: the robot as the estimator is \
             told it is.\n",
            args.scenario
        );
        let tmp = TempOutput::new(path)?;
        std::fs::write(&tmp.0, header + &text)
            .with_context(|| format!("cannot write {}", path.display()))?;
        tmp.commit(path)?;
    }
    let Some(output) = &args.output else {
        return Ok(false);
    };
    let create = |p: &PathBuf| -> anyhow::Result<(TempOutput, BufWriter<File>)> {
        let tmp = TempOutput::new(p)?;
        let f = File::create(&tmp.0)
            .map(BufWriter::new)
            .with_context(|| format!("cannot create {}", p.display()))?;
        Ok((tmp, f))
    };
    let (wire_tmp, mut wire) = create(output)?;
    let mut truth_tmp = None;
    let mut truth: Box<dyn std::io::Write> = match &args.truth {
        Some(p) => {
            let (t, f) = create(p)?;
            truth_tmp = Some(t);
            Box::new(f)
        }
        None => Box::new(std::io::sink()),
    };
    let summary = write_capture(&args.scenario, args.seed, &mut wire, &mut truth)?;
    use std::io::Write as _;
    wire.flush()
        .with_context(|| format!("cannot write {}", output.display()))?;
    truth.flush().context("cannot write --truth")?;
    drop((wire, truth));
    wire_tmp.commit(output)?;
    if let (Some(t), Some(p)) = (truth_tmp, &args.truth) {
        t.commit(p)?;
    }
    eprintln!("wrote {} samples to {}", summary.samples, output.display());
    Ok(true)
}

#[cfg(feature = "sim")]
/// Refuse an output `path` of `flag` whose folder is missing (never created) or that exists
/// without `--force`.
fn check_output(path: &std::path::Path, flag: &str, force: bool) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    anyhow::ensure!(
        dir.is_dir(),
        "cannot write {flag} {}: its folder {} does not exist; create it first",
        path.display(),
        dir.display()
    );
    anyhow::ensure!(
        force || std::fs::symlink_metadata(path).is_err(),
        "refusing to overwrite {} ({flag}): it exists; give --force to overwrite it",
        path.display()
    );
    Ok(())
}

#[cfg(feature = "sim")]
/// A temporary file beside an output, renamed over it by `commit` and removed if dropped
/// before: a failed run leaves no partial output.
struct TempOutput(PathBuf, bool);

#[cfg(feature = "sim")]
impl TempOutput {
    fn new(path: &std::path::Path) -> anyhow::Result<Self> {
        let name = path
            .file_name()
            .with_context(|| format!("{} is not a file name", path.display()))?;
        Ok(Self(
            path.with_file_name(format!(
                ".{}.tmp-{}",
                name.to_string_lossy(),
                std::process::id()
            )),
            false,
        ))
    }

    fn commit(mut self, path: &std::path::Path) -> anyhow::Result<()> {
        std::fs::rename(&self.0, path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        self.1 = true;
        Ok(())
    }
}

#[cfg(feature = "sim")]
impl Drop for TempOutput {
    fn drop(&mut self) {
        if !self.1 {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}
