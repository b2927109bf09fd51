//! One robot's share of the service: its estimator, its counters, its newest outputs and the
//! reused JSON buffers. [`RobotState::on_raw`] is the whole per-sample path minus the network:
//! decode `RawMsg` → [`Estimator::step`] → encode what the decimation says to publish.
//!
//! No Zenoh in here, so the per-sample logic is unit-tested without a session.

use cpe_bridge::msg::{LatestMsg, RawMsg};
use serde::Serialize;

use crate::config::RobotConfig;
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
    BadPayload(#[from] serde_json::Error),
}

/// What to publish after one sample. The bytes are in [`RobotState`]'s buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Emit {
    /// Publish `torque_json`.
    pub torque: bool,
    /// Publish `pose_json`.
    pub pose: bool,
    /// Publish `contact_json`.
    pub contact: bool,
}

/// Messages dropped by this service, by reason. Every one of them is also logged at ERROR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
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

/// Outputs published, per key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
pub struct Published {
    /// `torque` messages.
    pub torque: u64,
    /// `pose` messages.
    pub pose: u64,
    /// `contact` messages.
    pub contact: u64,
}

/// The `latest` reply: interface §2's `{"torque", "pose", "contact"}` plus the robot id.
#[derive(Debug, Clone, Serialize)]
pub struct LatestReply<'a> {
    /// Robot id.
    pub robot: &'a str,
    /// The newest of each output.
    #[serde(flatten)]
    pub latest: LatestMsg,
}

/// Per-robot state, behind one mutex in the service.
#[derive(Debug)]
pub struct RobotState {
    /// Robot id.
    pub id: String,
    /// Pipeline this robot's estimator runs.
    pub pipeline: PipelineKind,
    estimator: Estimator,
    decimation: Decimation,
    /// Samples seen by this service (the decimation phase).
    received: u64,
    /// Raw payloads that did not decode.
    pub bad_payloads: u64,
    /// Dropped messages by reason.
    pub dropped: Dropped,
    /// Published outputs by key.
    pub published: Published,
    /// The newest outputs, `None` before the first sample.
    pub latest: Option<LatestMsg>,
    last_in_contact: bool,
    /// Reused buffer holding the last encoded torque.
    pub torque_json: Vec<u8>,
    /// Reused buffer holding the last encoded pose.
    pub pose_json: Vec<u8>,
    /// Reused buffer holding the last encoded contact.
    pub contact_json: Vec<u8>,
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
            dropped: Dropped::default(),
            published: Published::default(),
            latest: None,
            last_in_contact: false,
            torque_json: Vec::with_capacity(256),
            pose_json: Vec::with_capacity(256),
            contact_json: Vec::with_capacity(256),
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
        let raw: RawMsg = match serde_json::from_slice(payload) {
            Ok(raw) => raw,
            Err(e) => {
                self.bad_payloads += 1;
                self.dropped.bad_payload += 1;
                return Err(e.into());
            }
        };
        let out = self.estimator.step(&raw.sample());
        let phase = self.received;
        self.received += 1;
        let changed = out.contact.in_contact != self.last_in_contact;
        self.last_in_contact = out.contact.in_contact;
        self.latest = Some(LatestMsg {
            torque: out.torque,
            pose: out.pose,
            contact: out.contact,
        });
        let emit = Emit {
            torque: phase.is_multiple_of(u64::from(self.decimation.torque.max(1))),
            pose: phase.is_multiple_of(u64::from(self.decimation.pose.max(1))),
            contact: changed || phase.is_multiple_of(u64::from(self.decimation.contact.max(1))),
        };
        if emit.torque {
            encode(&mut self.torque_json, &out.torque);
        }
        if emit.pose {
            encode(&mut self.pose_json, &out.pose);
        }
        if emit.contact {
            encode(&mut self.contact_json, &out.contact);
        }
        Ok(emit)
    }

    /// The `latest` reply as JSON, `None` before the first sample.
    pub fn latest_json(&self) -> Option<Vec<u8>> {
        let latest = self.latest?;
        serde_json::to_vec(&LatestReply {
            robot: &self.id,
            latest,
        })
        .ok()
    }
}

/// Serialize `msg` into `buf`, reusing its allocation. The payload structs are plain numbers,
/// options and bools, so serialization cannot fail; a failure would leave `buf` empty.
fn encode<T: Serialize>(buf: &mut Vec<u8>, msg: &T) {
    buf.clear();
    if serde_json::to_writer(&mut *buf, msg).is_err() {
        buf.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_bridge::wire::Sample;

    fn raw(seq: u32) -> Vec<u8> {
        let s = Sample {
            seq,
            t_us: seq.wrapping_mul(1000),
            enc_l: 0,
            enc_r: 0,
            i_l_ma: 0,
            i_r_ma: 0,
            iref_l_ma: 0,
            iref_r_ma: 0,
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
        assert_eq!(st.dropped.bad_payload, 2);
        assert_eq!(st.stats().samples, 0);
        assert!(st.latest.is_none());
        assert!(st.latest_json().is_none());
    }

    #[test]
    fn every_sample_publishes_all_three_without_decimation() {
        let mut st = state(Decimation::default());
        for seq in 0..5 {
            let emit = st.on_raw(&raw(seq)).expect("valid raw");
            assert_eq!(
                emit,
                Emit {
                    torque: true,
                    pose: true,
                    contact: true
                }
            );
            let c: serde_json::Value =
                serde_json::from_slice(&st.contact_json).expect("contact json");
            assert!(c.get("in_contact").is_some_and(|v| v.is_boolean()));
            let p: serde_json::Value = serde_json::from_slice(&st.pose_json).expect("pose json");
            assert!(p.get("x_m").is_some_and(|v| v.is_number()));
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
            counts.0 += u32::from(emit.torque);
            counts.1 += u32::from(emit.pose);
            counts.2 += u32::from(emit.contact);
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
