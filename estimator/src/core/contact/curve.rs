//! The curve model (docs/physics.md §4): on a curve the box's floor friction pulls sideways, so
//! the torques' moment reads the position shifted by the lateral force, and the centre of
//! pressure itself moves with the curvature.
//!
//! * [`PathMotion`]: v and ω smoothed for the curve factor, and their rates.
//! * [`curve_factor`]: λ = ω/(v − ω·y_c), the lateral force per unit push and unit lever, with
//!   the box's inertia ([`box_lambda`]) and its centripetal lever.
//! * [`cop_shift`]: how far the centre of pressure sits from the box's centre line per unit λ.
//! * [`reseat`]: the box re-seating on the bumper where the curvature changes.
//! * [`force_magnitude_n`]: the push with the lateral friction force that the curve adds.

use super::ContactParams;
use crate::core::observer::DecayCache;

/// v and ω for the curve factor, smoothed (`CURVE_TC_S`), and their rates.
#[derive(Debug, Clone)]
pub(super) struct PathMotion {
    /// Smoothed forward speed and yaw rate for the curve factor.
    pub v_smooth: f64,
    pub w_smooth: f64,
    /// ω̇ from the smoothed ω, smoothed again (`YAW_ACC_TC_S`), rad/s².
    pub w_dot: f64,
    /// |ω̇| with a decaying hold (`YAW_ACC_HOLD_S`), rad/s².
    pub w_dot_env: f64,
    /// exp(−Δt/`YAW_ACC_HOLD_S`), cached per Δt (this runs every sample).
    w_dot_hold: DecayCache,
    /// v̇ from the smoothed v, smoothed again (`YAW_ACC_TC_S`), m/s².
    pub v_dot: f64,
}

impl PathMotion {
    /// At rest.
    pub(super) fn new() -> Self {
        Self {
            v_smooth: 0.0,
            w_smooth: 0.0,
            w_dot: 0.0,
            w_dot_env: 0.0,
            w_dot_hold: DecayCache::new(1.0 / YAW_ACC_HOLD_S),
            v_dot: 0.0,
        }
    }

    /// One sample: Δt, 1/max(Δt, 1 µs), forward speed and yaw rate.
    #[inline]
    pub(super) fn update(&mut self, dt_s: f64, inv_dt: f64, v_m_s: f64, yaw_rate_rad_s: f64) {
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
    }
}

/// The curve factor of one sample, as [`curve_factor`] forms it.
#[derive(Debug, Clone, Copy)]
pub(super) struct CurveFactor {
    /// The lateral force per unit push and unit lever, f_y/F̂ per (d + a), 1/m (0 where the
    /// path is straight).
    pub lateral_per_m: f64,
    /// The box's centripetal force as a lever, where `object_floor_mu` is set, m.
    pub inertia_lever_m: f64,
    /// The same lever where it is not modelled, for `std_m` only, m.
    pub unmodelled_lever_m: f64,
    /// The curve factor as the tracker sees it: NaN while this contact has not measured one yet
    /// (then the first one measured is its baseline, not a change), 1/m.
    pub track_lambda: f64,
    /// The path's own λ where the box's inertia is added to it (for the Jacobian), 1/m.
    pub path_lambda: Option<f64>,
}

/// The curve factor at the last estimate `estimate_m` (the bumper's centre before the first),
/// from the smoothed path `m`, this contact's last λ (`lambda_prev`, NaN before the first) and
/// whether the box is still `settling` after the impact (`COP_SETTLE_S`).
#[inline]
pub(super) fn curve_factor(
    p: &ContactParams,
    m: &PathMotion,
    estimate_m: Option<f64>,
    lambda_prev: f64,
    settling: bool,
) -> CurveFactor {
    let w_m = p.track_width_m;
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
    if p.curve_correction {
        let y_c = w_m / 2.0 - estimate_m.unwrap_or(w_m / 2.0);
        let denom = m.v_smooth - m.w_smooth * y_c;
        if m.v_smooth.abs() < CURVE_MIN_SPEED_M_S || denom.abs() <= 0.02 {
            // Too slow for the speeds' noise to leave a curvature: the path keeps
            // this contact's last one (a robot brakes along its arc); before the
            // first, none is assumed.
            track_lambda = lambda_prev;
            if !track_lambda.is_nan() {
                lateral_per_m = track_lambda;
            }
        } else {
            if m.w_smooth.abs() > CURVE_DEADBAND_PER_M * m.v_smooth.abs() {
                // A dead band on the curvature |ω/v| (radius > 1/CURVE_DEADBAND): on
                // a straight push the yaw-rate noise must not let the depth in.
                lateral_per_m = m.w_smooth / denom;
                // v·(v − ω·y_c): the lever per 1/(μ·g), modelled or not.
                let v_denom = m.v_smooth * denom;
                let per_mu_g = if p.inertia_lever_per_v2 == 0.0 {
                    unmodelled_lever_m = v_denom.abs() * UNMODELLED_INERTIA_PER_V2;
                    UNMODELLED_INERTIA_PER_V2
                } else {
                    inertia_lever_m = v_denom * p.inertia_lever_per_v2;
                    p.inertia_lever_per_v2
                };
                if !settling {
                    path_lambda = Some(lateral_per_m);
                    lateral_per_m = box_lambda(lateral_per_m, m.w_dot, m.v_dot, per_mu_g);
                }
            }
            track_lambda = lateral_per_m;
        }
    }
    CurveFactor {
        lateral_per_m,
        inertia_lever_m,
        unmodelled_lever_m,
        track_lambda,
        path_lambda,
    }
}

/// The box re-seating on the bumper where the path's curvature changes, from the smoothed path
/// `m` (`moving`: above the slide detector's speed): the position's extra process noise for
/// this sample of length `dt_s`, m², and whether the depth learns from the centre of pressure's
/// move.
#[inline]
pub(super) fn reseat(m: &PathMotion, moving: bool, dt_s: f64) -> (f64, bool) {
    // A box re-seats on the bumper when the path's curvature κ = ω/v changes (the
    // robot turns under it before its floor friction lets it follow), so the contact
    // may move then: the position gets process noise (λ·κ̇)²·τ per second. Without
    // it a move at a curvature change reads as depth, the one place the depth is
    // learnt (s_curve: the depth went to 0.33 m for a true 0.1 m, and the position
    // stayed 15 mm off for the rest of the push, 3σ out).
    let kappa_rate = if moving {
        (m.w_dot * m.v_smooth - m.w_smooth * m.v_dot) / (m.v_smooth * m.v_smooth)
    } else {
        0.0
    };
    let reseat = CURVE_RESEAT_M * kappa_rate;
    let learn_depth = kappa_rate.abs() > CURVE_LEARN_RATE_PER_M_S;
    let reseat_q_m2 = reseat * reseat * CURVE_RESEAT_CORR_S * dt_s;
    (reseat_q_m2, learn_depth)
}

/// The magnitude of the contact force, N: the push F̂ (`force_n`, along the heading) with the
/// lateral part that the moment model carries on a curve, `lateral_per_m` per unit lever over
/// d + a + a_i (the depth `depth_m`, the box's inertia `inertia_lever_m`), or the bumper's
/// friction where the box slides (`saturated`).
#[inline]
pub(super) fn force_magnitude_n(
    p: &ContactParams,
    force_n: f64,
    lateral_per_m: f64,
    depth_m: f64,
    inertia_lever_m: f64,
    saturated: bool,
) -> f64 {
    let lateral = lateral_per_m * (p.bumper_offset_m + depth_m + inertia_lever_m);
    let lateral = if saturated {
        p.bumper_mu.copysign(lateral)
    } else {
        lateral
    };
    force_n * (1.0 + lateral * lateral).sqrt()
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
pub(super) fn cop_shift(d_m: f64, a_m: f64) -> (f64, f64) {
    let t = a_m * (d_m + a_m) + RHO2_PER_DEPTH2 * a_m * a_m;
    let dt_da = d_m + 2.0 * a_m * (1.0 + RHO2_PER_DEPTH2);
    (t, dt_da)
}

/// The curve factor with the box's inertia, λ' = (λ + ω̇/(μ·g))/(1 + v̇/(μ·g)), from the path's
/// λ, the yaw and forward accelerations ω̇ (rad/s²) and v̇ (m/s²) and 1/(μ·g) (s²/m; `μ` the
/// box's floor friction, `object_floor_mu` or 0.4): a box carried round a curve is also swung by
/// (d + a)·ω̇ and takes a push of m·(μ·g + v̇). Used once the box has settled (`COP_SETTLE_S`).
/// Why, and the runs that chose it: decision 0017.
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

/// Where `object_floor_mu` is unset, `std_m` carries the box's unmodelled centripetal lever
/// a_i = v·(v − ω·y_c)/(μ·g) at μ = 0.4: this, 1/(0.4·g) in s²/m (decision 0016).
const UNMODELLED_INERTIA_PER_V2: f64 = 1.0 / (0.4 * crate::core::GRAVITY_M_S2);
/// Time constant of the smoothing of v and ω in the curve factor, s.
const CURVE_TC_S: f64 = 0.1;
/// The shift of the centre of pressure teaches the depth only while the path's curvature changes
/// faster than this, 1/m per s (a deliberate turn-in; not the speed's jitter).
const CURVE_LEARN_RATE_PER_M_S: f64 = 0.2;
/// How long after the onset hold-off a box is still settling on the bumper, s: its centre of
/// pressure follows the curve factor's change then only by `COP_SETTLE_FRACTION`, and the depth
/// is not learnt from it (decision 0012).
pub(super) const COP_SETTLE_S: f64 = 0.5;
/// See `COP_SETTLE_S`.
pub(super) const COP_SETTLE_FRACTION: f64 = 0.5;
/// Below this forward speed the curve factor is held, m/s.
const CURVE_MIN_SPEED_M_S: f64 = 0.05;
/// Curvatures below this are straight, 1/m (a radius of 20 m).
const CURVE_DEADBAND_PER_M: f64 = 0.05;
/// How far a contact may move along the bumper per unit change of the path's curvature, m per
/// 1/m (decision 0007).
const CURVE_RESEAT_M: f64 = 0.1;
/// Correlation time of that move, s (about one change of the curvature).
const CURVE_RESEAT_CORR_S: f64 = 0.5;
/// Smoothing of the yaw acceleration, s.
const YAW_ACC_TC_S: f64 = 0.1;
/// How long a yaw acceleration keeps the measurement noise up after it ends, s (the torque
/// estimate and the object's response lag it).
const YAW_ACC_HOLD_S: f64 = 0.3;
