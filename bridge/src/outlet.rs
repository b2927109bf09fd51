//! The Zenoh side shared by `cpe-bridge serial`, `replay` and `sim`: one async task that
//! publishes what a reader thread hands it.
//!
//! A reader (a blocking thread that owns the port, the file or the simulator) sends [`Event`]s
//! over a bounded tokio channel. [`Outlet::run`] publishes them:
//! * samples as [`RawMsg`] on `cpe/<robot>/raw`, with `CongestionControl::Block` so that Zenoh
//!   never drops a raw sample between the bridge and the estimator;
//! * firmware text as [`LogMsg`] on `cpe/<robot>/log`, and a log line at the level of
//!   [`firmware_level`] (the firmware's periodic `dbg:`/`status` lines at DEBUG);
//! * truth as [`TruthMsg`] on `cpe/<robot>/truth` (simulator only);
//! * every `status_interval`, a [`BridgeStatus`] on `cpe/<robot>/status`.
//!
//! It also holds the liveliness token `cpe/<robot>/alive/<service>` while it runs. When the
//! reader drops its sender, the outlet drains the channel, publishes a last status and returns.
//!
//! Nothing waits in silence: a bridge that publishes `raw` says at WARN when no estimator
//! holds `cpe/<robot>/alive/estimator` after [`NO_ESTIMATOR_WARN_AFTER`] (naming the robots
//! whose estimators are up: a `--robot` that is not the config's `robot.id`), and every
//! [`PROGRESS_EVERY`] at most it logs one INFO line of its counts when they changed.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::msg::{LogMsg, RawMsg, TruthMsg};
use cpe_protocol::status::{BridgeStatus, Source, StatusMsg};
use cpe_protocol::wire::Sample;
use cpe_protocol::{keys, RobotId};
use cpe_runtime::publish::{json_publisher, liveliness_token, put_json_or_warn};
use cpe_runtime::ZenohContext;
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;

use crate::status::Counters;

/// What a reader hands to the outlet.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A decoded sample and its host receive time (ns since the Unix epoch).
    Sample(Sample, u64),
    /// A firmware text line and its host receive time.
    Text(String, u64),
    /// Ground truth (simulator only).
    Truth(TruthMsg),
}

/// How an outlet presents itself.
#[derive(Debug, Clone)]
pub struct OutletConfig {
    /// Robot id for `cpe/<robot>/…`.
    pub robot: RobotId,
    /// Where the samples come from (the status's `source`).
    pub source: Source,
    /// Declare the raw publisher. False for `sim --serial-out`, which writes a serial device
    /// instead: its status then says `"service": "sim"` and its token is `alive/sim`.
    pub publish_raw: bool,
    /// Status period.
    pub status_interval: Duration,
    /// Bytes per second the source can carry (a serial line: baud / 10), to warn when the stream
    /// comes close to it; `None` for sources without a limit.
    pub line_capacity_bytes_per_s: Option<f64>,
    /// Check the firmware's boot banner against this config (`cpe-bridge serial --config`).
    pub banner: Option<BannerCheck>,
}

/// What to do with the firmware's boot banner ([`cpe_protocol::banner::Banner`]).
#[derive(Debug, Clone)]
pub struct BannerCheck {
    /// The robot config the banner must agree with.
    pub config: cpe_protocol::config::RobotConfig,
    /// `--ignore-banner`: a contradiction is a WARN; otherwise the bridge stops with an error.
    pub ignore: bool,
}

impl OutletConfig {
    /// The service name: `bridge` when publishing `raw`, else `sim`.
    pub fn service(&self) -> &'static str {
        if self.publish_raw {
            "bridge"
        } else {
            "sim"
        }
    }
}

/// How long a bridge publishes `raw` with no estimator for its robot before it says so.
pub const NO_ESTIMATOR_WARN_AFTER: Duration = Duration::from_secs(4);

/// The shortest time between two progress lines (INFO, only when the counts changed).
pub const PROGRESS_EVERY: Duration = Duration::from_secs(5);

/// The log level of a firmware text line. The firmware prefixes every line with `cpe-fw: `
/// (the QEMU build with `cpe-qemu: `); after that prefix, its periodic lines (`dbg: …` from the
/// simulated firmware, `status …` from the MBED's once-a-second report) are DEBUG, a line that
/// starts `ERROR`/`WARNING` is WARN, and every other line (boot banner, watchdog, refused
/// commands, bring-up replies) is INFO. All of them go to `cpe/<robot>/log` whatever the level.
pub fn firmware_level(text: &str) -> tracing::Level {
    let body = text.trim_start();
    let body = ["cpe-fw:", "cpe-qemu:"]
        .iter()
        .find_map(|p| body.strip_prefix(p))
        .unwrap_or(body)
        .trim_start();
    let lower = body.to_ascii_lowercase();
    if lower.starts_with("dbg:") || lower.starts_with("debug") || lower.starts_with("status ") {
        tracing::Level::DEBUG
    } else if lower.starts_with("error") || lower.starts_with("warning") {
        tracing::Level::WARN
    } else {
        tracing::Level::INFO
    }
}

/// A stream above this fraction of its line's capacity is warned about: a UART that full
/// delays and drops bytes.
pub const LINE_CAPACITY_WARN_FRACTION: f64 = 0.9;

/// Declared publishers and the liveliness token of one bridge-side service.
pub struct Outlet {
    cfg: OutletConfig,
    raw: Option<zenoh::pubsub::Publisher<'static>>,
    log: zenoh::pubsub::Publisher<'static>,
    truth: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    token: zenoh::liveliness::LivelinessToken,
    started: Instant,
    session: zenoh::Session,
}

impl Outlet {
    /// Declare the publishers and the liveliness token.
    pub async fn declare(session: &zenoh::Session, cfg: OutletConfig) -> anyhow::Result<Self> {
        let robot = &cfg.robot;
        let raw = if cfg.publish_raw {
            Some(json_publisher(session, keys::raw(robot), CongestionControl::Block).await?)
        } else {
            None
        };
        // Truth is complete too (the accuracy checks compare it sample by sample); log and status
        // are low-rate.
        let truth = json_publisher(session, keys::truth(robot), CongestionControl::Block).await?;
        let log = json_publisher(session, keys::log(robot), CongestionControl::Block).await?;
        let status = json_publisher(session, keys::status(robot), CongestionControl::Drop).await?;
        let token = liveliness_token(session, keys::alive(robot, cfg.service())).await?;
        Ok(Self {
            cfg,
            raw,
            log,
            truth,
            status,
            token,
            started: Instant::now(),
            session: session.clone(),
        })
    }

    /// Publish events until the channel closes, with a status every `status_interval`.
    pub async fn run(
        self,
        mut rx: mpsc::Receiver<Event>,
        counters: Arc<Counters>,
    ) -> anyhow::Result<()> {
        let mut tick = tokio::time::interval(self.cfg.status_interval);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last = Last::new(&counters);
        let watching = tokio_util::sync::CancellationToken::new();
        let _stop_watching = watching.clone().drop_guard();
        if self.cfg.publish_raw {
            tokio::spawn(cpe_runtime::presence::warn_until_alive(
                self.session.clone(),
                self.cfg.robot.clone(),
                &["estimator"],
                NO_ESTIMATOR_WARN_AFTER,
                "nobody estimates what this bridge publishes: start `cpe-estimator run --config \
                 <robot>.toml` (its robot.id must be this --robot)",
                watching,
            ));
        }
        loop {
            tokio::select! {
                ev = rx.recv() => match ev {
                    Some(ev) => self.publish(ev, &counters).await?,
                    None => break,
                },
                _ = tick.tick() => {
                    self.publish_status(&counters, &mut last).await;
                }
            }
        }
        self.publish_status(&counters, &mut last).await;
        let Outlet { token, .. } = self;
        token
            .undeclare()
            .await
            .zenoh_context(|| "cannot undeclare liveliness token")?;
        Ok(())
    }

    async fn publish(&self, ev: Event, counters: &Counters) -> anyhow::Result<()> {
        let robot = &self.cfg.robot;
        match ev {
            Event::Sample(sample, rx_unix_ns) => {
                let Some(raw) = &self.raw else { return Ok(()) };
                let msg = RawMsg::new(&sample, rx_unix_ns);
                let payload = serde_json::to_vec(&msg).context("encode raw sample")?;
                raw.put(payload)
                    .await
                    .zenoh_context(|| format!("cannot publish on {}", keys::raw(robot)))?;
                counters.add_sample();
                tracing::trace!(%robot, seq = sample.seq, "raw sample published");
            }
            Event::Text(text, rx_unix_ns) => {
                if let Some(check) = &self.cfg.banner {
                    let verdict =
                        cpe_protocol::banner::Banner::parse(&text).map(|b| b.check(&check.config));
                    if let Some(Err(why)) = verdict {
                        if check.ignore {
                            tracing::warn!(%robot, "{why} (--ignore-banner: running anyway)");
                        } else {
                            put_json_or_warn(&self.log, &LogMsg { rx_unix_ns, text }).await;
                            anyhow::bail!("{why}; give the right --config, or --ignore-banner");
                        }
                    }
                }
                match firmware_level(&text) {
                    tracing::Level::DEBUG => tracing::debug!(%robot, text = %text, "firmware"),
                    tracing::Level::WARN => tracing::warn!(%robot, text = %text, "firmware"),
                    _ => tracing::info!(%robot, text = %text, "firmware"),
                }
                put_json_or_warn(&self.log, &LogMsg { rx_unix_ns, text }).await;
            }
            Event::Truth(truth) => {
                let payload = serde_json::to_vec(&truth).context("encode truth")?;
                self.truth
                    .put(payload)
                    .await
                    .zenoh_context(|| format!("cannot publish on {}", keys::truth(robot)))?;
            }
        }
        Ok(())
    }

    async fn publish_status(&self, counters: &Counters, last: &mut Last) {
        let stats = counters.snapshot();
        let now = Instant::now();
        let dt_s = now.duration_since(last.at).as_secs_f64();
        let per_s = |now: u64, before: u64| {
            if dt_s > 0.0 {
                now.saturating_sub(before) as f64 / dt_s
            } else {
                0.0
            }
        };
        let rate_hz = per_s(stats.samples, last.samples);
        let bytes_per_s = per_s(stats.bytes, last.bytes);
        let changed =
            (stats.samples, stats.lost, stats.bad_lines, stats.dropped) != last.progress.1;
        if changed && now.duration_since(last.progress.0) >= PROGRESS_EVERY {
            tracing::info!(
                robot = %self.cfg.robot,
                samples = stats.samples,
                new = stats.samples.saturating_sub(last.progress.1 .0),
                lost = stats.lost,
                bad_lines = stats.bad_lines,
                text_lines = stats.text_lines,
                dropped = stats.dropped,
                "progress"
            );
            last.progress = (
                now,
                (stats.samples, stats.lost, stats.bad_lines, stats.dropped),
            );
        }
        *last = Last {
            at: now,
            samples: stats.samples,
            bytes: stats.bytes,
            warned_capacity: last.warned_capacity,
            progress: last.progress,
        };
        if let Some(capacity) = self.cfg.line_capacity_bytes_per_s {
            let full = bytes_per_s > LINE_CAPACITY_WARN_FRACTION * capacity;
            let due = last
                .warned_capacity
                .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(60));
            if full && due {
                last.warned_capacity = Some(now);
                tracing::warn!(
                    robot = %self.cfg.robot,
                    bytes_per_s = bytes_per_s.round(),
                    capacity_bytes_per_s = capacity.round(),
                    "the serial stream is at {:.0} % of the line's capacity: is --baud the \
                     firmware's rate (921600 for 1 kHz)? A full UART delays and drops bytes",
                    100.0 * bytes_per_s / capacity
                );
            }
        }
        let status = BridgeStatus {
            source: self.cfg.source,
            robot: self.cfg.robot.clone(),
            stats,
            port_connected: counters.port_connected(),
            rate_hz,
            bytes_per_s,
            uptime_s: now.duration_since(self.started).as_secs_f64(),
            commands: counters.commands(),
        };
        tracing::debug!(
            robot = %self.cfg.robot,
            samples = stats.samples,
            lost = stats.lost,
            bad_lines = stats.bad_lines,
            dropped = stats.dropped,
            "status"
        );
        let msg = if self.cfg.publish_raw {
            StatusMsg::Bridge(status)
        } else {
            StatusMsg::Sim(status)
        };
        put_json_or_warn(&self.status, &msg).await;
    }
}

/// Counters at the previous status, for rates.
struct Last {
    at: Instant,
    samples: u64,
    bytes: u64,
    warned_capacity: Option<Instant>,
    /// When the last progress line was logged, and the counts it showed (samples, lost, bad
    /// lines, dropped).
    progress: (Instant, (u64, u64, u64, u64)),
}

impl Last {
    fn new(counters: &Counters) -> Self {
        let s = counters.snapshot();
        let now = Instant::now();
        Self {
            at: now,
            samples: s.samples,
            bytes: s.bytes,
            warned_capacity: None,
            // The first progress line comes after the first PROGRESS_EVERY.
            progress: (now, (s.samples, s.lost, s.bad_lines, s.dropped)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_firmware_lines_are_debug_and_errors_are_warnings() {
        use tracing::Level;
        for (line, level) in [
            ("dbg: seq=100 vbat=24.01V loop_us=71", Level::DEBUG),
            (
                "cpe-fw: status seq=1000 dropped=0 enc_err_l=0 enc_err_r=0",
                Level::DEBUG,
            ),
            ("cpe-qemu: status samples=1000 seq=999", Level::DEBUG),
            (
                "cpe-fw: boot: cpe firmware, wire format CPE1 v1",
                Level::INFO,
            ),
            ("MBED CPE firmware 1.4.2 boot", Level::INFO),
            (
                "cpe-fw: watchdog: no command for 200 ms, stopping",
                Level::INFO,
            ),
            (
                "cpe-fw: ERROR: speed loop parameter 3 out of range",
                Level::WARN,
            ),
            (
                "cpe-fw: WARNING: left current sensor zero is far from mid-scale",
                Level::WARN,
            ),
        ] {
            assert_eq!(firmware_level(line), level, "{line}");
        }
    }
}
