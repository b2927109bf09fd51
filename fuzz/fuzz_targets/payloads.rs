//! Every decoder of what arrives from Zenoh, on arbitrary bytes: the key splitter, each topic's
//! JSON payload (`decode::Payload::decode`, `decode::raw`), the typed status, and the same bytes
//! as CBOR and as batches (`decode::all`). Never a panic; a
//! payload that decodes encodes and decodes again (raw and log: to the same value). And a bad
//! publisher on `raw` cannot crash the estimator: whatever `decode::raw` accepts is stepped
//! through an `Estimator`, whose outputs must be finite.
//!
//! Input: byte 0 picks the topic (`% 10`, in `Topic` order); the rest is the payload and also,
//! read as UTF-8, a key.
#![no_main]

use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::codec::Codec;
use cpe_protocol::config::RobotConfig;
use cpe_protocol::decode::{self, Payload};
use cpe_protocol::keys::{self, Topic};
use cpe_protocol::status::StatusMsg;
use cpe_protocol::RobotId;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

const TOPICS: [Topic; 10] = [
    Topic::Raw,
    Topic::Torque,
    Topic::Pose,
    Topic::Contact,
    Topic::Latest,
    Topic::Truth,
    Topic::Status,
    Topic::Log,
    Topic::Push,
    Topic::Cmd,
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let topic = TOPICS[usize::from(pick) % TOPICS.len()];

    if let Ok(key) = std::str::from_utf8(bytes) {
        if let Ok(Some((robot, t))) = decode::split_key(key) {
            assert_eq!(t.key(&robot), key, "split_key must invert Topic::key");
        }
        if let Some((robot, rest)) = keys::split(key) {
            assert!(RobotId::new(robot.as_str()).is_ok());
            assert_eq!(format!("cpe/{}/{rest}", robot.as_str()), key);
        }
        let _ = RobotId::new(key);
    }

    match Payload::decode(topic, bytes) {
        Ok(p) => {
            assert_eq!(p.topic(), topic);
            let json = match &p {
                Payload::Raw(m) => serde_json::to_vec(m),
                Payload::Torque(m) => serde_json::to_vec(m),
                Payload::Pose(m) => serde_json::to_vec(m),
                Payload::Contact(m) => serde_json::to_vec(m),
                Payload::Latest(m) => serde_json::to_vec(m),
                Payload::Truth(m) => serde_json::to_vec(m),
                Payload::Status(m) => serde_json::to_vec(m),
                Payload::Log(m) => serde_json::to_vec(m),
                Payload::Push(m) => serde_json::to_vec(m),
                Payload::Cmd(m) => serde_json::to_vec(m),
            }
            .expect("a decoded payload encodes");
            let again = Payload::decode(topic, &json).expect("a re-encoded payload decodes");
            if matches!(p, Payload::Raw(_) | Payload::Log(_)) {
                assert_eq!(again, p, "integers and text round-trip exactly");
            }
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
    let _ = serde_json::from_slice::<StatusMsg>(bytes);

    // The same bytes as CBOR, and as the batches in either codec (docs/interface.md, "Encodings
    // and batches"): a decoded batch's rows are its columns' length.
    for codec in Codec::ALL {
        if let Ok(rows) = decode::all(codec, topic, bytes) {
            assert_eq!(rows.len(), 1, "a per-sample topic holds one sample");
        }
        for batch in [Topic::TorqueBatch, Topic::PoseBatch, Topic::ContactBatch] {
            if let Ok(rows) = decode::all(codec, batch, bytes) {
                for row in &rows {
                    assert!(row.is_per_sample(), "a batch holds samples");
                }
            }
        }
    }

    // What the estimator service does with every `raw` sample.
    if let Ok(raw) = decode::raw(bytes) {
        static CFG: OnceLock<RobotConfig> = OnceLock::new();
        let cfg = CFG.get_or_init(RobotConfig::reference);
        let pipeline = PipelineKind::ALL[usize::from(pick / 8 % 3)];
        let mut est = Estimator::new(cfg, pipeline);
        // Twice, so the second is a step (or a restart) after the first.
        for s in [raw.sample, raw.sample] {
            let out = est.step(&s);
            cpe_fuzz::check_published(&out.torque, &out.pose, &out.contact);
        }
    }
});
