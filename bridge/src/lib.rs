//! # cpe-bridge: from the MBED serial port to Zenoh
//!
//! The first stage of the pipeline `serial → bridge → Zenoh → estimator → Zenoh → viewer`.
//!
//! * [`wire`]: the MBED wire format v1, a sans-IO [`wire::LineDecoder`] and [`wire::encode`].
//! * [`msg`]: Zenoh key expressions and the JSON payloads every service shares.
//! * [`sim`]: the simulated robot, an independent forward simulation that emits wire lines
//!   and ground truth.
//!
//! Data flows: port bytes → [`wire::LineDecoder`] → [`wire::Sample`] → [`msg::RawMsg`] →
//! `cpe/<robot>/raw`.

pub mod msg;
pub mod live;
pub mod net;
pub mod serial;
pub mod sim;
pub mod wire;
