//! The three observer pipelines behind one interface, [`Observer`].
//!
//! Each turns motor torques K_t·i and encoder angles into a per-wheel estimate of the external
//! (reaction) torque, [R, L]:
//! * [`paper::PaperObserver`]: per-wheel DOB → RTOB (minus friction) → minus the platform part of
//!   M_w·θ̈ from differentiated, filtered encoder data (the paper's method).
//! * [`coupled::CoupledObserver`]: the coupled reaction-torque observer of physics.md §3.
//! * [`kalman::KalmanObserver`]: the 6-state Kalman filter of physics.md §4.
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
    /// ZOH gain of the observer bandwidth g for this Δt: 1 − exp(−g·Δt).
    pub alpha_g: f64,
    /// ZOH gain of the output filter for this Δt.
    pub alpha_out: f64,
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
