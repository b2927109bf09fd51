//! The state estimator of docs/physics.md §4: one Kalman filter per robot with the states
//! `x = [θ_R, θ_L, ω_R, ω_L, τ_ext,R, τ_ext,L]`.
//!
//! * Model: M_w θ̈ = K_t·i − τ̂_f(ω̂) − τ_ext, the measured current as a known input (its sensor
//!   noise as process noise), the external torques as random walks.
//! * Measurements: the encoder angles, with uniform quantization noise q²/12 per wheel.
//! * Discretization: the chain θ → ω → τ is nilpotent, so `F = I + AΔt + A²Δt²/2` is exact for
//!   each Δt; the full filter rebuilds F, G and Q when Δt (in µs) changes, the modal one forms
//!   its few entries every step.
//!
//! Because the current predicts the acceleration, the filter needs no differentiation; its
//! bandwidth follows from the noise levels (coarser encoders automatically average longer).
//!
//! **Modal split.** When the nominal robot is left/right symmetric (J_R = J_L, equal encoders),
//! M_w, the measurement noise, the input noise and the random walks are all diagonal in the
//! orthonormal sum/difference basis T = [[1, 1], [1, −1]]/√2, so the 6-state filter is exactly
//! two independent 3-state filters (translation and rotation). That is what runs then, about
//! ten times cheaper; an asymmetric config runs the full 6-state filter. A test checks that both
//! give the same estimates.

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

use super::{ObsInput, ObsOutput, Observer};
use crate::core::dynamics::Model;

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
type M62 = SMatrix<f64, 6, 2>;

/// Kalman filter state: the modal split when the config allows it, else the full filter.
#[derive(Debug, Clone)]
pub struct KalmanObserver {
    model: Model,
    inner: Inner,
}

// The modal filter stays inline (the hot path, no indirection); the rare full one is boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Inner {
    Full(Box<FullKalman>),
    Modal(ModalKalman),
}

impl KalmanObserver {
    /// A filter for `model` with current-sensor noise `current_noise_ma` (1σ) and the random
    /// walks of the external torques' sum and difference (in the orthonormal basis T below),
    /// `q_tau_nm2_s` and `q_moment_nm2_s`. Uses the exact modal split when the model is
    /// symmetric.
    pub fn new(model: Model, current_noise_ma: f64, q_tau_nm2_s: f64, q_moment_nm2_s: f64) -> Self {
        let symmetric = model.m_w[(0, 0)] == model.m_w[(1, 1)]
            && model.rad_per_count[0] == model.rad_per_count[1]
            && model.kt_nm_per_a[0] == model.kt_nm_per_a[1];
        Self::with_split(
            model,
            current_noise_ma,
            [q_tau_nm2_s, q_moment_nm2_s],
            symmetric,
        )
    }

    /// Like [`KalmanObserver::new`] (`q_nm2_s`: the sum's and the difference's random walks),
    /// choosing the implementation explicitly (`modal` must only be true for a symmetric model).
    pub fn with_split(model: Model, current_noise_ma: f64, q_nm2_s: [f64; 2], modal: bool) -> Self {
        let inner = if modal {
            Inner::Modal(ModalKalman::new(&model, current_noise_ma, q_nm2_s))
        } else {
            Inner::Full(Box::new(FullKalman::new(
                model.clone(),
                current_noise_ma,
                q_nm2_s,
            )))
        };
        Self { model, inner }
    }

    /// Whether the modal split runs.
    pub fn is_modal(&self) -> bool {
        matches!(self.inner, Inner::Modal(_))
    }
}

impl Observer for KalmanObserver {
    fn start(&mut self, motor_nm: &Vector2<f64>) {
        match &mut self.inner {
            Inner::Full(k) => k.start(motor_nm),
            Inner::Modal(k) => k.started = false,
        }
    }

    #[inline]
    fn update(&mut self, inp: &ObsInput) -> ObsOutput {
        match &mut self.inner {
            Inner::Full(k) => k.update(inp),
            Inner::Modal(k) => k.update(&self.model, inp),
        }
    }
}

/// 1/√2.
const S2: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Two lanes, one per mode (lane 0 translation, lane 1 rotation): the two modes run the same
/// arithmetic on different numbers, so each operation on a `Lanes` is one two-wide vector
/// instruction (SSE2 or NEON, by the compiler's SLP vectorizer) instead of two scalar ones, and
/// each lane computes exactly what a scalar filter would (same operations, same order).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Lanes([f64; 2]);

impl Lanes {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Self([v, v])
    }
}

macro_rules! lanes_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl std::ops::$tr for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: Lanes) -> Lanes {
                Lanes([self.0[0] $op o.0[0], self.0[1] $op o.0[1]])
            }
        }
        impl std::ops::$tr<Lanes> for f64 {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: Lanes) -> Lanes {
                Lanes([self $op o.0[0], self $op o.0[1]])
            }
        }
    };
}
lanes_op!(Add, add, +);
lanes_op!(Sub, sub, -);
lanes_op!(Mul, mul, *);
lanes_op!(Div, div, /);

impl std::ops::Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        Lanes([-self.0[0], -self.0[1]])
    }
}

/// The modal coordinates (T·v: sum and difference over √2) of a wheel-basis pair [R, L].
#[inline(always)]
fn to_modes(v: &Vector2<f64>) -> Lanes {
    Lanes([(v[0] + v[1]) * S2, (v[0] - v[1]) * S2])
}

/// The wheel-basis pair [R, L] of modal coordinates (T is its own inverse).
#[inline(always)]
fn from_modes(m: Lanes) -> Vector2<f64> {
    Vector2::new((m.0[0] + m.0[1]) * S2, (m.0[0] - m.0[1]) * S2)
}

/// Both modes: per mode the states [θ, ω, τ] in the modal basis. The covariance is kept as its
/// six distinct entries and propagated with the closed forms of F·P·Fᵀ for
/// F = [[1, Δt, −Δt²/(2m)], [0, 1, −Δt/m], [0, 0, 1]] (checked against the matrix product by
/// the full-filter equality test).
#[derive(Debug, Clone)]
struct Modes {
    /// [θ, ω, τ].
    x: [Lanes; 3],
    /// [p00, p01, p02, p11, p12, p22].
    p: [Lanes; 6],
    /// 1 / modal inertia.
    m_inv: Lanes,
}

impl Modes {
    /// Predict over `dt_s` with the net torque `u_nm` and update with the angle `z_rad`, both
    /// modal; `var_u_nm2` is the input noise, `q_tau_nm2_s` the torques' random walks.
    ///
    /// F and Q are formed afresh each step (a dozen two-wide multiplications): Δt changes by
    /// microseconds on most samples, so a cache of them was rebuilt almost every step anyway,
    /// and its stores and loads cost more than the arithmetic.
    #[inline]
    fn step(
        &mut self,
        dt_s: f64,
        var_u_nm2: f64,
        q_tau_nm2_s: Lanes,
        u_nm: Lanes,
        z_rad: Lanes,
        r_rad2: f64,
    ) {
        // F = [[1, a, b], [0, 1, c], [0, 0, 1]]; the input matrix G is (−b, −c, 0).
        let h2 = dt_s * dt_s / 2.0;
        let (g0, g1) = (h2 * self.m_inv, dt_s * self.m_inv);
        let (a, b, c) = (dt_s, -g0, -g1);
        // The nonzero entries of Q: [q00, q01, q11, q22] (q02 = q12 = 0).
        let q = [
            g0 * g0 * Lanes::splat(var_u_nm2),
            g0 * g1 * Lanes::splat(var_u_nm2),
            g1 * g1 * Lanes::splat(var_u_nm2),
            q_tau_nm2_s * Lanes::splat(dt_s),
        ];
        let [x0, x1, x2] = self.x;
        let x0 = x0 + a * x1 + b * x2 - b * u_nm;
        let x1 = x1 + c * x2 - c * u_nm;
        let [p00, p01, p02, p11, p12, p22] = self.p;
        // Rows of F·P.
        let r00 = p00 + a * p01 + b * p02;
        let r01 = p01 + a * p11 + b * p12;
        let r02 = p02 + a * p12 + b * p22;
        let r11 = p11 + c * p12;
        let r12 = p12 + c * p22;
        let n00 = r00 + a * r01 + b * r02 + q[0];
        let n01 = r01 + c * r02 + q[1];
        let n02 = r02;
        let n11 = r11 + c * r12 + q[2];
        let n12 = r12;
        let n22 = p22 + q[3];
        // Update with z = θ + noise.
        let inv_s = 1.0 / (n00 + Lanes::splat(r_rad2));
        let (k0, k1, k2) = (n00 * inv_s, n01 * inv_s, n02 * inv_s);
        let y = z_rad - x0;
        self.x = [x0 + k0 * y, x1 + k1 * y, x2 + k2 * y];
        self.p = [
            n00 - k0 * n00,
            n01 - k0 * n01,
            n02 - k0 * n02,
            n11 - k1 * n01,
            n12 - k1 * n02,
            n22 - k2 * n02,
        ];
    }
}

/// The two modes of a symmetric robot.
#[derive(Debug, Clone)]
struct ModalKalman {
    modes: Modes,
    var_u_nm2: f64,
    /// Random walks of the translation and rotation modes' torques, N²·m²/s.
    q_tau_nm2_s: Lanes,
    r_rad2: f64,
    started: bool,
}

impl ModalKalman {
    fn new(model: &Model, current_noise_ma: f64, q_tau_nm2_s: [f64; 2]) -> Self {
        let kt = model.kt_nm_per_a.max();
        let sigma_u = kt * current_noise_ma.max(1.0) * 1e-3;
        let q = model.rad_per_count[0];
        let a = model.m_w[(0, 0)];
        let b = model.m_w[(0, 1)];
        let one = Lanes::splat(1.0);
        let zero = Lanes::default();
        Self {
            modes: Modes {
                x: [zero; 3],
                p: [one, zero, zero, one, zero, one],
                m_inv: Lanes([1.0 / (a + b), 1.0 / (a - b)]),
            },
            var_u_nm2: sigma_u * sigma_u,
            q_tau_nm2_s: Lanes(q_tau_nm2_s),
            r_rad2: q * q / 12.0,
            started: false,
        }
    }

    #[inline]
    fn update(&mut self, model: &Model, inp: &ObsInput) -> ObsOutput {
        let z = to_modes(&inp.theta_rad);
        let m = &mut self.modes;
        if !self.started {
            m.x = [z, to_modes(&inp.omega_rad_s), Lanes::default()];
            let zero = Lanes::default();
            m.p = [
                Lanes::splat(self.r_rad2),
                zero,
                zero,
                Lanes::splat(1.0),
                zero,
                Lanes::splat(0.05),
            ];
            self.started = true;
        }
        let omega_hat = from_modes(m.x[1]);
        let u = inp.motor_nm - model.friction_nm(&omega_hat, &inp.motor_nm);
        m.step(
            inp.dt_s,
            self.var_u_nm2,
            self.q_tau_nm2_s,
            to_modes(&u),
            z,
            self.r_rad2,
        );
        let reaction = from_modes(m.x[2]);
        ObsOutput {
            disturbance_nm: reaction + (inp.motor_nm - u),
            reaction_nm: reaction,
            omega_rad_s: from_modes(m.x[1]),
        }
    }
}

/// The full 6-state filter (any config).
#[derive(Debug, Clone)]
pub struct FullKalman {
    model: Model,
    x: V6,
    p: M6,
    /// Per-step input-noise variance of the motor torque, N²·m².
    var_u_nm2: f64,
    /// Random-walk intensity of τ_ext, N²·m²/s, in the wheel basis [R, L] (from the sum's and
    /// the difference's: T·diag(q_sum, q_diff)·Tᵀ).
    q_tau_nm2_s: Matrix2<f64>,
    /// Measurement noise (q²/12), rad², [R, L].
    r_rad2: Vector2<f64>,
    cached_dt_s: f64,
    f: M6,
    /// Input matrix: how the net torque enters [θ, ω].
    g_in: M62,
    q: M6,
    started: bool,
}

impl FullKalman {
    /// A full filter for `model`.
    pub fn new(model: Model, current_noise_ma: f64, q_nm2_s: [f64; 2]) -> Self {
        let kt = model.kt_nm_per_a.max();
        let sigma_u = kt * current_noise_ma.max(1.0) * 1e-3;
        let r_rad2 = model.rad_per_count.map(|q| q * q / 12.0);
        let [q_sum, q_diff] = q_nm2_s;
        let q_tau_nm2_s = Matrix2::new(
            q_sum + q_diff,
            q_sum - q_diff,
            q_sum - q_diff,
            q_sum + q_diff,
        ) * 0.5;
        Self {
            model,
            x: V6::zeros(),
            p: M6::identity(),
            var_u_nm2: sigma_u * sigma_u,
            q_tau_nm2_s,
            r_rad2,
            cached_dt_s: f64::NAN,
            f: M6::identity(),
            g_in: M62::zeros(),
            q: M6::zeros(),
            started: false,
        }
    }

    /// The posterior covariance (for diagnostics and tests).
    pub fn covariance(&self) -> &M6 {
        &self.p
    }

    fn rebuild(&mut self, dt_s: f64) {
        let mi = self.model.m_w_inv;
        let mut f = M6::identity();
        let mut g = M62::zeros();
        let h2 = dt_s * dt_s / 2.0;
        for i in 0..2 {
            f[(i, i + 2)] = dt_s;
            for j in 0..2 {
                // θ and ω respond to −τ_ext through M_w⁻¹.
                f[(i, j + 4)] = -h2 * mi[(i, j)];
                f[(i + 2, j + 4)] = -dt_s * mi[(i, j)];
                g[(i, j)] = h2 * mi[(i, j)];
                g[(i + 2, j)] = dt_s * mi[(i, j)];
            }
        }
        let mut q = g * g.transpose() * self.var_u_nm2;
        let mut q_tau = q.fixed_view_mut::<2, 2>(4, 4);
        q_tau += self.q_tau_nm2_s * dt_s;
        self.f = f;
        self.g_in = g;
        self.q = q;
        self.cached_dt_s = dt_s;
    }
}

impl Observer for FullKalman {
    fn start(&mut self, _motor_nm: &Vector2<f64>) {
        self.started = false;
    }

    #[inline]
    fn update(&mut self, inp: &ObsInput) -> ObsOutput {
        if !self.started {
            let th = inp.theta_rad;
            let w = inp.omega_rad_s;
            self.x = V6::new(th[0], th[1], w[0], w[1], 0.0, 0.0);
            self.p = M6::zeros();
            for i in 0..2 {
                self.p[(i, i)] = self.r_rad2[i];
                self.p[(i + 2, i + 2)] = 1.0;
                self.p[(i + 4, i + 4)] = 0.05;
            }
            self.started = true;
        }
        if inp.dt_s != self.cached_dt_s {
            self.rebuild(inp.dt_s);
        }
        // Predict with the measured current and the friction at the estimated speed.
        let omega_hat = Vector2::new(self.x[2], self.x[3]);
        let u = inp.motor_nm - self.model.friction_nm(&omega_hat, &inp.motor_nm);
        self.x = self.f * self.x + self.g_in * u;
        self.p = self.f * self.p * self.f.transpose() + self.q;
        // Update with the encoder angles (H = [I 0 0]).
        let s = self.p.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::from_diagonal(&self.r_rad2);
        let s_inv = s.try_inverse().unwrap_or_else(Matrix2::zeros);
        let pht: M62 = self.p.fixed_view::<6, 2>(0, 0).into_owned();
        let k: M62 = pht * s_inv;
        let innovation = inp.theta_rad - Vector2::new(self.x[0], self.x[1]);
        self.x += k * innovation;
        self.p -= k * pht.transpose();
        // Keep P symmetric against round-off.
        self.p = (self.p + self.p.transpose()) * 0.5;
        let reaction = Vector2::new(self.x[4], self.x[5]);
        let omega = Vector2::new(self.x[2], self.x[3]);
        ObsOutput {
            disturbance_nm: reaction + (inp.motor_nm - u),
            reaction_nm: reaction,
            omega_rad_s: omega,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::config::RobotConfig;

    #[test]
    fn the_moment_random_walk_leaves_the_force_alone() {
        // The sum (force) and difference (moment) modes are independent: a faster moment walk
        // changes the difference of the torques and nothing of their sum.
        let model = Model::new(&RobotConfig::reference());
        let mut slow = KalmanObserver::new(model.clone(), 10.0, 1e-3, 1e-3);
        let mut fast = KalmanObserver::new(model, 10.0, 1e-3, 0.3);
        let q = std::f64::consts::TAU / 4096.0;
        let mut moved_diff = 0.0f64;
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let th = Vector2::new((6.0 * t / q).floor() * q, (5.0 * t / q).floor() * q);
            let inp = ObsInput {
                dt_s: 1e-3,
                omega_rad_s: Vector2::new(6.0, 5.0),
                theta_rad: th,
                motor_nm: Vector2::new(0.1 + 0.05 * (3.0 * t).sin(), 0.12),
            };
            let (a, b) = (slow.update(&inp), fast.update(&inp));
            let sum = |o: &ObsOutput| o.reaction_nm[0] + o.reaction_nm[1];
            let diff = |o: &ObsOutput| o.reaction_nm[0] - o.reaction_nm[1];
            assert!(
                (sum(&a) - sum(&b)).abs() < 1e-12,
                "step {k}: {a:?} vs {b:?}"
            );
            moved_diff = moved_diff.max((diff(&a) - diff(&b)).abs());
        }
        assert!(
            moved_diff > 1e-4,
            "the moment walk changed nothing: {moved_diff}"
        );
    }

    #[test]
    fn modal_split_equals_the_full_filter() {
        let model = Model::new(&RobotConfig::reference());
        // Different random walks for the sum and the difference: the full filter's wheel-basis
        // Q must be the modal one rotated.
        let mut full = KalmanObserver::with_split(model.clone(), 10.0, [1e-3, 3e-2], false);
        let mut modal = KalmanObserver::new(model, 10.0, 1e-3, 3e-2);
        assert!(modal.is_modal() && !full.is_modal());
        let q = std::f64::consts::TAU / 4096.0;
        let (mut th_r, mut th_l) = (0.0f64, 0.0f64);
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let dt = 1e-3 + if k % 7 == 0 { 3e-5 } else { 0.0 };
            let (w_r, w_l) = (6.0 * (t / 2.0).min(1.0) + t.sin(), 5.0 * (t / 2.0).min(1.0));
            let (c_r, c_l) = (
                ((th_r + w_r * dt) / q).floor(),
                ((th_l + w_l * dt) / q).floor(),
            );
            let inp = ObsInput {
                dt_s: dt,
                omega_rad_s: Vector2::new((c_r * q - th_r) / dt, (c_l * q - th_l) / dt),
                theta_rad: Vector2::new(c_r * q, c_l * q),
                motor_nm: Vector2::new(0.1 + 0.05 * t.cos(), 0.12),
            };
            th_r = c_r * q;
            th_l = c_l * q;
            let (a, b) = (full.update(&inp), modal.update(&inp));
            assert!(
                (a.reaction_nm - b.reaction_nm).abs().max() < 1e-9,
                "step {k}: {a:?} vs {b:?}"
            );
            assert!((a.omega_rad_s - b.omega_rad_s).abs().max() < 1e-9);
        }
    }
}
