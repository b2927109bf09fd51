//! Decoding of Zenoh samples (`cpe/<robot>/<topic>`, JSON) into logger [`Event`]s.
//!
//! Check-first: the key must have the `cpe/<robot>/<topic>` shape and the payload must parse
//! as that topic's struct from [`cpe_bridge::msg`], or a [`DecodeError`] says why. Topics the
//! logger does not draw (`raw`, `latest`, `alive/…`) decode to `Ok(None)`.

use std::sync::Arc;

use cpe_bridge::msg::{keys, ContactMsg, LogMsg, PoseMsg, TorqueMsg, TruthMsg};

/// Why a sample could not be turned into an [`Event`].
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The key is not `cpe/<robot>/<topic>`.
    #[error("key {0:?} is not cpe/<robot>/<topic>")]
    BadKey(String),
    /// The payload is not the JSON the topic requires.
    #[error("bad {topic} payload: {source}")]
    BadPayload {
        /// The topic.
        topic: &'static str,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
}

/// What a sample carries.
#[derive(Debug, Clone)]
pub enum Payload {
    /// `torque`.
    Torque(TorqueMsg),
    /// `pose`.
    Pose(PoseMsg),
    /// `contact`.
    Contact(ContactMsg),
    /// `truth`.
    Truth(TruthMsg),
    /// `status`: any JSON object of counters.
    Status(serde_json::Map<String, serde_json::Value>),
    /// `log`: a firmware text line.
    Log(LogMsg),
}

impl Payload {
    /// Short topic name, for counters.
    pub fn topic(&self) -> &'static str {
        match self {
            Payload::Torque(_) => "torque",
            Payload::Pose(_) => "pose",
            Payload::Contact(_) => "contact",
            Payload::Truth(_) => "truth",
            Payload::Status(_) => "status",
            Payload::Log(_) => "log",
        }
    }

    /// MBED time of the payload, if it has one.
    pub fn t_s(&self) -> Option<f64> {
        match self {
            Payload::Torque(m) => Some(m.t_s),
            Payload::Pose(m) => Some(m.t_s),
            Payload::Contact(m) => Some(m.t_s),
            Payload::Truth(m) => Some(m.t_s),
            Payload::Status(_) | Payload::Log(_) => None,
        }
    }

    /// Whether `--decimate` applies (the per-sample streams).
    pub fn is_per_sample(&self) -> bool {
        self.t_s().is_some()
    }
}

/// One decoded sample, with the robot it belongs to and when the logger received it.
#[derive(Debug, Clone)]
pub struct Event {
    /// Robot id.
    pub robot: Arc<str>,
    /// Receive time at the logger, ns since the Unix epoch.
    pub rx_unix_ns: u64,
    /// The message.
    pub payload: Payload,
}

impl Event {
    /// Decode a sample from its key and payload bytes.
    pub fn decode(key: &str, bytes: &[u8], rx_unix_ns: u64) -> Result<Option<Event>, DecodeError> {
        let robot = keys::robot_of(key).ok_or_else(|| DecodeError::BadKey(key.to_owned()))?;
        let topic = keys::topic_of(key).ok_or_else(|| DecodeError::BadKey(key.to_owned()))?;
        fn parse<T: serde::de::DeserializeOwned>(
            topic: &'static str,
            bytes: &[u8],
        ) -> Result<T, DecodeError> {
            serde_json::from_slice(bytes)
                .map_err(|source| DecodeError::BadPayload { topic, source })
        }
        let payload = match topic {
            "torque" => Payload::Torque(parse("torque", bytes)?),
            "pose" => Payload::Pose(parse("pose", bytes)?),
            "contact" => Payload::Contact(parse("contact", bytes)?),
            "truth" => Payload::Truth(parse("truth", bytes)?),
            "status" => Payload::Status(parse("status", bytes)?),
            "log" => Payload::Log(parse("log", bytes)?),
            _ => return Ok(None),
        };
        Ok(Some(Event {
            robot: Arc::from(robot),
            rx_unix_ns,
            payload,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_contact_with_nulls_and_ignores_raw() {
        let c = ContactMsg {
            t_s: 1.5,
            seq: 3,
            ..ContactMsg::default()
        };
        let bytes = serde_json::to_vec(&c).expect("json");
        let ev = Event::decode("cpe/r9/contact", &bytes, 42)
            .expect("ok")
            .expect("some");
        assert_eq!(&*ev.robot, "r9");
        assert_eq!(ev.rx_unix_ns, 42);
        match ev.payload {
            Payload::Contact(m) => assert_eq!(m, c),
            other => panic!("wrong payload {other:?}"),
        }
        assert!(Event::decode("cpe/r9/raw", b"{}", 0).expect("ok").is_none());
    }

    #[test]
    fn rejects_bad_key_and_bad_json() {
        assert!(matches!(
            Event::decode("zzz", b"{}", 0),
            Err(DecodeError::BadKey(_))
        ));
        assert!(matches!(
            Event::decode("cpe/r1/torque", b"{\"t_s\": \"x\"}", 0),
            Err(DecodeError::BadPayload {
                topic: "torque",
                ..
            })
        ));
        assert!(matches!(
            Event::decode("cpe/r1/status", b"[1,2]", 0),
            Err(DecodeError::BadPayload {
                topic: "status",
                ..
            })
        ));
    }
}
