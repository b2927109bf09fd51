//! The state estimator of physics.md §4: one Kalman filter per robot with the states
//! `x = [θ_R, θ_L, ω_R, ω_L, τ_ext,R, τ_ext,L]`.
//!
//! * Model: M_w θ̈ = K_t·i − τ̂_f(ω̂) − τ_ext, the measured current as a known input (its sensor
//!   noise as process noise), the external torques as random walks.
//! * Measurements: the encoder angles, with uniform quantization noise q²/12 per wheel.
//! * Discretization: the chain θ → ω → τ is nilpotent, so `F = I + AΔt + A²Δt²/2` is exact for
//!   each Δt; F, G and Q are rebuilt only when Δt (in µs) changes.
//!
//! Because the current predicts the acceleration, the filter needs no differentiation; its
//! bandwidth follows from the noise levels (coarser encoders automatically average longer).

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

use super::{ObsInput, ObsOutput, Observer};
use crate::core::dynamics::Model;

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
type M62 = SMatrix<f64, 6, 2>;

/// Kalman filter state.
#[derive(Debug, Clone)]
pub struct KalmanObserver {
    model: Model,
    x: V6,
    p: M6,
    /// Per-step input-noise variance of the motor torque, N²·m².
    var_u_nm2: f64,
    /// Random-walk intensity of τ_ext, N²·m²/s.
    q_tau_nm2_s: f64,
    /// Measurement noise (q²/12), rad², [R, L].
    r_rad2: Vector2<f64>,
    cached_dt_s: f64,
    f: M6,
    /// Input matrix: how the net torque enters [θ, ω].
    g_in: M62,
    q: M6,
    started: bool,
}

impl KalmanObserver {
    /// A filter for `model` with current-sensor noise `current_noise_ma` (1σ) and torque random
    /// walk `q_tau_nm2_s`.
    pub fn new(model: Model, current_noise_ma: f64, q_tau_nm2_s: f64) -> Self {
        let kt = model.kt_nm_per_a.max();
        let sigma_u = kt * current_noise_ma.max(1.0) * 1e-3;
        let r_rad2 = model.rad_per_count.map(|q| q * q / 12.0);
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
        q[(4, 4)] += self.q_tau_nm2_s * dt_s;
        q[(5, 5)] += self.q_tau_nm2_s * dt_s;
        self.f = f;
        self.g_in = g;
        self.q = q;
        self.cached_dt_s = dt_s;
    }
}

impl Observer for KalmanObserver {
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
        let u = inp.motor_nm - self.model.friction_nm(&omega_hat);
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
            disturbance_nm: reaction + self.model.friction_nm(&omega),
            reaction_nm: reaction,
            omega_rad_s: omega,
        }
    }
}
