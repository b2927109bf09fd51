//! `cpe/<robot>/status`: the counters each service publishes about once a second.
//!
//! Every status is one JSON object whose `"service"` field says who sent it; [`StatusMsg`] is
//! that object as a Rust enum (`#[serde(tag = "service")]`), so a client reads any status into
//! one type and matches on the service:
//!
//! | `service` | sent by | payload |
//! |---|---|---|
//! | `bridge` | `cpe-bridge serial`, `replay`, `sim` (when it publishes `raw`) | [`BridgeStatus`] |
//! | `sim` | `cpe-bridge sim --serial-out` (writes a serial device) | [`BridgeStatus`] |
//! | `estimator` | `cpe-estimator run` | [`EstimatorStatus`] |
//! | `viewer` | `cpe-viewer log` | [`ViewerStatus`] |
//! | `pusher` | `cpe-pusher run` | [`PusherStatus`] |
//!
//! Counters only grow while a service runs. Rates are over the last status interval.

use serde::{Deserialize, Serialize};

use crate::config::PipelineKind;
use crate::keys::RobotId;
pub use crate::wire::BadLineCounts;

/// Any service's status, tagged by its `"service"` field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "service", rename_all = "lowercase")]
pub enum StatusMsg {
    /// A bridge-side service that publishes `raw`.
    Bridge(BridgeStatus),
    /// The simulated robot writing a serial device (`sim --serial-out`).
    Sim(BridgeStatus),
    /// The estimator.
    Estimator(EstimatorStatus),
    /// The Rerun logger.
    Viewer(ViewerStatus),
    /// The pushing controller (`cpe-pusher run`).
    Pusher(PusherStatus),
}

impl StatusMsg {
    /// The `"service"` name.
    pub fn service(&self) -> &'static str {
        match self {
            Self::Bridge(_) => "bridge",
            Self::Sim(_) => "sim",
            Self::Estimator(_) => "estimator",
            Self::Viewer(_) => "viewer",
            Self::Pusher(_) => "pusher",
        }
    }
}

/// Where a bridge-side service's samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// A serial port (`cpe-bridge serial`).
    Serial,
    /// A recorded capture (`cpe-bridge replay`).
    Replay,
    /// The simulated robot (`cpe-bridge sim`).
    Sim,
}

/// Counters of a bridge-side service (the serial bridge, replay or the live simulator).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeStats {
    /// Samples published on `cpe/<robot>/raw` (or, for `sim --serial-out`, written).
    pub samples: u64,
    /// Samples missing from the seq sequence seen at the bridge (gaps), e.g. while unplugged.
    pub lost: u64,
    /// Times seq went backwards or repeated (firmware restart); not counted as lost.
    pub seq_restarts: u64,
    /// Dropped lines, all kinds together.
    pub bad_lines: u64,
    /// Dropped lines by kind.
    pub bad_by_kind: BadLineCounts,
    /// Firmware text lines (logged and published on `cpe/<robot>/log`).
    pub text_lines: u64,
    /// Empty lines (a bare `\n` or `\r\n`): skipped, neither samples nor firmware text.
    #[serde(default)]
    pub blank_lines: u64,
    /// Samples (and firmware text lines) dropped because the local queue to the publisher was
    /// full (data loss; logged at ERROR).
    pub dropped: u64,
    /// Times the serial port was reopened after it was lost.
    pub reconnects: u64,
    /// Bytes read from the source.
    #[serde(default)]
    pub bytes: u64,
}

/// `cpe/<robot>/status` of the bridge-side services (`"service": "bridge"` or `"sim"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeStatus {
    /// Where the samples come from.
    pub source: Source,
    /// The robot id.
    pub robot: RobotId,
    /// The counters (flattened into the object).
    #[serde(flatten)]
    pub stats: BridgeStats,
    /// Whether the serial port is open (replay and sim: whether the source is open).
    pub port_connected: bool,
    /// Samples per second published since the previous status.
    pub rate_hz: f64,
    /// Bytes per second read since the previous status.
    #[serde(default)]
    pub bytes_per_s: f64,
    /// Seconds since the service started.
    pub uptime_s: f64,
    /// The downlink's counters (`cpe-bridge serial --config`, the live simulator); absent where
    /// the service takes no commands.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commands: Option<CommandStats>,
}

/// Commands refused, by why (each refused command is counted once, under the first reason that
/// applies, in this order).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandRefusals {
    /// Not a JSON `CmdMsg` / `EstopMsg`.
    pub malformed: u64,
    /// `v_m_s` or `omega_rad_s` NaN or infinite.
    pub non_finite: u64,
    /// A `source` that is not one of the bridge's `--commander` names.
    pub unknown_source: u64,
    /// While the e-stop is engaged.
    pub estop: u64,
    /// A `seq` not newer than the last one taken from its source (a replay, or out of order).
    pub stale: u64,
    /// `|v_m_s|` or `|omega_rad_s|` beyond `[limits]`.
    pub over_limit: u64,
}

impl CommandRefusals {
    /// Sum over every reason.
    pub fn total(&self) -> u64 {
        self.malformed
            + self.non_finite
            + self.unknown_source
            + self.estop
            + self.stale
            + self.over_limit
    }
}

/// The downlink's counters and state: what came on `cpe/<robot>/cmd` and `estop`, and what went
/// down to the wheels.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandStats {
    /// `cmd` messages received: `forwarded + preempted + refused.total()`.
    pub received: u64,
    /// Commands taken and sent down as wheel speeds.
    pub forwarded: u64,
    /// Commands refused, by why.
    pub refused: CommandRefusals,
    /// Commands from a source of lower priority while a higher one drives: not sent down.
    pub preempted: u64,
    /// Times the bridge's watchdog stopped the wheels (no fresh command within the timeout).
    pub watchdog_stops: u64,
    /// Times the dead-man switch engaged the e-stop (the driving commander's liveliness token
    /// disappeared while it commanded motion).
    pub deadman_stops: u64,
    /// `estop` messages received (engage or release).
    pub estop_messages: u64,
    /// Whether the e-stop is engaged now (latched until an explicit release).
    pub estop_engaged: bool,
    /// Why it was engaged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estop_reason: Option<String>,
    /// The source whose commands drive the wheels now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub driver: Option<String>,
    /// `$CMD1` and `$STOP` lines sent down.
    pub lines_written: u64,
    /// Lines that could not be sent down (the port was closed or the write failed).
    pub lines_not_written: u64,
}

/// `cpe/<robot>/status` of the pusher (`"service": "pusher"`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PusherStatus {
    /// The mode of the push in progress (`null` before the first path), as on `push`:
    /// `approach`, `push`, `recover`, `done`, `failed`.
    pub mode: Option<String>,
    /// Commands put on `cmd` so far.
    pub commands: u64,
    /// Paths received on `cpe/<robot>/path`.
    pub paths_received: u64,
    /// Paths refused (not a path, or one that does not validate).
    pub paths_refused: u64,
    /// Pose estimates received.
    pub estimates: u64,
    /// Pushes that ended done.
    pub done: u64,
    /// Pushes that ended failed.
    pub failed: u64,
    /// Seconds since the service started.
    pub uptime_s: f64,
}

/// Messages the estimator dropped, by reason. Every one of them is also logged at ERROR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Dropped {
    /// Raw payloads that were not a JSON `RawMsg` (also in `bad_payloads`).
    pub bad_payload: u64,
    /// Outputs whose `put` returned an error.
    pub publish_error: u64,
}

impl Dropped {
    /// Sum over all reasons.
    pub fn total(&self) -> u64 {
        self.bad_payload + self.publish_error
    }
}

/// Estimator outputs published, per key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Published {
    /// `torque` messages.
    pub torque: u64,
    /// `pose` messages.
    pub pose: u64,
    /// `contact` messages.
    pub contact: u64,
}

/// Estimator rates over the last status interval, Hz.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Rates {
    /// Raw samples estimated per second.
    pub samples_hz: f64,
    /// `torque` messages per second.
    pub torque_hz: f64,
    /// `pose` messages per second.
    pub pose_hz: f64,
    /// `contact` messages per second.
    pub contact_hz: f64,
}

/// `cpe/<robot>/status` of the estimator (`"service": "estimator"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorStatus {
    /// Robot id.
    pub robot: RobotId,
    /// Observer pipeline.
    pub pipeline: PipelineKind,
    /// Samples estimated.
    pub samples: u64,
    /// Samples lost upstream (seq gaps).
    pub lost: u64,
    /// Estimator restarts (seq going backwards, large time gaps: a restarted bridge).
    pub resets: u64,
    /// Messages this service dropped, by reason.
    pub dropped: Dropped,
    /// Raw payloads that were not a JSON `RawMsg`.
    pub bad_payloads: u64,
    /// Outputs published per key.
    pub published: Published,
    /// Contacts detected.
    pub contacts: u64,
    /// Whether the newest estimate is in contact.
    pub in_contact: bool,
    /// Rates over the last status interval.
    pub rates: Rates,
    /// Seconds since the service started.
    pub uptime_s: f64,
}

/// What the Rerun logger has counted since it started: in its `status` (flattened) and in the
/// report it returns when it stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ViewerCounts {
    /// Samples received from Zenoh.
    pub received: u64,
    /// Of `received`: the per-sample messages (torque, pose, contact, truth), before
    /// `--decimate`.
    #[serde(default)]
    pub per_sample: u64,
    /// Samples that did not decode.
    pub decode_errors: u64,
    /// Samples skipped by `--decimate`.
    pub decimated: u64,
    /// Samples the estimator numbered that never arrived and were not recovered: `torque` the
    /// link dropped (it is not cached), or `contact`/`pose` older than the estimator's cache.
    #[serde(default)]
    pub missed: u64,
    /// Estimates (contact, pose, torque) that arrived with a `seq` not above the previous one
    /// of their stream: 0 when recovery delivers in order (an MBED reset counts once).
    #[serde(default)]
    pub out_of_order: u64,
}

/// `cpe/<robot>/status` of the Rerun logger (`"service": "viewer"`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ViewerStatus {
    /// The counters (flattened into the object).
    #[serde(flatten)]
    pub counts: ViewerCounts,
    /// Events lost by the sinks (their queues were full), all sinks together.
    pub dropped: u64,
    /// Events queued for the file sink now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_queued: Option<u64>,
    /// Events the file sink lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_dropped: Option<u64>,
    /// Events queued for the remote (viewer or gRPC server) sink now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remote_queued: Option<u64>,
    /// Events the remote sink lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remote_dropped: Option<u64>,
    /// Seconds since the logger started.
    pub uptime_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bridge() -> BridgeStatus {
        BridgeStatus {
            source: Source::Serial,
            robot: RobotId::new("r1").expect("id"),
            stats: BridgeStats {
                samples: 3,
                ..BridgeStats::default()
            },
            port_connected: true,
            rate_hz: 1000.0,
            bytes_per_s: 65_000.0,
            uptime_s: 1.5,
            commands: None,
        }
    }

    #[test]
    fn bridge_status_json_is_flat_and_names_the_service() {
        let st = StatusMsg::Bridge(bridge());
        let v = serde_json::to_value(&st).expect("json");
        assert_eq!(v["service"], "bridge");
        assert_eq!(v["source"], "serial");
        assert_eq!(v["samples"], 3);
        assert_eq!(v["bad_by_kind"]["bad_checksum"], 0);
        let back: StatusMsg = serde_json::from_value(v).expect("round trip");
        assert_eq!(back, st);
        assert_eq!(back.service(), "bridge");
    }

    #[test]
    fn every_service_reads_back_into_one_type() {
        let est = StatusMsg::Estimator(EstimatorStatus {
            robot: RobotId::new("r2").expect("id"),
            pipeline: PipelineKind::Kalman,
            samples: 10,
            lost: 1,
            resets: 0,
            dropped: Dropped::default(),
            bad_payloads: 0,
            published: Published::default(),
            contacts: 1,
            in_contact: true,
            rates: Rates::default(),
            uptime_s: 2.0,
        });
        let viewer = StatusMsg::Viewer(ViewerStatus {
            counts: ViewerCounts {
                received: 5,
                ..ViewerCounts::default()
            },
            file_dropped: Some(0),
            ..ViewerStatus::default()
        });
        for st in [StatusMsg::Sim(bridge()), est, viewer] {
            let text = serde_json::to_string(&st).expect("json");
            let back: StatusMsg = serde_json::from_str(&text).expect(&text);
            assert_eq!(back, st, "{text}");
        }
        let text = r#"{"service":"estimator","pipeline":"kalman"}"#;
        assert!(
            serde_json::from_str::<StatusMsg>(text).is_err(),
            "incomplete"
        );
        assert!(serde_json::from_str::<StatusMsg>(r#"{"service":"x"}"#).is_err());
    }
}
