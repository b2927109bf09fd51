//! The three observer pipelines behind one interface, [`Observer`].
//!
//! Each turns motor torques K_t·i and encoder angles into a per-wheel estimate of the external
//! (reaction) torque, [R, L]:
//! * [`paper::PaperObserver`]: per-wheel DOB → RTOB (minus friction) → minus the platform part of
//!   M_w·θ̈ from differentiated, filtered encoder data (the paper's method).
//! * [`coupled::CoupledObserver`]: the coupled reaction-torque observer of docs/physics.md §3.
//! * [`kalman::KalmanObserver`]: the 6-state Kalman filter of docs/physics.md §4.
//!
//! Everything here is pure arithmetic on fixed-size nalgebra types: no I/O, no clock, no heap.

pub mod coupled;
pub mod kalman;
pub mod paper;

use nalgebra::Vector2;

/// What every observer gets per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsInput {
    /// Time since the previous sample, s.
    pub dt_s: f64,
    /// Mean wheel speeds over the step from the encoders, [R, L], rad/s.
    pub omega_rad_s: Vector2<f64>,
    /// Wheel angles since the state (re)started, [R, L], rad (quantized).
    pub theta_rad: Vector2<f64>,
    /// Motor torques K_t·i (measured current), [R, L], N·m.
    pub motor_nm: Vector2<f64>,
}

/// What every observer returns per step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObsOutput {
    /// Total non-inertial torque (friction + external), [R, L], N·m.
    pub disturbance_nm: Vector2<f64>,
    /// External (reaction) torque, [R, L], N·m.
    pub reaction_nm: Vector2<f64>,
    /// Smoothed wheel speeds, [R, L], rad/s (for the pose and the curve correction).
    pub omega_rad_s: Vector2<f64>,
}

/// One observer pipeline.
pub trait Observer {
    /// (Re)start from rest-or-unknown state at the current motor torque.
    fn start(&mut self, motor_nm: &Vector2<f64>);
    /// One step.
    fn update(&mut self, inp: &ObsInput) -> ObsOutput;
}

/// A first-order low-pass on a 2-vector, discretized with a per-step ZOH gain.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lpf2 {
    /// The filter state (its output).
    pub y: Vector2<f64>,
}

impl Lpf2 {
    /// y ← y + α (x − y).
    #[inline]
    pub fn update(&mut self, x: &Vector2<f64>, alpha: f64) -> Vector2<f64> {
        self.y += (x - self.y) * alpha;
        self.y
    }
}

/// The ZOH gain 1 − exp(−g·Δt).
#[inline]
pub fn zoh_alpha(g_rad_s: f64, dt_s: f64) -> f64 {
    -(-g_rad_s * dt_s).exp_m1()
}

/// exp(−rate·Δt) for a stream of Δt that jitter around a nominal value, without calling `exp`
/// per sample: exp(−rate·Δt) = exp(−rate·Δt₀)·exp(−rate·(Δt − Δt₀)), the second factor by its
/// Taylor series (to 3rd order while |rate·(Δt − Δt₀)| < 10⁻⁴, to 6th while < 0.05: relative
/// error < 2·10⁻¹³), else computed afresh and made the new Δt₀.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecayCache {
    rate_per_s: f64,
    base_dt_s: f64,
    base_decay: f64,
}

impl DecayCache {
    /// A cache for `rate_per_s`.
    pub fn new(rate_per_s: f64) -> Self {
        Self {
            rate_per_s,
            base_dt_s: f64::NAN,
            base_decay: 1.0,
        }
    }

    /// exp(−rate·Δt).
    #[inline]
    pub fn decay(&mut self, dt_s: f64) -> f64 {
        // Reciprocal constants: dividing by 3, 5 or 6 is a real division to the compiler.
        const I3: f64 = 1.0 / 3.0;
        const I5: f64 = 1.0 / 5.0;
        const I6: f64 = 1.0 / 6.0;
        let d = -self.rate_per_s * (dt_s - self.base_dt_s);
        if d.abs() < 1e-4 {
            // The common case, Δt jittering by microseconds: the 4th-order term is below
            // 5·10⁻¹⁸ of the result here, so the third-order series is as exact.
            return self.base_decay * (1.0 + d * (1.0 + d * 0.5 * (1.0 + d * I3)));
        }
        if d.abs() < 0.05 {
            let series = 1.0
                + d * (1.0
                    + d * 0.5
                        * (1.0 + d * I3 * (1.0 + d * 0.25 * (1.0 + d * I5 * (1.0 + d * I6)))));
            self.base_decay * series
        } else {
            self.base_dt_s = dt_s;
            self.base_decay = (-self.rate_per_s * dt_s).exp();
            self.base_decay
        }
    }

    /// The ZOH gain 1 − exp(−rate·Δt).
    #[inline]
    pub fn alpha(&mut self, dt_s: f64) -> f64 {
        1.0 - self.decay(dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_cache_matches_exp_under_jitter() {
        let mut c = DecayCache::new(100.0);
        for k in 0..10_000u32 {
            let dt =
                1e-3 + f64::from(k % 97) * 1e-6 - 4e-5 + if k % 1000 == 0 { 3e-3 } else { 0.0 };
            let exact = -(-100.0 * dt).exp_m1();
            let got = c.alpha(dt);
            assert!(
                (got - exact).abs() < 1e-12 * exact.max(1e-3),
                "dt {dt}: {got} vs {exact}"
            );
        }
        // A slow rate under microsecond jitter takes the third-order path (|d| < 1e-4).
        let mut slow = DecayCache::new(1.0 / 0.3);
        for k in 0..10_000u32 {
            let dt = 1e-3 + f64::from(k % 23) * 1e-6;
            let exact = (-dt / 0.3).exp();
            let got = slow.decay(dt);
            assert!((got - exact).abs() < 1e-15, "dt {dt}: {got} vs {exact}");
        }
    }
}
