//! The coupled reaction-torque observer (docs/physics.md §3), a generalized-momentum observer:
//!
//! ```text
//! τ̂_ext = LPF_g(K_t·i − τ̂_f(ω) + g·M_w·ω) − g·M_w·ω
//! ```
//!
//! Every term passes the same filter, so no model torque is subtracted out of phase, and no
//! acceleration is ever formed. A second low-pass stage removes the high-frequency part of the
//! encoder-quantization noise that the unfiltered g·M_w·ω term carries.

use nalgebra::Vector2;

use super::{DecayCache, Lpf2, ObsInput, ObsOutput, Observer};
use crate::core::dynamics::Model;

/// State of the coupled observer.
#[derive(Debug, Clone)]
pub struct CoupledObserver {
    model: Model,
    g_rad_s: f64,
    /// The ZOH gains of g and of the output filter for the sample's Δt.
    decay_g: DecayCache,
    decay_out: DecayCache,
    /// LPF_g state.
    z: Vector2<f64>,
    out: Lpf2,
    omega: Lpf2,
    started: bool,
}

impl CoupledObserver {
    /// A coupled observer with bandwidth `g_rad_s` and an output filter at `out_rad_s`.
    pub fn new(model: Model, g_rad_s: f64, out_rad_s: f64) -> Self {
        Self {
            model,
            g_rad_s,
            decay_g: DecayCache::new(g_rad_s),
            decay_out: DecayCache::new(out_rad_s),
            z: Vector2::zeros(),
            out: Lpf2::default(),
            omega: Lpf2::default(),
            started: false,
        }
    }
}

impl Observer for CoupledObserver {
    fn start(&mut self, _motor_nm: &Vector2<f64>) {
        self.started = false;
    }

    #[inline]
    fn update(&mut self, inp: &ObsInput) -> ObsOutput {
        let friction = self.model.friction_nm(&inp.omega_rad_s, &inp.motor_nm);
        let p = self.model.m_w * inp.omega_rad_s * self.g_rad_s;
        let drive = inp.motor_nm - friction;
        if !self.started {
            // Start at zero external torque, at the current speed.
            self.z = drive + p;
            self.out.y = Vector2::zeros();
            self.omega.y = inp.omega_rad_s;
            self.started = true;
        }
        let alpha_g = self.decay_g.alpha(inp.dt_s);
        self.z += (drive + p - self.z) * alpha_g;
        let raw = self.z - p;
        let reaction = self.out.update(&raw, self.decay_out.alpha(inp.dt_s));
        let omega = self.omega.update(&inp.omega_rad_s, alpha_g);
        ObsOutput {
            disturbance_nm: reaction + friction,
            reaction_nm: reaction,
            omega_rad_s: omega,
        }
    }
}
