//! # cpe-estimator: reaction torques, pose and contact position from raw samples
//!
//! The second stage of `serial → bridge → Zenoh → estimator → Zenoh → viewer`.
//!
//! * [`config`]: the robot configuration (TOML), validated.
//! * [`core`]: the pure estimation core. [`core::Estimator::step`] takes one
//!   [`cpe_bridge::wire::Sample`] and returns torque, pose and contact. No I/O, no clock.
//! * [`offline`]: the same `step()` over a recorded capture, one JSON line per sample.
//! * [`service`]: the same `step()` as a Zenoh service for many robots (`cpe-estimator run`).
//! * [`query`]: ask a running service for `cpe/<robot>/latest` (`cpe-estimator query`).
//!
//! Data flows: `Sample` → counter unwrapping → observer pipeline (paper, coupled or kalman) →
//! reaction torques → contact gate and weighted least squares → [`cpe_bridge::msg`] payloads.

pub mod config;
pub mod core;
pub mod offline;
pub mod query;
pub mod service;
