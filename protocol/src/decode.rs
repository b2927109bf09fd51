//! Decoding what arrives on a key: `cpe/<robot>/<topic>` and its bytes (JSON or CBOR, by the
//! sample's encoding: [`crate::codec`]) → a typed [`Payload`], check-first.
//!
//! The key must have the `cpe/<robot>/<topic>` shape with a valid robot id, and the bytes must
//! parse as that topic's payload, or a [`DecodeError`] says why. This is the one decoder every
//! subscriber uses (the estimator for `raw`, the logger for the rest), so a publisher that sends
//! garbage is refused the same way everywhere; `fuzz/` runs it on arbitrary input.

use crate::batch::{ContactBatch, PoseBatch, TorqueBatch};
use crate::codec::{Codec, CodecError};
use crate::command::CmdMsg;
use crate::keys::{self, RobotId, Topic};
use crate::msg::{ContactMsg, LatestMsg, LogMsg, PoseMsg, RawMsg, TorqueMsg, TruthMsg};
use crate::push::PushMsg;

/// Why a sample could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The key is not `cpe/<robot>/<topic>` with a valid robot id.
    #[error("key {0:?} is not cpe/<robot>/<topic>")]
    BadKey(String),
    /// The payload is not the JSON (or CBOR) the topic requires.
    #[error("bad {topic} payload: {source}")]
    BadPayload {
        /// The topic.
        topic: &'static str,
        /// The decoder's error.
        #[source]
        source: CodecError,
    },
    /// A batch whose columns differ in length.
    #[error("bad {topic} payload: {source}")]
    Ragged {
        /// The topic.
        topic: &'static str,
        /// Which column.
        #[source]
        source: crate::batch::RaggedBatch,
    },
    /// A batch topic given to [`Payload::decode`], which decodes one sample.
    #[error("{0} holds several samples: decode it with decode::all")]
    IsBatch(&'static str),
}

/// What a sample carries.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// `raw`.
    Raw(RawMsg),
    /// `torque`.
    Torque(TorqueMsg),
    /// `pose`.
    Pose(PoseMsg),
    /// `contact`.
    Contact(ContactMsg),
    /// `latest` (a query reply).
    Latest(LatestMsg),
    /// `truth`.
    Truth(TruthMsg),
    /// `status`: any JSON object of counters (read [`crate::status::StatusMsg`] from it for the
    /// typed fields; unknown services are kept).
    Status(serde_json::Map<String, serde_json::Value>),
    /// `log`: a firmware text line.
    Log(LogMsg),
    /// `push`: the pusher's state (20 Hz; the path in the first state after a new path and
    /// then once a second).
    Push(Box<PushMsg>),
    /// `cmd`: a commander's body twist.
    Cmd(CmdMsg),
}

/// Decode a JSON `cpe/<robot>/raw` payload (what the estimator does for every sample).
pub fn raw(bytes: &[u8]) -> Result<RawMsg, DecodeError> {
    raw_as(Codec::Json, bytes)
}

/// Decode a `cpe/<robot>/raw` payload in `codec`.
pub fn raw_as(codec: Codec, bytes: &[u8]) -> Result<RawMsg, DecodeError> {
    match codec {
        // The hot path: straight from the bytes, as before codecs existed.
        Codec::Json => serde_json::from_slice(bytes).map_err(|e| DecodeError::BadPayload {
            topic: Topic::Raw.name(),
            source: CodecError::Json(e),
        }),
        Codec::Cbor => parse(codec, Topic::Raw, bytes),
    }
}

fn parse<T: serde::de::DeserializeOwned>(
    codec: Codec,
    topic: Topic,
    bytes: &[u8],
) -> Result<T, DecodeError> {
    codec
        .decode(bytes)
        .map_err(|source| DecodeError::BadPayload {
            topic: topic.name(),
            source,
        })
}

/// Decode `bytes` of `topic` into the samples they hold: one for a per-sample topic, a batch's
/// rows for `batch/…` (as the per-sample messages, [`crate::batch`]).
pub fn all(codec: Codec, topic: Topic, bytes: &[u8]) -> Result<Vec<Payload>, DecodeError> {
    fn rows<B, R>(
        codec: Codec,
        topic: Topic,
        bytes: &[u8],
        rows: impl Fn(&B) -> Result<Vec<R>, crate::batch::RaggedBatch>,
        wrap: impl Fn(R) -> Payload,
    ) -> Result<Vec<Payload>, DecodeError>
    where
        B: serde::de::DeserializeOwned,
    {
        let batch: B = parse(codec, topic, bytes)?;
        let rows = rows(&batch).map_err(|source| DecodeError::Ragged {
            topic: topic.name(),
            source,
        })?;
        Ok(rows.into_iter().map(wrap).collect())
    }
    match topic {
        Topic::TorqueBatch => rows(codec, topic, bytes, TorqueBatch::rows, Payload::Torque),
        Topic::PoseBatch => rows(codec, topic, bytes, PoseBatch::rows, Payload::Pose),
        Topic::ContactBatch => rows(codec, topic, bytes, ContactBatch::rows, Payload::Contact),
        _ => Ok(vec![Payload::decode_as(codec, topic, bytes)?]),
    }
}

impl Payload {
    /// Decode JSON `bytes` as the payload of `topic`.
    pub fn decode(topic: Topic, bytes: &[u8]) -> Result<Self, DecodeError> {
        Self::decode_as(Codec::Json, topic, bytes)
    }

    /// Decode `bytes` in `codec` as the payload of `topic` (one sample: a batch topic is an
    /// error, [`all`] decodes those).
    pub fn decode_as(codec: Codec, topic: Topic, bytes: &[u8]) -> Result<Self, DecodeError> {
        Ok(match topic {
            Topic::TorqueBatch | Topic::PoseBatch | Topic::ContactBatch => {
                return Err(DecodeError::IsBatch(topic.name()))
            }
            Topic::Raw => Self::Raw(raw_as(codec, bytes)?),
            Topic::Torque => Self::Torque(parse(codec, topic, bytes)?),
            Topic::Pose => Self::Pose(parse(codec, topic, bytes)?),
            Topic::Contact => Self::Contact(parse(codec, topic, bytes)?),
            Topic::Latest => Self::Latest(parse(codec, topic, bytes)?),
            Topic::Truth => Self::Truth(parse(codec, topic, bytes)?),
            Topic::Status => Self::Status(parse(codec, topic, bytes)?),
            Topic::Log => Self::Log(parse(codec, topic, bytes)?),
            Topic::Push => Self::Push(Box::new(parse(codec, topic, bytes)?)),
            Topic::Cmd => Self::Cmd(parse(codec, topic, bytes)?),
        })
    }

    /// The topic it came on.
    pub fn topic(&self) -> Topic {
        match self {
            Self::Raw(_) => Topic::Raw,
            Self::Torque(_) => Topic::Torque,
            Self::Pose(_) => Topic::Pose,
            Self::Contact(_) => Topic::Contact,
            Self::Latest(_) => Topic::Latest,
            Self::Truth(_) => Topic::Truth,
            Self::Status(_) => Topic::Status,
            Self::Log(_) => Topic::Log,
            Self::Push(_) => Topic::Push,
            Self::Cmd(_) => Topic::Cmd,
        }
    }

    /// MBED time of the payload, if it has one (the pusher's state: that of the newest
    /// estimate it acted on).
    pub fn t_s(&self) -> Option<f64> {
        match self {
            Self::Torque(m) => Some(m.t_s),
            Self::Pose(m) => Some(m.t_s),
            Self::Contact(m) => Some(m.t_s),
            Self::Truth(m) => Some(m.t_s),
            Self::Push(m) => Some(m.t_s),
            Self::Raw(_) | Self::Latest(_) | Self::Status(_) | Self::Log(_) | Self::Cmd(_) => None,
        }
    }

    /// Whether this is one of the per-sample estimate or truth streams (torque, pose, contact,
    /// truth), one per MBED sample. Not the pusher's state or the commands, which come at the
    /// control rate (and the state carries the path only now and then: a decimating logger must
    /// not skip it).
    pub fn is_per_sample(&self) -> bool {
        matches!(
            self,
            Self::Torque(_) | Self::Pose(_) | Self::Contact(_) | Self::Truth(_)
        )
    }
}

/// Split a received key into its robot and topic. `Ok(None)` for keys under `cpe/<robot>/` that
/// are not a payload topic (`alive/<service>`).
pub fn split_key(key: &str) -> Result<Option<(RobotId, Topic)>, DecodeError> {
    let (robot, rest) = keys::split(key).ok_or_else(|| DecodeError::BadKey(key.to_owned()))?;
    Ok(Topic::from_name(rest).map(|t| (robot, t)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_decodes_into_its_samples_in_either_codec_and_only_through_all() {
        let mut b = crate::batch::PoseBatch::default();
        for i in 0..3u64 {
            b.push(&PoseMsg {
                t_s: i as f64 * 1e-3,
                seq: 10 + i,
                x_m: 0.5,
                ..PoseMsg::default()
            });
        }
        for codec in Codec::ALL {
            let bytes = codec.encode(&b).expect("encode");
            let rows = all(codec, Topic::PoseBatch, &bytes).expect("rows");
            let seqs: Vec<u64> = rows
                .iter()
                .map(|p| match p {
                    Payload::Pose(p) => p.seq,
                    other => panic!("{other:?}"),
                })
                .collect();
            assert_eq!(seqs, [10, 11, 12], "{codec}");
            assert!(matches!(
                Payload::decode_as(codec, Topic::PoseBatch, &bytes),
                Err(DecodeError::IsBatch("batch/pose"))
            ));
        }
        // A per-sample topic through `all`: one payload. CBOR given as JSON: an error.
        let one = Codec::Cbor.encode(&PoseMsg::default()).expect("cbor");
        assert_eq!(all(Codec::Cbor, Topic::Pose, &one).expect("one").len(), 1);
        assert!(all(Codec::Json, Topic::Pose, &one).is_err());
        b.x_m.pop();
        let bytes = Codec::Cbor.encode(&b).expect("ragged");
        let err = all(Codec::Cbor, Topic::PoseBatch, &bytes).expect_err("ragged");
        assert!(err.to_string().contains("x_m"), "{err}");
    }

    #[test]
    fn each_topic_decodes_its_own_payload() {
        let c = ContactMsg {
            t_s: 1.5,
            seq: 3,
            ..ContactMsg::default()
        };
        let bytes = serde_json::to_vec(&c).expect("json");
        assert_eq!(
            Payload::decode(Topic::Contact, &bytes).expect("contact"),
            Payload::Contact(c)
        );
        let raw =
            serde_json::to_vec(&RawMsg::new(&crate::wire::Sample::default(), 9)).expect("raw");
        assert!(
            matches!(Payload::decode(Topic::Raw, &raw), Ok(Payload::Raw(r)) if r.rx_unix_ns == 9)
        );
        assert!(
            Payload::decode(Topic::Pose, &raw).is_err(),
            "a raw sample is not a pose"
        );
    }

    #[test]
    fn keys_and_bad_json_are_refused_with_the_reason() {
        assert!(matches!(split_key("zzz"), Err(DecodeError::BadKey(_))));
        assert!(matches!(
            split_key("cpe/r 1/raw"),
            Err(DecodeError::BadKey(_))
        ));
        assert!(matches!(split_key("cpe/r1/alive/bridge"), Ok(None)));
        let (robot, topic) = split_key("cpe/r1/torque").expect("ok").expect("topic");
        assert_eq!((robot.as_str(), topic), ("r1", Topic::Torque));
        assert!(matches!(
            Payload::decode(Topic::Torque, b"{\"t_s\": \"x\"}"),
            Err(DecodeError::BadPayload {
                topic: "torque",
                ..
            })
        ));
        assert!(matches!(
            Payload::decode(Topic::Status, b"[1,2]"),
            Err(DecodeError::BadPayload {
                topic: "status",
                ..
            })
        ));
        for (topic, name) in [(Topic::Push, "push"), (Topic::Cmd, "cmd")] {
            let err = Payload::decode(topic, b"{\"v_m_s\": \"fast\"}").expect_err(name);
            assert!(
                matches!(err, DecodeError::BadPayload { topic, .. } if topic == name),
                "{err:?}"
            );
            assert!(
                err.to_string().starts_with(&format!("bad {name} payload")),
                "{err}"
            );
        }
    }

    #[test]
    fn the_pushers_state_and_the_commands_decode_on_their_topics() {
        let (robot, topic) = split_key("cpe/r1/push").expect("ok").expect("topic");
        assert_eq!((robot.as_str(), topic), ("r1", Topic::Push));
        assert_eq!(
            split_key("cpe/r1/cmd").expect("ok").map(|(_, t)| t),
            Some(Topic::Cmd)
        );
        let cmd = CmdMsg {
            seq: 7,
            v_m_s: 0.2,
            omega_rad_s: -0.5,
            source: Some("pusher".into()),
        };
        let bytes = serde_json::to_vec(&cmd).expect("json");
        let p = Payload::decode(Topic::Cmd, &bytes).expect("cmd");
        assert_eq!(p, Payload::Cmd(cmd));
        assert_eq!(
            (p.topic(), p.t_s(), p.is_per_sample()),
            (Topic::Cmd, None, false)
        );
        let push = crate::push::PushMsg {
            t_s: 3.5,
            mode: crate::push::PushMode::Push,
            progress: 0.25,
            s_m: 0.5,
            length_m: 2.0,
            lateral_error_m: Some(0.01),
            heading_error_rad: Some(0.02),
            box_estimate: None,
            recoveries: 0,
            dither: false,
            v_m_s: 0.2,
            omega_rad_s: 0.1,
            reason: None,
            path: Some(crate::push::PathMsg::polyline(vec![[0.5, 0.0], [2.5, 0.0]])),
        };
        let bytes = serde_json::to_vec(&push).expect("json");
        let p = Payload::decode(Topic::Push, &bytes).expect("push");
        assert_eq!(p, Payload::Push(Box::new(push)));
        assert_eq!(p.t_s(), Some(3.5));
        assert!(!p.is_per_sample(), "the control rate, never decimated");
        assert!(
            Payload::decode(Topic::Push, &serde_json::to_vec(&cmd_json()).expect("json")).is_err(),
            "a command is not a push state"
        );
    }

    fn cmd_json() -> serde_json::Value {
        serde_json::json!({"seq": 1, "v_m_s": 0.1, "omega_rad_s": 0.0})
    }
}
