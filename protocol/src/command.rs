//! Commands to a robot over Zenoh: `cpe/<robot>/cmd` (a body twist) and `cpe/<robot>/estop`,
//! the limits they are held to (`[limits]` in the robot config), and the conversion of a twist
//! into the wheel speeds of the MBED's `$CMD1` line ([`crate::downlink`]).
//!
//! A commander (the pusher, a teleop program) puts a [`CmdMsg`] at a fixed rate (10–50 Hz)
//! even when it has not changed, and declares the liveliness token `cpe/<robot>/alive/<source>`
//! under the name it gives in `source`. The bridge forwards the newest fresh command within the
//! limits and stops the wheels when none is fresh (its watchdog), when the commander's token
//! disappears (the dead-man switch) and while an e-stop is engaged. See docs/interface.md,
//! "Commands".

use serde::{Deserialize, Serialize};

/// `cpe/<robot>/cmd`: a body twist, in the convention of the README (x forward, y left,
/// heading counter-clockwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmdMsg {
    /// The commander's own counter: it increases by 1 per message. A command whose `seq` is not
    /// newer than the last one taken from the same source is refused as stale (a replay).
    pub seq: u64,
    /// Forward speed of the axle's midpoint, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub omega_rad_s: f64,
    /// Who commands: the name of its liveliness token `cpe/<robot>/alive/<source>` (the
    /// bridge's dead-man switch watches it) and of its priority (`cpe-bridge --commander`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

/// `cpe/<robot>/estop`: engage (latched) or release the emergency stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstopMsg {
    /// `true` engages: the wheels stop and every command is refused until a release.
    /// `false` releases; the robot then moves again only on fresh commands.
    pub engage: bool,
    /// Why, for the log and the status.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// `[limits]`: what the bridge lets through to the wheels. Optional, with these defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest |v|, m/s.
    pub max_speed_m_s: f64,
    /// Largest |ω|, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Largest rate of increase of |v|, m/s² (the yaw rate ramps at the same rate at the
    /// wheels: max_accel_m_s2 / (W/2) rad/s²).
    pub max_accel_m_s2: f64,
    /// Largest rate of decrease of |v| (braking, stopping), m/s².
    pub max_decel_m_s2: f64,
    /// With no fresh command for this long, the bridge stops the wheels itself, s.
    pub command_timeout_s: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.5,
            max_yaw_rate_rad_s: 2.0,
            max_accel_m_s2: 0.5,
            max_decel_m_s2: 1.0,
            command_timeout_s: 0.5,
        }
    }
}

impl LimitsConfig {
    /// Check the limits; the dotted key and the problem.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (key, v) in [
            ("limits.max_speed_m_s", self.max_speed_m_s),
            ("limits.max_yaw_rate_rad_s", self.max_yaw_rate_rad_s),
            ("limits.max_accel_m_s2", self.max_accel_m_s2),
            ("limits.max_decel_m_s2", self.max_decel_m_s2),
            ("limits.command_timeout_s", self.command_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key.into(), format!("must be a positive number, got {v}")));
            }
        }
        if self.command_timeout_s > 5.0 {
            return Err((
                "limits.command_timeout_s".into(),
                format!(
                    "must be at most 5 s (a robot that keeps its last command longer is not \
                     safe to stop by timeout), got {}",
                    self.command_timeout_s
                ),
            ));
        }
        Ok(())
    }
}

/// Wheel speeds (rad/s, positive rolling forward) of the body twist (`v_m_s`, `omega_rad_s`)
/// on a robot of track width `track_width_m` and wheel radius `wheel_radius_m`: the left wheel
/// (y = +W/2) rolls at v − ω·W/2, the right at v + ω·W/2.
pub fn wheel_speeds_rad_s(
    v_m_s: f64,
    omega_rad_s: f64,
    track_width_m: f64,
    wheel_radius_m: f64,
) -> (f64, f64) {
    let half = 0.5 * track_width_m;
    (
        (v_m_s - omega_rad_s * half) / wheel_radius_m,
        (v_m_s + omega_rad_s * half) / wheel_radius_m,
    )
}

/// The body twist (v m/s, ω rad/s) of wheel speeds `(wl, wr)` rad/s: the inverse of
/// [`wheel_speeds_rad_s`].
pub fn twist_of_wheel_speeds(
    wl_rad_s: f64,
    wr_rad_s: f64,
    track_width_m: f64,
    wheel_radius_m: f64,
) -> (f64, f64) {
    (
        0.5 * (wl_rad_s + wr_rad_s) * wheel_radius_m,
        (wr_rad_s - wl_rad_s) * wheel_radius_m / track_width_m,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turning_left_slows_the_left_wheel_and_the_twist_comes_back() {
        let (wl, wr) = wheel_speeds_rad_s(0.3, 1.0, 0.375, 0.05);
        assert!(
            wl < wr,
            "a counter-clockwise turn: the left wheel is inside"
        );
        assert!((wl - (0.3 - 0.1875) / 0.05).abs() < 1e-12);
        let (v, w) = twist_of_wheel_speeds(wl, wr, 0.375, 0.05);
        assert!((v - 0.3).abs() < 1e-12 && (w - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_command_reads_without_its_source_and_limits_default_when_absent() {
        let c: CmdMsg =
            serde_json::from_str(r#"{"seq": 3, "v_m_s": 0.2, "omega_rad_s": -0.5}"#).expect("cmd");
        assert_eq!((c.seq, c.source), (3, None));
        let l: LimitsConfig = toml::from_str("max_speed_m_s = 0.3").expect("limits");
        assert_eq!(l.max_speed_m_s, 0.3);
        assert_eq!(
            l.command_timeout_s,
            LimitsConfig::default().command_timeout_s
        );
        assert!(
            toml::from_str::<LimitsConfig>("max_speed = 1").is_err(),
            "unknown key"
        );
        let bad = LimitsConfig {
            command_timeout_s: 0.0,
            ..LimitsConfig::default()
        };
        assert_eq!(
            bad.validate().expect_err("zero timeout").0,
            "limits.command_timeout_s"
        );
    }
}
