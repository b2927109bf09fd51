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
//!   The filter predicts that move (see [`cop_shift`](curve::cop_shift)); while the curvature
//!   changes fast it is what teaches the depth.
//! * **The box's inertia.** Its centre accelerates sideways by (d + a)·ω̇ as well as by v·ω, and
//!   the push that it takes is m·(μ·g + v̇), not μ·m·g: per unit push the lateral force and the
//!   centre of pressure's offset go with λ' = (λ + ω̇/(μ·g))/(1 + v̇/(μ·g)) in place of λ (where
//!   the box has settled on the bumper). On a constant radius λ' = λ while braking; through an
//!   S-curve's change of direction λ' leads λ. The depth is learnt from λ alone (see
//!   `box_lambda`).
//! * The paper's method ([`PositionMethod::Instant`]) instead applies eq. (7) to each sample,
//!   with no re-zeroing or curve correction; the paper does not say how it detects contact, and
//!   this rendering of it uses a fixed force threshold.
//!
//! The files follow those parts: `gate` (re-zeroing and the gate), `tracker` (the position
//! filter) and `curve` (the curve factor, the box's centre of pressure and inertia, and the
//! lateral force a curve adds).

mod curve;
mod gate;
mod tracker;

use nalgebra::Vector2;

use self::curve::{
    curve_factor, force_magnitude_n, reseat, CurveFactor, PathMotion, COP_SETTLE_FRACTION,
    COP_SETTLE_S,
};
use self::gate::{Gate, GateEvent, GateStep};
use self::tracker::{TrackInput, Tracker, SLIDE_MAX_ACCEL_M_S2, SLIDE_MIN_SPEED_M_S};
use super::dynamics::R;

pub use self::tracker::TrackOutput;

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
    /// The gate, with the re-zeroing and the free-motion noise it learns.
    gate: Gate,
    since_entry_s: f64,
    /// The position filter (tracking method).
    track: Tracker,
    /// Running mean and mean square of eq. (7) (instant method's spread).
    inst_mean_m: f64,
    inst_var_m2: f64,
    inst_started: bool,
    estimate_m: Option<f64>,
    /// Smoothed forward speed and yaw rate for the curve factor, and their rates.
    motion: PathMotion,
}

impl ContactEstimator {
    /// A fresh estimator.
    pub fn new(p: ContactParams) -> Self {
        Self {
            p,
            gate: Gate::new(&p),
            since_entry_s: 0.0,
            track: Tracker::new(&p),
            inst_mean_m: 0.0,
            inst_var_m2: 0.0,
            inst_started: false,
            estimate_m: None,
            motion: PathMotion::new(),
        }
    }

    /// Forget everything (after an estimator restart).
    pub fn reset(&mut self) {
        *self = Self::new(self.p);
    }

    /// The current enter threshold, N.
    pub fn enter_threshold_n(&self) -> f64 {
        self.gate.enter_threshold_n(&self.p)
    }

    /// The torque offsets being removed, [R, L], N·m.
    pub fn offset_nm(&self) -> Vector2<f64> {
        self.gate.offset_nm()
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
        let g = self.gate.step(p, raw_nm, dt_s);
        match g.event {
            Some(GateEvent::Entered) => {
                self.since_entry_s = 0.0;
                self.inst_started = false;
                self.track.start(p, g.sigma_n * p.wheel_radius_m);
                self.estimate_m = None;
            }
            Some(GateEvent::Left) => self.estimate_m = None,
            None => {}
        }
        self.motion.update(dt_s, inv_dt, v_m_s, yaw_rate_rad_s);

        let mut out = ContactState {
            in_contact: g.in_contact,
            entered: g.event == Some(GateEvent::Entered),
            force_n: g.force_n,
            force_magnitude_n: None,
            from_left_m: None,
            std_m: None,
            object_depth_m: None,
            object_depth_std_m: None,
            reaction_nm: g.tau,
        };
        if !g.in_contact {
            return out;
        }
        out.force_magnitude_n = Some(g.force_n);
        match p.method {
            PositionMethod::Instant => self.instant(&mut out, &g, dt_s),
            PositionMethod::Tracking => self.tracking(&mut out, &g, dt_s, inv_dt),
        }
        self.since_entry_s += dt_s;
        out
    }

    /// The paper's method: eq. (7) on this sample, with the spread of the recent ones as its
    /// standard error.
    #[inline]
    fn instant(&mut self, out: &mut ContactState, g: &GateStep, dt_s: f64) {
        let p = &self.p;
        let (tau, sum_nm) = (g.tau, g.sum_nm);
        let w_m = p.track_width_m;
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

    /// The tracking method: the curve factor, the tracker's input, one step of the tracker,
    /// and what it says into `out`.
    #[inline]
    fn tracking(&mut self, out: &mut ContactState, g: &GateStep, dt_s: f64, inv_dt: f64) {
        let p = &self.p;
        let w_m = p.track_width_m;
        let settling = self.since_entry_s < p.onset_holdoff_s + COP_SETTLE_S;
        let curve = curve_factor(
            p,
            &self.motion,
            self.estimate_m,
            self.track.lambda_prev(),
            settling,
        );
        let onset = self.since_entry_s < p.onset_holdoff_s;
        // The unmodelled moment σ_J·|ω̇| moves W·τ_R by r·σ_J·|ω̇| (the sum is unchanged).
        // It is one error over a whole change of the yaw rate, not white noise: each
        // sample counts as Δt/`YAW_MODEL_CORR_S` of an independent one.
        let sigma_y = p.wheel_radius_m * p.yaw_inertia_std_kg_m2 * self.motion.w_dot_env;
        let model_var = sigma_y * sigma_y * (YAW_MODEL_CORR_S * inv_dt);
        // Slides are looked for at a steady speed only: speeding up and braking move the
        // torques' split for a while (the object's inertia), and so does the object
        // settling at a standstill; neither is a slide.
        let moving = self.motion.v_smooth.abs() > SLIDE_MIN_SPEED_M_S;
        let steady = moving && self.motion.v_dot.abs() < SLIDE_MAX_ACCEL_M_S2;
        let (reseat_q_m2, learn_depth) = reseat(&self.motion, moving, dt_s);
        // While the box settles after the impact, its centre of pressure follows a
        // change of the curve factor only partly (`COP_SETTLE_S`).
        let cop_fraction = if settling { COP_SETTLE_FRACTION } else { 1.0 };
        let input = TrackInput {
            dt_s,
            inv_dt,
            y_nm_m: w_m * g.tau[R],
            sum_nm: g.sum_nm,
            lambda_per_m: curve.track_lambda,
            jacobian_lambda_per_m: curve.path_lambda.unwrap_or(curve.track_lambda),
            cop_fraction,
            learn_depth,
            onset,
            model_var,
            steady,
            reseat_q_m2,
            inertia_lever_m: curve.inertia_lever_m,
        };
        if let Some(f) = self.track.update(p, &input) {
            publish(p, out, &f, &curve, g.force_n, self.track.depth_learnt());
            self.estimate_m = Some(f.x_m);
        }
    }
}

/// What the tracker `f` says, into `out`: the position and its standard error (with what the
/// filter does not carry: the bumper's friction on a slide, the box's unmodelled centripetal
/// lever, the torque ratio), the force's magnitude with the curve's lateral part, and the depth
/// where a curve made it matter (or the contact has learnt it: `depth_learnt`).
#[inline]
fn publish(
    p: &ContactParams,
    out: &mut ContactState,
    f: &TrackOutput,
    curve: &CurveFactor,
    force_n: f64,
    depth_learnt: bool,
) {
    let CurveFactor {
        lateral_per_m,
        inertia_lever_m,
        unmodelled_lever_m,
        ..
    } = *curve;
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
        f.var_m2 + k * k * unmodelled_lever_m * (2.0 * depth_std_m + unmodelled_lever_m)
    } else {
        f.var_m2
    };
    out.std_m = Some(with_ratio_error(p, f.x_m, var_m2));
    // The push F̂ is the force along the heading; on a curve the contact force
    // also has the lateral part that the moment model carries (the bumper's
    // friction, where the box slides).
    // (Off the curves the magnitude is F̂ itself, already set: no square root.)
    if lateral_per_m != 0.0 {
        out.force_magnitude_n = Some(force_magnitude_n(
            p,
            force_n,
            lateral_per_m,
            f.depth_m,
            inertia_lever_m,
            f.saturated,
        ));
    }
    if lateral_per_m * p.bumper_offset_m != 0.0 || depth_learnt {
        out.object_depth_m = Some(f.depth_m);
        out.object_depth_std_m = Some(depth_std_m);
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

/// Correlation time of the unmodelled yaw moment, s: about one change of the yaw rate.
const YAW_MODEL_CORR_S: f64 = 0.5;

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
