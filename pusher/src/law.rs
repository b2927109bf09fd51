//! The steering laws: plain functions of where the robot, the box and the path are, returning
//! the curvature to drive (ω = κ·v). Three candidates are kept side by side so the benchmark can
//! compare them on the same trials (docs/decisions/0031-the-pushing-law.md):
//!
//! - [`Law::Curvature`] (the default): the box's centre, a point rigidly ahead of the axle while
//!   the face is flush, is steered onto the path (its direction of motion is set outright by the
//!   curvature); the curvature is then held within Lynch and Mason's stable-pushing region
//!   ([`stable_curvature_bounds`]), widened where the path itself needs more.
//! - [`Law::ForcePush`]: Heins and Schoellig's force-angle law, θ_p = (1 + k_θ)·θ_d + k_y·y_c,
//!   with the box's bearing from the robot (its heading error plus the contact's offset angle)
//!   for the force angle θ_d, and a heading servo on θ_p.
//! - [`Law::Dipole`]: Igarashi et al.'s dipole field at the bumper's centre, F = 2(p·r̂)r̂ − p,
//!   with p the direction from the box to a point ahead on the path, and a heading servo on F.

use crate::path::{dir, left, wrap, Path, Projection, Vec2};
use serde::{Deserialize, Serialize};

/// Which steering law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// The box's centre steered onto the path, bounded by the stable-pushing region.
    Curvature,
    /// Force Push's law (Heins and Schoellig, RA-L 2024) on the contact's offset.
    ForcePush,
    /// Igarashi's dipole field (ICRA 2010).
    Dipole,
}

impl Law {
    /// Its name, as in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Curvature => "curvature",
            Self::ForcePush => "force_push",
            Self::Dipole => "dipole",
        }
    }
}

/// Where the stable-pushing bound applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StableBound {
    /// Not at all.
    Off,
    /// Always: the curvature never leaves the region (a path tighter than it is cut).
    Strict,
    /// The region, widened to the curvature the path itself needs just ahead: the feedback and
    /// the dither stay in it, the path's own turn may exceed it (the box then slides).
    Path,
}

/// The laws' gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LawGains {
    /// Curvature law: the box's approach angle to the path is atan(k·e_y), per m.
    pub lateral_gain_per_m: f64,
    /// Curvature law: the largest approach angle, rad.
    pub max_approach_rad: f64,
    /// Curvature law: the path's direction is taken this far ahead of the box, m.
    pub preview_m: f64,
    /// Force Push: k_θ.
    pub fp_k_theta: f64,
    /// Force Push: k_y, rad per m of lateral error.
    pub fp_k_y_per_m: f64,
    /// Force Push and dipole: the heading servo, curvature per rad of heading error, 1/m.
    pub steer_per_m: f64,
    /// Dipole: the point ahead on the path the box is sent towards, m.
    pub dipole_lookahead_m: f64,
    /// The stable-pushing bound's margin: the fraction of the bumper's friction cone used.
    pub stable_margin: f64,
    /// With [`StableBound::Path`], the path's curvature is looked for this far ahead, m.
    pub bound_preview_m: f64,
}

impl Default for LawGains {
    fn default() -> Self {
        Self {
            lateral_gain_per_m: 2.0,
            max_approach_rad: 0.6,
            preview_m: 0.1,
            fp_k_theta: 0.3,
            fp_k_y_per_m: 1.0,
            steer_per_m: 3.0,
            dipole_lookahead_m: 0.5,
            stable_margin: 0.9,
            bound_preview_m: 0.3,
        }
    }
}

/// What a law sees.
#[derive(Debug, Clone, Copy)]
pub struct Situation<'a> {
    /// The axle midpoint, world, m.
    pub axle: Vec2,
    /// The robot's heading, rad.
    pub heading_rad: f64,
    /// Forward distance from the axle to the bumper line d, m.
    pub bumper_offset_m: f64,
    /// The box's centre ahead of the axle, d + a, m.
    pub lever_m: f64,
    /// The box's centre's lateral body coordinate (the contact's offset, left positive), m.
    pub offset_m: f64,
    /// The box's centre, world, m.
    pub box_centre: Vec2,
    /// Its projection onto the path.
    pub proj: Projection,
    /// The path.
    pub path: &'a Path,
    /// How much of the corrections to make, 0–1 (1: a confident estimate).
    pub caution: f64,
}

/// The curvature `law` asks for, 1/m, before any bound.
pub fn curvature(law: Law, g: &LawGains, s: &Situation) -> f64 {
    match law {
        Law::Curvature => point_curvature(
            s.heading_rad,
            s.path.heading_at(s.proj.s_m + g.preview_m),
            s.proj.lateral_m,
            s.caution * g.lateral_gain_per_m,
            g.max_approach_rad,
            s.lever_m,
            s.offset_m,
        ),
        Law::ForcePush => {
            let e_theta = wrap(s.heading_rad - s.proj.heading_rad);
            let theta_d = e_theta + s.offset_m.atan2(s.lever_m);
            let theta_p =
                (1.0 + g.fp_k_theta) * theta_d - s.caution * g.fp_k_y_per_m * s.proj.lateral_m;
            g.steer_per_m * wrap(theta_p - e_theta)
        }
        Law::Dipole => {
            let target = s.path.point_at(s.proj.s_m + g.dipole_lookahead_m);
            let to_target = target - s.box_centre;
            let p = if to_target.norm() > 1e-6 {
                to_target.normalize()
            } else {
                dir(s.proj.heading_rad)
            };
            let bumper = s.axle + dir(s.heading_rad) * s.bumper_offset_m;
            let r = bumper - s.box_centre;
            let r_hat = if r.norm() > 1e-6 {
                r.normalize()
            } else {
                -dir(s.heading_rad)
            };
            let f = r_hat * (2.0 * p.dot(&r_hat)) - p;
            g.steer_per_m * wrap(f.y.atan2(f.x) - s.heading_rad)
        }
    }
}

/// The curvature that sends a point at body (`lever_m`, `offset_m`) towards a line or path of
/// direction `path_heading_rad` from `lateral_m` to its left, at the approach angle
/// atan(`gain`·e) (at most `max_approach_rad`): the point's direction of motion is
/// ψ = heading + atan(κ·L/(1 − κ·y)), so κ = tan δ/(L + y·tan δ) with δ = ψ_wanted − heading.
pub fn point_curvature(
    heading_rad: f64,
    path_heading_rad: f64,
    lateral_m: f64,
    gain_per_m: f64,
    max_approach_rad: f64,
    lever_m: f64,
    offset_m: f64,
) -> f64 {
    let approach = (gain_per_m * lateral_m)
        .atan()
        .clamp(-max_approach_rad, max_approach_rad);
    let delta = wrap(path_heading_rad - approach - heading_rad).clamp(-1.4, 1.4);
    let t = delta.tan();
    let den = lever_m + offset_m * t;
    t / den.max(0.5 * lever_m)
}

/// Lynch and Mason's stable-pushing region for a flush face, as bounds on the robot's curvature
/// (lower, upper), 1/m: the box's centre at body (L, y) moves at the angle atan(κ·L/(1 − κ·y))
/// to the bumper's normal, and its floor friction then asks the bumper for that ratio of
/// tangential to normal force; within `bumper_mu` the bumper holds it (the face stays flush and
/// does not slide), beyond it the box slides outwards along the bumper.
pub fn stable_curvature_bounds(lever_m: f64, offset_m: f64, bumper_mu: f64) -> (f64, f64) {
    // κL/(1 − κy) ≤ μ ⇔ κ ≤ μ/(L + μy) for κ > 0; for κ < 0, |κ| ≤ μ/(L − μy).
    let up = bumper_mu / (lever_m + bumper_mu * offset_m).max(0.05);
    let down = bumper_mu / (lever_m - bumper_mu * offset_m).max(0.05);
    (-down, up)
}

/// The robot's curvature at which a point `lever_m` ahead of its axle moves on a circle of
/// curvature `box_per_m`: the axle's circle has the radius √(R² − L²).
pub fn robot_curvature_for(box_per_m: f64, lever_m: f64) -> f64 {
    let r = 1.0 / box_per_m.abs().max(1e-9);
    if r <= lever_m * 1.05 {
        return box_per_m.signum() * 1.0 / (0.3 * lever_m);
    }
    box_per_m.signum() / (r * r - lever_m * lever_m).sqrt()
}

/// `kappa` held to `bound` for the situation: the stable region of a box of centre (L, y) on a
/// bumper of friction `bumper_mu` (times the margin), widened with [`StableBound::Path`] to what
/// the path needs over the next `bound_preview_m`.
pub fn bound_curvature(
    kappa: f64,
    bound: StableBound,
    g: &LawGains,
    s: &Situation,
    bumper_mu: f64,
) -> f64 {
    let (lo, hi) = stable_curvature_bounds(s.lever_m, s.offset_m, g.stable_margin * bumper_mu);
    match bound {
        StableBound::Off => kappa,
        StableBound::Strict => kappa.clamp(lo, hi),
        StableBound::Path => {
            let need = robot_curvature_for(
                s.path
                    .peak_curvature(s.proj.s_m, s.proj.s_m + g.bound_preview_m),
                s.lever_m,
            );
            // The region's width around what the path needs: the feedback and the dither stay
            // as far from the path's own turn as they may from a straight push.
            kappa.clamp(lo.min(need + lo), hi.max(need + hi))
        }
    }
}

/// Of a box's footprint: the mean squared distance of its points from its centre, per half-depth
/// squared (a square footprint; the estimator's `RHO2_PER_DEPTH2`).
pub const RHO2_PER_DEPTH2: f64 = 0.5855;

/// How far a flush box's centre of pressure moves along the bumper per unit of curve factor
/// λ = ω/(v − ω·y), m²: T(a) = a·(d + a) + ρ², the lateral force's lever a and the floor torque
/// (estimator/ESTIMATOR.md, "The box on a curve"). The contact reads y_c = y₀ − λ·T(a), y₀ the
/// box's centre line.
pub fn cop_lever_m2(bumper_offset_m: f64, depth_m: f64) -> f64 {
    depth_m * (bumper_offset_m + depth_m) + RHO2_PER_DEPTH2 * depth_m * depth_m
}

/// The box's centre of a robot at `axle`, heading `heading_rad`, touching at lateral body `offset_m`
/// with a box of centre `lever_m` ahead of the axle.
pub fn box_centre(axle: Vec2, heading_rad: f64, lever_m: f64, offset_m: f64) -> Vec2 {
    axle + dir(heading_rad) * lever_m + left(heading_rad) * offset_m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_point_law_turns_towards_the_path_and_holds_a_point_on_an_arc() {
        // A point 0.1 m right of a straight path turns the robot left.
        let k = point_curvature(0.0, 0.0, -0.1, 2.0, 0.6, 0.35, 0.0);
        assert!(k > 0.0, "{k}");
        // On the path, the robot heading atan(κL) outside an arc of curvature κ: the point
        // moves along the arc's tangent, so the law asks for about κ.
        let (kp, l) = (0.5_f64, 0.35_f64);
        let heading = -(kp * l).asin();
        let k = point_curvature(heading, 0.0, 0.0, 2.0, 0.6, l, 0.0);
        // The exact steady state: κ = tan(asin(κL))/L.
        assert!((k - (kp * l).asin().tan() / l).abs() < 1e-12, "{k}");
    }

    #[test]
    fn the_stable_region_narrows_for_a_deep_box_and_on_the_boxs_side() {
        let (lo, hi) = stable_curvature_bounds(0.25, 0.0, 0.3);
        assert!((hi - 1.2).abs() < 1e-12 && (lo + 1.2).abs() < 1e-12);
        let (_, deep) = stable_curvature_bounds(0.5, 0.0, 0.3);
        assert!(deep < hi);
        // A box on the left: turning left (towards it) is tighter than turning right.
        let (lo, hi) = stable_curvature_bounds(0.3, 0.1, 0.3);
        assert!(hi < -lo, "{lo} {hi}");
    }
}
