//! One robot's share of the service: its estimator, its counters and its newest outputs.
//! [`RobotState::on_raw`] is the whole per-sample path minus the network: decode `RawMsg` →
//! [`Estimator::step`] → encode what the decimation says to publish, as owned payloads that the
//! caller publishes *after* releasing the robot's lock (a blocked `put` never holds up the
//! `latest` queryable or the status task).
//!
//! No Zenoh in here, so the per-sample logic is unit-tested without a session.

use cpe_protocol::config::RobotConfig;
use cpe_protocol::decode::DecodeError;
use cpe_protocol::msg::LatestMsg;
use cpe_protocol::RobotId;
use serde::Serialize;

use crate::contact_log::ContactLog;
use crate::core::{Estimator, PipelineKind};

/// Publish every `n`-th output of each key (1 = every sample).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decimation {
    /// Every n-th torque.
    pub torque: u32,
    /// Every n-th pose.
    pub pose: u32,
    /// Every n-th contact. Contact state changes are published whatever this is.
    pub contact: u32,
}

impl Default for Decimation {
    fn default() -> Self {
        Self {
            torque: 1,
            pose: 1,
            contact: 1,
        }
    }
}

/// Why an incoming message was not estimated.
#[derive(Debug, thiserror::Error)]
pub enum RawError {
    /// The payload is not a JSON `RawMsg`.
    #[error("payload is not a raw sample: {0}")]
    BadPayload(#[from] DecodeError),
}

/// What to publish after one sample: the encoded payloads, `None` where the decimation skips.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Emit {
    /// The `torque` payload.
    pub torque: Option<Vec<u8>>,
    /// The `pose` payload.
    pub pose: Option<Vec<u8>>,
    /// The `contact` payload.
    pub contact: Option<Vec<u8>>,
}

/// Per-robot state, behind one mutex in the service.
#[derive(Debug)]
pub struct RobotState {
    /// Robot id.
    pub id: RobotId,
    /// Pipeline this robot's estimator runs.
    pub pipeline: PipelineKind,
    estimator: Estimator,
    decimation: Decimation,
    /// Samples seen by this service (the decimation phase).
    received: u64,
    /// Raw payloads that did not decode.
    pub bad_payloads: u64,
    /// The newest outputs, `None` before the first sample.
    pub latest: Option<LatestMsg>,
    last_in_contact: bool,
    contacts: ContactLog,
}

impl RobotState {
    /// A fresh state for `cfg`, running `pipeline`.
    pub fn new(cfg: &RobotConfig, pipeline: PipelineKind, decimation: Decimation) -> Self {
        Self {
            id: cfg.robot.id.clone(),
            pipeline,
            estimator: Estimator::new(cfg, pipeline),
            decimation,
            received: 0,
            bad_payloads: 0,
            latest: None,
            last_in_contact: false,
            contacts: ContactLog::new(cfg.robot.id.clone()),
        }
    }

    /// The estimator's counters (samples, lost, resets, contacts).
    pub fn stats(&self) -> crate::core::Stats {
        self.estimator.stats()
    }

    /// Whether the newest contact estimate is in contact.
    pub fn in_contact(&self) -> bool {
        self.last_in_contact
    }

    /// Decode one raw payload, step the estimator and encode the outputs to publish.
    pub fn on_raw(&mut self, payload: &[u8]) -> Result<Emit, RawError> {
        let raw = match cpe_protocol::decode::raw(payload) {
            Ok(raw) => raw,
            Err(e) => {
                self.bad_payloads += 1;
                return Err(e.into());
            }
        };
        let out = self.estimator.step(&raw.sample);
        let phase = self.received;
        self.received += 1;
        let changed = out.contact.in_contact != self.last_in_contact;
        self.last_in_contact = out.contact.in_contact;
        self.contacts.observe(&out.contact);
        self.latest = Some(LatestMsg {
            robot: None,
            torque: out.torque,
            pose: out.pose,
            contact: out.contact,
        });
        let every = |n: u32| phase.is_multiple_of(u64::from(n.max(1)));
        Ok(Emit {
            torque: every(self.decimation.torque).then(|| encode(&out.torque)),
            pose: every(self.decimation.pose).then(|| encode(&out.pose)),
            contact: (changed || every(self.decimation.contact)).then(|| encode(&out.contact)),
        })
    }

    /// The `latest` reply as JSON (the newest outputs and the robot id), `None` before the first
    /// sample.
    pub fn latest_json(&self) -> Option<Vec<u8>> {
        let mut latest = self.latest.clone()?;
        latest.robot = Some(self.id.clone());
        Some(encode(&latest))
    }
}

/// Serialize `msg` as JSON. The payload structs are plain numbers, options, bools and ids, so
/// serialization cannot fail; a failure would give an empty payload, which every reader rejects.
fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut buf = Vec::with_capacity(256);
    if serde_json::to_writer(&mut buf, msg).is_err() {
        buf.clear();
    }
    buf
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::msg::RawMsg;
    use cpe_protocol::wire::Sample;

    fn raw(seq: u32) -> Vec<u8> {
        let s = Sample {
            seq,
            t_us: seq.wrapping_mul(1000),
            ..Sample::default()
        };
        serde_json::to_vec(&RawMsg::new(&s, 1)).expect("encode raw")
    }

    fn state(decimation: Decimation) -> RobotState {
        RobotState::new(&RobotConfig::reference(), PipelineKind::DEFAULT, decimation)
    }

    #[test]
    fn bad_payload_is_counted_and_not_stepped() {
        let mut st = state(Decimation::default());
        assert!(st.on_raw(b"{not json").is_err());
        assert!(st.on_raw(br#"{"seq": 1}"#).is_err());
        assert_eq!(st.bad_payloads, 2);
        assert_eq!(st.stats().samples, 0);
        assert!(st.latest.is_none());
        assert!(st.latest_json().is_none());
    }

    #[test]
    fn every_sample_publishes_all_three_without_decimation() {
        let mut st = state(Decimation::default());
        for seq in 0..5 {
            let emit = st.on_raw(&raw(seq)).expect("valid raw");
            let c: serde_json::Value =
                serde_json::from_slice(&emit.contact.expect("contact")).expect("contact json");
            assert!(c.get("in_contact").is_some_and(|v| v.is_boolean()));
            let p: serde_json::Value =
                serde_json::from_slice(&emit.pose.expect("pose")).expect("pose json");
            assert!(p.get("x_m").is_some_and(|v| v.is_number()));
            let t: serde_json::Value =
                serde_json::from_slice(&emit.torque.expect("torque")).expect("torque json");
            assert!(t["left"].get("reaction_nm").is_some_and(|v| v.is_number()));
        }
        assert_eq!(st.stats().samples, 5);
    }

    #[test]
    fn decimation_publishes_every_nth_and_latest_holds_the_newest() {
        let mut st = state(Decimation {
            torque: 10,
            pose: 4,
            contact: 1,
        });
        let mut counts = (0, 0, 0);
        for seq in 0..40 {
            let emit = st.on_raw(&raw(seq)).expect("valid raw");
            counts.0 += u32::from(emit.torque.is_some());
            counts.1 += u32::from(emit.pose.is_some());
            counts.2 += u32::from(emit.contact.is_some());
        }
        assert_eq!(counts, (4, 10, 40));
        let latest: serde_json::Value =
            serde_json::from_slice(&st.latest_json().expect("latest after samples")).expect("json");
        assert_eq!(latest["robot"], "r1");
        for part in ["torque", "pose", "contact"] {
            assert!(latest[part].is_object(), "latest lacks {part}: {latest}");
        }
    }
}
