//! Motion profiles: a [`Profile`] is a list of keyframes ([`Key`]) of the body twist `(v, ω)`
//! joined by smoothstep ramps, and the builders of the registry's paths (straight runs,
//! [`arc_profile`], S-curves, [`calibration_profile`]).

/// One keyframe of the body twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Time, s since the start.
    pub t_s: f64,
    /// Forward speed, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s (CCW positive).
    pub omega_rad_s: f64,
}

/// A smooth motion profile through keyframes (held constant after the last one).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    keys: Vec<Key>,
}

impl Profile {
    /// Keyframes `(t_s, v_m_s, omega_rad_s)`, in increasing time.
    pub fn new(keys: &[(f64, f64, f64)]) -> Self {
        Self {
            keys: keys
                .iter()
                .map(|&(t_s, v_m_s, omega_rad_s)| Key {
                    t_s,
                    v_m_s,
                    omega_rad_s,
                })
                .collect(),
        }
    }

    /// Reference `(v, ω, v̇, ω̇)` at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64, f64) {
        let (Some(first), Some(last)) = (self.keys.first(), self.keys.last()) else {
            return (0.0, 0.0, 0.0, 0.0);
        };
        if t_s <= first.t_s {
            return (first.v_m_s, first.omega_rad_s, 0.0, 0.0);
        }
        if t_s >= last.t_s {
            return (last.v_m_s, last.omega_rad_s, 0.0, 0.0);
        }
        let i = self.keys.partition_point(|k| k.t_s <= t_s) - 1;
        let (a, b) = (self.keys[i], self.keys[i + 1]);
        let span = b.t_s - a.t_s;
        let s = (t_s - a.t_s) / span;
        let h = s * s * (3.0 - 2.0 * s);
        let dh = 6.0 * s * (1.0 - s) / span;
        (
            a.v_m_s + (b.v_m_s - a.v_m_s) * h,
            a.omega_rad_s + (b.omega_rad_s - a.omega_rad_s) * h,
            (b.v_m_s - a.v_m_s) * dh,
            (b.omega_rad_s - a.omega_rad_s) * dh,
        )
    }

    /// Nominal pose `(x, y, heading)` at `t_s`, integrated from the origin at rest.
    pub fn pose_at(&self, t_s: f64) -> (f64, f64, f64) {
        let dt = 1e-4;
        let n = (t_s / dt).round() as u64;
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..n {
            let (v, w, _, _) = self.at((k as f64 + 0.5) * dt);
            let mid = h + 0.5 * w * dt;
            x += v * mid.cos() * dt;
            y += v * mid.sin() * dt;
            h += w * dt;
        }
        (x, y, h)
    }
}

/// Start, ramp to `v`, push from `contact_t` until `stop_t`, stop, back off, rest: a straight run.
pub(super) fn straight_profile(v: f64, stop_t: f64) -> Profile {
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (stop_t, v, 0.0),
        (stop_t + 1.0, 0.0, 0.0),
        (stop_t + 1.3, 0.0, 0.0),
        (stop_t + 2.0, -0.1, 0.0),
        (stop_t + 2.8, 0.0, 0.0),
    ])
}

/// Speed `v` straight, then an arc of signed radius `radius_m` (positive turns left) from 3.5 s
/// to 12 s, stop, back off: 16 s.
pub fn arc_profile(v: f64, radius_m: f64) -> Profile {
    let w = v / radius_m;
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (2.5, v, 0.0),
        (3.5, v, w),
        (12.0, v, w),
        (13.0, 0.0, 0.0),
        (13.3, 0.0, 0.0),
        (14.0, -0.1, 0.0),
        (14.8, 0.0, 0.0),
    ])
}

/// Straight to 4 s, a left arc of radius `radius_m` (5–8 s), a right one (9.5–12.5 s),
/// straight, stop, back off: 18 s.
pub(super) fn s_curve_profile(v: f64, radius_m: f64) -> Profile {
    let w = v / radius_m;
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (4.0, v, 0.0),
        (5.0, v, w),
        (8.0, v, w),
        (9.5, v, -w),
        (12.5, v, -w),
        (13.5, v, 0.0),
        (14.0, v, 0.0),
        (15.0, 0.0, 0.0),
        (15.3, 0.0, 0.0),
        (16.0, -0.1, 0.0),
        (16.8, 0.0, 0.0),
    ])
}

/// The calibration manoeuvre (`turns`: also turns in place and arcs): rest; forward at 0.1,
/// 0.3, 0.6 and 0.2 m/s with accelerations up to ≈ 2 m/s² and a hard brake; the same
/// backwards; turns in place at ±1, ±3 and ±0.5 rad/s with yaw accelerations up to
/// ≈ 12 rad/s²; arcs forward and backward to both sides; pivots about either standing wheel,
/// forward and back. 50 s with turns, 18 s without.
pub fn calibration_profile(turns: bool) -> Profile {
    let mut keys = vec![
        (0.0, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (2.0, 0.1, 0.0),
        (3.5, 0.1, 0.0),
        (4.0, 0.3, 0.0),
        (5.5, 0.3, 0.0),
        (5.9, 0.6, 0.0),
        (7.0, 0.6, 0.0),
        (7.3, 0.2, 0.0),
        (8.3, 0.2, 0.0),
        (8.8, 0.0, 0.0),
        (9.5, 0.0, 0.0),
        (10.5, -0.1, 0.0),
        (12.0, -0.1, 0.0),
        (12.5, -0.3, 0.0),
        (14.0, -0.3, 0.0),
        (14.4, -0.6, 0.0),
        (15.5, -0.6, 0.0),
        (15.8, -0.2, 0.0),
        (16.8, -0.2, 0.0),
        (17.3, 0.0, 0.0),
        (18.0, 0.0, 0.0),
    ];
    if turns {
        keys.extend_from_slice(&[
            (18.5, 0.0, 1.0),
            (20.0, 0.0, 1.0),
            (20.5, 0.0, 3.0),
            (21.5, 0.0, 3.0),
            (21.8, 0.0, 0.5),
            (22.8, 0.0, 0.5),
            (23.3, 0.0, 0.0),
            (24.0, 0.0, 0.0),
            (24.5, 0.0, -1.0),
            (26.0, 0.0, -1.0),
            (26.5, 0.0, -3.0),
            (27.5, 0.0, -3.0),
            (27.8, 0.0, -0.5),
            (28.8, 0.0, -0.5),
            (29.3, 0.0, 0.0),
            (30.0, 0.0, 0.0),
            (31.0, 0.4, 1.2),
            (32.5, 0.4, 1.2),
            (33.0, 0.4, -1.2),
            (34.5, 0.4, -1.2),
            (35.0, 0.0, 0.0),
            (35.5, 0.0, 0.0),
            (36.5, -0.3, 0.8),
            (38.0, -0.3, 0.8),
            (38.5, -0.3, -0.8),
            (40.0, -0.3, -0.8),
            (40.5, 0.0, 0.0),
            (41.0, 0.0, 0.0),
            // Pivots about one standing wheel, forward and back, both sides: the wheels'
            // coupling (the off-diagonal of M_w) is all the standing wheel feels.
            (41.4, 0.3, 1.6),
            (42.2, 0.3, 1.6),
            (42.5, 0.0, 0.0),
            (43.0, 0.0, 0.0),
            (43.4, 0.3, -1.6),
            (44.2, 0.3, -1.6),
            (44.5, 0.0, 0.0),
            (45.0, 0.0, 0.0),
            (45.4, -0.3, -1.6),
            (46.2, -0.3, -1.6),
            (46.5, 0.0, 0.0),
            (47.0, 0.0, 0.0),
            (47.4, -0.3, 1.6),
            (48.2, -0.3, 1.6),
            (48.5, 0.0, 0.0),
            (50.0, 0.0, 0.0),
        ]);
    }
    Profile::new(&keys)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn profile_ramps_are_smooth_and_arcs_keep_their_radius() {
        let s = Scenario::by_name("arc_1m").expect("arc_1m");
        // During the curvature ramp and the arc, the speed is constant; at the end ω = v/R.
        let (v, w, _, _) = s.profile.at(8.0);
        assert!((v / w - 1.0).abs() < 1e-12);
        // The derivative matches a finite difference.
        let t = 1.3;
        let h = 1e-6;
        let (v0, ..) = s.profile.at(t - h);
        let (v1, ..) = s.profile.at(t + h);
        let (_, _, a, _) = s.profile.at(t);
        assert!(((v1 - v0) / (2.0 * h) - a).abs() < 1e-5);
    }

    #[test]
    fn the_straight_calibration_never_turns_and_the_full_one_turns_both_ways() {
        let straight = calibration_profile(false);
        let full = calibration_profile(true);
        let (mut max_w, mut min_w) = (0.0f64, 0.0f64);
        for k in 0..50_000 {
            let t = k as f64 * 1e-3;
            assert_eq!(straight.at(t).1, 0.0);
            let (v, w, ..) = full.at(t);
            if v == 0.0 {
                max_w = max_w.max(w);
                min_w = min_w.min(w);
            }
        }
        assert!(max_w >= 3.0 && min_w <= -3.0, "turns in place both ways");
    }
}
