//! # cpe-bridge: from the MBED serial port to Zenoh
//!
//! The first stage of the pipeline `serial → bridge → Zenoh → estimator → Zenoh → viewer`.
//!
//! * [`wire`]: the MBED wire format v1, a sans-IO [`wire::LineDecoder`] and [`wire::encode`].
//! * [`msg`]: Zenoh key expressions and the JSON payloads every service shares.
//! * [`sim`]: the simulated robot, an independent forward simulation that emits wire lines
//!   and ground truth.
//! * [`net`]: the Zenoh flags every service shares ([`net::ZenohArgs`]).
//! * [`serial`], [`replay`], [`live`]: the three bridge services (serial port, recorded
//!   capture, simulated robot in real time), each a `run(session, opts, cancel)`.
//! * [`outlet`]: their common Zenoh side (raw/log/truth/status publishers, liveliness);
//!   [`status`]: their counters and the `cpe/<robot>/status` payload.
//!
//! Data flows: port bytes → [`wire::LineDecoder`] → [`wire::Sample`] → [`msg::RawMsg`] →
//! `cpe/<robot>/raw`.

pub mod app;
pub mod live;
pub mod msg;
pub mod net;
pub mod outlet;
pub mod replay;
pub mod serial;
pub mod sim;
pub mod status;
pub mod wire;
