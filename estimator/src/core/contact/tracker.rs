//! The contact-position filter ([`Tracker`]): a small extended Kalman filter over the contact's
//! position x_c, the object's depth a and, where the bumper's friction is told, the contact's
//! speed along the bumper; with its onset hold-off, robust update and slide detector.

use super::curve::cop_shift;
use super::ContactParams;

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

/// One sample's input to [`Tracker::update`].
#[derive(Debug, Clone, Copy)]
pub(super) struct TrackInput {
    /// Δt, s.
    pub dt_s: f64,
    /// 1/max(Δt, 1 µs), 1/s.
    pub inv_dt: f64,
    /// y = W·τ_R, N·m·m.
    pub y_nm_m: f64,
    /// S = τ_L + τ_R, N·m.
    pub sum_nm: f64,
    /// The curve factor λ, 1/m: 0 where the path is straight, NaN while the contact has not
    /// measured one (the moment arm per unit depth is k = λ·d).
    pub lambda_per_m: f64,
    /// The path's own λ for the measurement's Jacobian (λ without the box's inertia,
    /// [`box_lambda`](super::curve::box_lambda); NaN as λ is), 1/m.
    pub jacobian_lambda_per_m: f64,
    /// The fraction of the centre of pressure's modelled move that happens (1 once the box has
    /// settled).
    pub cop_fraction: f64,
    /// Whether the depth learns from that move.
    pub learn_depth: bool,
    /// In the onset hold-off (then the sample weighs `ONSET_WEIGHT`).
    pub onset: bool,
    /// The variance of y's model error, (N·m·m)², already scaled for its correlation.
    pub model_var: f64,
    /// Whether the robot moves at a steady speed (slides are looked for only then).
    pub steady: bool,
    /// The position's extra process noise for this sample while the curvature changes, m².
    pub reseat_q_m2: f64,
    /// The box's inertia as a lever added to d + a, m.
    pub inertia_lever_m: f64,
}

/// The curve factor's terms of one sample ([`Tracker::advance_lambda`]).
#[derive(Debug, Clone, Copy)]
struct LambdaTerms {
    /// λ, 0 until this contact has measured one, 1/m.
    lambda: f64,
    /// Its change since the last sample (NaN where there is none).
    d_lambda: f64,
    /// How far the estimate moved since the last λ was formed, m.
    x_moved: f64,
    /// The moment arm per unit depth k = λ·d.
    k: f64,
    /// The Jacobian's k_h = λ_h·d and slope dk/dx_c = −k_h·λ_h, 1/m.
    k_h: f64,
    dk_dx: f64,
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
pub(super) struct Tracker {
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

/// Random walk of a contact's speed along the bumper, m²/s³, while the lateral force is
/// saturated at `bumper_mu` (only where that is set; see [`Tracker::update`]; decision 0018).
const SLIDE_SPEED_RW_M2_S3: f64 = 1e-4;
/// The weight of a sample in the onset hold-off (see
/// [`ContactEstimator`](super::ContactEstimator)).
const ONSET_WEIGHT: f64 = 0.02;
/// Depth random walk, m²/s: a box turning on the bumper changes its lever arm slowly.
const DEPTH_RW_M2_S: f64 = 1e-6;
/// Time constant of the second smoothing of the curve factor for the measurement's Jacobian, s
/// (decision 0011).
const JACOBIAN_LAMBDA_TC_S: f64 = 0.1;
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
/// per this time, s (decision 0006).
const SLIDE_Q_TC_S: f64 = 0.05;
/// The innovation mean must stand out of its expected spread by this many σ² to be a slide.
const SLIDE_SIGMAS2: f64 = 9.0;
/// Below this speed the slide detector rests, m/s.
pub(super) const SLIDE_MIN_SPEED_M_S: f64 = 0.05;
/// Above this |v̇| the slide detector rests, m/s².
pub(super) const SLIDE_MAX_ACCEL_M_S2: f64 = 0.1;

impl Tracker {
    /// A filter before any contact.
    pub(super) fn new(p: &ContactParams) -> Self {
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
    pub(super) fn start(&mut self, p: &ContactParams, sigma_sum_nm: f64) {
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

    /// Whether this contact has learnt anything of the depth yet (then it is published).
    pub(super) fn depth_learnt(&self) -> bool {
        self.depth_info > 0.0
    }

    /// The curve factor of the last sample, 1/m (NaN until this contact has measured one).
    pub(super) fn lambda_prev(&self) -> f64 {
        self.lambda_prev
    }

    /// One sample ([`TrackInput`]): predict, then correct with the measurement W·τ_R/S (none
    /// where S is 0). `None` before the first contact.
    #[inline]
    pub(super) fn update(&mut self, p: &ContactParams, inp: &TrackInput) -> Option<TrackOutput> {
        if !self.started {
            return None;
        }
        let lam = self.advance_lambda(p, inp);
        self.predict(p, inp, &lam);
        if inp.sum_nm.abs() < 1e-9 {
            return Some(self.output());
        }
        Some(self.correct(p, inp, &lam))
    }

    /// The curve factor of this sample: its change since the last one, and λ smoothed again for
    /// the measurement's Jacobian.
    #[inline]
    fn advance_lambda(&mut self, p: &ContactParams, inp: &TrackInput) -> LambdaTerms {
        let (lambda, jacobian_lambda, dt_s) =
            (inp.lambda_per_m, inp.jacobian_lambda_per_m, inp.dt_s);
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
        LambdaTerms {
            lambda,
            d_lambda,
            x_moved,
            k,
            k_h,
            dk_dx,
        }
    }

    /// The prediction: the centre of pressure's move with the curve factor, the contact's
    /// speed along the bumper, and the process noise.
    #[inline]
    fn predict(&mut self, p: &ContactParams, inp: &TrackInput, lam: &LambdaTerms) {
        let TrackInput {
            dt_s,
            cop_fraction,
            learn_depth,
            reseat_q_m2,
            ..
        } = *inp;
        let LambdaTerms {
            lambda,
            d_lambda,
            x_moved,
            ..
        } = *lam;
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
    }

    /// The correction with y/S: the measurement noise (learnt from the residuals), the robust
    /// down-weighting, the slide detector, then the Kalman update.
    #[inline]
    fn correct(&mut self, p: &ContactParams, inp: &TrackInput, lam: &LambdaTerms) -> TrackOutput {
        let TrackInput {
            dt_s,
            inv_dt,
            y_nm_m: y,
            sum_nm: s,
            onset,
            model_var,
            steady,
            inertia_lever_m,
            ..
        } = *inp;
        let LambdaTerms {
            lambda,
            k,
            k_h,
            dk_dx,
            ..
        } = *lam;
        let moving_contact = p.bumper_mu > 0.0;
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
        self.finish_update(innov, ph_x, ph_a, inv_s_innov, k_h, weight)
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
