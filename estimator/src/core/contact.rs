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
//! * **Position** by a small Kalman filter that tracks the contact (see [`Tracker`]), restarted
//!   at each contact. Its state is the position x_c (a random walk: a contact may slide, and
//!   more so while the curvature changes, when a box re-seats on the bumper) and the object's
//!   depth a; its standard error is `std_m`. Samples in the first `onset_holdoff_s`
//!   after the gate closes weigh 1/50: the onset transient (the object being accelerated from
//!   rest) cannot dominate, yet a position exists from the first sample in contact.
//! * **Curve correction.** The object's floor friction acts at its centre, a depth a ahead of the
//!   bumper point (d, y_c), and opposes that centre's velocity, whose lateral component is
//!   ω·(d + a); so f_y/F ≈ −ω·(d + a)/(v − ω·y_c) and the torques' moment reads the position
//!   x_c − d·f_y/F. On a constant arc only x_c + k·a is measured (k = ω·d/(v − ω·y_c)): the depth
//!   comes from its prior (`object_depth_m` ± `object_depth_std_m`) and is learnt where the
//!   curvature changes (at half weight in the impact's first half second, `COP_SETTLE_S`),
//!   and its spread is carried into `std_m`, with the box's centripetal force where that is not
//!   modelled (`UNMODELLED_INERTIA_PER_V2`).
//! * **The box on a curve.** The bumper turns the box by that lateral force, a lever a behind its
//!   centre, and holds its floor friction torque F̂·ρ²·λ (λ = ω/(v − ω·y_c)): so the contact
//!   itself sits λ·T(a) = λ·(a·(d + a) + ρ²) from the box's centre line and moves when λ changes.
//!   The filter predicts that move (see [`cop_shift`]); while the curvature changes fast it is
//!   what teaches the depth.
//! * **The box's inertia.** Its centre accelerates sideways by (d + a)·ω̇ as well as by v·ω, and
//!   the push that it takes is m·(μ·g + v̇), not μ·m·g: per unit push the lateral force and the
//!   centre of pressure's offset go with λ' = (λ + ω̇/(μ·g))/(1 + v̇/(μ·g)) in place of λ (where
//!   the box has settled on the bumper). On a constant radius λ' = λ while braking; through an
//!   S-curve's change of direction λ' leads λ. The depth is learnt from λ alone (see
//!   `box_lambda`).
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
    /// The tracking filter over (position, sliding speed, depth), with onset hold-off and curve
    /// correction.
    Tracking,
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
    /// Prior mean of the object's depth a, m.
    pub object_depth_m: f64,
    /// Prior standard deviation of the depth, m.
    pub object_depth_std_m: f64,
    /// The objects' centripetal force as a lever per unit v·(v − ω·y_c), 1/(μ·g) in s²/m; 0 where
    /// it is not modelled (`[estimator] object_floor_mu` unset).
    pub inertia_lever_per_v2: f64,
    /// Friction coefficient between the objects and the bumper, where a slide saturates the
    /// lateral force; 0 where it is not modelled (`[estimator] bumper_friction` unset: then the
    /// contact has no velocity state either).
    pub bumper_mu: f64,
    /// Its standard deviation (`[estimator] bumper_friction_std`).
    pub bumper_mu_std: f64,
    /// Random-walk intensity of the contact position (how fast it may slide), m²/s.
    pub slide_rw_m2_s: f64,
    /// Uncertainty of the yaw inertia the torques carry while turning, kg·m² (see
    /// `[estimator] yaw_inertia_std_kg_m2`).
    pub yaw_inertia_std_kg_m2: f64,
    /// Standard error of the wheels' torque ratio under load, a fraction (see
    /// `[estimator] torque_ratio_std`).
    pub torque_ratio_std: f64,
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
    /// Magnitude of the contact force, N (in contact only): F̂·√(1 + (f_y/F̂)²), with the lateral
    /// part f_y/F̂ from the curve model (the object's floor friction at its depth; 0 where the
    /// path is straight or the pipeline does not model it).
    pub force_magnitude_n: Option<f64>,
    /// Position from the left wheel, m (in contact only).
    pub from_left_m: Option<f64>,
    /// Standard error, m (in contact only).
    pub std_m: Option<f64>,
    /// Object depth, m (in contact, once a curve made it matter).
    pub object_depth_m: Option<f64>,
    /// Its standard error, m.
    pub object_depth_std_m: Option<f64>,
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
    /// σ_F = max(√`noise_var_n2`, `noise_floor_n`), N (kept: it changes in free motion only).
    sigma_n: f64,
    in_contact: bool,
    above_s: f64,
    below_s: f64,
    cusum: f64,
    since_entry_s: f64,
    /// The position filter (tracking method).
    track: Tracker,
    /// Running mean and mean square of eq. (7) (instant method's spread).
    inst_mean_m: f64,
    inst_var_m2: f64,
    inst_started: bool,
    estimate_m: Option<f64>,
    /// Smoothed forward speed and yaw rate for the curve factor.
    v_smooth: f64,
    w_smooth: f64,
    /// ω̇ from the smoothed ω, smoothed again (`YAW_ACC_TC_S`), rad/s².
    w_dot: f64,
    /// |ω̇| with a decaying hold (`YAW_ACC_HOLD_S`), rad/s².
    w_dot_env: f64,
    /// exp(−Δt/`YAW_ACC_HOLD_S`), cached per Δt (this runs every sample).
    w_dot_hold: DecayCache,
    /// v̇ from the smoothed v, smoothed again (`YAW_ACC_TC_S`), m/s².
    v_dot: f64,
    /// 1 / wheel radius, 1 / re-zero time constant, 1 / noise time constant (no division per
    /// sample).
    inv_radius_m: f64,
    inv_rezero_tc_s: f64,
    inv_noise_tc_s: f64,
}

impl ContactEstimator {
    /// A fresh estimator.
    pub fn new(p: ContactParams) -> Self {
        let noise_var_n2 = (0.5 * p.min_force_n).max(p.noise_floor_n).powi(2);
        Self {
            p,
            offset_nm: Vector2::zeros(),
            noise_var_n2,
            sigma_n: noise_var_n2.sqrt().max(p.noise_floor_n),
            in_contact: false,
            above_s: 0.0,
            below_s: 0.0,
            cusum: 0.0,
            since_entry_s: 0.0,
            track: Tracker::new(&p),
            inst_mean_m: 0.0,
            inst_var_m2: 0.0,
            inst_started: false,
            estimate_m: None,
            v_smooth: 0.0,
            w_smooth: 0.0,
            w_dot: 0.0,
            w_dot_env: 0.0,
            w_dot_hold: DecayCache::new(1.0 / YAW_ACC_HOLD_S),
            v_dot: 0.0,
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

    /// One step: raw reaction torques [R, L], Δt and 1/max(Δt, 1 µs) (the caller has it
    /// already), forward speed and yaw rate.
    #[inline]
    pub fn update(
        &mut self,
        raw_nm: &Vector2<f64>,
        dt_s: f64,
        inv_dt: f64,
        v_m_s: f64,
        yaw_rate_rad_s: f64,
    ) -> ContactState {
        // Borrowed, not copied: a copy of the parameters was 3 % of the step.
        let p = &self.p;
        let tau = raw_nm - self.offset_nm;
        let sum_nm = tau[R] + tau[L];
        let force_n = sum_nm * self.inv_radius_m;
        let sigma_n = self.sigma_n;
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
                self.inst_started = false;
                self.track.start(p, sigma_n * p.wheel_radius_m);
                self.estimate_m = None;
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

        // v and ω for the curve factor are smoothed (`CURVE_TC_S`): their sample noise comes
        // from the same encoders as the torques', and a noisy regressor would teach the filter
        // a depth from noise.
        let beta_k = (dt_s * (1.0 / CURVE_TC_S)).min(1.0);
        let v_prev = self.v_smooth;
        self.v_smooth += (v_m_s - self.v_smooth) * beta_k;
        let w_prev = self.w_smooth;
        self.w_smooth += (yaw_rate_rad_s - self.w_smooth) * beta_k;
        // The yaw acceleration, for the unmodelled moment σ_J·ω̇ (see `yaw_moment_var`).
        let beta_a = (dt_s * (1.0 / YAW_ACC_TC_S)).min(1.0);
        let w_dot_now = (self.w_smooth - w_prev) * inv_dt;
        self.w_dot += (w_dot_now - self.w_dot) * beta_a;
        let v_dot_now = (self.v_smooth - v_prev) * inv_dt;
        self.v_dot += (v_dot_now - self.v_dot) * beta_a;
        let hold = self.w_dot_hold.decay(dt_s);
        self.w_dot_env = self.w_dot.abs().max(self.w_dot_env * hold);

        let mut out = ContactState {
            in_contact: self.in_contact,
            entered,
            force_n,
            force_magnitude_n: None,
            from_left_m: None,
            std_m: None,
            object_depth_m: None,
            object_depth_std_m: None,
            reaction_nm: tau,
        };
        if !self.in_contact {
            return out;
        }
        out.force_magnitude_n = Some(force_n);
        let w_m = p.track_width_m;
        match p.method {
            PositionMethod::Instant => {
                if sum_nm.abs() > 1e-9 {
                    let x = w_m * tau[R] / sum_nm;
                    out.from_left_m = Some(x);
                    // Spread of the per-sample eq. (7) values over the last ~0.2 s.
                    let beta = (dt_s / 0.2).min(1.0);
                    if !self.inst_started {
                        self.inst_mean_m = x;
                        self.inst_var_m2 = 0.0;
                        self.inst_started = true;
                    }
                    let d = x - self.inst_mean_m;
                    self.inst_mean_m += beta * d;
                    self.inst_var_m2 = (1.0 - beta) * (self.inst_var_m2 + beta * d * d);
                    out.std_m = Some(with_ratio_error(p, x, self.inst_var_m2));
                }
            }
            PositionMethod::Tracking => {
                // Moment arm per unit depth: k = ω·d/(v − ω·y_c), with y_c = W/2 − x_c at the
                // last estimate, and its slope dk/dx_c = −k·ω/(v − ω·y_c) (the filter is an EKF:
                // without the slope, moving along the unobservable direction x_c + k·a would
                // feed itself). Without curve correction, or at a standstill, k = 0 and the
                // depth neither matters nor is learnt. The tracker forms k = λ·d and its slope
                // from λ.
                // The lateral force per unit push and unit lever: f_y/F̂ = −ω·(d + a)/(v − ω·y_c).
                // The box's centripetal force m·v·ω adds v·ω/(μ·g) of the push μ·m·g (the mass
                // cancels): a lever of v·(v − ω·y_c)/(μ·g) more, about 16 mm at 0.25 m/s
                // (`inertia_lever_m`), where `object_floor_mu` is set. Unmodelled, it biases an
                // arc of known depth by 1–2 mm.
                let mut lateral_per_m = 0.0;
                let mut inertia_lever_m = 0.0;
                // The same lever where it is not modelled, for `std_m` only.
                let mut unmodelled_lever_m = 0.0;
                // The curve factor as the tracker sees it: NaN while this contact has not
                // measured one yet (then the first one measured is its baseline, not a change).
                let mut track_lambda = 0.0;
                // The path's own λ where the box's inertia is added to it (for the Jacobian).
                let mut path_lambda = None;
                let settling = self.since_entry_s < p.onset_holdoff_s + COP_SETTLE_S;
                if p.curve_correction {
                    let y_c = w_m / 2.0 - self.estimate_m.unwrap_or(w_m / 2.0);
                    let denom = self.v_smooth - self.w_smooth * y_c;
                    if self.v_smooth.abs() < CURVE_MIN_SPEED_M_S || denom.abs() <= 0.02 {
                        // Too slow for the speeds' noise to leave a curvature: the path keeps
                        // this contact's last one (a robot brakes along its arc); before the
                        // first, none is assumed.
                        track_lambda = self.track.lambda_prev;
                        if !track_lambda.is_nan() {
                            lateral_per_m = track_lambda;
                        }
                    } else {
                        if self.w_smooth.abs() > CURVE_DEADBAND_PER_M * self.v_smooth.abs() {
                            // A dead band on the curvature |ω/v| (radius > 1/CURVE_DEADBAND): on
                            // a straight push the yaw-rate noise must not let the depth in.
                            lateral_per_m = self.w_smooth / denom;
                            // v·(v − ω·y_c): the lever per 1/(μ·g), modelled or not.
                            let v_denom = self.v_smooth * denom;
                            let per_mu_g = if p.inertia_lever_per_v2 == 0.0 {
                                unmodelled_lever_m = v_denom.abs() * UNMODELLED_INERTIA_PER_V2;
                                UNMODELLED_INERTIA_PER_V2
                            } else {
                                inertia_lever_m = v_denom * p.inertia_lever_per_v2;
                                p.inertia_lever_per_v2
                            };
                            if !settling {
                                path_lambda = Some(lateral_per_m);
                                lateral_per_m =
                                    box_lambda(lateral_per_m, self.w_dot, self.v_dot, per_mu_g);
                            }
                        }
                        track_lambda = lateral_per_m;
                    }
                }
                let onset = self.since_entry_s < p.onset_holdoff_s;
                // The unmodelled moment σ_J·|ω̇| moves W·τ_R by r·σ_J·|ω̇| (the sum is unchanged).
                // It is one error over a whole change of the yaw rate, not white noise: each
                // sample counts as Δt/`YAW_MODEL_CORR_S` of an independent one.
                let sigma_y = p.wheel_radius_m * p.yaw_inertia_std_kg_m2 * self.w_dot_env;
                let model_var = sigma_y * sigma_y * (YAW_MODEL_CORR_S * inv_dt);
                // Slides are looked for at a steady speed only: speeding up and braking move the
                // torques' split for a while (the object's inertia), and so does the object
                // settling at a standstill; neither is a slide.
                let moving = self.v_smooth.abs() > SLIDE_MIN_SPEED_M_S;
                let steady = moving && self.v_dot.abs() < SLIDE_MAX_ACCEL_M_S2;
                // A box re-seats on the bumper when the path's curvature κ = ω/v changes (the
                // robot turns under it before its floor friction lets it follow), so the contact
                // may move then: the position gets process noise (λ·κ̇)²·τ per second. Without
                // it a move at a curvature change reads as depth, the one place the depth is
                // learnt (s_curve: the depth went to 0.33 m for a true 0.1 m, and the position
                // stayed 15 mm off for the rest of the push, 3σ out).
                let kappa_rate = if moving {
                    (self.w_dot * self.v_smooth - self.w_smooth * self.v_dot)
                        / (self.v_smooth * self.v_smooth)
                } else {
                    0.0
                };
                let reseat = CURVE_RESEAT_M * kappa_rate;
                let learn_depth = kappa_rate.abs() > CURVE_LEARN_RATE_PER_M_S;
                // While the box settles after the impact, its centre of pressure follows a
                // change of the curve factor only partly (`COP_SETTLE_S`).
                let cop_fraction = if settling { COP_SETTLE_FRACTION } else { 1.0 };
                let reseat_q_m2 = reseat * reseat * CURVE_RESEAT_CORR_S * dt_s;
                if let Some(f) = self.track.update(
                    p,
                    dt_s,
                    inv_dt,
                    w_m * tau[R],
                    sum_nm,
                    track_lambda,
                    path_lambda.unwrap_or(track_lambda),
                    cop_fraction,
                    learn_depth,
                    onset,
                    model_var,
                    steady,
                    reseat_q_m2,
                    inertia_lever_m,
                ) {
                    out.from_left_m = Some(f.x_m);
                    let depth_std_m = f.depth_var_m2.sqrt();
                    // A sliding box: the bumper's friction is one unknown for the whole slide,
                    // and moves the estimate by d·Δμ_b (like the torque ratio: added, not fed).
                    let var_m2 = if f.saturated {
                        let e = p.bumper_offset_m * p.bumper_mu_std;
                        f.var_m2 + e * e
                    } else if unmodelled_lever_m > 0.0 {
                        // The box's centripetal force, where it is not modelled, lengthens the
                        // lever by a one-signed a_i: the lever's σ is taken as σ_a + a_i, and
                        // the position moves by k = λ·d per metre of lever
                        // (`UNMODELLED_INERTIA_PER_V2`).
                        let k = lateral_per_m * p.bumper_offset_m;
                        f.var_m2
                            + k * k * unmodelled_lever_m * (2.0 * depth_std_m + unmodelled_lever_m)
                    } else {
                        f.var_m2
                    };
                    out.std_m = Some(with_ratio_error(p, f.x_m, var_m2));
                    // The push F̂ is the force along the heading; on a curve the contact force
                    // also has the lateral part that the moment model carries (the bumper's
                    // friction, where the box slides).
                    // (Off the curves the magnitude is F̂ itself, already set: no square root.)
                    if lateral_per_m != 0.0 {
                        let lateral =
                            lateral_per_m * (p.bumper_offset_m + f.depth_m + inertia_lever_m);
                        let lateral = if f.saturated {
                            p.bumper_mu.copysign(lateral)
                        } else {
                            lateral
                        };
                        out.force_magnitude_n = Some(force_n * (1.0 + lateral * lateral).sqrt());
                    }
                    if lateral_per_m * p.bumper_offset_m != 0.0 || self.track.depth_learnt() {
                        out.object_depth_m = Some(f.depth_m);
                        out.object_depth_std_m = Some(depth_std_m);
                    }
                    self.estimate_m = Some(f.x_m);
                }
            }
        }
        self.since_entry_s += dt_s;
        out
    }
}

/// `std_m` of an estimate at `x_m` of variance `var_m2`, with the torque-ratio error added: a
/// mismatch Δε of the wheels' torque ratio moves x = W·τ_R/(τ_L + τ_R) by x(W − x)/W·Δε. It is
/// one error for the whole contact (no averaging removes it), so it is added to the filter's
/// variance, not fed to it.
#[inline]
fn with_ratio_error(p: &ContactParams, x_m: f64, var_m2: f64) -> f64 {
    let w = p.track_width_m;
    let x = x_m.clamp(0.0, w);
    let ratio_m = x * (w - x) / w * p.torque_ratio_std;
    (var_m2 + ratio_m * ratio_m).sqrt()
}

/// What the [`Tracker`] says after one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackOutput {
    /// Contact position from the left wheel, m.
    pub x_m: f64,
    /// Its variance, m² (the square roots are taken where they are published).
    pub var_m2: f64,
    /// Object depth, m.
    pub depth_m: f64,
    /// Its variance, m².
    pub depth_var_m2: f64,
    /// Whether the lateral force is saturated at the bumper's friction (a sliding box).
    pub saturated: bool,
}

/// The contact-position filter: a Kalman filter over θ = (x_c, a).
///
/// * **Process.** The contact moves by Δλ·T(a) when the curve factor changes (the box's centre
///   of pressure, [`cop_shift`]), and may slide along the bumper: x_c is a random walk of
///   intensity `slide_rw_m2_s`; the depth a drifts very slowly (the box turning on the bumper
///   changes the lever arm).
/// * **Measurement.** W·τ_R/S = x_c + k·(d + a) + e, with S = τ_L + τ_R and the curve
///   factor k(x_c) (see the module docs), linearised at the estimate (an extended filter). The noise e of one sample is correlated over the torque
///   estimate's own bandwidth, so each sample counts as Δt/(2·τ_corr) of an independent one,
///   and its variance is learnt from the residuals while in contact (model error — a box
///   rocking, a caster — is thereby carried into `std_m`).
/// * **Prior** at each contact: x_c anywhere on the bumper, a ~ N(`object_depth_m`,
///   `object_depth_std_m`²).
///
/// P is kept as its three upper-triangle terms; a sample costs about 40 flops and no
/// allocation.
#[derive(Debug, Clone, Copy)]
struct Tracker {
    x: f64,
    a: f64,
    pxx: f64,
    pxa: f64,
    paa: f64,
    /// Running variance of the unnormalised residual W·τ_R − S·(x + k·(d + a)), (N·m·m)².
    var_z: f64,
    /// Depth information gathered (Σ k²·weight): the depth is published once a curve made it
    /// matter.
    depth_info: f64,
    /// Running mean of the innovation, m (`SLIDE_TC_S`): a contact that slides shows as a
    /// persistent one.
    innov_mean_m: f64,
    /// Running mean of the innovation variance the filter expects, m².
    innov_var_m2: f64,
    /// Upper bound of the depth, m.
    depth_max_m: f64,
    /// The curve factor λ = ω/(v − ω·y_c) of the last sample, 1/m (NaN until this contact has
    /// measured one): the centre of pressure moves by Δλ·T(a) when it changes (see
    /// [`cop_shift`]); below walking speed the caller holds it.
    lambda_prev: f64,
    /// λ smoothed again (`JACOBIAN_LAMBDA_TC_S`) for the measurement's Jacobian, 1/m (NaN before
    /// the first).
    lambda_h: f64,
    /// The estimate at which the last sample's λ was formed, m.
    x_lambda_m: f64,
    /// Where `bumper_mu` is set: the contact's speed along the bumper, m/s, and its covariances
    /// with x_c and a and its variance (all 0 otherwise).
    u: f64,
    pxu: f64,
    pau: f64,
    puu: f64,
    /// Whether the last update had the lateral force saturated at the bumper's friction (the
    /// box sliding).
    saturated: bool,
    started: bool,
}

/// Under the ellipsoidal limit surface a box's floor friction torque is about μ·m·g·ρ²·λ (ρ the
/// footprint's mean distance from its centre), and ρ² ≈ this × a² (a square footprint:
/// ρ = (√2 + asinh 1)/3 · a). The box's width is not known; what it gets wrong goes mostly into
/// the depth, which moves the position only through d·Δa (ESTIMATOR.md).
const RHO2_PER_DEPTH2: f64 = 0.5855;

/// How far the centre of pressure sits from the box's centre line per unit curve factor λ, and
/// its slope in the depth: T(a) = a·(d + a) + ρ²(a), m² (ESTIMATOR.md, "The box on a curve").
/// The bumper turns the box by a lateral force λ·(d + a)·F̂ at a lever a behind its centre, and
/// holds its floor friction torque F̂·ρ²·λ: both move the resultant along the bumper.
#[inline]
fn cop_shift(d_m: f64, a_m: f64) -> (f64, f64) {
    let t = a_m * (d_m + a_m) + RHO2_PER_DEPTH2 * a_m * a_m;
    let dt_da = d_m + 2.0 * a_m * (1.0 + RHO2_PER_DEPTH2);
    (t, dt_da)
}

/// The curve factor with the box's inertia, λ' = (λ + ω̇/(μ·g))/(1 + v̇/(μ·g)), from the path's
/// λ, the yaw and forward accelerations ω̇ (rad/s²) and v̇ (m/s²) and 1/(μ·g) (s²/m; `μ` the
/// box's floor friction, `object_floor_mu` or 0.4). A box that follows the robot round a curve
/// has its centre accelerated sideways by (d + a)·ω̇ besides v·ω, and takes a push of
/// m·(μ·g + v̇): per unit push the lateral force is λ'·(d + a) (+ the centripetal lever), and its
/// centre of pressure sits λ'·T(a) off its centre line (its yaw inertia m·ρ²·ω̇ beside the floor
/// friction torque μ·m·g·ρ²·λ; [`cop_shift`]). On a constant radius ω̇ = λ·v̇ and λ' = λ: braking
/// along an arc changes nothing, and ω̇ without v̇ made the arcs' braking worse (arc_1m5_box15
/// p95 6.6 → 8.8 mm). The measurement's Jacobian keeps the path's λ: a depth learnt from ω̇, a
/// derivative of the encoders, walked on the field robot's constant arc (field_left_arc_tuning
/// p95 23.6 → 26.5 mm, its depth 151 → 70 mm for a true 150). Used once the box has settled
/// (`COP_SETTLE_S`), where the quasi-static model holds. Tuning set, seeds 1–4, kalman, median /
/// p95 mm: s_curve 2.2 / 13.4 → 1.4 / 9.0, s_curve_2m_box20 3.7 / 12.0 → 3.8 / 7.6, demo
/// 0.9 / 10.2 → 0.7 / 6.7, realistic 3.5 / 9.9 → 3.2 / 9.2, no scenario worse by more than
/// 0.1 mm; pooled 2.03 / 19.36 → 1.90 / 19.31 (ESTIMATOR.md, "The box's inertia").
#[inline]
fn box_lambda(lambda: f64, w_dot: f64, v_dot: f64, per_mu_g: f64) -> f64 {
    let swing = (w_dot * per_mu_g).clamp(-BOX_SWING_MAX_PER_M, BOX_SWING_MAX_PER_M);
    (lambda + swing) / (1.0 + v_dot * per_mu_g).max(BOX_PUSH_MIN_FRACTION)
}

/// The most that [`box_lambda`] adds for the yaw acceleration, ω̇/(μ·g) in 1/m: a box swung
/// harder (3.9 rad/s² at μ 0.4) needs a lateral force of more than (d + a) times this of the
/// push, beyond what a bumper's friction holds, so it slides instead of following (an S-curve's
/// reversal is 0.03–0.06 1/m). It also bounds what a garbled encoder stream can feed in: without
/// it, the estimator fuzz target drove `std_m` to infinity with yaw accelerations of 10⁶ rad/s².
const BOX_SWING_MAX_PER_M: f64 = 1.0;

/// Where the robot brakes harder than half what the box's floor friction can stop
/// (v̇ < −μ·g/2), the box is leaving the bumper: [`box_lambda`] holds the push's share at this.
const BOX_PUSH_MIN_FRACTION: f64 = 0.5;

/// Random walk of a contact's speed along the bumper, m²/s³, while the lateral force is
/// saturated at `bumper_mu` (only where that is set; see [`Tracker::update`]; tuned on
/// the tuning set's slide_1m with its depth and bumper friction told, seeds 1, 2: 0 → 16.5 mm,
/// 1e-6 → 12.6, 1e-5 → 1.3, 1e-4 → 0.5 mm; ESTIMATOR.md, "A box sliding along the bumper").
const SLIDE_SPEED_RW_M2_S3: f64 = 1e-4;
/// Where `object_floor_mu` is unset, the box's centripetal force m·v·ω is not modelled: it
/// lengthens the lever by a_i = v·(v − ω·y_c)/(μ·g) for the box's own μ (16 mm at 0.25 m/s and
/// μ 0.4), always the same way and one value for a whole push. `std_m` carries it with the
/// depth's σ, linearly, σ_a + a_i, at μ = 0.4 (the middle of the 0.3–0.5 a lab's boxes have):
/// this, 1/(0.4·g) in s²/m. Chosen on the tuning set (seeds 1, 2): arc_2m5_box30 (0.3 m/s, a
/// 0.3 m box) with its calibrated config had 64 % of its errors within ±2σ, and 95 % with the
/// term (seeds 3, 4: 64 → 95 %); μ 0.3 / 0.5 / 0.6 gave 95 / 94 / 93 %, pooled ±1σ 81 → 83 / 82
/// / 82 %. (Modelling a_i instead, as `object_floor_mu` does, hurts where the box is shallower
/// than the prior: ESTIMATOR.md, "The box's centripetal force".)
const UNMODELLED_INERTIA_PER_V2: f64 = 1.0 / (0.4 * super::GRAVITY_M_S2);
/// The weight of a sample in the onset hold-off (see [`ContactEstimator`]).
const ONSET_WEIGHT: f64 = 0.02;
/// Depth random walk, m²/s: a box turning on the bumper changes its lever arm slowly.
const DEPTH_RW_M2_S: f64 = 1e-6;
/// Time constant of the smoothing of v and ω in the curve factor, s.
const CURVE_TC_S: f64 = 0.1;
/// Time constant of the second smoothing of the curve factor for the measurement's Jacobian, s
/// (tuned on the tuning set, kalman, pooled median / p95 mm; seeds 1, 2: none 1.8 / 17.4,
/// 0.1 → 1.7 / 17.2, 0.15 → 1.7 / 17.0, 0.2 → 1.8 / 17.0, 0.3 → 1.8 / 16.9, 1 → 1.8 / 17.3;
/// seeds 3, 4: none 1.8 / 17.2, 0.1 → 1.7 / 17.1, 0.15 → 1.7 / 17.0. Above 0.1 s the slide
/// suffers: slide_1m 2.0 / 29.2 → 2.4 / 28.6 (0.1), 2.5 / 32.1 (0.15), 7.3 / 41.5 (0.3),
/// because a sliding contact changes k through y_c and the filter follows it by the depth).
const JACOBIAN_LAMBDA_TC_S: f64 = 0.1;
/// The shift of the centre of pressure teaches the depth only while the path's curvature changes
/// faster than this, 1/m per s (a deliberate turn-in; not the speed's jitter).
const CURVE_LEARN_RATE_PER_M_S: f64 = 0.2;
/// How long after the onset hold-off a box is still settling on the bumper, s. An off-centre
/// impact yaws the robot and its controller turns it back over about half a second: the curve
/// factor changes then, but the box is being struck and turned onto the bumper, not carried
/// round a curve, and its centre of pressure follows the change only partly
/// (`COP_SETTLE_FRACTION`; the box's yaw inertia, which the quasi-static model leaves out).
/// With the full shift, a deep box's estimate was pushed the wrong way and its depth learnt
/// from it, σ 0.10 → 0.08 m on a constant arc, where nothing can teach it (arc_1m8_box28: ±2σ
/// 31 %); with none (no shift and no learning in the window), a shallow box lost the depth it
/// had learnt there (arc_1m4_box10 0.8 → 3.2 mm). Tuned on the tuning set, kalman, with the λ
/// fix (see `Tracker::update`), pooled median / p95 mm, seeds 1, 2 (seeds 3, 4), window 0.5 s:
/// fraction 1 (no window) 1.80 / 17.95 (1.77 / 18.03), 0.7 → 1.79 / 17.59 (1.72 / 17.70, but
/// arc_1m8_box28 ±2σ 89 / 88 %), 0.5 → 1.90 / 17.50 (1.81 / 17.61), 0.3 → 1.98 / 17.56
/// (1.88 / 17.67), 0 → 2.09 / 18.07; at 0.5 the window 0.3 s → 1.89 / 17.65 (arc_1m8_box28
/// ±2σ 92 %), 1 s → 1.94 / 17.49 (s_curve 2.3 → 2.9 mm).
const COP_SETTLE_S: f64 = 0.5;
/// See `COP_SETTLE_S`.
const COP_SETTLE_FRACTION: f64 = 0.5;
/// Below this forward speed the curve factor is held, m/s.
const CURVE_MIN_SPEED_M_S: f64 = 0.05;
/// Curvatures below this are straight, 1/m (a radius of 20 m).
const CURVE_DEADBAND_PER_M: f64 = 0.05;
/// Innovations beyond this many σ² are down-weighted (a robust update).
const GATE_SIGMAS2: f64 = 9.0;
/// Time constant of the residual-variance estimate, s.
const RESIDUAL_TC_S: f64 = 0.5;
/// The depth estimate is bounded to the prior mean + this many prior σ, and at least
/// `DEPTH_BOUND_MIN_M`. The bound is there to stop the depth from absorbing a slide (which
/// drove it to 0.6–0.7 m on the S-curves), not to enforce the prior: the prior does that.
const DEPTH_BOUND_SIGMAS: f64 = 2.0;
/// See `DEPTH_BOUND_SIGMAS`, m.
const DEPTH_BOUND_MIN_M: f64 = 0.1;
/// Time constant of the slide detector's innovation mean, s.
const SLIDE_TC_S: f64 = 0.2;
/// While a slide is detected, the position's process noise is the innovation mean's excess
/// per this time, s (tuned on the tuning set: 0.2 s, 0.05 s and 0.01 s gave pooled p95 17.7,
/// 17.0 and 16.9 mm).
const SLIDE_Q_TC_S: f64 = 0.05;
/// The innovation mean must stand out of its expected spread by this many σ² to be a slide.
const SLIDE_SIGMAS2: f64 = 9.0;
/// Below this speed the slide detector rests, m/s.
const SLIDE_MIN_SPEED_M_S: f64 = 0.05;
/// Above this |v̇| the slide detector rests, m/s².
const SLIDE_MAX_ACCEL_M_S2: f64 = 0.1;
/// How far a contact may move along the bumper per unit change of the path's curvature, m per
/// 1/m (tuned on the tuning set, seeds 1, 2, kalman; pooled median / p95 mm and ±1σ / ±2σ:
/// 0 → 2.39 / 16.98, 74 % / 91 %; 0.05 → 2.34 / 17.76, 76 % / 93 %; 0.1 → 2.05 / 16.66,
/// 78 % / 95 %; 0.2 → 2.10 / 16.41, 81 % / 95 %; checked on seeds 3, 4: 0 → 2.45 / 17.06,
/// 74 % / 91 %; 0.1 → 1.98 / 16.60, 79 % / 96 %).
const CURVE_RESEAT_M: f64 = 0.1;
/// Correlation time of that move, s (about one change of the curvature).
const CURVE_RESEAT_CORR_S: f64 = 0.5;
/// Smoothing of the yaw acceleration, s.
const YAW_ACC_TC_S: f64 = 0.1;
/// How long a yaw acceleration keeps the measurement noise up after it ends, s (the torque
/// estimate and the object's response lag it).
const YAW_ACC_HOLD_S: f64 = 0.3;
/// Correlation time of the unmodelled yaw moment, s: about one change of the yaw rate.
const YAW_MODEL_CORR_S: f64 = 0.5;

impl Tracker {
    fn new(p: &ContactParams) -> Self {
        let mut t = Self {
            x: 0.0,
            a: 0.0,
            pxx: 0.0,
            pxa: 0.0,
            paa: 0.0,
            var_z: 0.0,
            depth_info: 0.0,
            innov_mean_m: 0.0,
            innov_var_m2: 0.0,
            depth_max_m: 0.0,
            lambda_prev: f64::NAN,
            lambda_h: f64::NAN,
            x_lambda_m: 0.0,
            u: 0.0,
            pxu: 0.0,
            pau: 0.0,
            puu: 0.0,
            saturated: false,
            started: false,
        };
        t.start(p, 0.0);
        t.started = false;
        t
    }

    /// A new contact: the prior. `sigma_sum_nm` is the free-motion noise of S = τ_L + τ_R.
    fn start(&mut self, p: &ContactParams, sigma_sum_nm: f64) {
        let w = p.track_width_m;
        self.x = w / 2.0;
        self.a = p.object_depth_m;
        // Anywhere on (and a little beyond) the bumper: the data, not the prior, place it.
        self.pxx = w * w;
        self.pxa = 0.0;
        self.paa = p.object_depth_std_m * p.object_depth_std_m;
        // Until the residuals speak: the free-motion noise of W·τ_R (≈ W·σ_S/√2).
        self.var_z = 0.5 * (w * sigma_sum_nm).powi(2);
        self.depth_info = 0.0;
        self.innov_mean_m = 0.0;
        self.innov_var_m2 = 0.0;
        self.depth_max_m =
            p.object_depth_m + (DEPTH_BOUND_SIGMAS * p.object_depth_std_m).max(DEPTH_BOUND_MIN_M);
        self.lambda_prev = f64::NAN;
        self.lambda_h = f64::NAN;
        self.x_lambda_m = self.x;
        // A new contact stands still until the data say it slides.
        self.u = 0.0;
        self.pxu = 0.0;
        self.pau = 0.0;
        self.puu = 0.0;
        self.saturated = false;
        self.started = true;
    }

    fn depth_learnt(&self) -> bool {
        self.depth_info > 0.0
    }

    /// One sample: Δt and 1/Δt, `y` = W·τ_R, `s` = S, the curve factor λ (0 where the path is
    /// straight, NaN while the contact has not measured one; the moment arm per unit depth is
    /// k = λ·d), the path's own λ for the measurement's Jacobian (λ without the box's inertia,
    /// [`box_lambda`]; NaN as λ is), the fraction of the centre of pressure's modelled move that
    /// happens (1 once the box has settled), whether the depth learns from that move, whether it is
    /// in the onset hold-off (then it weighs `ONSET_WEIGHT`), the variance of y's model error
    /// (N·m·m)², already scaled for its correlation, whether the robot moves at a steady speed
    /// (slides are looked for only then), the position's extra process noise for this sample
    /// while the curvature changes (m²), and the box's inertia as a lever added to d + a (m).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn update(
        &mut self,
        p: &ContactParams,
        dt_s: f64,
        inv_dt: f64,
        y: f64,
        s: f64,
        lambda: f64,
        jacobian_lambda: f64,
        cop_fraction: f64,
        learn_depth: bool,
        onset: bool,
        model_var: f64,
        steady: bool,
        reseat_q_m2: f64,
        inertia_lever_m: f64,
    ) -> Option<TrackOutput> {
        if !self.started {
            return None;
        }
        // λ is NaN until this contact has measured one: no curve yet, and no change of it.
        let d_lambda = lambda - self.lambda_prev;
        self.lambda_prev = lambda;
        // How far the estimate moved since the last λ was formed (see the prediction below).
        let x_moved = self.x - self.x_lambda_m;
        self.x_lambda_m = self.x;
        let lambda = if lambda.is_nan() { 0.0 } else { lambda };
        let jacobian_lambda = if jacobian_lambda.is_nan() {
            lambda
        } else {
            jacobian_lambda
        };
        // The moment arm per unit depth k = λ·d predicts the measurement. Its Jacobian takes λ
        // smoothed once more, k_h = λ_h·d with the slope dk/dx_c = −k_h·λ_h (see the caller): on
        // a constant arc the speeds' jitter moves k by a few per cent, in step with the torques'
        // own disturbances (stiction, the floor), and an H that follows it learnt a depth from
        // that noise (a field robot's box: 118 → 69 mm for a true 150 mm over 6 s, and 10 mm of
        // position with it). A real change of the curvature still reaches H within the
        // smoothing time. For the same reason H takes the path's λ without the box's inertia
        // (`jacobian_lambda`; see [`box_lambda`]).
        let k = lambda * p.bumper_offset_m;
        if self.lambda_h.is_nan() {
            self.lambda_h = jacobian_lambda;
        }
        self.lambda_h +=
            (jacobian_lambda - self.lambda_h) * (dt_s * (1.0 / JACOBIAN_LAMBDA_TC_S)).min(1.0);
        let k_h = self.lambda_h * p.bumper_offset_m;
        let dk_dx = -k_h * self.lambda_h;
        // Predict. Where the curve factor changes, the centre of pressure moves with it by
        // Δλ·T(a): x ← x + Δλ·T(a), with the Jacobian [[1, Δλ·T'(a)], [0, 1]]. This couples the
        // position to the depth, which is how the depth is learnt where the curvature changes.
        // While the box settles after the impact it moves by `cop_fraction` of that.
        // λ = ω/(v − ω·y_c) is formed at the last estimate's lateral offset y_c = W/2 − x, so it
        // also moves when the estimate does (∂λ/∂y_c = λ²). That part is not the path's: the
        // box's centre of pressure moves with the true offset, which is still. It is taken out,
        // else the estimate converging after an onset on an arc moved itself and taught the
        // depth (slide_1m 2.4 → 2.0 mm, seeds 1, 2; ESTIMATOR.md, "No depth from the impact").
        if d_lambda != 0.0 && d_lambda.is_finite() {
            let (t, dt_da) = cop_shift(p.bumper_offset_m, self.a);
            let d_lambda = (d_lambda + lambda * lambda * x_moved) * cop_fraction;
            self.x += d_lambda * t;
            if learn_depth {
                let g = d_lambda * dt_da;
                self.pxx += g * (2.0 * self.pxa + g * self.paa);
                self.pxa += g * self.paa;
                self.pxu += g * self.pau;
            }
        }
        let moving_contact = p.bumper_mu > 0.0;
        if moving_contact {
            // Constant velocity along the bumper: x ← x + u·Δt, u a random walk. A box sliding
            // at a steady rate is then followed without the lag of a random walk in x, which
            // trailed slide_1m by 16 mm at 24 mm/s (ESTIMATOR.md, "A box sliding along the
            // bumper").
            self.x += self.u * dt_s;
            self.pxx += dt_s * (2.0 * self.pxu + dt_s * self.puu);
            self.pxu += dt_s * self.puu;
            self.pxa += dt_s * self.pau;
            // The speed walks only while the lateral force is saturated: a box that the
            // bumper can hold does not slide along it, and a speed let walk there made still
            // contacts wander (tuning set, boxes and bumpers told, seeds 1, 2: p95 arc_2m
            // 5.1 → 3.6 mm, mismatch 4.1 → 2.4, slide_1m unchanged). Out of saturation the speed
            // keeps its value and covariance, so the measurements still correct it; decaying
            // it there instead (τ 0.2 s) broke the slide where μ_b is told too high and the
            // saturation comes and goes (0.3 for 0.25: p95 16.6 → 20.5 mm, ±2σ 91 → 74 %).
            if self.saturated {
                self.puu += SLIDE_SPEED_RW_M2_S3 * dt_s;
            }
        }
        self.pxx += p.slide_rw_m2_s * dt_s + reseat_q_m2;
        self.paa += DEPTH_RW_M2_S * dt_s;
        if s.abs() < 1e-9 {
            return Some(self.output());
        }
        let (weight, inv_weight) = if onset {
            (ONSET_WEIGHT, 1.0 / ONSET_WEIGHT)
        } else {
            (1.0, 1.0)
        };
        // Update with y/S = h(x, a) = x + k(x)·(d + a + a_i): H = [1 + k'·(d + a + a_i), k],
        // a_i the box's inertia as a lever (`inertia_lever_m`).
        let inv_s = 1.0 / s;
        let lever_m = p.bumper_offset_m + self.a + inertia_lever_m;
        // The lateral force per unit push is λ·(d + a + a_i), unless that is more than the
        // bumper can carry: then the box slides, the bumper carries ±μ_b, and the depth is not
        // in the measurement (H = [1, 0]).
        if moving_contact {
            self.saturated = (lambda * lever_m).abs() > p.bumper_mu;
        }
        let (moment_arm_m, k_h, dk_dx) = if self.saturated {
            (
                p.bumper_offset_m * p.bumper_mu.copysign(lambda * lever_m),
                0.0,
                0.0,
            )
        } else {
            (k * lever_m, k_h, dk_dx)
        };
        let resid_z = y - s * (self.x + moment_arm_m);
        let beta = (dt_s * (1.0 / RESIDUAL_TC_S)).min(1.0) * weight;
        self.var_z += (resid_z * resid_z - self.var_z) * beta;
        let n_corr = (2.0 * p.noise_corr_s * inv_dt).max(1.0);
        let mut r = (self.var_z * n_corr + model_var) * (inv_s * inv_s) * inv_weight;
        if onset {
            // The onset transient (the object accelerated from rest) carries large torques,
            // so an S²-weighted sample would dominate for good: in the hold-off a sample is
            // worth no more than a guess within the track width.
            let w = p.track_width_m;
            r = r.max(w * w * n_corr);
        }
        let innov = resid_z * inv_s;
        let hx = 1.0 + dk_dx * lever_m;
        let ph_x = self.pxx * hx + self.pxa * k_h;
        let ph_a = self.pxa * hx + self.paa * k_h;
        let mut s_innov = hx * ph_x + k_h * ph_a + r;
        let mut inv_s_innov = 1.0 / s_innov;
        // A robust update: a sample whose innovation is beyond 3σ of what the filter expects
        // (a release, a bump, the robot braking) is down-weighted so that its pull is bounded,
        // instead of moving the estimate by centimetres at once.
        let nis = innov * innov * inv_s_innov;
        if nis > GATE_SIGMAS2 {
            s_innov += r * (nis * (1.0 / GATE_SIGMAS2) - 1.0);
            inv_s_innov = 1.0 / s_innov;
        }
        // A sliding contact: the innovation's running mean stands out of what the filter
        // expects of it. Then the position gets
        // process noise at the rate of the slide (innovation² per `SLIDE_TC_S`), so the
        // position follows it instead of the depth absorbing it.
        let slide_beta = (dt_s * (1.0 / SLIDE_TC_S)).min(1.0);
        let beta_s = slide_beta * weight;
        self.innov_mean_m += (innov - self.innov_mean_m) * beta_s;
        self.innov_var_m2 += (s_innov - self.innov_var_m2) * beta_s;
        // (s_innov already counts the samples' correlation: r carries n_corr.)
        let mean_var = self.innov_var_m2 * slide_beta * 0.5;
        let excess = self.innov_mean_m * self.innov_mean_m - SLIDE_SIGMAS2 * mean_var;
        let (ph_x, inv_s_innov) = if excess > 0.0 && !onset && steady {
            let q = excess * dt_s * (1.0 / SLIDE_Q_TC_S);
            self.pxx += q;
            let ph_x_add = q * hx;
            s_innov += hx * ph_x_add;
            (ph_x + ph_x_add, 1.0 / s_innov)
        } else {
            (ph_x, inv_s_innov)
        };
        if moving_contact {
            self.update_speed(innov, ph_x, hx, k_h, ph_a, inv_s_innov);
        }
        Some(self.finish_update(innov, ph_x, ph_a, inv_s_innov, k_h, weight))
    }

    /// The Kalman update with the innovation `innov`, P·Hᵀ = (`ph_x`, `ph_a`) and the inverse
    /// of its variance.
    #[inline]
    fn finish_update(
        &mut self,
        innov: f64,
        ph_x: f64,
        ph_a: f64,
        inv_s: f64,
        k: f64,
        weight: f64,
    ) -> TrackOutput {
        self.x += ph_x * inv_s * innov;
        self.a += ph_a * inv_s * innov;
        self.pxx -= ph_x * ph_x * inv_s;
        self.pxa -= ph_x * ph_a * inv_s;
        self.paa -= ph_a * ph_a * inv_s;
        self.depth_info += k * k * weight;
        // The depth stays where boxes are: 0 … prior + DEPTH_BOUND_SIGMAS·σ (a projection of the
        // estimate; what the bound holds back stays in the innovation, where the slide
        // detector sees it).
        self.a = self.a.clamp(0.0, self.depth_max_m);
        self.output()
    }

    /// The speed's part of the Kalman update (before [`Self::finish_update`], which changes the
    /// terms it reads), H = [`hx`, 0, `k_h`] over (x_c, u, a) and P·Hᵀ's other terms `ph_x`,
    /// `ph_a`.
    #[inline]
    fn update_speed(&mut self, innov: f64, ph_x: f64, hx: f64, k_h: f64, ph_a: f64, inv_s: f64) {
        let ph_u = self.pxu * hx + self.pau * k_h;
        self.u += ph_u * inv_s * innov;
        self.pxu -= ph_x * ph_u * inv_s;
        self.pau -= ph_u * ph_a * inv_s;
        self.puu -= ph_u * ph_u * inv_s;
    }

    fn output(&self) -> TrackOutput {
        TrackOutput {
            x_m: self.x,
            var_m2: self.pxx.max(0.0),
            depth_m: self.a,
            depth_var_m2: self.paa.max(0.0),
            saturated: self.saturated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ContactParams {
        ContactParams {
            track_width_m: 0.3,
            wheel_radius_m: 0.05,
            bumper_offset_m: 0.2,
            min_force_n: 1.0,
            enter_sigmas: 6.0,
            noise_floor_n: 0.05,
            exit_ratio: 0.5,
            enter_dwell_s: 0.010,
            exit_dwell_s: 0.020,
            entry: EntryTest::Dwell,
            method: PositionMethod::Tracking,
            object_depth_m: 0.15,
            object_depth_std_m: 0.1,
            inertia_lever_per_v2: 0.0,
            bumper_mu: 0.0,
            bumper_mu_std: 0.0,
            slide_rw_m2_s: 1e-6,
            yaw_inertia_std_kg_m2: 0.0,
            torque_ratio_std: 0.0,
            onset_holdoff_s: 0.1,
            noise_corr_s: 0.005,
            noise_tc_s: 0.3,
            rezero: true,
            rezero_tc_s: 1.0,
            curve_correction: true,
        }
    }

    /// Drives the estimator at 1 kHz for `secs` with a push `force_n` at `x_m` from the left
    /// (seen through the moment model x + k·(d + a) with the prior depth) and speeds from
    /// `motion(t)`, plus a small deterministic torque noise. Returns each sample's state.
    fn drive(
        est: &mut ContactEstimator,
        rng: &mut u64,
        secs: f64,
        force_n: f64,
        x_m: f64,
        motion: impl Fn(f64) -> (f64, f64),
    ) -> Vec<(f64, ContactState)> {
        let p = params();
        let dt = 1e-3;
        let mut out = Vec::new();
        for i in 0..(secs / dt).round() as usize {
            let t = i as f64 * dt;
            let (v, w) = motion(t);
            let lambda = if v.abs() > 1e-9 {
                w / (v - w * (p.track_width_m / 2.0 - x_m))
            } else {
                0.0
            };
            let s = force_n * p.wheel_radius_m;
            let h = x_m + lambda * p.bumper_offset_m * (p.bumper_offset_m + p.object_depth_m);
            let mut noise = || {
                *rng = rng
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((*rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.004
            };
            let tau_r = s * h / p.track_width_m + noise();
            let tau_l = s - s * h / p.track_width_m + noise();
            let st = est.update(&Vector2::new(tau_r, tau_l), dt, 1.0 / dt, v, w);
            out.push((t, st));
        }
        out
    }

    #[test]
    fn a_contact_that_begins_at_a_standstill_does_not_inherit_the_last_contacts_curve() {
        let mut est = ContactEstimator::new(params());
        let mut rng = 7u64;
        // Free motion, then a push on a left arc of radius 1 m, released, and the robot stops.
        let arc = |_t: f64| (0.2, 0.2);
        drive(&mut est, &mut rng, 2.0, 0.0, 0.15, arc);
        let first = drive(&mut est, &mut rng, 2.0, 10.0, 0.10, arc);
        assert!(first.last().is_some_and(|(_, s)| s.in_contact));
        drive(&mut est, &mut rng, 0.5, 0.0, 0.15, arc);
        let stopped = drive(&mut est, &mut rng, 0.5, 0.0, 0.15, |_| (0.0, 0.0));
        assert!(stopped.last().is_some_and(|(_, s)| !s.in_contact));
        // A new contact, straight ahead at 0.2 m, begins at a standstill and then the robot
        // drives off straight: nothing about the contact changes when the speed shows.
        let push = drive(&mut est, &mut rng, 3.0, 10.0, 0.20, |t| {
            (
                if t < 1.0 {
                    0.0
                } else {
                    (0.2 * (t - 1.0)).min(0.2)
                },
                0.0,
            )
        });
        let settled = push
            .iter()
            .find(|(t, _)| *t >= 0.9)
            .map(|(_, s)| s.from_left_m);
        let settled = settled.flatten().expect("an estimate at a standstill");
        assert!((settled - 0.20).abs() < 0.002, "at a standstill: {settled}");
        let worst = push
            .iter()
            .filter(|(t, _)| *t >= 1.0)
            .filter_map(|(_, s)| s.from_left_m)
            .map(|x| (x - 0.20).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.003,
            "after driving off: {:.1} mm off",
            worst * 1e3
        );
    }
}
