//! The Zenoh side shared by `cpe-bridge serial`, `replay` and `sim`: one async task that
//! publishes what a reader thread hands it.
//!
//! A reader (a blocking thread that owns the port, the file or the simulator) sends [`Event`]s
//! over a bounded tokio channel. [`Outlet::run`] publishes them:
//! * samples as [`RawMsg`] on `cpe/<robot>/raw`, with `CongestionControl::Block` so that Zenoh
//!   never drops a raw sample between the bridge and the estimator;
//! * firmware text as [`LogMsg`] on `cpe/<robot>/log` (and an INFO log line);
//! * truth as [`TruthMsg`] on `cpe/<robot>/truth` (simulator only);
//! * every `status_interval`, a [`BridgeStatus`] on `cpe/<robot>/status`.
//!
//! It also holds the liveliness token `cpe/<robot>/alive/<service>` while it runs. When the
//! reader drops its sender, the outlet drains the channel, publishes a last status and returns.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::sync::mpsc;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;

use crate::msg::{keys, LogMsg, RawMsg, TruthMsg};
use crate::status::{BridgeStatus, Counters};
use crate::wire::Sample;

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
    pub robot: String,
    /// `service` field of the status and the liveliness token name.
    pub service: &'static str,
    /// `source` field of the status.
    pub source: &'static str,
    /// Declare the raw publisher (false for `sim --serial-out`).
    pub publish_raw: bool,
    /// Status period.
    pub status_interval: Duration,
}

/// Declared publishers and the liveliness token of one bridge-side service.
pub struct Outlet {
    cfg: OutletConfig,
    raw: Option<zenoh::pubsub::Publisher<'static>>,
    log: zenoh::pubsub::Publisher<'static>,
    truth: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    token: zenoh::liveliness::LivelinessToken,
    started: Instant,
}

/// Declare a JSON (`application/json`) publisher on `key` with `congestion`, with one clear
/// error naming the key.
pub async fn json_publisher(
    session: &zenoh::Session,
    key: String,
    congestion: CongestionControl,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .encoding(Encoding::APPLICATION_JSON)
        .congestion_control(congestion)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("cannot declare publisher on {key}"))
}

impl Outlet {
    /// Declare the publishers and the liveliness token.
    pub async fn declare(session: &zenoh::Session, cfg: OutletConfig) -> anyhow::Result<Self> {
        let robot = cfg.robot.as_str();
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
        let alive = keys::alive(robot, cfg.service);
        let token = session
            .liveliness()
            .declare_token(alive.clone())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("cannot declare liveliness token {alive}"))?;
        Ok(Self {
            cfg,
            raw,
            log,
            truth,
            status,
            token,
            started: Instant::now(),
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
        let mut last = (Instant::now(), counters.snapshot().samples);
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
            .map_err(|e| anyhow::anyhow!("{e}"))
            .context("cannot undeclare liveliness token")?;
        Ok(())
    }

    async fn publish(&self, ev: Event, counters: &Counters) -> anyhow::Result<()> {
        let robot = self.cfg.robot.as_str();
        match ev {
            Event::Sample(sample, rx_unix_ns) => {
                let Some(raw) = &self.raw else { return Ok(()) };
                let msg = RawMsg::new(&sample, rx_unix_ns);
                let payload = serde_json::to_vec(&msg).context("encode raw sample")?;
                raw.put(payload)
                    .await
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("cannot publish on {}", keys::raw(robot)))?;
                counters.add_sample();
                tracing::trace!(robot, seq = sample.seq, "raw sample published");
            }
            Event::Text(text, rx_unix_ns) => {
                tracing::info!(robot, text = %text, "firmware");
                let payload =
                    serde_json::to_vec(&LogMsg { rx_unix_ns, text }).context("encode log line")?;
                if let Err(e) = self.log.put(payload).await {
                    tracing::warn!(robot, cause = %e, "cannot publish firmware text");
                }
            }
            Event::Truth(truth) => {
                let payload = serde_json::to_vec(&truth).context("encode truth")?;
                self.truth
                    .put(payload)
                    .await
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("cannot publish on {}", keys::truth(robot)))?;
            }
        }
        Ok(())
    }

    async fn publish_status(&self, counters: &Counters, last: &mut (Instant, u64)) {
        let stats = counters.snapshot();
        let now = Instant::now();
        let dt_s = now.duration_since(last.0).as_secs_f64();
        let rate_hz = if dt_s > 0.0 {
            (stats.samples - last.1) as f64 / dt_s
        } else {
            0.0
        };
        *last = (now, stats.samples);
        let status = BridgeStatus {
            service: self.cfg.service.to_owned(),
            source: self.cfg.source.to_owned(),
            robot: self.cfg.robot.clone(),
            stats,
            port_connected: counters.port_connected(),
            rate_hz,
            uptime_s: now.duration_since(self.started).as_secs_f64(),
        };
        tracing::debug!(
            robot = %self.cfg.robot,
            samples = stats.samples,
            lost = stats.lost,
            bad_lines = stats.bad_lines,
            dropped = stats.dropped,
            "status"
        );
        match serde_json::to_vec(&status) {
            Ok(payload) => {
                if let Err(e) = self.status.put(payload).await {
                    tracing::warn!(robot = %self.cfg.robot, cause = %e, "cannot publish status");
                }
            }
            Err(e) => tracing::warn!(cause = %e, "cannot encode status"),
        }
    }
}
