//! Zenoh samples (`cpe/<robot>/<topic>`, JSON) as logger [`Event`]s.
//!
//! The decoding itself is [`cpe_protocol::decode`], check-first: the key must have the
//! `cpe/<robot>/<topic>` shape and the payload must parse as that topic's struct, or a
//! [`DecodeError`] says why. `raw` is decoded for its bridge receive time (the `bridge_time`
//! timeline); topics the logger does not use (`latest`, `alive/…`) give `Ok(None)` without
//! being parsed.

use std::sync::Arc;

use cpe_protocol::codec::Codec;
pub use cpe_protocol::decode::{DecodeError, Payload};
use cpe_protocol::keys::Topic;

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
    /// Decode a JSON sample from its key and payload bytes.
    pub fn decode(key: &str, bytes: &[u8], rx_unix_ns: u64) -> Result<Option<Event>, DecodeError> {
        let Some((robot, topic)) = cpe_protocol::decode::split_key(key)? else {
            return Ok(None);
        };
        if matches!(topic, Topic::Latest) {
            return Ok(None);
        }
        let payload = Payload::decode(topic, bytes)?;
        Ok(Some(Event {
            robot: Arc::from(robot.as_str()),
            rx_unix_ns,
            payload,
        }))
    }

    /// Decode a sample in `codec` (its Zenoh encoding) into its events: none for keys the
    /// logger does not use, one per sample, a batch's rows for `batch/…`.
    pub fn decode_all(
        key: &str,
        codec: Codec,
        bytes: &[u8],
        rx_unix_ns: u64,
    ) -> Result<Vec<Event>, DecodeError> {
        let Some((robot, topic)) = cpe_protocol::decode::split_key(key)? else {
            return Ok(Vec::new());
        };
        if matches!(topic, Topic::Latest) {
            return Ok(Vec::new());
        }
        let robot: Arc<str> = Arc::from(robot.as_str());
        Ok(cpe_protocol::decode::all(codec, topic, bytes)?
            .into_iter()
            .map(|payload| Event {
                robot: Arc::clone(&robot),
                rx_unix_ns,
                payload,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::msg::ContactMsg;

    #[test]
    fn decode_all_reads_either_codec_and_a_batch_as_its_rows() {
        let c = ContactMsg {
            t_s: 2.5,
            seq: 2500,
            in_contact: true,
            from_left_m: Some(0.2),
            ..ContactMsg::default()
        };
        for codec in Codec::ALL {
            let bytes = codec.encode(&c).expect("encode");
            let evs = Event::decode_all("cpe/r9/contact", codec, &bytes, 5).expect("decode");
            assert_eq!(evs.len(), 1, "{codec}");
            assert!(matches!(&evs[0].payload, Payload::Contact(m) if m.seq == 2500));
            let mut batch = cpe_protocol::batch::ContactBatch::default();
            batch.push(&c);
            batch.push(&ContactMsg { seq: 2501, ..c });
            let bytes = codec.encode(&batch).expect("batch");
            let evs = Event::decode_all("cpe/r9/batch/contact", codec, &bytes, 5).expect("batch");
            let seqs: Vec<u64> = evs
                .iter()
                .map(|e| match &e.payload {
                    Payload::Contact(m) => m.seq,
                    other => panic!("{other:?}"),
                })
                .collect();
            assert_eq!(seqs, [2500, 2501], "{codec}");
            assert!(evs.iter().all(|e| &*e.robot == "r9" && e.rx_unix_ns == 5));
        }
        assert!(Event::decode_all("cpe/r9/latest", Codec::Json, b"{}", 0)
            .expect("latest")
            .is_empty());
        assert!(Event::decode_all("cpe/r9/contact", Codec::Cbor, b"{}", 0).is_err());
    }

    #[test]
    fn decodes_contact_with_nulls_and_raw_and_ignores_latest() {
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
        assert!(Event::decode("cpe/r9/latest", b"{}", 0)
            .expect("ok")
            .is_none());
        let raw = cpe_protocol::msg::RawMsg::new(&cpe_protocol::wire::Sample::default(), 77);
        let bytes = serde_json::to_vec(&raw).expect("json");
        let ev = Event::decode("cpe/r9/raw", &bytes, 0)
            .expect("ok")
            .expect("raw is kept for its receive time");
        assert!(matches!(ev.payload, Payload::Raw(r) if r.rx_unix_ns == 77));
        let cmd = br#"{"seq": 4, "v_m_s": 0.2, "omega_rad_s": 0.0, "source": "pusher"}"#;
        let ev = Event::decode("cpe/r9/cmd", cmd, 0)
            .expect("ok")
            .expect("the commands are logged");
        assert!(matches!(ev.payload, Payload::Cmd(c) if c.seq == 4));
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
        assert!(matches!(
            Event::decode("cpe/r1/push", b"{\"mode\": \"sideways\"}", 0),
            Err(DecodeError::BadPayload { topic: "push", .. })
        ));
    }
}
