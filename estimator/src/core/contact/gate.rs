//! The contact gate (docs/physics.md §4): F̂ = (τ̂_L + τ̂_R)/r against an enter threshold that
//! scales with the free-motion noise of F̂, with hysteresis (dwell or CUSUM in, dwell out); and,
//! in clearly free motion, the re-zeroing of the torque offsets and the learning of that noise.

use nalgebra::Vector2;

use super::{ContactParams, EntryTest};
use crate::core::dynamics::{L, R};

/// What the gate did on one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum GateEvent {
    /// It closed: a contact starts.
    Entered,
    /// It opened: the contact is over.
    Left,
}

/// One sample through the gate.
#[derive(Debug, Clone, Copy)]
pub(super) struct GateStep {
    /// Reaction torques after re-zeroing, [R, L], N·m.
    pub tau: Vector2<f64>,
    /// S = τ_L + τ_R, N·m.
    pub sum_nm: f64,
    /// F̂ = S/r, N.
    pub force_n: f64,
    /// σ_F the thresholds were formed with, N.
    pub sigma_n: f64,
    /// The gate is closed after this sample.
    pub in_contact: bool,
    /// Whether this sample closed or opened it.
    pub event: Option<GateEvent>,
}

/// The gate's state: the torque offsets being removed, the free-motion noise of F̂ and the dwell
/// timers.
#[derive(Debug, Clone)]
pub(super) struct Gate {
    offset_nm: Vector2<f64>,
    /// Running mean square of F̂ in free motion, N².
    noise_var_n2: f64,
    /// σ_F = max(√`noise_var_n2`, `noise_floor_n`), N (kept: it changes in free motion only).
    sigma_n: f64,
    in_contact: bool,
    above_s: f64,
    below_s: f64,
    cusum: f64,
    /// 1 / wheel radius, 1 / re-zero time constant, 1 / noise time constant (no division per
    /// sample).
    inv_radius_m: f64,
    inv_rezero_tc_s: f64,
    inv_noise_tc_s: f64,
}

impl Gate {
    /// An open gate, nothing learnt.
    pub(super) fn new(p: &ContactParams) -> Self {
        let noise_var_n2 = (0.5 * p.min_force_n).max(p.noise_floor_n).powi(2);
        Self {
            offset_nm: Vector2::zeros(),
            noise_var_n2,
            sigma_n: noise_var_n2.sqrt().max(p.noise_floor_n),
            in_contact: false,
            above_s: 0.0,
            below_s: 0.0,
            cusum: 0.0,
            inv_radius_m: 1.0 / p.wheel_radius_m,
            inv_rezero_tc_s: 1.0 / p.rezero_tc_s,
            inv_noise_tc_s: 1.0 / p.noise_tc_s,
        }
    }

    /// The current enter threshold, N.
    pub(super) fn enter_threshold_n(&self, p: &ContactParams) -> f64 {
        p.min_force_n.max(p.enter_sigmas * self.noise_var_n2.sqrt())
    }

    /// The torque offsets being removed, [R, L], N·m.
    pub(super) fn offset_nm(&self) -> Vector2<f64> {
        self.offset_nm
    }

    /// One sample: the raw reaction torques [R, L] and Δt.
    #[inline]
    pub(super) fn step(&mut self, p: &ContactParams, raw_nm: &Vector2<f64>, dt_s: f64) -> GateStep {
        let tau = raw_nm - self.offset_nm;
        let sum_nm = tau[R] + tau[L];
        let force_n = sum_nm * self.inv_radius_m;
        let sigma_n = self.sigma_n;
        let enter_n = p.min_force_n.max(p.enter_sigmas * sigma_n);
        let exit_n = enter_n * p.exit_ratio;
        let mut event = None;

        if self.in_contact {
            if force_n < exit_n {
                self.below_s += dt_s;
                if self.below_s >= p.exit_dwell_s - 1e-9 {
                    self.in_contact = false;
                    self.below_s = 0.0;
                    self.above_s = 0.0;
                    self.cusum = 0.0;
                    event = Some(GateEvent::Left);
                }
            } else {
                self.below_s = 0.0;
            }
        } else {
            if force_n > enter_n {
                self.above_s += dt_s;
            } else {
                self.above_s = 0.0;
            }
            let enter = match p.entry {
                EntryTest::Dwell => self.above_s >= p.enter_dwell_s - 1e-9,
                EntryTest::Cusum => {
                    // Detect a jump of size `enter_n`: drift at half of it; alarm when the
                    // normalised sum Σ(F̂ − enter/2)/σ_F reaches h = (enter_sigmas/2)·dwell/Δt
                    // (kept in newtons and cross-multiplied: no division per sample).
                    self.cusum = (self.cusum + force_n - 0.5 * enter_n).max(0.0);
                    self.cusum * dt_s >= 0.5 * p.enter_sigmas * p.enter_dwell_s * sigma_n
                        && force_n > enter_n
                }
            };
            if enter {
                self.in_contact = true;
                self.below_s = 0.0;
                event = Some(GateEvent::Entered);
            } else if force_n.abs() < 0.5 * enter_n && self.above_s == 0.0 {
                // Clearly free motion: learn the offsets and the noise level.
                let beta = (dt_s * self.inv_rezero_tc_s).min(1.0);
                if p.rezero {
                    self.offset_nm += (raw_nm - self.offset_nm) * beta;
                }
                let beta_noise = (dt_s * self.inv_noise_tc_s).min(1.0);
                self.noise_var_n2 += (force_n * force_n - self.noise_var_n2) * beta_noise;
                self.sigma_n = self.noise_var_n2.sqrt().max(p.noise_floor_n);
            }
        }
        GateStep {
            tau,
            sum_nm,
            force_n,
            sigma_n,
            in_contact: self.in_contact,
            event,
        }
    }
}
