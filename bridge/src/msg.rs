//! Zenoh key expressions and JSON payloads (interface §2), shared by every cpe service.
//!
//! Each payload is a serde struct whose field names are the wire names. Services publish them
//! with encoding `application/json`. Fields may be added; none listed in the interface may be
//! renamed or removed.

use serde::{Deserialize, Serialize};

use crate::wire::Sample;

/// Key expressions under `cpe/<robot>/…`.
pub mod keys {
    /// `cpe/<robot>/raw`: one [`super::RawMsg`] per sample, from the bridge.
    pub fn raw(robot: &str) -> String {
        format!("cpe/{robot}/raw")
    }
    /// `cpe/<robot>/torque`: [`super::TorqueMsg`], from the estimator.
    pub fn torque(robot: &str) -> String {
        format!("cpe/{robot}/torque")
    }
    /// `cpe/<robot>/pose`: [`super::PoseMsg`], from the estimator.
    pub fn pose(robot: &str) -> String {
        format!("cpe/{robot}/pose")
    }
    /// `cpe/<robot>/contact`: [`super::ContactMsg`], from the estimator.
    pub fn contact(robot: &str) -> String {
        format!("cpe/{robot}/contact")
    }
    /// `cpe/<robot>/latest`: queryable answering [`super::LatestMsg`].
    pub fn latest(robot: &str) -> String {
        format!("cpe/{robot}/latest")
    }
    /// `cpe/<robot>/status`: counters from each service, about once a second.
    pub fn status(robot: &str) -> String {
        format!("cpe/{robot}/status")
    }
    /// `cpe/<robot>/truth`: [`super::TruthMsg`], from the synthetic publisher only.
    pub fn truth(robot: &str) -> String {
        format!("cpe/{robot}/truth")
    }
    /// `cpe/<robot>/log`: firmware text lines from the bridge ([`super::LogMsg`]).
    pub fn log(robot: &str) -> String {
        format!("cpe/{robot}/log")
    }
    /// `cpe/<robot>/alive/<service>`: liveliness token of a running service.
    pub fn alive(robot: &str, service: &str) -> String {
        format!("cpe/{robot}/alive/{service}")
    }
    /// The robot id in a key `cpe/<robot>/…`, if it has that shape.
    pub fn robot_of(key: &str) -> Option<&str> {
        let rest = key.strip_prefix("cpe/")?;
        let (robot, _) = rest.split_once('/')?;
        (!robot.is_empty()).then_some(robot)
    }
    /// The last segment of a key `cpe/<robot>/<topic>` (for example `"contact"`).
    pub fn topic_of(key: &str) -> Option<&str> {
        let rest = key.strip_prefix("cpe/")?;
        let (_, topic) = rest.split_once('/')?;
        Some(topic)
    }
}

/// The JSON encoding used for every payload.
pub const ENCODING_JSON: &str = "application/json";

/// `cpe/<robot>/raw`: one MBED sample plus the host receive time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RawMsg {
    /// Sample counter (wraps at 2^32).
    pub seq: u32,
    /// MBED microsecond ticker (wraps at 2^32).
    pub t_us: u32,
    /// Left encoder counts.
    pub enc_l: i32,
    /// Right encoder counts.
    pub enc_r: i32,
    /// Left measured current, mA.
    pub i_l_ma: i32,
    /// Right measured current, mA.
    pub i_r_ma: i32,
    /// Left current reference, mA.
    pub iref_l_ma: i32,
    /// Right current reference, mA.
    pub iref_r_ma: i32,
    /// Host receive time, ns since the Unix epoch.
    pub rx_unix_ns: u64,
}

impl RawMsg {
    /// Wrap a sample with its host receive time.
    pub fn new(s: &Sample, rx_unix_ns: u64) -> Self {
        Self {
            seq: s.seq,
            t_us: s.t_us,
            enc_l: s.enc_l,
            enc_r: s.enc_r,
            i_l_ma: s.i_l_ma,
            i_r_ma: s.i_r_ma,
            iref_l_ma: s.iref_l_ma,
            iref_r_ma: s.iref_r_ma,
            rx_unix_ns,
        }
    }

    /// The sample without the receive time.
    pub fn sample(&self) -> Sample {
        Sample {
            seq: self.seq,
            t_us: self.t_us,
            enc_l: self.enc_l,
            enc_r: self.enc_r,
            i_l_ma: self.i_l_ma,
            i_r_ma: self.i_r_ma,
            iref_l_ma: self.iref_l_ma,
            iref_r_ma: self.iref_r_ma,
        }
    }
}

/// Torques of one wheel, N·m, referred to the wheel.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelTorque {
    /// Motor torque command, K_t·i_ref.
    pub command_nm: f64,
    /// Disturbance torque estimate (everything that is not inertia: friction + external).
    pub disturbance_nm: f64,
    /// Reaction torque: the external torque caused by the pushed object.
    pub reaction_nm: f64,
}

/// `cpe/<robot>/torque`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TorqueMsg {
    /// MBED time, s since the first sample (unwrapped).
    pub t_s: f64,
    /// Unwrapped sample counter.
    pub seq: u64,
    /// Left wheel.
    pub left: WheelTorque,
    /// Right wheel.
    pub right: WheelTorque,
}

/// `cpe/<robot>/pose`: dead-reckoned pose, world frame, heading CCW from world X.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseMsg {
    /// MBED time, s.
    pub t_s: f64,
    /// Unwrapped sample counter.
    pub seq: u64,
    /// World X of the axle midpoint, m.
    pub x_m: f64,
    /// World Y of the axle midpoint, m.
    pub y_m: f64,
    /// Heading, rad, CCW from world X.
    pub heading_rad: f64,
    /// Forward speed, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s.
    pub omega_rad_s: f64,
}

/// `cpe/<robot>/contact`. The position fields are `null` when not in contact.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ContactMsg {
    /// MBED time, s.
    pub t_s: f64,
    /// Unwrapped sample counter.
    pub seq: u64,
    /// Whether the contact gate is closed.
    pub in_contact: bool,
    /// Push force magnitude estimate, N (reported in and out of contact).
    pub force_n: f64,
    /// Contact point along the axle line from the left wheel, m.
    pub from_left_m: Option<f64>,
    /// Contact point from the right wheel, m (= W − from_left_m).
    pub from_right_m: Option<f64>,
    /// Standard error of `from_left_m`, m.
    pub std_m: Option<f64>,
}

/// `cpe/<robot>/latest`: the newest of each estimator output.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatestMsg {
    /// Newest torque.
    pub torque: TorqueMsg,
    /// Newest pose.
    pub pose: PoseMsg,
    /// Newest contact.
    pub contact: ContactMsg,
}

/// `cpe/<robot>/truth`: ground truth from the synthetic publisher.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TruthMsg {
    /// MBED time, s since the first sample.
    pub t_s: f64,
    /// Sample counter as sent (wraps with the wire field).
    pub seq: u64,
    /// Whether an object is in contact with the bumper.
    pub in_contact: bool,
    /// True contact point from the left wheel, m (`null` outside contact).
    pub from_left_m: Option<f64>,
    /// True push force magnitude, N (0 outside contact).
    pub force_n: f64,
    /// True world X, m.
    pub x_m: f64,
    /// True world Y, m.
    pub y_m: f64,
    /// True heading, rad.
    pub heading_rad: f64,
}

/// `cpe/<robot>/log`: one firmware text line.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogMsg {
    /// Host receive time, ns since the Unix epoch.
    pub rx_unix_ns: u64,
    /// The line, without its line ending.
    pub text: String,
}

/// Host time now, ns since the Unix epoch (0 if the clock is before 1970).
pub fn unix_ns_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_nulls_serialize_as_json_null() {
        let c = ContactMsg::default();
        let v: serde_json::Value = serde_json::to_value(c).expect("json");
        assert!(v["from_left_m"].is_null());
        assert!(v["std_m"].is_null());
        assert_eq!(v["in_contact"], false);
    }

    #[test]
    fn key_helpers_parse_robot_and_topic() {
        assert_eq!(keys::robot_of(&keys::contact("r7")), Some("r7"));
        assert_eq!(
            keys::topic_of(&keys::alive("r7", "bridge")),
            Some("alive/bridge")
        );
        assert_eq!(keys::robot_of("other/r1/raw"), None);
    }
}
