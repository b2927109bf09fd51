//! The paper's pipeline, built faithfully as the baseline:
//!
//! 1. one DOB per wheel, knowing only that wheel's inertia J_n, in pseudo-derivative form:
//!    τ̂_dis = LPF_g(K_t·i + g·J_n·ω) − g·J_n·ω;
//! 2. the RTOB: the DOB output minus the identified friction;
//! 3. minus the "estimated torque profile" of the path: the platform part of M_w·θ̈, with θ̈ from
//!    differentiated encoder speeds through a separate (second-order) filter, as the paper does;
//! 4. eq. (7) is applied by the contact estimator on the result.
//!
//! Tuning (the best of the variants measured on the accuracy bench): the acceleration filter is
//! two cascaded first-order stages at g. One stage at g (which makes the inertial part match the
//! DOB filter exactly) measured 14–15 mm on off-centre straight pushes, two stages at 2g 9–10 mm,
//! two stages at g 5–6 mm. The same output stage as the coupled observer follows.

use nalgebra::{Matrix2, Vector2};

use super::{DecayCache, Lpf2, ObsInput, ObsOutput, Observer};
use crate::core::dynamics::Model;

/// State of the paper's DOB/RTOB pipeline.
#[derive(Debug, Clone)]
pub struct PaperObserver {
    model: Model,
    g_rad_s: f64,
    /// The ZOH gains of g and of the output filter for the sample's Δt.
    decay_g: DecayCache,
    decay_out: DecayCache,
    /// Platform part of M_w: M_w − diag(J_R, J_L).
    m_platform: Matrix2<f64>,
    z: Vector2<f64>,
    acc1: Lpf2,
    acc2: Lpf2,
    prev_omega: Vector2<f64>,
    out: Lpf2,
    omega: Lpf2,
    started: bool,
}

impl PaperObserver {
    /// The paper's pipeline with DOB bandwidth `g_rad_s` and an output filter at `out_rad_s`.
    pub fn new(model: Model, g_rad_s: f64, out_rad_s: f64) -> Self {
        let m_platform = model.m_w - Matrix2::from_diagonal(&model.j_wheel);
        Self {
            model,
            g_rad_s,
            decay_g: DecayCache::new(g_rad_s),
            decay_out: DecayCache::new(out_rad_s),
            m_platform,
            z: Vector2::zeros(),
            acc1: Lpf2::default(),
            acc2: Lpf2::default(),
            prev_omega: Vector2::zeros(),
            out: Lpf2::default(),
            omega: Lpf2::default(),
            started: false,
        }
    }
}

impl Observer for PaperObserver {
    fn start(&mut self, _motor_nm: &Vector2<f64>) {
        self.started = false;
    }

    #[inline]
    fn update(&mut self, inp: &ObsInput) -> ObsOutput {
        let w = inp.omega_rad_s;
        let p = self.model.j_wheel.component_mul(&w) * self.g_rad_s;
        let friction = self.model.friction_nm(&w, &inp.motor_nm);
        if !self.started {
            self.z = inp.motor_nm + p;
            self.prev_omega = w;
            self.acc1.y = Vector2::zeros();
            self.acc2.y = Vector2::zeros();
            self.out.y = Vector2::zeros();
            self.omega.y = w;
            self.started = true;
        }
        // 1. DOB per wheel.
        let alpha_g = self.decay_g.alpha(inp.dt_s);
        self.z += (inp.motor_nm + p - self.z) * alpha_g;
        let dob = self.z - p;
        // 2. RTOB.
        let rtob = dob - friction;
        // 3. The path's model torque from differentiated, filtered encoder data.
        let acc_raw = (w - self.prev_omega) / inp.dt_s;
        self.prev_omega = w;
        let a_acc = alpha_g;
        let acc = self.acc2.update(&self.acc1.update(&acc_raw, a_acc), a_acc);
        let model_nm = self.m_platform * acc;
        let reaction = self
            .out
            .update(&(rtob - model_nm), self.decay_out.alpha(inp.dt_s));
        let omega = self.omega.update(&w, alpha_g);
        ObsOutput {
            disturbance_nm: reaction + friction,
            reaction_nm: reaction,
            omega_rad_s: omega,
        }
    }
}
