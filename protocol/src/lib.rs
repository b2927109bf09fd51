//! # cpe-protocol: the contract between the robot, the services and their clients
//!
//! Everything that crosses a process boundary in cpe is defined here, and nothing here does
//! I/O, reads a clock or starts a thread. An outside Rust client depends on this crate alone to
//! read what the services publish.
//!
//! * [`wire`]: the MBED serial line format v1 (`$CPE1,…*CS\r\n`): [`wire::Sample`], the
//!   sans-IO [`wire::LineDecoder`] and [`wire::encode`]. Start here.
//! * [`downlink`]: the host → MBED lines (`$CMD1,…*CS`, `$STOP*CS`): [`downlink::Command`], the
//!   sans-IO [`downlink::CommandDecoder`] and [`downlink::encode`].
//! * [`keys`]: the validated [`keys::RobotId`] and the Zenoh keys `cpe/<robot>/…`.
//! * [`msg`]: the JSON payloads of those keys ([`msg::RawMsg`], [`msg::ContactMsg`], …).
//! * [`codec`]: the payload encodings, JSON (the default) and CBOR ([`codec::Codec`]).
//! * [`batch`]: consecutive estimates as columns, for `cpe/<robot>/batch/…` (the lab link).
//! * [`status`]: the `cpe/<robot>/status` payloads of every service, as one tagged enum.
//! * [`decode`]: a received key and its bytes → a typed [`decode::Payload`], check-first.
//! * [`command`]: commands over Zenoh ([`command::CmdMsg`] on `cpe/<robot>/cmd`,
//!   [`command::EstopMsg`] on `cpe/<robot>/estop`), the `[limits]` they are held to, and a
//!   twist's wheel speeds.
//! * [`push`]: the pushing task: the box's path ([`push::PathMsg`], `cpe/<robot>/path` and
//!   `cpe-pusher run --path FILE`) and the pusher's state ([`push::PushMsg`] on
//!   `cpe/<robot>/push`).
//! * [`config`]: the robot configuration file ([`config::RobotConfig`]) and
//!   [`config::PipelineKind`].
//!
//! Data flows through these types as: serial bytes → [`wire::LineDecoder`] → [`wire::Sample`] →
//! [`msg::RawMsg`] on `cpe/<robot>/raw` → estimator → [`msg::TorqueMsg`], [`msg::PoseMsg`],
//! [`msg::ContactMsg`] on `cpe/<robot>/{torque,pose,contact}` and [`msg::LatestMsg`] from the
//! `cpe/<robot>/latest` queryable. The full description of each surface is in
//! `docs/interface.md`.

pub mod banner;
pub mod batch;
pub mod codec;
pub mod command;
pub mod config;
pub mod decode;
pub mod downlink;
pub mod keys;
pub mod msg;
pub mod push;
pub mod status;
pub mod wire;

pub use keys::{RobotId, RobotPattern};
