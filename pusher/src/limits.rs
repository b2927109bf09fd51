//! Holding a twist to `[limits]`: speed and yaw rate, and their rates of change given the tick's
//! Δt, the way the bridge reads them (docs/interface.md §5).
//!
//! - |v| ≤ `max_speed_m_s`, |ω| ≤ `max_yaw_rate_rad_s`;
//! - |v| grows by at most `max_accel_m_s2`·Δt and shrinks by at most `max_decel_m_s2`·Δt; a
//!   change of direction first brakes to 0 at the deceleration, then speeds up at the
//!   acceleration, within the same Δt;
//! - ω likewise at `max_accel_m_s2`/(W/2) and `max_decel_m_s2`/(W/2) rad/s² (the same rate at the
//!   wheels).
//!
//! [`within_limits`] is the check, used by the tests.

use cpe_protocol::command::LimitsConfig;

/// A body twist.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Twist {
    /// Forward speed of the axle midpoint, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub omega_rad_s: f64,
}

impl Twist {
    /// Standing still.
    pub const ZERO: Self = Self {
        v_m_s: 0.0,
        omega_rad_s: 0.0,
    };
}

/// A scalar's bounds: the magnitude, and its rates of growth and of shrinking, per second.
#[derive(Debug, Clone, Copy)]
struct Ramp {
    max: f64,
    accel: f64,
    decel: f64,
}

/// What is left of each rate after this margin, so that a command computed in floating point
/// passes the check it was computed against.
const MARGIN: f64 = 1.0 - 1e-9;

impl Ramp {
    fn step(&self, from: f64, want: f64, dt_s: f64) -> f64 {
        let want = want.clamp(-self.max, self.max);
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return from.clamp(-self.max, self.max);
        }
        let up = self.accel * dt_s * MARGIN;
        let down = self.decel * dt_s * MARGIN;
        if from == 0.0 || want == 0.0 || from.signum() == want.signum() {
            let (a, w) = (from.abs(), want.abs());
            let sign = if from != 0.0 {
                from.signum()
            } else {
                want.signum()
            };
            let mag = if w >= a {
                w.min(a + up)
            } else {
                w.max(a - down)
            };
            return sign * mag;
        }
        // A change of direction: brake to 0, then speed up with what is left of Δt.
        let brake_s = from.abs() / (self.decel * MARGIN);
        if brake_s >= dt_s {
            return from - from.signum() * down;
        }
        want.signum() * want.abs().min(self.accel * (dt_s - brake_s) * MARGIN)
    }

    fn allows(&self, from: f64, to: f64, dt_s: f64) -> bool {
        const EPS: f64 = 1e-12;
        if to.abs() > self.max + EPS {
            return false;
        }
        if from == 0.0 || to == 0.0 || from.signum() == to.signum() {
            let (a, b) = (from.abs(), to.abs());
            if b >= a {
                b - a <= self.accel * dt_s + EPS
            } else {
                a - b <= self.decel * dt_s + EPS
            }
        } else {
            from.abs() / self.decel + to.abs() / self.accel <= dt_s + EPS
        }
    }
}

fn ramps(limits: &LimitsConfig, track_width_m: f64) -> (Ramp, Ramp) {
    let half = 0.5 * track_width_m;
    (
        Ramp {
            max: limits.max_speed_m_s,
            accel: limits.max_accel_m_s2,
            decel: limits.max_decel_m_s2,
        },
        Ramp {
            max: limits.max_yaw_rate_rad_s,
            accel: limits.max_accel_m_s2 / half,
            decel: limits.max_decel_m_s2 / half,
        },
    )
}

/// The twist nearest `want` that a robot of track width `track_width_m` may take `dt_s` after
/// commanding `last`, under `limits`. A Δt that is not positive (a repeated tick) keeps `last`.
pub fn limit(
    limits: &LimitsConfig,
    track_width_m: f64,
    last: Twist,
    want: Twist,
    dt_s: f64,
) -> Twist {
    let (v, w) = ramps(limits, track_width_m);
    let want_v = if want.v_m_s.is_finite() {
        want.v_m_s
    } else {
        0.0
    };
    let want_w = if want.omega_rad_s.is_finite() {
        want.omega_rad_s
    } else {
        0.0
    };
    Twist {
        v_m_s: v.step(last.v_m_s, want_v, dt_s),
        omega_rad_s: w.step(last.omega_rad_s, want_w, dt_s),
    }
}

/// Whether going from `last` to `next` in `dt_s` keeps to `limits` (see the module).
pub fn within_limits(
    limits: &LimitsConfig,
    track_width_m: f64,
    last: Twist,
    next: Twist,
    dt_s: f64,
) -> bool {
    let (v, w) = ramps(limits, track_width_m);
    next.v_m_s.is_finite()
        && next.omega_rad_s.is_finite()
        && v.allows(last.v_m_s, next.v_m_s, dt_s)
        && w.allows(last.omega_rad_s, next.omega_rad_s, dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: f64 = 0.375;

    #[test]
    fn a_step_ramps_at_the_acceleration_and_a_stop_at_the_deceleration() {
        let l = LimitsConfig::default();
        let mut t = Twist::ZERO;
        let want = Twist {
            v_m_s: 0.4,
            omega_rad_s: 1.0,
        };
        t = limit(&l, W, t, want, 0.02);
        assert!((t.v_m_s - 0.01).abs() < 1e-9, "0.5 m/s² × 20 ms: {t:?}");
        assert!((t.omega_rad_s - 0.02 * 0.5 / 0.1875).abs() < 1e-9);
        for _ in 0..100 {
            t = limit(&l, W, t, want, 0.02);
        }
        assert!((t.v_m_s - 0.4).abs() < 1e-9 && (t.omega_rad_s - 1.0).abs() < 1e-9);
        let s = limit(&l, W, t, Twist::ZERO, 0.02);
        assert!(
            (s.v_m_s - (0.4 - 0.02)).abs() < 1e-9,
            "1 m/s² × 20 ms: {s:?}"
        );
    }

    #[test]
    fn reversing_brakes_through_zero_and_too_much_is_capped() {
        let l = LimitsConfig::default();
        let fwd = Twist {
            v_m_s: 0.005,
            omega_rad_s: 0.0,
        };
        let back = limit(
            &l,
            W,
            fwd,
            Twist {
                v_m_s: -0.3,
                omega_rad_s: 9.0,
            },
            0.02,
        );
        // 5 ms of braking, then 15 ms at 0.5 m/s².
        assert!((back.v_m_s + 0.0075).abs() < 1e-9, "{back:?}");
        assert!(within_limits(&l, W, fwd, back, 0.02));
        assert!(!within_limits(
            &l,
            W,
            fwd,
            Twist {
                v_m_s: -0.01,
                omega_rad_s: 0.0
            },
            0.02
        ));
        let mut t = Twist::ZERO;
        for _ in 0..500 {
            t = limit(
                &l,
                W,
                t,
                Twist {
                    v_m_s: 3.0,
                    omega_rad_s: -9.0,
                },
                0.02,
            );
        }
        assert_eq!((t.v_m_s, t.omega_rad_s), (0.5, -2.0));
    }
}
