//! One robot's share of the service: its estimator, its counters and its newest outputs.
//! [`RobotState::on_raw`] is the whole per-sample path minus the network: decode `RawMsg` →
//! [`Estimator::step`] → encode what the decimation says to publish, as owned payloads that the
//! caller publishes *after* releasing the robot's lock (a blocked `put` never holds up the
//! `latest` queryable or the status task).
//!
//! No Zenoh in here, so the per-sample logic is unit-tested without a session.

use cpe_protocol::batch::{ContactBatch, PoseBatch, TorqueBatch};
use cpe_protocol::codec::Codec;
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
    /// The three batches, when this sample filled them.
    pub batches: Option<BatchEmit>,
}

/// Encoded `batch/torque`, `batch/pose` and `batch/contact` payloads: the same samples.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BatchEmit {
    /// `batch/torque`.
    pub torque: Vec<u8>,
    /// `batch/pose`.
    pub pose: Vec<u8>,
    /// `batch/contact`.
    pub contact: Vec<u8>,
    /// Samples in each.
    pub rows: usize,
}

/// The batches being filled: every sample goes in, whatever the decimation.
#[derive(Debug, Default)]
struct Batches {
    /// Samples per batch.
    rows: usize,
    /// Their encoding.
    codec: Codec,
    torque: TorqueBatch,
    pose: PoseBatch,
    contact: ContactBatch,
}

impl Batches {
    fn take(&mut self) -> Option<BatchEmit> {
        if self.contact.is_empty() {
            return None;
        }
        let codec = self.codec;
        let out = BatchEmit {
            torque: encode(codec, &self.torque),
            pose: encode(codec, &self.pose),
            contact: encode(codec, &self.contact),
            rows: self.contact.len(),
        };
        self.torque.clear();
        self.pose.clear();
        self.contact.clear();
        Some(out)
    }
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
    /// Encoding of the outputs (not of `latest`, which is JSON).
    codec: Codec,
    /// `None`: no batches.
    batches: Option<Batches>,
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
            codec: Codec::Json,
            batches: None,
        }
    }

    /// Encode the per-sample outputs in `codec`, and fill batches of `batch_rows` samples
    /// (0: none) encoded in `batch_codec`.
    pub fn with_output(mut self, codec: Codec, batch_rows: usize, batch_codec: Codec) -> Self {
        self.codec = codec;
        self.batches = (batch_rows > 0).then(|| Batches {
            rows: batch_rows,
            codec: batch_codec,
            ..Batches::default()
        });
        self
    }

    /// The batches filled so far, encoded, and emptied (`None` when empty or off): for a
    /// flush when samples stop coming, and at the end.
    pub fn take_batches(&mut self) -> Option<BatchEmit> {
        self.batches.as_mut()?.take()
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
        let codec = self.codec;
        let batches = match self.batches.as_mut() {
            Some(b) => {
                b.torque.push(&out.torque);
                b.pose.push(&out.pose);
                b.contact.push(&out.contact);
                if b.contact.len() >= b.rows {
                    b.take()
                } else {
                    None
                }
            }
            None => None,
        };
        Ok(Emit {
            torque: every(self.decimation.torque).then(|| encode(codec, &out.torque)),
            pose: every(self.decimation.pose).then(|| encode(codec, &out.pose)),
            contact: (changed || every(self.decimation.contact))
                .then(|| encode(codec, &out.contact)),
            batches,
        })
    }

    /// The `latest` reply as JSON (the newest outputs and the robot id), `None` before the first
    /// sample.
    pub fn latest_json(&self) -> Option<Vec<u8>> {
        let mut latest = self.latest.clone()?;
        latest.robot = Some(self.id.clone());
        Some(encode(Codec::Json, &latest))
    }
}

/// Serialize `msg` in `codec`. The payload structs are plain numbers, options, bools and ids,
/// so serialization cannot fail; a failure would give an empty payload, which every reader
/// rejects.
fn encode<T: Serialize>(codec: Codec, msg: &T) -> Vec<u8> {
    let mut buf = Vec::with_capacity(256);
    if codec.encode_into(msg, &mut buf).is_err() {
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

    #[test]
    fn batches_carry_every_sample_in_order_whatever_the_decimation() {
        use cpe_protocol::decode::{all, Payload};
        use cpe_protocol::keys::Topic;
        let mut st = state(Decimation {
            torque: 7,
            pose: 3,
            contact: 5,
        })
        .with_output(Codec::Cbor, 4, Codec::Cbor);
        let mut per_sample = Vec::new();
        let mut batched = Vec::new();
        for seq in 0..10 {
            let emit = st.on_raw(&raw(seq)).expect("valid raw");
            per_sample.push(st.latest.clone().expect("latest").contact);
            if let Some(pose) = &emit.pose {
                // The per-sample outputs are in the codec too.
                let p: cpe_protocol::msg::PoseMsg = Codec::Cbor.decode(pose).expect("cbor pose");
                assert_eq!(p.seq, u64::from(seq));
            }
            if let Some(b) = emit.batches {
                assert_eq!(b.rows, 4);
                batched.push(b);
            }
        }
        assert_eq!(batched.len(), 2, "two full batches of 4 in 10 samples");
        // The last two samples wait for a flush.
        batched.push(st.take_batches().expect("a partial batch"));
        assert!(st.take_batches().is_none(), "taken once");
        let mut seqs = Vec::new();
        for b in &batched {
            for (topic, bytes) in [
                (Topic::ContactBatch, &b.contact),
                (Topic::PoseBatch, &b.pose),
                (Topic::TorqueBatch, &b.torque),
            ] {
                let rows = all(Codec::Cbor, topic, bytes).expect("a batch");
                assert_eq!(rows.len(), b.rows, "{topic:?}");
            }
            for row in all(Codec::Cbor, Topic::ContactBatch, &b.contact).expect("contact") {
                let Payload::Contact(c) = row else {
                    panic!("not a contact")
                };
                seqs.push(c.seq);
                let want = per_sample[c.seq as usize];
                assert_eq!((c.t_s, c.in_contact), (want.t_s, want.in_contact));
                assert!((c.force_n - want.force_n).abs() <= want.force_n.abs() * 1e-6 + 1e-30);
            }
        }
        assert_eq!(seqs, (0..10).collect::<Vec<u64>>());
    }

    #[test]
    fn without_batches_nothing_is_batched() {
        let mut st = state(Decimation::default());
        for seq in 0..100 {
            assert!(st.on_raw(&raw(seq)).expect("raw").batches.is_none());
        }
        assert!(st.take_batches().is_none());
    }
}
