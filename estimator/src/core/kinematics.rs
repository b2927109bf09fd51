//! Differential-drive kinematics (eqs. 12–17 with the docs/physics.md §1 sign fix, i.e. eq. 20) and
//! dead reckoning with the midpoint heading (eqs. 18–20).
//!
//! Wheel order is [R, L]; body frame x forward, y left; heading CCW from world X.

use std::f64::consts::PI;

use nalgebra::{Matrix2x3, Matrix3x2};

/// The direct Jacobian of eqs. (12)–(13) in wheel order [R, L], with the docs/physics.md §1 sign
/// fix on its third row: `[ẋ, ẏ, φ̇]ᵀ = J(φ)·[θ̇_R, θ̇_L]ᵀ`.
pub fn jacobian(heading_rad: f64, wheel_radius_m: f64, track_width_m: f64) -> Matrix3x2<f64> {
    let (s, c) = heading_rad.sin_cos();
    let r = wheel_radius_m;
    Matrix3x2::new(
        r * c / 2.0,
        r * c / 2.0,
        r * s / 2.0,
        r * s / 2.0,
        r / track_width_m,
        -r / track_width_m,
    )
}

/// The inverse Jacobian of eq. (16) (first row θ̇_R, second θ̇_L): `θ̇ = J⁺(φ)·Ẋ`, and with the
/// Jacobian derivative neglected, eq. (17), `θ̈ = J⁺(φ)·Ẍ`.
pub fn inverse_jacobian(
    heading_rad: f64,
    wheel_radius_m: f64,
    track_width_m: f64,
) -> Matrix2x3<f64> {
    let (s, c) = heading_rad.sin_cos();
    let k = 1.0 / wheel_radius_m;
    let h = track_width_m / 2.0;
    Matrix2x3::new(k * c, k * s, k * h, k * c, k * s, -k * h)
}

/// Body velocities from wheel speeds: `(v_m_s, yaw_rate_rad_s)` = (r(ω_R+ω_L)/2, r(ω_R−ω_L)/W).
#[inline]
pub fn body_velocity(
    omega_r_rad_s: f64,
    omega_l_rad_s: f64,
    wheel_radius_m: f64,
    track_width_m: f64,
) -> (f64, f64) {
    (
        wheel_radius_m * (omega_r_rad_s + omega_l_rad_s) / 2.0,
        wheel_radius_m * (omega_r_rad_s - omega_l_rad_s) / track_width_m,
    )
}

/// Wheel speeds [R, L] for body velocities (the inverse of [`body_velocity`], eq. 16 in the
/// body frame).
#[inline]
pub fn wheel_speeds(
    v_m_s: f64,
    yaw_rate_rad_s: f64,
    wheel_radius_m: f64,
    track_width_m: f64,
) -> [f64; 2] {
    [
        (v_m_s + yaw_rate_rad_s * track_width_m / 2.0) / wheel_radius_m,
        (v_m_s - yaw_rate_rad_s * track_width_m / 2.0) / wheel_radius_m,
    ]
}

/// Wrap an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        a
    } else {
        let w = a.rem_euclid(2.0 * PI);
        if w > PI {
            w - 2.0 * PI
        } else {
            w
        }
    }
}

/// Dead-reckoned world pose of the axle midpoint.
///
/// The heading's unit vector (cos φ, sin φ) is carried along and rotated by each step's small
/// angle with a 7th-order series (exact to round-off for |Δφ| < 0.05 rad, i.e. anything a wheel
/// can do in one sample), so no `sin_cos` runs per sample; it is recomputed exactly from φ every
/// 1024 steps and whenever a step turns further than that.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeadReckoning {
    /// World X, m.
    pub x_m: f64,
    /// World Y, m.
    pub y_m: f64,
    /// Heading, rad, wrapped to (−π, π].
    pub heading_rad: f64,
    /// (cos φ, sin φ), valid when `steps_since_exact` > 0.
    dir: (f64, f64),
    steps_since_exact: u32,
}

/// (sin x, cos x) by series for small |x|. Multiplies by reciprocal constants: a division by
/// 6 or 42 is not a multiplication to the compiler, and seven dependent divisions were a fifth
/// of the estimator's step.
#[inline]
fn small_sin_cos(x: f64) -> (f64, f64) {
    const I6: f64 = 1.0 / 6.0;
    const I20: f64 = 1.0 / 20.0;
    const I42: f64 = 1.0 / 42.0;
    const I12: f64 = 1.0 / 12.0;
    const I30: f64 = 1.0 / 30.0;
    const I56: f64 = 1.0 / 56.0;
    let x2 = x * x;
    let s = x * (1.0 - x2 * I6 * (1.0 - x2 * I20 * (1.0 - x2 * I42)));
    let c = 1.0 - x2 * 0.5 * (1.0 - x2 * I12 * (1.0 - x2 * I30 * (1.0 - x2 * I56)));
    (s, c)
}

#[inline]
fn rotate((c, s): (f64, f64), (sa, ca): (f64, f64)) -> (f64, f64) {
    (c * ca - s * sa, s * ca + c * sa)
}

impl DeadReckoning {
    /// Advance by one step's body motion: the distance `ds_m` along the heading and the heading
    /// change `dphi_rad` ([`body_velocity`] of the wheel rotations), using the heading at the
    /// middle of the step (eqs. 18–19).
    #[inline]
    pub fn advance(&mut self, ds_m: f64, dphi_rad: f64) {
        if self.steps_since_exact == 0 || self.steps_since_exact >= 1024 || dphi_rad.abs() >= 0.05 {
            let (s, c) = self.heading_rad.sin_cos();
            self.dir = (c, s);
            self.steps_since_exact = 0;
        }
        if dphi_rad.abs() >= 0.05 {
            let (s, c) = (self.heading_rad + dphi_rad / 2.0).sin_cos();
            self.x_m += ds_m * c;
            self.y_m += ds_m * s;
            self.heading_rad = wrap_angle(self.heading_rad + dphi_rad);
            self.steps_since_exact = 0;
            return;
        }
        let half = small_sin_cos(dphi_rad / 2.0);
        let mid = rotate(self.dir, half);
        self.x_m += ds_m * mid.0;
        self.y_m += ds_m * mid.1;
        self.dir = rotate(mid, half);
        self.heading_rad = wrap_angle(self.heading_rad + dphi_rad);
        self.steps_since_exact += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_jacobian_inverts_the_jacobian() {
        for phi in [0.0, 0.7, -2.5, 3.1] {
            let j = jacobian(phi, 0.05, 0.375);
            let jp = inverse_jacobian(phi, 0.05, 0.375);
            let id = jp * j;
            assert!(
                (id - nalgebra::Matrix2::identity()).abs().max() < 1e-12,
                "{id}"
            );
            // Consistent with eq. (20): ω_R > ω_L turns left.
            let xdot = j * nalgebra::Vector2::new(11.0, 9.0);
            let (v, w) = body_velocity(11.0, 9.0, 0.05, 0.375);
            assert!((xdot[2] - w).abs() < 1e-12 && (xdot[0].hypot(xdot[1]) - v).abs() < 1e-12);
        }
    }

    #[test]
    fn right_wheel_faster_turns_left() {
        let (v, w) = body_velocity(11.0, 9.0, 0.05, 0.375);
        assert!((v - 0.5).abs() < 1e-12);
        assert!(w > 0.0, "eq. 20: ω_R > ω_L is a CCW (left) turn");
        let back = wheel_speeds(v, w, 0.05, 0.375);
        assert!((back[0] - 11.0).abs() < 1e-12 && (back[1] - 9.0).abs() < 1e-12);
    }

    #[test]
    fn full_circle_returns_home() {
        // Radius 1 m circle at 0.5 m/s, integrated in 1 ms steps.
        let (r, w) = (0.05, 0.375);
        let radius_m = 1.0;
        let v = 0.5;
        let yaw = v / radius_m;
        let [wr, wl] = wheel_speeds(v, yaw, r, w);
        let period_s = 2.0 * PI / yaw;
        let n = (period_s / 1e-3).round() as usize;
        let dt = period_s / n as f64;
        let mut p = DeadReckoning::default();
        let (ds, dphi) = body_velocity(wr * dt, wl * dt, r, w);
        for _ in 0..n {
            p.advance(ds, dphi);
        }
        assert!(p.x_m.abs() < 1e-6 && p.y_m.abs() < 1e-6, "{p:?}");
        // Quarter circle: at (R, R) heading π/2.
        let mut p = DeadReckoning::default();
        for _ in 0..n / 4 {
            p.advance(ds, dphi);
        }
        assert!(
            (p.x_m - 1.0).abs() < 1e-3 && (p.y_m - 1.0).abs() < 1e-3,
            "{p:?}"
        );
        assert!((p.heading_rad - PI / 2.0).abs() < 1e-2);
    }

    #[test]
    fn series_rotation_matches_exact_midpoint_integration() {
        let (r, w) = (0.05, 0.375);
        let mut fast = DeadReckoning::default();
        let (mut x, mut y, mut phi) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..20_000 {
            let t = k as f64 * 1e-3;
            let (dr, dl) = (
                0.006 + 0.004 * (t * 0.7).sin(),
                0.006 - 0.003 * (t * 1.3).cos(),
            );
            let ds = r * (dr + dl) / 2.0;
            let dphi = r * (dr - dl) / w;
            fast.advance(ds, dphi);
            x += ds * (phi + dphi / 2.0).cos();
            y += ds * (phi + dphi / 2.0).sin();
            phi += dphi;
        }
        assert!(
            (fast.x_m - x).abs() < 1e-9 && (fast.y_m - y).abs() < 1e-9,
            "{fast:?} vs {x} {y}"
        );
        assert!((fast.heading_rad - wrap_angle(phi)).abs() < 1e-9);
    }
}
