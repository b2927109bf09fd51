//! The simulated MBED's wheel-speed controller, run once per sample (1 kHz).
//!
//! [`Controller::step`] turns the motion reference of the scenario (body twist and its rate) and
//! the quantized encoder counts into per-wheel current references, as firmware would:
//!
//! * feed-forward from the *nominal* robot: rigid-body inertia of the reference acceleration plus
//!   nominal friction at the reference speed;
//! * a PI loop per wheel on wheel speed, where speed comes from encoder counts over a short
//!   window and the integral of the speed error is the (count-quantized) wheel-angle error;
//! * a current limit with conditional integration (anti-windup), and whole-mA outputs.
//!
//! It knows only what the firmware knows: counts, its own clock, and the nominal parameters.

use super::plant::{wheel_speeds_rad_s, RobotParams};

/// Controller gains and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerGains {
    /// Speed-error gain, N·m·s/rad.
    pub kp_nm_s: f64,
    /// Integral gain (on the wheel-angle error), N·m/rad.
    pub ki_nm: f64,
    /// Current limit, A.
    pub max_current_a: f64,
    /// Samples in the encoder speed window.
    pub speed_window: usize,
}

impl Default for ControllerGains {
    fn default() -> Self {
        Self {
            kp_nm_s: 0.4,
            ki_nm: 6.0,
            max_current_a: 6.0,
            speed_window: 10,
        }
    }
}

/// Reference of one wheel at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct WheelRef {
    omega_rad_s: f64,
    alpha_rad_s2: f64,
}

/// Per-wheel controller state.
#[derive(Debug, Clone, Default)]
struct WheelLoop {
    last_counts: Option<i32>,
    /// Measured angle (unwrapped counts × 2π/cpr), rad.
    theta_rad: f64,
    /// Integral of the speed error: reference angle − measured angle, rad.
    integral_rad: f64,
    last_ref_omega_rad_s: f64,
    /// Ring of (t_s, theta_rad) for the speed window.
    history: std::collections::VecDeque<(f64, f64)>,
    saturated: f64,
}

impl WheelLoop {
    fn measure(&mut self, counts: i32, cpr: u32, t_s: f64, window: usize) -> f64 {
        if let Some(last) = self.last_counts {
            let delta = counts.wrapping_sub(last);
            self.theta_rad += f64::from(delta) * std::f64::consts::TAU / f64::from(cpr);
        }
        self.last_counts = Some(counts);
        self.history.push_back((t_s, self.theta_rad));
        while self.history.len() > window + 1 {
            self.history.pop_front();
        }
        match (self.history.front(), self.history.back()) {
            (Some(&(t0, a0)), Some(&(t1, a1))) if t1 > t0 => (a1 - a0) / (t1 - t0),
            _ => 0.0,
        }
    }
}

/// The wheel-speed controller of both wheels.
#[derive(Debug, Clone)]
pub struct Controller {
    nominal: RobotParams,
    gains: ControllerGains,
    left: WheelLoop,
    right: WheelLoop,
    last_t_s: Option<f64>,
}

impl Controller {
    /// A controller that uses the `nominal` parameters for its feed-forward.
    pub fn new(nominal: RobotParams, gains: ControllerGains) -> Self {
        Self {
            nominal,
            gains,
            left: WheelLoop::default(),
            right: WheelLoop::default(),
            last_t_s: None,
        }
    }

    /// One control period at firmware time `t_s`: counts in, current references (mA) out.
    /// `twist` is the reference `(v, ω, v̇, ω̇)` in m/s, rad/s, m/s², rad/s².
    pub fn step(
        &mut self,
        t_s: f64,
        counts_l: i32,
        counts_r: i32,
        twist: (f64, f64, f64, f64),
    ) -> (i32, i32) {
        let p = &self.nominal;
        let (v, w, v_dot, w_dot) = twist;
        let (wl, wr) = wheel_speeds_rad_s(p, v, w);
        let (al, ar) = wheel_speeds_rad_s(p, v_dot, w_dot);
        let refs = [
            WheelRef {
                omega_rad_s: wl,
                alpha_rad_s2: al,
            },
            WheelRef {
                omega_rad_s: wr,
                alpha_rad_s2: ar,
            },
        ];
        let dt_s = self.last_t_s.map_or(0.0, |t| t_s - t);
        self.last_t_s = Some(t_s);

        // Feed-forward torques of the rigid body: the force M·v̇ and moment J·ω̇ shared by the
        // two wheels, plus each wheel's own inertia and nominal friction.
        let r = p.wheel_radius_m;
        let half = 0.5 * p.track_width_m;
        let body_l = r * (0.5 * p.mass_kg * v_dot - p.yaw_inertia_kg_m2 * w_dot / (2.0 * half));
        let body_r = r * (0.5 * p.mass_kg * v_dot + p.yaw_inertia_kg_m2 * w_dot / (2.0 * half));
        let ff = [
            body_l
                + p.left.inertia_kg_m2 * refs[0].alpha_rad_s2
                + p.left.friction_nm(refs[0].omega_rad_s),
            body_r
                + p.right.inertia_kg_m2 * refs[1].alpha_rad_s2
                + p.right.friction_nm(refs[1].omega_rad_s),
        ];

        let g = &self.gains;
        let wheels = [
            (
                &mut self.left,
                counts_l,
                p.left.counts_per_rev,
                p.left.torque_constant_nm_per_a,
            ),
            (
                &mut self.right,
                counts_r,
                p.right.counts_per_rev,
                p.right.torque_constant_nm_per_a,
            ),
        ];
        let mut out = [0i32; 2];
        for (k, (lp, counts, cpr, kt)) in wheels.into_iter().enumerate() {
            let before = lp.theta_rad;
            let speed = lp.measure(counts, cpr, t_s, g.speed_window);
            let ref_step = 0.5 * (lp.last_ref_omega_rad_s + refs[k].omega_rad_s) * dt_s;
            lp.last_ref_omega_rad_s = refs[k].omega_rad_s;
            let err_step = ref_step - (lp.theta_rad - before);
            // Conditional integration: do not wind further into the limit.
            if lp.saturated == 0.0 || err_step.signum() != lp.saturated {
                lp.integral_rad += err_step;
            }
            let torque_nm =
                ff[k] + g.kp_nm_s * (refs[k].omega_rad_s - speed) + g.ki_nm * lp.integral_rad;
            let amps = torque_nm / kt;
            let limited = amps.clamp(-g.max_current_a, g.max_current_a);
            lp.saturated = if amps > g.max_current_a {
                1.0
            } else if amps < -g.max_current_a {
                -1.0
            } else {
                0.0
            };
            out[k] = (limited * 1000.0).round() as i32;
        }
        (out[0], out[1])
    }
}
