//! # cpe-estimator: reaction torques, pose and contact position from raw samples
//!
//! The second stage of `serial → bridge → Zenoh → estimator → Zenoh → viewer`.
//!
//! * [`core`]: the pure estimation core. [`core::Estimator::step`] takes one
//!   [`cpe_protocol::wire::Sample`] and returns torque, pose and contact. No I/O, no clock; it
//!   depends on `cpe-protocol`, `nalgebra`, `serde` and `thiserror` only (build with
//!   `default-features = false`).
//!   [`core::identify`] fits a robot's drive parameters to a free-motion capture's samples.
//!
//! With the `app` feature (on by default), the adapters around that one `step()` (`offline`
//! and `contact_log` alone with the lighter `offline` feature, which has no network):
//! * `offline`: over a recorded capture, one JSON line per sample (`cpe-estimator offline`),
//!   encoded by `json_line` (the bytes serde_json would write, faster).
//! * `service`: as a Zenoh service for many robots (`cpe-estimator run`).
//! * `query`: ask a running service for `cpe/<robot>/latest` (`cpe-estimator query`).
//! * `calibrate`: read a free-motion capture, identify the robot's drive parameters with
//!   [`core::identify`] and write the calibrated config (`cpe-estimator calibrate`).
//! * `output`: output files that refuse to overwrite without `--force` and never stay partial.
//! * `contact_log`: one INFO line when a contact starts and when it ends.
//!
//! Data flows: `Sample` → counter unwrapping → observer pipeline (paper, coupled or kalman) →
//! reaction torques → contact gate and weighted least squares → [`cpe_protocol::msg`] payloads.
//! The physics behind each step is in `docs/physics.md`.

pub mod core;

#[cfg(feature = "app")]
pub mod calibrate;
#[cfg(feature = "offline")]
pub mod contact_log;
#[cfg(feature = "offline")]
pub mod json_line;
#[cfg(feature = "offline")]
pub mod offline;
#[cfg(feature = "offline")]
pub mod output;
#[cfg(feature = "app")]
pub mod query;
#[cfg(feature = "app")]
pub mod service;
