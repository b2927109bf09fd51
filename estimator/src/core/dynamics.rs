//! Wheel-space dynamics of the differential-drive platform (docs/physics.md §2), order [R, L]:
//!
//! ```text
//! M_w θ̈ = K_t·(i − i₀) − τ_f(ω, τ_m) − τ_ext
//! ```
//!
//! [`Model`] holds the corrected inertia matrix M_w (eq. 40 × r², with J_L in place of the
//! paper's "I/r²" typo), its inverse, the wheel torque constants and current-sensor offsets i₀,
//! and the identified friction `(F_c + η·|τ_m|)·tanh(ω/ω_ε) + B·ω` (η the load-dependent gear
//! loss, τ_m = K_t·(i − i₀) the motor torque), all from the [`RobotConfig`] (nominal, or as
//! `cpe-estimator calibrate` identified it).

use nalgebra::{Matrix2, Vector2};

use cpe_protocol::config::{RobotConfig, WheelConfig};

/// Index of the right wheel in every `[R, L]` array.
pub const R: usize = 0;
/// Index of the left wheel in every `[R, L]` array.
pub const L: usize = 1;

/// Where [`fast_tanh`] returns ±1.
pub const TANH_SATURATED: f64 = 9.0;

/// tanh through one `exp` (libm's `tanh` costs about three times as much): (e^{2x} − 1)/(e^{2x} + 1),
/// absolute error < 4·10⁻¹⁶; and ±1 beyond |x| = [`TANH_SATURATED`], where tanh is within
/// 2e^{−2·9} ≈ 3.05·10⁻⁸ of it. Friction is evaluated every sample and a wheel turning faster than
/// 9 smoothing speeds (4.5 rad/s by default) is the common case: no `exp` there.
#[inline]
pub fn fast_tanh(x: f64) -> f64 {
    if x.abs() > TANH_SATURATED {
        return x.signum();
    }
    let t = (2.0 * x).exp();
    (t - 1.0) / (t + 1.0)
}

/// Friction of one wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Coulomb torque, N·m.
    pub coulomb_nm: f64,
    /// Viscous coefficient, N·m·s/rad.
    pub viscous_nm_s: f64,
    /// Reciprocal of the tanh smoothing speed, s/rad.
    pub inv_smoothing_s_rad: f64,
    /// Load-dependent gear loss η: extra Coulomb-like torque η·|τ_m|.
    pub gear_loss_fraction: f64,
}

impl Friction {
    fn from_wheel(w: &WheelConfig) -> Self {
        Self {
            coulomb_nm: w.coulomb_nm,
            viscous_nm_s: w.viscous_nm_s,
            inv_smoothing_s_rad: 1.0 / w.coulomb_smoothing_rad_s,
            gear_loss_fraction: w.gear_loss_fraction,
        }
    }
    /// Friction torque at wheel speed `omega_rad_s` with motor torque `motor_nm`, N·m.
    #[inline]
    pub fn torque_nm(&self, omega_rad_s: f64, motor_nm: f64) -> f64 {
        let x = omega_rad_s * self.inv_smoothing_s_rad;
        (self.coulomb_nm + self.gear_loss_fraction * motor_nm.abs()) * fast_tanh(x)
            + self.viscous_nm_s * omega_rad_s
    }
}

/// The nominal dynamic model of one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Track width W, m.
    pub track_width_m: f64,
    /// Wheel radius r, m.
    pub wheel_radius_m: f64,
    /// Forward distance d from the axle to the bumper, m.
    pub bumper_offset_m: f64,
    /// Full wheel-space inertia matrix M_w, kg·m², [R, L].
    pub m_w: Matrix2<f64>,
    /// M_w⁻¹.
    pub m_w_inv: Matrix2<f64>,
    /// The wheels' own inertias diag(J_R, J_L), kg·m² (what a per-wheel DOB knows).
    pub j_wheel: Vector2<f64>,
    /// Torque constants referred to the wheel, N·m/A, [R, L].
    pub kt_nm_per_a: Vector2<f64>,
    /// Current-sensor offsets i₀, mA, [R, L]: the motor torque is K_t·(i − i₀).
    pub current_offset_ma: Vector2<f64>,
    /// Friction, [R, L].
    pub friction: [Friction; 2],
    /// Encoder resolution, rad per count, [R, L].
    pub rad_per_count: Vector2<f64>,
    /// r/2, m (see [`Model::body_motion`]).
    pub half_radius_m: f64,
    /// r/W (see [`Model::body_motion`]).
    pub radius_per_track: f64,
}

/// M_w of docs/physics.md §2, [R, L].
pub fn inertia_matrix(
    mass_kg: f64,
    yaw_inertia_kg_m2: f64,
    track_width_m: f64,
    wheel_radius_m: f64,
    j_r_kg_m2: f64,
    j_l_kg_m2: f64,
) -> Matrix2<f64> {
    let r2 = wheel_radius_m * wheel_radius_m;
    let a = mass_kg / 4.0;
    let b = yaw_inertia_kg_m2 / (track_width_m * track_width_m);
    Matrix2::new(
        r2 * (a + b) + j_r_kg_m2,
        r2 * (a - b),
        r2 * (a - b),
        r2 * (a + b) + j_l_kg_m2,
    )
}

impl Model {
    /// The body motion of wheel motions [R, L] (speeds or one step's rotations): forward
    /// r(a_R + a_L)/2 and yaw r(a_R − a_L)/W, as [`body_velocity`](super::kinematics::body_velocity)
    /// with r/2 and r/W precomputed (no division per sample).
    #[inline]
    pub fn body_motion(&self, a_r: f64, a_l: f64) -> (f64, f64) {
        (
            self.half_radius_m * (a_r + a_l),
            self.radius_per_track * (a_r - a_l),
        )
    }

    /// The model of a validated config.
    pub fn new(cfg: &RobotConfig) -> Self {
        let p = &cfg.robot;
        let m_w = inertia_matrix(
            p.mass_kg,
            p.yaw_inertia_kg_m2,
            p.track_width_m,
            p.wheel_radius_m,
            cfg.right.inertia_kg_m2,
            cfg.left.inertia_kg_m2,
        );
        // M_w is symmetric positive definite for any validated config (positive masses and
        // inertias), so the inverse exists; fall back to the diagonal only as a guard.
        let m_w_inv = m_w.try_inverse().unwrap_or_else(|| {
            Matrix2::from_diagonal(&Vector2::new(1.0 / m_w[(0, 0)], 1.0 / m_w[(1, 1)]))
        });
        let tau = std::f64::consts::TAU;
        Self {
            track_width_m: p.track_width_m,
            wheel_radius_m: p.wheel_radius_m,
            bumper_offset_m: p.bumper_offset_m,
            m_w,
            m_w_inv,
            j_wheel: Vector2::new(cfg.right.inertia_kg_m2, cfg.left.inertia_kg_m2),
            kt_nm_per_a: Vector2::new(
                cfg.right.torque_constant_nm_per_a,
                cfg.left.torque_constant_nm_per_a,
            ),
            current_offset_ma: Vector2::new(
                cfg.right.current_offset_ma,
                cfg.left.current_offset_ma,
            ),
            friction: [
                Friction::from_wheel(&cfg.right),
                Friction::from_wheel(&cfg.left),
            ],
            rad_per_count: Vector2::new(
                tau / f64::from(cfg.right.counts_per_rev),
                tau / f64::from(cfg.left.counts_per_rev),
            ),
            half_radius_m: p.wheel_radius_m / 2.0,
            radius_per_track: p.wheel_radius_m / p.track_width_m,
        }
    }

    /// Friction torques at wheel speeds ω with motor torques τ_m, [R, L], N·m.
    #[inline]
    pub fn friction_nm(&self, omega_rad_s: &Vector2<f64>, motor_nm: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.friction[R].torque_nm(omega_rad_s[R], motor_nm[R]),
            self.friction[L].torque_nm(omega_rad_s[L], motor_nm[L]),
        )
    }

    /// Motor torques K_t·(i − i₀) from measured currents in mA, [R, L], N·m.
    #[inline]
    pub fn motor_nm(&self, i_r_ma: i32, i_l_ma: i32) -> Vector2<f64> {
        Vector2::new(
            self.kt_nm_per_a[R] * (f64::from(i_r_ma) - self.current_offset_ma[R]) * 1e-3,
            self.kt_nm_per_a[L] * (f64::from(i_l_ma) - self.current_offset_ma[L]) * 1e-3,
        )
    }

    /// Commanded motor torques K_t·i_ref from current references in mA (a reference has no
    /// sensor offset), [R, L], N·m.
    #[inline]
    pub fn command_nm(&self, iref_r_ma: i32, iref_l_ma: i32) -> Vector2<f64> {
        Vector2::new(
            self.kt_nm_per_a[R] * f64::from(iref_r_ma) * 1e-3,
            self.kt_nm_per_a[L] * f64::from(iref_l_ma) * 1e-3,
        )
    }

    /// The external torques [R, L] that a force `(fx_n, fy_n)` (body frame) at the bumper point
    /// `(d, y_c)` causes (docs/physics.md §2).
    pub fn external_torque_nm(&self, fx_n: f64, fy_n: f64, y_c_m: f64) -> Vector2<f64> {
        let mz = self.bumper_offset_m * fy_n - y_c_m * fx_n;
        let r = self.wheel_radius_m;
        let w = self.track_width_m;
        Vector2::new(-r * (fx_n / 2.0 + mz / w), -r * (fx_n / 2.0 - mz / w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertia_matrix_matches_eq_40_corrected() {
        let m = inertia_matrix(8.0, 0.25, 0.375, 0.05, 0.004, 0.005);
        let r2 = 0.05f64 * 0.05;
        assert!((m[(0, 0)] - (r2 * (2.0 + 0.25 / 0.140625) + 0.004)).abs() < 1e-12);
        assert!((m[(1, 1)] - (r2 * (2.0 + 0.25 / 0.140625) + 0.005)).abs() < 1e-12);
        assert!((m[(0, 1)] - r2 * (2.0 - 0.25 / 0.140625)).abs() < 1e-12);
        assert_eq!(m[(0, 1)], m[(1, 0)]);
        // A pure forward acceleration a needs total wheel force M·a: (τ_R + τ_L)/r = M·a.
        let a = 1.0;
        let th = Vector2::new(a / 0.05, a / 0.05);
        let tau = m * th - Vector2::new(0.004, 0.005).component_mul(&th);
        assert!(((tau[0] + tau[1]) / 0.05 - 8.0 * a).abs() < 1e-9);
    }

    #[test]
    fn fast_tanh_matches_tanh() {
        for k in -40_000..=40_000 {
            let x = f64::from(k) * 1e-3;
            let tol = if x.abs() > TANH_SATURATED {
                2.0 * (-2.0 * TANH_SATURATED).exp()
            } else {
                1e-15
            };
            assert!((fast_tanh(x) - x.tanh()).abs() < tol, "x = {x}");
        }
        assert_eq!(fast_tanh(1e300), 1.0);
        assert_eq!(fast_tanh(-1e300), -1.0);
    }

    #[test]
    fn pure_push_gives_eqs_4_and_5() {
        let m = Model::new(&RobotConfig::reference());
        let w = m.track_width_m;
        let x_c = 0.215;
        let f = 12.0;
        let t = m.external_torque_nm(-f, 0.0, w / 2.0 - x_c);
        assert!((t[R] - 0.05 * f * x_c / w).abs() < 1e-12);
        assert!((t[L] - 0.05 * f * (w - x_c) / w).abs() < 1e-12);
        // eq. (7)
        assert!((t[R] * w / (t[R] + t[L]) - x_c).abs() < 1e-12);
    }
}
