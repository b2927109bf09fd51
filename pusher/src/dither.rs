//! Active sensing of the box's depth: a small triangle wave of curvature added to the law's while
//! the depth is uncertain.
//!
//! The wheel torques measure the push and its moment, never the lateral force; on a constant
//! curvature only x_c + k·a is seen, and the depth a stays at its prior (docs/physics.md §2). Where
//! the curvature changes while the contact stays put, the box's centre of pressure moves by
//! Δλ·T(a), and the estimator learns the depth from that move (estimator/ESTIMATOR.md, "The box
//! on a curve") — but only while the curvature changes faster than 0.2 /(m·s). A triangle wave
//! changes it at the constant rate 4·A·v/P (amplitude A, period P in metres of travel) at every
//! instant but its turning points.
//!
//! The dither is bounded to stay inside the stable-pushing region
//! ([`crate::law::stable_curvature_bounds`]): where the law's own curvature leaves less room
//! than A on one side, the wave is cut there, so a box the bumper holds is never made to slide.

use serde::{Deserialize, Serialize};

/// The dither's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DitherConfig {
    /// Whether the pusher dithers at all.
    pub enabled: bool,
    /// It starts when `object_depth_std_m` exceeds this, m.
    pub on_std_m: f64,
    /// It stops when `object_depth_std_m` falls below this, m.
    pub off_std_m: f64,
    /// Amplitude of the curvature wave, 1/m.
    pub amplitude_per_m: f64,
    /// Its period in metres travelled.
    pub period_m: f64,
    /// It waits this long after a contact begins (the impact's settling), s.
    pub settle_s: f64,
}

impl Default for DitherConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            on_std_m: 0.04,
            off_std_m: 0.025,
            amplitude_per_m: 0.25,
            period_m: 0.6,
            settle_s: 1.0,
        }
    }
}

/// The dither's state: on or off, and the wave's phase in metres travelled.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dither {
    on: bool,
    phase_m: f64,
}

/// The triangle wave of period 1 in [−1, 1], 0 at 0, rising first.
pub fn triangle(x: f64) -> f64 {
    let f = (x + 0.25).rem_euclid(1.0);
    1.0 - 4.0 * (f - 0.5).abs()
}

impl Dither {
    /// Whether it is on.
    pub fn is_on(&self) -> bool {
        self.on
    }

    /// Turn it off (the contact ended, the push stopped).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The curvature to add, 1/m, after travelling `ds_m` more, with the depth's std
    /// `depth_std_m`, the contact `contact_age_s` old, the law's curvature `base_per_m` and the
    /// stable region `(lo, hi)`.
    pub fn step(
        &mut self,
        cfg: &DitherConfig,
        ds_m: f64,
        depth_std_m: f64,
        contact_age_s: f64,
        base_per_m: f64,
        (lo, hi): (f64, f64),
    ) -> f64 {
        let wanted = cfg.enabled
            && contact_age_s >= cfg.settle_s
            && if self.on {
                depth_std_m > cfg.off_std_m
            } else {
                depth_std_m > cfg.on_std_m
            };
        if !wanted {
            self.reset();
            return 0.0;
        }
        self.on = true;
        self.phase_m += ds_m.abs();
        let k = cfg.amplitude_per_m * triangle(self.phase_m / cfg.period_m);
        // Inside the stable region where the law's curvature is; nothing where it is not.
        if base_per_m < lo || base_per_m > hi {
            return 0.0;
        }
        (base_per_m + k).clamp(lo, hi) - base_per_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_triangle_rises_from_zero_and_turns_at_a_quarter() {
        assert!(triangle(0.0).abs() < 1e-12);
        assert!((triangle(0.25) - 1.0).abs() < 1e-12);
        assert!(triangle(0.5).abs() < 1e-12);
        assert!((triangle(0.75) + 1.0).abs() < 1e-12);
        assert!((triangle(0.125) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn it_stays_inside_the_stable_region_and_follows_the_depth_std() {
        let cfg = DitherConfig::default();
        let mut d = Dither::default();
        let mut seen = (0.0_f64, 0.0_f64);
        for _ in 0..1000 {
            let k = d.step(&cfg, 0.005, 0.1, 2.0, 0.3, (-0.5, 0.4));
            assert!((0.3 + k) <= 0.4 + 1e-12 && (0.3 + k) >= -0.5 - 1e-12);
            seen = (seen.0.min(k), seen.1.max(k));
        }
        assert!(d.is_on());
        assert!(seen.0 < -0.2 && seen.1 <= 0.1 + 1e-12, "{seen:?}");
        // Below the off threshold it stops; it waits for the impact to settle.
        assert_eq!(d.step(&cfg, 0.005, 0.01, 2.0, 0.0, (-1.0, 1.0)), 0.0);
        assert!(!d.is_on());
        assert_eq!(d.step(&cfg, 0.005, 0.1, 0.5, 0.0, (-1.0, 1.0)), 0.0);
    }
}
