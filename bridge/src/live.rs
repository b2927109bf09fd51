//! `cpe-bridge sim` live mode: the simulated robot in real time, on Zenoh or on a serial device.
//!
//! Data flow: a blocking thread steps [`Simulator`] once per sample period (scaled by
//! [`LiveSimOptions::speed`]), sleeping to absolute deadlines `start + n·period`, so a late
//! wake-up is caught up by the next samples and never accumulates as drift. It then either
//! * hands each sample (as sent, `SimOutput::sample`) to the [`Outlet`], which publishes it as
//!   `RawMsg` on `cpe/<robot>/raw`; the firmware text in the wire bytes goes to
//!   `cpe/<robot>/log` and corrupted lines are counted in the status, as the serial bridge
//!   would see them; or
//! * with [`LiveSimOptions::serial_out`], writes the exact wire bytes (`SimOutput::wire`, with
//!   its firmware text and corrupted lines) to that serial device, for example one end of a
//!   pseudo-terminal pair read by `cpe-bridge serial`.
//!
//! Truth is always published on `cpe/<robot>/truth`. The simulator shares no code with the
//! estimator.
//!
//! A **commanded scenario** (`commanded`, `commanded_box`) stands still until commands come:
//! with `serial_out`, the `$CMD1`/`$STOP` lines a bridge writes down that device (read before
//! each sample, as the firmware's UART would); without it, `cpe/<robot>/cmd` and `estop` from
//! Zenoh through the serial bridge's own gate ([`crate::gate`], [`crate::downlink`]), with the
//! scenario's nominal config and its `[limits]`.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::status::{BridgeStats, Source};
use cpe_protocol::wire::{Frame, LineDecoder};
use cpe_protocol::RobotId;
use cpe_runtime::io::{is_transient, sleep_until, unix_ns_now};
use cpe_sim::Simulator;
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

use crate::outlet::{Event, Outlet, OutletConfig};
use crate::status::{Counters, SeqTracker};

/// Options of the live simulated robot. Build with [`LiveSimOptions::new`], then change
/// fields.
#[derive(Debug, Clone)]
pub struct LiveSimOptions {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Robot id for `cpe/<robot>/…`.
    pub robot: RobotId,
    /// Write wire lines to this serial device instead of publishing `raw` (truth is still
    /// published on Zenoh).
    pub serial_out: Option<PathBuf>,
    /// Real-time factor (1.0 = real time, 2.0 = twice as fast).
    pub speed: f64,
    /// Baud rate set on the `serial_out` device.
    pub baud: u32,
    /// Period of `cpe/<robot>/status`.
    pub status_interval: Duration,
    /// Commanders allowed to drive a commanded scenario, highest priority first (the gate's
    /// `--commander`); empty: any.
    pub commanders: Vec<String>,
    /// The gate's `[limits]` (default: the scenario's nominal config's).
    pub limits: Option<cpe_protocol::command::LimitsConfig>,
}

impl LiveSimOptions {
    /// Scenario `scenario` with `seed` for `robot`, in real time, published on Zenoh.
    pub fn new(scenario: impl Into<String>, seed: u64, robot: RobotId) -> Self {
        Self {
            scenario: scenario.into(),
            seed,
            robot,
            serial_out: None,
            speed: 1.0,
            baud: crate::serial::DEFAULT_BAUD,
            status_interval: Duration::from_secs(1),
            commanders: Vec::new(),
            limits: None,
        }
    }
}

/// What a live run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LiveSummary {
    /// Counters; `samples` are the samples published (or written to `serial_out`).
    #[serde(flatten)]
    pub stats: BridgeStats,
    /// Sample periods stepped (including periods whose sample the simulator dropped).
    pub periods: u64,
    /// Largest lateness of a sample behind its deadline, s.
    pub max_late_s: f64,
    /// Whether the scenario ran to its end (false if cancelled).
    pub complete: bool,
}

/// Run the simulated robot in real time until the scenario ends or `cancel` fires.
pub async fn run(
    session: zenoh::Session,
    opts: LiveSimOptions,
    cancel: CancellationToken,
) -> anyhow::Result<()> {
    run_summary(session, opts, cancel).await.map(|_| ())
}

/// [`run`], returning what was done.
pub async fn run_summary(
    session: zenoh::Session,
    opts: LiveSimOptions,
    cancel: CancellationToken,
) -> anyhow::Result<LiveSummary> {
    anyhow::ensure!(
        opts.speed.is_finite() && opts.speed > 0.0,
        "--speed must be a positive number, got {}",
        opts.speed
    );
    // Fail early on an unknown scenario, before declaring anything.
    let probe = Simulator::new(&opts.scenario, opts.seed)?;
    let serial_out = opts.serial_out.is_some();
    // A commanded scenario takes commands: from the serial device it writes (a bridge's
    // downlink), or, without one, from Zenoh through the same gate the serial bridge runs.
    let gate = (probe.scenario().commanded && !serial_out).then(|| {
        let mut config = probe.nominal_config(opts.robot.clone());
        if let Some(limits) = opts.limits {
            config.limits = limits;
        }
        crate::gate::GateConfig::new(&config, opts.commanders.clone())
    });
    let counters = Arc::new(Counters::new());
    // The downlink's subscribers before the outlet's liveliness token (docs/interface.md).
    let (downlink, command_rx) = match gate {
        Some(cfg) => {
            let (line_tx, line_rx) = std::sync::mpsc::sync_channel(1024);
            let d = crate::downlink::Downlink::declare(
                &session,
                &opts.robot,
                cfg,
                line_tx,
                counters.clone(),
            )
            .await?;
            (Some(d), Some(line_rx))
        }
        None => (None, None),
    };
    let outlet = Outlet::declare(
        &session,
        OutletConfig {
            robot: opts.robot.clone(),
            source: Source::Sim,
            publish_raw: !serial_out,
            status_interval: opts.status_interval,
            line_capacity_bytes_per_s: None,
            banner: None,
        },
    )
    .await?;
    let (tx, rx) = mpsc::channel(1024);
    let stop = cancel.child_token();
    let commands = downlink.map(|d| tokio::spawn(d.run(stop.clone())));
    let stepper = {
        let (counters, stop, opts) = (counters.clone(), stop.clone(), opts.clone());
        tokio::task::spawn_blocking(move || {
            step_real_time(&opts, &counters, &tx, command_rx.as_ref(), &stop)
        })
    };
    let published = outlet.run(rx, counters.clone()).await;
    stop.cancel();
    let stepped = stepper.await.context("simulator thread join")?;
    if let Some(commands) = commands {
        commands.await.context("downlink task join")??;
    }
    published?;
    let mut summary = stepped?;
    summary.stats = counters.snapshot();
    tracing::info!(
        robot = %opts.robot,
        scenario = %opts.scenario,
        samples = summary.stats.samples,
        periods = summary.periods,
        max_late_ms = summary.max_late_s * 1e3,
        complete = summary.complete,
        "simulation finished"
    );
    Ok(summary)
}

fn step_real_time(
    opts: &LiveSimOptions,
    counters: &Counters,
    tx: &mpsc::Sender<Event>,
    commands: Option<&std::sync::mpsc::Receiver<cpe_protocol::downlink::Command>>,
    cancel: &CancellationToken,
) -> anyhow::Result<LiveSummary> {
    let mut sim = Simulator::new(&opts.scenario, opts.seed)?;
    let period_s = sim.sample_period_s() / opts.speed;
    anyhow::ensure!(
        period_s > 0.0,
        "the simulator's sample period must be positive"
    );
    let mut out = match &opts.serial_out {
        Some(path) => Some(
            serialport::new(path.display().to_string(), opts.baud)
                .timeout(Duration::from_millis(200))
                .open_native()
                .with_context(|| format!("cannot open serial output {}", path.display()))?,
        ),
        None => None,
    };
    counters.set_port_connected(true);
    let mut decoder = LineDecoder::new();
    let mut seq = SeqTracker::new();
    let mut summary = LiveSummary::default();
    let start = Instant::now();
    let mut rx_buf = [0u8; 1024];
    loop {
        // What the firmware received since the last sample: the gate's lines, or the bytes a
        // bridge wrote down the serial device.
        if let Some(commands) = commands {
            while let Ok(cmd) = commands.try_recv() {
                // A refusal is the firmware's to report (a cpe-fw text line).
                let _ = sim.command(&cmd);
            }
        }
        if let Some(port) = &mut out {
            if sim.scenario().commanded {
                read_available(port, &mut rx_buf, |bytes| {
                    sim.receive_serial(bytes);
                });
            }
        }
        let Some(output) = sim.next_sample() else {
            break;
        };
        let due = start + Duration::from_secs_f64(summary.periods as f64 * period_s);
        summary.periods += 1;
        if !sleep_until(due, cancel) {
            return Ok(summary);
        }
        summary.max_late_s = summary.max_late_s.max(due.elapsed().as_secs_f64());
        match &mut out {
            Some(port) => {
                let path = opts
                    .serial_out
                    .as_deref()
                    .unwrap_or(std::path::Path::new(""));
                if !write_fully(port, &output.wire, cancel)
                    .with_context(|| format!("cannot write to {}", path.display()))?
                {
                    return Ok(summary);
                }
                counters.add_bytes(output.wire.len());
                if output.sample.is_some() {
                    counters.add_sample();
                }
            }
            None => {
                let rx_unix_ns = unix_ns_now();
                // The wire bytes carry the firmware text and corrupted lines: treat them as the
                // serial bridge would. The sample itself is taken as sent.
                counters.add_bytes(output.wire.len());
                decoder.extend(&output.wire);
                while let Some(frame) = decoder.next_frame() {
                    counters.add_frame(&frame);
                    if let Frame::Text(text) = frame {
                        if tx.blocking_send(Event::Text(text, rx_unix_ns)).is_err() {
                            return Ok(summary);
                        }
                    }
                }
                if let Some(sample) = output.sample {
                    counters.add_seq_event(seq.observe(sample.seq));
                    if tx.blocking_send(Event::Sample(sample, rx_unix_ns)).is_err() {
                        return Ok(summary);
                    }
                }
            }
        }
        if tx.blocking_send(Event::Truth(output.truth)).is_err() {
            return Ok(summary);
        }
    }
    summary.complete = true;
    Ok(summary)
}

/// Hand `f` every byte the device holds now, without waiting for more.
fn read_available(port: &mut serialport::TTYPort, buf: &mut [u8], mut f: impl FnMut(&[u8])) {
    use serialport::SerialPort as _;
    use std::io::Read as _;
    while port.bytes_to_read().is_ok_and(|n| n > 0) {
        match port.read(buf) {
            Ok(0) => return,
            Ok(n) => f(&buf[..n]),
            Err(_) => return,
        }
    }
}

/// Write all of `bytes`, waiting (with one WARN) while the reader of the device is not keeping
/// up. Ok(false) if cancelled.
fn write_fully(
    port: &mut impl Write,
    bytes: &[u8],
    cancel: &CancellationToken,
) -> std::io::Result<bool> {
    let mut rest = bytes;
    let mut warned = false;
    while !rest.is_empty() {
        if cancel.is_cancelled() {
            return Ok(false);
        }
        match port.write(rest) {
            Ok(0) => return Err(std::io::ErrorKind::WriteZero.into()),
            Ok(n) => rest = &rest[n..],
            Err(e) if is_transient(&e) => {
                if !warned {
                    warned = true;
                    tracing::warn!("serial output is full: is anything reading the other end?");
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}
