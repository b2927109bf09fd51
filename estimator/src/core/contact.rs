//! The contact estimator (docs/physics.md §4): from per-wheel reaction torques to "is something
//! touching the bumper, where, and how hard".
//!
//! * **Re-zeroing.** During free motion a slow low-pass tracks the torque offsets that the
//!   friction model leaves (the RTOB residual); they are subtracted before anything else and
//!   frozen while a contact is pending or closed.
//! * **Gate** on F̂ = (τ̂_L + τ̂_R)/r with hysteresis: enter above a threshold that scales with the
//!   free-motion noise of F̂ (never below `min_contact_force_n`) for ≥ 10 ms, or, for the Kalman
//!   pipeline, when a one-sided CUSUM jump test on F̂ alarms while F̂ is above the threshold;
//!   leave below half the threshold for ≥ 20 ms.
//! * **Position** by weighted least squares with forgetting on y = W·τ_R = x_c·S (S = τ_L + τ_R),
//!   restarted at each contact, with a standard error. Samples in the first `onset_holdoff_s`
//!   after the gate closes weigh 1/50: the onset transient (the object being accelerated from
//!   rest) cannot dominate, yet a position exists from the first sample in contact.
//! * **Curve correction.** The object's floor friction opposes the velocity of its own centre,
//!   whose lateral component at the bumper point (d, y_c) is ω·d; so f_y/F ≈ −ω·d/(v − ω·y_c) and
//!   x_c = x̂ + d·f_y/F.
//! * The paper's method ([`PositionMethod::Instant`]) instead applies eq. (7) to each sample, with
//!   a fixed threshold and no re-zeroing or curve correction.

use nalgebra::Vector2;

use super::dynamics::{L, R};
use super::observer::DecayCache;

/// How the position is computed in contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionMethod {
    /// Eq. (7) on each sample (the paper).
    Instant,
    /// Weighted least squares with forgetting, onset hold-off and curve correction.
    Wls,
}

/// How the gate enters contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryTest {
    /// F̂ above the threshold for ≥ the enter dwell.
    Dwell,
    /// One-sided CUSUM on F̂ normalised by its noise, with F̂ above the threshold.
    Cusum,
}

/// Tuning of the contact estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// Track width W, m.
    pub track_width_m: f64,
    /// Wheel radius r, m.
    pub wheel_radius_m: f64,
    /// Bumper offset d, m.
    pub bumper_offset_m: f64,
    /// Force below which contact is never declared, N.
    pub min_force_n: f64,
    /// Enter threshold in units of the free-motion noise σ_F (0: fixed threshold).
    pub enter_sigmas: f64,
    /// Floor of σ_F, N.
    pub noise_floor_n: f64,
    /// Exit threshold as a fraction of the enter threshold.
    pub exit_ratio: f64,
    /// Time F̂ must stay above the enter threshold, s.
    pub enter_dwell_s: f64,
    /// Time F̂ must stay below the exit threshold, s.
    pub exit_dwell_s: f64,
    /// Entry test.
    pub entry: EntryTest,
    /// Position method.
    pub method: PositionMethod,
    /// Forgetting time constant of the least squares, s.
    pub wls_memory_s: f64,
    /// Onset hold-off, s.
    pub onset_holdoff_s: f64,
    /// Correlation time of the torque noise, s (for the standard error).
    pub noise_corr_s: f64,
    /// Time constant of the free-motion noise estimate, s.
    pub noise_tc_s: f64,
    /// Re-zero torque offsets during free motion.
    pub rezero: bool,
    /// Time constant of the re-zeroing, s.
    pub rezero_tc_s: f64,
    /// Correct the lateral-friction bias on curves.
    pub curve_correction: bool,
}

/// What the contact estimator says about one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Gate closed.
    pub in_contact: bool,
    /// This sample closed the gate.
    pub entered: bool,
    /// Force estimate F̂, N (after re-zeroing).
    pub force_n: f64,
    /// Position from the left wheel, m (in contact only).
    pub from_left_m: Option<f64>,
    /// Standard error, m (in contact only).
    pub std_m: Option<f64>,
    /// Reaction torques after re-zeroing, [R, L], N·m.
    pub reaction_nm: Vector2<f64>,
}

/// The contact estimator's state.
#[derive(Debug, Clone)]
pub struct ContactEstimator {
    p: ContactParams,
    offset_nm: Vector2<f64>,
    /// Running mean square of F̂ in free motion, N².
    noise_var_n2: f64,
    in_contact: bool,
    above_s: f64,
    below_s: f64,
    cusum: f64,
    since_entry_s: f64,
    // Least-squares sums (with forgetting).
    sum_ss: f64,
    sum_ys: f64,
    sum_yy: f64,
    sum_w: f64,
    estimate_m: Option<f64>,
    /// Forgetting factor λ = exp(−Δt / memory).
    forget: DecayCache,
    /// 1 / wheel radius, 1 / re-zero time constant, 1 / noise time constant (no division per
    /// sample).
    inv_radius_m: f64,
    inv_rezero_tc_s: f64,
    inv_noise_tc_s: f64,
}

impl ContactEstimator {
    /// A fresh estimator.
    pub fn new(p: ContactParams) -> Self {
        Self {
            p,
            offset_nm: Vector2::zeros(),
            noise_var_n2: (0.5 * p.min_force_n).max(p.noise_floor_n).powi(2),
            in_contact: false,
            above_s: 0.0,
            below_s: 0.0,
            cusum: 0.0,
            since_entry_s: 0.0,
            sum_ss: 0.0,
            sum_ys: 0.0,
            sum_yy: 0.0,
            sum_w: 0.0,
            estimate_m: None,
            forget: DecayCache::new(1.0 / p.wls_memory_s),
            inv_radius_m: 1.0 / p.wheel_radius_m,
            inv_rezero_tc_s: 1.0 / p.rezero_tc_s,
            inv_noise_tc_s: 1.0 / p.noise_tc_s,
        }
    }

    /// Forget everything (after an estimator restart).
    pub fn reset(&mut self) {
        *self = Self::new(self.p);
    }

    /// The current enter threshold, N.
    pub fn enter_threshold_n(&self) -> f64 {
        self.p
            .min_force_n
            .max(self.p.enter_sigmas * self.noise_var_n2.sqrt())
    }

    /// The torque offsets being removed, [R, L], N·m.
    pub fn offset_nm(&self) -> Vector2<f64> {
        self.offset_nm
    }

    /// One step: raw reaction torques [R, L], Δt, forward speed and yaw rate.
    #[inline]
    pub fn update(
        &mut self,
        raw_nm: &Vector2<f64>,
        dt_s: f64,
        v_m_s: f64,
        yaw_rate_rad_s: f64,
    ) -> ContactState {
        let p = self.p;
        let tau = raw_nm - self.offset_nm;
        let sum_nm = tau[R] + tau[L];
        let force_n = sum_nm * self.inv_radius_m;
        let sigma_n = self.noise_var_n2.sqrt().max(p.noise_floor_n);
        let enter_n = p.min_force_n.max(p.enter_sigmas * sigma_n);
        let exit_n = enter_n * p.exit_ratio;
        let mut entered = false;

        if self.in_contact {
            if force_n < exit_n {
                self.below_s += dt_s;
                if self.below_s >= p.exit_dwell_s - 1e-9 {
                    self.in_contact = false;
                    self.below_s = 0.0;
                    self.above_s = 0.0;
                    self.cusum = 0.0;
                    self.estimate_m = None;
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
                entered = true;
                self.since_entry_s = 0.0;
                self.below_s = 0.0;
                self.sum_ss = 0.0;
                self.sum_ys = 0.0;
                self.sum_yy = 0.0;
                self.sum_w = 0.0;
                self.estimate_m = None;
            } else if force_n.abs() < 0.5 * enter_n && self.above_s == 0.0 {
                // Clearly free motion: learn the offsets and the noise level.
                let beta = (dt_s * self.inv_rezero_tc_s).min(1.0);
                if p.rezero {
                    self.offset_nm += (raw_nm - self.offset_nm) * beta;
                }
                let beta_noise = (dt_s * self.inv_noise_tc_s).min(1.0);
                self.noise_var_n2 += (force_n * force_n - self.noise_var_n2) * beta_noise;
            }
        }

        let mut out = ContactState {
            in_contact: self.in_contact,
            entered,
            force_n,
            from_left_m: None,
            std_m: None,
            reaction_nm: tau,
        };
        if !self.in_contact {
            return out;
        }
        let w_m = p.track_width_m;
        match p.method {
            PositionMethod::Instant => {
                if sum_nm.abs() > 1e-9 {
                    let x = w_m * tau[R] / sum_nm;
                    out.from_left_m = Some(x);
                    // Spread of the per-sample eq. (7) values over the last ~0.2 s.
                    let beta = (dt_s / 0.2).min(1.0);
                    if self.sum_w == 0.0 {
                        self.sum_ys = x;
                        self.sum_yy = 0.0;
                        self.sum_w = 1.0;
                    }
                    let d = x - self.sum_ys;
                    self.sum_ys += beta * d;
                    self.sum_yy = (1.0 - beta) * (self.sum_yy + beta * d * d);
                    out.std_m = Some(self.sum_yy.sqrt());
                }
            }
            PositionMethod::Wls => {
                let mut y = w_m * tau[R];
                if p.curve_correction {
                    let x_prev = self.estimate_m.unwrap_or(w_m / 2.0);
                    let y_c = w_m / 2.0 - x_prev;
                    let denom = v_m_s - yaw_rate_rad_s * y_c;
                    if denom.abs() > 0.02 {
                        let d = p.bumper_offset_m;
                        y -= sum_nm * yaw_rate_rad_s * d * d / denom;
                    }
                }
                let weight = if self.since_entry_s < p.onset_holdoff_s {
                    0.02
                } else {
                    1.0
                };
                let lambda = self.forget.decay(dt_s);
                self.sum_ss = lambda * self.sum_ss + weight * sum_nm * sum_nm;
                self.sum_ys = lambda * self.sum_ys + weight * y * sum_nm;
                self.sum_yy = lambda * self.sum_yy + weight * y * y;
                self.sum_w = lambda * self.sum_w + weight;
                if self.sum_ss > 1e-12 {
                    let x = self.sum_ys / self.sum_ss;
                    let resid =
                        (self.sum_yy - 2.0 * x * self.sum_ys + x * x * self.sum_ss).max(0.0);
                    let var_e = resid / self.sum_w.max(1e-12);
                    let n_corr = (2.0 * p.noise_corr_s / dt_s.max(1e-6)).max(1.0);
                    out.from_left_m = Some(x);
                    out.std_m = Some((var_e * n_corr / self.sum_ss).sqrt());
                    self.estimate_m = Some(x);
                }
            }
        }
        self.since_entry_s += dt_s;
        out
    }
}
