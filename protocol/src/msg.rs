//! The JSON payloads of the Zenoh keys (see [`crate::keys`]), shared by every cpe service and
//! by outside clients.
//!
//! Each payload is a serde struct whose field names are the wire names; services publish them
//! with encoding [`ENCODING_JSON`]. Fields may be added (clients must ignore fields they do not
//! know); none may be renamed or removed. Status payloads are in [`crate::status`].

use serde::{Deserialize, Serialize};

use crate::keys::RobotId;
use crate::wire::Sample;

/// The JSON encoding used for every payload.
pub const ENCODING_JSON: &str = "application/json";

/// `cpe/<robot>/raw`: one MBED sample plus the host receive time.
///
/// On the wire the sample's fields stand at the top level beside `rx_unix_ns`
/// (`{"seq":…,"t_us":…,"enc_l":…,…,"rx_unix_ns":…}`): the fields of [`Sample`], flattened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RawMsg {
    /// The decoded MBED line (`seq`, `t_us`, encoders, currents and references).
    #[serde(flatten)]
    pub sample: Sample,
    /// Host receive time, ns since the Unix epoch.
    pub rx_unix_ns: u64,
}

impl RawMsg {
    /// Wrap a sample with its host receive time.
    pub fn new(s: &Sample, rx_unix_ns: u64) -> Self {
        Self {
            sample: *s,
            rx_unix_ns,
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
    /// Push force estimate F̂ = (τ_L + τ_R)/r, N, reported in and out of contact; signed (out of
    /// contact it is noise around 0 and may be negative).
    pub force_n: f64,
    /// Magnitude of the contact force, N, in contact only (`null` out of contact): `force_n`
    /// with the lateral part that the object's floor friction adds on a curve,
    /// F̂·√(1 + (f_y/F̂)²). Equal to `force_n` on a straight push and in the `paper` pipeline.
    #[serde(default)]
    pub force_magnitude_n: Option<f64>,
    /// Contact point along the axle line from the left wheel, m.
    pub from_left_m: Option<f64>,
    /// Contact point from the right wheel, m (= W − from_left_m).
    pub from_right_m: Option<f64>,
    /// Standard error of `from_left_m`, m.
    pub std_m: Option<f64>,
    /// The pushed object's centre ahead of the contact point (its half-depth), m, as estimated;
    /// `null` out of contact or where the pipeline does not model it.
    #[serde(default)]
    pub object_depth_m: Option<f64>,
    /// Standard error of `object_depth_m`, m.
    #[serde(default)]
    pub object_depth_std_m: Option<f64>,
}

/// `cpe/<robot>/latest`: the newest of each estimator output. The offline mode writes the same
/// object (without `robot`) once per sample.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LatestMsg {
    /// The robot that answered (in `latest` replies; absent in offline output).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotId>,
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
    /// The pushed box's half-depth: its centre is this far ahead of the contact face, m
    /// (`null` outside contact and in captures from before it was recorded).
    #[serde(default)]
    pub object_depth_m: Option<f64>,
    /// True forward speed, m/s.
    #[serde(default)]
    pub v_m_s: f64,
    /// True yaw rate, rad/s.
    #[serde(default)]
    pub omega_rad_s: f64,
    /// The first box still in the world: its centre and heading, world frame (`null` without
    /// one, and in captures from before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_pose: Option<ObjectPose>,
}

/// A box's pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ObjectPose {
    /// World X of its centre, m.
    pub x_m: f64,
    /// World Y of its centre, m.
    pub y_m: f64,
    /// World heading of its depth axis, rad.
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
    fn older_contact_payloads_without_depth_still_parse() {
        let c: ContactMsg = serde_json::from_str(
            r#"{"t_s":1.0,"seq":3,"in_contact":true,"force_n":9.0,"from_left_m":0.2,"from_right_m":0.175,"std_m":0.001}"#,
        )
        .expect("parse");
        assert_eq!(c.object_depth_m, None);
        assert_eq!(c.from_left_m, Some(0.2));
    }

    #[test]
    fn latest_names_its_robot_only_when_it_has_one() {
        let mut l = LatestMsg::default();
        let v = serde_json::to_value(&l).expect("json");
        assert!(v.get("robot").is_none());
        l.robot = Some(RobotId::new("r1").expect("id"));
        let v = serde_json::to_value(&l).expect("json");
        assert_eq!(v["robot"], "r1");
    }
}
