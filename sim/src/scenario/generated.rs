//! The generated sets: scenarios drawn from a seed, uniformly over stated ranges ([`RANGES`]).
//!
//! A [`Generated`] scenario is one draw: the [`Motion`] it exercises (a straight push, a box met
//! on a constant arc, an S-curve, a slide that the bumper's friction causes, a creep that it does
//! not, a box that bears on one corner, free motion), a robot, a box and a path, each quantity
//! uniform over its range, from its own seed. [`generate`] makes one; [`held_out`] is the
//! **held-out set** ([`ScenarioSet::HeldOut`], [`HELD_OUT_FIRST_SEED`] on) and
//! [`tuning_ensemble`] draws **tuning** scenarios with the same generator from other seeds
//! ([`TUNING_FIRST_SEED`] on). Neither range of seeds was used before this generator existed
//! (tuning 1–99, validation 101–103, the ensemble bench 1001–2000).
//!
//! The held-out set is scored once per release and never looked at to choose a model; nobody
//! clones a tuning scenario from one of its draws (docs/decisions/0002). The registry does not
//! list generated scenarios: they are found by seed, not by name.

use super::builders::{arc, boxed, s_curve, straight_with};
use super::{ObjectPlan, Profile, Robot, Scenario, ScenarioKind, ScenarioSet};
use crate::plant::ObjectSpec;
use crate::rng::Rng;

/// What a generated scenario exercises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// A straight push (worn, kt or field robot).
    Straight,
    /// A box met on a constant arc: its depth is never seen.
    Arc,
    /// A push through an S-curve (met before the first turn).
    SCurve,
    /// A box on a tight arc and a slippery bumper: it slides along the bumper because the bumper
    /// cannot hold the lateral force.
    Slide,
    /// A straight push on a floor that falls sideways, with a bumper face that gives way below its
    /// friction limit (rollers, a soft cover): the box creeps along the bumper while the lateral
    /// force stays far below `μ_b·N`.
    Creep,
    /// A deep, narrow box met on a tight arc: its centre of pressure would need to be past the
    /// edge of its face, so it bears on one corner.
    Corner,
    /// Free motion, no box: hard accelerations, turns, spins, reversing.
    Free,
}

impl Motion {
    /// Every motion, in the order the sets list them.
    pub const ALL: [Motion; 7] = [
        Self::Straight,
        Self::Arc,
        Self::SCurve,
        Self::Slide,
        Self::Creep,
        Self::Corner,
        Self::Free,
    ];

    /// Lower-case name (`straight`, `arc`, `s_curve`, `slide`, `creep`, `corner`, `free`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Straight => "straight",
            Self::Arc => "arc",
            Self::SCurve => "s_curve",
            Self::Slide => "slide",
            Self::Creep => "creep",
            Self::Corner => "corner",
            Self::Free => "free",
        }
    }

    /// The robots this motion is drawn on (uniformly).
    pub fn robots(self) -> &'static [&'static str] {
        match self {
            Self::Straight => &["worn", "kt", "field"],
            _ => &["worn", "field"],
        }
    }

    /// How many draws of this motion the held-out set holds.
    pub fn held_out_count(self) -> u64 {
        match self {
            Self::Straight | Self::Arc => 8,
            Self::SCurve | Self::Slide | Self::Creep | Self::Corner => 4,
            Self::Free => 2,
        }
    }
}

/// A closed range, drawn uniformly.
pub type Range = (f64, f64);

/// The ranges every draw is uniform over. A motion narrows some of them (`slide_*`, `creep_*`,
/// `corner_*`) where its physics needs it; the rest apply to every motion with a box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ranges {
    /// The box's half-depth, m (the lab's boxes, issue "real objects").
    pub depth_m: Range,
    /// The width of its face on the bumper, m.
    pub width_m: Range,
    /// Its mass, kg.
    pub mass_kg: Range,
    /// Its floor friction coefficient.
    pub floor_mu: Range,
    /// The bumper's friction coefficient against it.
    pub bumper_mu: Range,
    /// Where its face's centre line meets the bumper, from the left wheel, m.
    pub from_left_m: Range,
    /// The push speed, m/s.
    pub speed_m_s: Range,
    /// The radius of arcs and S-curves (either side for arcs), m.
    pub radius_m: Range,
    /// When a box met on an arc is met (the arc is constant from 3.5 s), s.
    pub arc_contact_t_s: Range,
    /// When a box is met on a straight run or before an S-curve's first turn, s.
    pub straight_contact_t_s: Range,
    /// Slides: the arc's radius, m.
    pub slide_radius_m: Range,
    /// Slides: the bumper's friction (a plastic face).
    pub slide_bumper_mu: Range,
    /// Slides: how much more lateral force than the bumper holds the box asks for, per unit push
    /// (the quasi-static excess λ·(d + a) − μ_b; 0.1 slides at about 20 mm/s).
    pub slide_excess: Range,
    /// Slides: the face's width, m (narrower than the other boxes, so that the box slides
    /// across the bumper before it overhangs its end).
    pub slide_width_m: Range,
    /// Slides: the half-depth, m (deep enough to need more than the bumper holds).
    pub slide_depth_m: Range,
    /// Creeps: the floor's sideways grade (its sign drawn too).
    pub creep_grade: Range,
    /// Creeps: how far the bumper face gives way, m/s per N of tangential load at a corner.
    pub creep_m_s_per_n: Range,
    /// Corners: the half-depth, m.
    pub corner_depth_m: Range,
    /// Corners: the face's width, m.
    pub corner_width_m: Range,
    /// Corners: the arc's radius, m.
    pub corner_radius_m: Range,
    /// Corners: the push speed, m/s.
    pub corner_speed_m_s: Range,
}

/// The stated ranges of the generated sets.
pub const RANGES: Ranges = Ranges {
    depth_m: (0.05, 0.3),
    width_m: (0.15, 0.35),
    mass_kg: (2.0, 6.0),
    floor_mu: (0.3, 0.5),
    bumper_mu: (0.25, 0.45),
    from_left_m: (0.08, 0.30),
    speed_m_s: (0.2, 0.35),
    radius_m: (1.2, 3.0),
    arc_contact_t_s: (4.5, 6.0),
    straight_contact_t_s: (3.0, 3.8),
    slide_radius_m: (1.0, 1.6),
    slide_bumper_mu: (0.2, 0.3),
    slide_excess: (0.03, 0.12),
    slide_width_m: (0.15, 0.25),
    slide_depth_m: (0.12, 0.3),
    creep_grade: (0.01, 0.03),
    creep_m_s_per_n: (0.1, 0.5),
    corner_depth_m: (0.22, 0.3),
    corner_width_m: (0.15, 0.3),
    corner_radius_m: (1.2, 1.7),
    corner_speed_m_s: (0.2, 0.3),
};

/// The first seed of the held-out set (one seed per draw, in [`Motion::ALL`] order).
pub const HELD_OUT_FIRST_SEED: u64 = 60_001;
/// The first seed of the generated tuning ensemble.
pub const TUNING_FIRST_SEED: u64 = 40_001;
/// The seed of the calibration runs and centred pushes behind the generated sets' calibrated
/// configs: a lab calibrates each robot once, not before every push.
pub const CALIBRATION_SEED: u64 = 60_000;

/// Everything a draw chose, for the tables.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Drawn {
    /// Half-depth, m (0 without a box).
    pub depth_m: f64,
    /// Face width, m.
    pub width_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor μ.
    pub floor_mu: f64,
    /// Bumper μ.
    pub bumper_mu: f64,
    /// Where the face's centre line meets the bumper, from the left wheel, m.
    pub from_left_m: f64,
    /// Push speed, m/s.
    pub speed_m_s: f64,
    /// Signed radius (positive turns left), m; 0 on a straight run.
    pub radius_m: f64,
    /// The floor's sideways grade (creeps), 1.
    pub grade: f64,
    /// The bumper's creep, m/s per N (creeps).
    pub creep_m_s_per_n: f64,
}

/// One generated scenario.
#[derive(Debug, Clone)]
pub struct Generated {
    /// `<motion>_<seed>`, e.g. `arc_60009`.
    pub id: String,
    /// Its seed: the draw's, and the simulator's for its run.
    pub seed: u64,
    /// The set it belongs to.
    pub set: ScenarioSet,
    /// What it exercises.
    pub motion: Motion,
    /// Its kind, as the registry's scenarios have one (the field robot's curves are
    /// `FieldCurve`, the kt robot's straight pushes `TorqueConstant`, …).
    pub kind: ScenarioKind,
    /// The calibration run of its robot (run with [`CALIBRATION_SEED`]); `None` without a box.
    pub calibration: Option<&'static str>,
    /// What was drawn.
    pub drawn: Drawn,
    /// The scenario (its `name` is the motion's, `generated_<motion>`).
    pub scenario: Scenario,
}

/// Uniform on `r`.
fn draw(rng: &mut Rng, r: Range) -> f64 {
    r.0 + (r.1 - r.0) * rng.uniform()
}

fn robot(name: &str) -> Robot {
    match name {
        "kt" => Robot::kt(),
        "field" => Robot::field(),
        _ => Robot::worn(),
    }
}

fn calibration_of(robot: &str) -> &'static str {
    match robot {
        "kt" => "kt_calibration",
        "field" => "field_calibration",
        _ => "calibration",
    }
}

/// The scenario name of a motion's draws.
fn scenario_name(motion: Motion) -> &'static str {
    match motion {
        Motion::Straight => "generated_straight",
        Motion::Arc => "generated_arc",
        Motion::SCurve => "generated_s_curve",
        Motion::Slide => "generated_slide",
        Motion::Creep => "generated_creep",
        Motion::Corner => "generated_corner",
        Motion::Free => "generated_free",
    }
}

/// The registry kind of a draw.
fn kind_of(motion: Motion, robot: &str) -> ScenarioKind {
    use ScenarioKind as K;
    match (motion, robot) {
        (Motion::Straight, "kt") => K::TorqueConstant,
        (Motion::Straight, "field") => K::FieldStraight,
        (Motion::Straight, _) => K::Straight,
        (Motion::Arc | Motion::SCurve, "field") => K::FieldCurve,
        (Motion::Arc, _) => K::Arc,
        (Motion::SCurve, _) => K::SCurve,
        (Motion::Slide, _) => K::Slide,
        (Motion::Creep, _) => K::Creep,
        (Motion::Corner, _) => K::Corner,
        (Motion::Free, _) => K::FreeMotion,
    }
}

/// Draw one scenario of `motion` from `seed`, for `set`.
pub fn generate(motion: Motion, seed: u64, set: ScenarioSet) -> Generated {
    // The draw has its own stream; the simulator's noise comes from the same seed's others.
    let mut rng = Rng::new(seed, 0x6E4E_5A7E);
    let robots = motion.robots();
    let robot_name = robots[(rng.uniform() * robots.len() as f64) as usize % robots.len()];
    let r = RANGES;
    let name = scenario_name(motion);
    let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let mut d = Drawn {
        depth_m: draw(&mut rng, r.depth_m),
        width_m: draw(&mut rng, r.width_m),
        mass_kg: draw(&mut rng, r.mass_kg),
        floor_mu: draw(&mut rng, r.floor_mu),
        bumper_mu: draw(&mut rng, r.bumper_mu),
        from_left_m: draw(&mut rng, r.from_left_m),
        speed_m_s: draw(&mut rng, r.speed_m_s),
        radius_m: side * draw(&mut rng, r.radius_m),
        grade: 0.0,
        creep_m_s_per_n: 0.0,
    };
    let plan = |d: &Drawn, t: f64| -> ObjectPlan {
        boxed(
            d.from_left_m,
            t,
            d.mass_kg,
            d.floor_mu,
            d.depth_m,
            d.width_m,
        )
    };
    let mut s = match motion {
        Motion::Straight => {
            d.radius_m = 0.0;
            let t = draw(&mut rng, r.straight_contact_t_s);
            straight_with(name, d.speed_m_s, 12.0, plan(&d, t))
        }
        Motion::Arc => {
            // Boxes the bumper holds flush (the slides and the corners are their own motions):
            // redrawn until the lateral force is under the bumper's friction and the centre of
            // pressure inside the face (rejection keeps the draw uniform over those).
            while !Load::of(&d, d.radius_m).held() {
                d.depth_m = draw(&mut rng, r.depth_m);
                d.width_m = draw(&mut rng, r.width_m);
                d.bumper_mu = draw(&mut rng, r.bumper_mu);
                d.radius_m = side * draw(&mut rng, r.radius_m);
            }
            let t = draw(&mut rng, r.arc_contact_t_s);
            arc(name, d.speed_m_s, d.radius_m, plan(&d, t))
        }
        Motion::SCurve => {
            d.radius_m = d.radius_m.abs();
            // Held flush through both turns (see Arc).
            while !(Load::of(&d, d.radius_m).held() && Load::of(&d, -d.radius_m).held()) {
                d.depth_m = draw(&mut rng, r.depth_m);
                d.width_m = draw(&mut rng, r.width_m);
                d.bumper_mu = draw(&mut rng, r.bumper_mu);
                d.radius_m = draw(&mut rng, r.radius_m);
            }
            let t = draw(&mut rng, r.straight_contact_t_s);
            s_curve(name, d.speed_m_s, d.radius_m, plan(&d, t))
        }
        Motion::Slide => {
            // Uniform over the boxes that need more lateral force than the bumper holds (by
            // `slide_excess`), with a face that stays flush while it slides (rejection keeps the
            // draw uniform there).
            // A box slides towards the outside of the curve: it is met on the inner half of
            // the `from_left_m` range, so that it slides across the bumper, not off its end.
            let (lo, hi) = r.from_left_m;
            let mid = 0.5 * (lo + hi);
            let inner = if side > 0.0 { (lo, mid) } else { (mid, hi) };
            loop {
                d.from_left_m = draw(&mut rng, inner);
                d.radius_m = side * draw(&mut rng, r.slide_radius_m);
                d.bumper_mu = draw(&mut rng, r.slide_bumper_mu);
                d.depth_m = draw(&mut rng, r.slide_depth_m);
                d.width_m = draw(&mut rng, r.slide_width_m);
                let load = Load::of(&d, d.radius_m);
                let excess = load.lateral - d.bumper_mu;
                if (r.slide_excess.0..=r.slide_excess.1).contains(&excess)
                    && load.cop_offset_m < 0.8 * load.half_width_m
                {
                    break;
                }
            }
            let t = draw(&mut rng, r.arc_contact_t_s);
            arc(name, d.speed_m_s, d.radius_m, plan(&d, t)).lossy()
        }
        Motion::Creep => {
            d.radius_m = 0.0;
            d.grade = draw(&mut rng, r.creep_grade);
            d.creep_m_s_per_n = draw(&mut rng, r.creep_m_s_per_n);
            // The box falls towards world −y (to the robot's right, from_left growing) on a
            // positive grade: towards the side with more bumper left.
            let centre_m = 0.5 * Robot::worn().nominal.track_width_m;
            if d.from_left_m > centre_m {
                d.grade = -d.grade;
            }
            let t = draw(&mut rng, r.straight_contact_t_s);
            let mut s = straight_with(name, d.speed_m_s, 12.0, plan(&d, t)).lossy();
            s.contact.floor_grade_y = d.grade;
            s.contact.bumper_creep_m_s_per_n = d.creep_m_s_per_n;
            s
        }
        Motion::Corner => {
            // Uniform over the boxes whose flush centre of pressure would sit past the edge of
            // their face.
            loop {
                d.depth_m = draw(&mut rng, r.corner_depth_m);
                d.width_m = draw(&mut rng, r.corner_width_m);
                d.radius_m = side * draw(&mut rng, r.corner_radius_m);
                let load = Load::of(&d, d.radius_m);
                if load.cop_offset_m > 1.1 * load.half_width_m {
                    break;
                }
            }
            d.speed_m_s = draw(&mut rng, r.corner_speed_m_s);
            let t = draw(&mut rng, r.arc_contact_t_s);
            arc(name, d.speed_m_s, d.radius_m, plan(&d, t))
        }
        Motion::Free => {
            d = Drawn::default();
            free_motion(name, &mut rng)
        }
    };
    s.contact.bumper_friction = d.bumper_mu;
    let s = s.with_robot(robot(robot_name));
    let has_box = !s.objects.is_empty();
    Generated {
        id: format!("{}_{seed}", motion.name()),
        seed,
        set,
        motion,
        kind: kind_of(motion, robot_name),
        calibration: has_box.then(|| calibration_of(robot_name)),
        drawn: d,
        scenario: s,
    }
}

/// What a box met on a curve of signed radius `radius_m` asks of the bumper, quasi-statically
/// (docs/physics.md §4): the lateral force per unit push, λ·(d + a) with λ = 1/(R − y_c), and how
/// far its centre of pressure sits from the face's centre line, λ·(a·(d + a) + ρ²) (ρ the
/// footprint's mean distance from its centre, [`ObjectSpec::pressure_radius_m`]). Only what the
/// generator sorts draws by; the simulator's physics decides what happens.
struct Load {
    lateral: f64,
    cop_offset_m: f64,
    half_width_m: f64,
    bumper_mu: f64,
}

impl Load {
    fn of(d: &Drawn, radius_m: f64) -> Self {
        let nominal = Robot::worn().nominal;
        let y_c = 0.5 * nominal.track_width_m - d.from_left_m;
        let lambda = (1.0 / (radius_m - y_c)).abs();
        let spec = ObjectSpec {
            mass_kg: d.mass_kg,
            floor_mu: d.floor_mu,
            half_depth_m: d.depth_m,
            half_width_m: 0.5 * d.width_m,
            yaw_inertia_kg_m2: 1.0,
            world_x_m: 0.0,
            world_y_m: 0.0,
            heading_rad: 0.0,
        };
        let rho = spec.pressure_radius_m();
        let lever_m = nominal.bumper_offset_m + d.depth_m;
        Self {
            lateral: lambda * lever_m,
            cop_offset_m: lambda * (d.depth_m * lever_m + rho * rho),
            half_width_m: 0.5 * d.width_m,
            bumper_mu: d.bumper_mu,
        }
    }

    /// Held flush: the lateral force 0.02 under the bumper's friction, the centre of pressure
    /// within 90 % of the half-width.
    fn held(&self) -> bool {
        self.lateral < self.bumper_mu - 0.02 && self.cop_offset_m < 0.9 * self.half_width_m
    }
}

/// Free motion: rest, then ten moves to a random (v, ω) in −0.4…0.7 m/s × ±2 rad/s, each ramped
/// in 0.4–0.7 s or, where that would be harder, at peak accelerations of 2 m/s² and 8 rad/s²
/// (the calibration manoeuvre's), and held 0.3–0.9 s; rest: about 15 s.
fn free_motion(name: &'static str, rng: &mut Rng) -> Scenario {
    let mut keys = vec![(0.0, 0.0, 0.0), (0.5, 0.0, 0.0)];
    let mut t = 0.5;
    let (mut v0, mut w0) = (0.0f64, 0.0f64);
    for _ in 0..10 {
        let v = draw(rng, (-0.4, 0.7));
        let w = draw(rng, (-2.0, 2.0));
        // A smoothstep ramp of Δ over T peaks at 1.5·Δ/T.
        let ramp = draw(rng, (0.4, 0.7))
            .max(1.5 * (v - v0).abs() / 2.0)
            .max(1.5 * (w - w0).abs() / 8.0);
        (v0, w0) = (v, w);
        t += ramp;
        keys.push((t, v, w));
        t += draw(rng, (0.3, 0.9));
        keys.push((t, v, w));
    }
    t += (1.5 * v0.abs() / 2.0).max(1.5 * w0.abs() / 8.0).max(0.8);
    keys.push((t, 0.0, 0.0));
    let duration_s = (t + 1.0).max(8.0);
    let mut s = Scenario::base(name, duration_s, Profile::new(&keys), vec![]);
    s.stream.corrupt_prob = 0.0005;
    s
}

/// The held-out set: [`Motion::held_out_count`] draws of each motion, seeds
/// [`HELD_OUT_FIRST_SEED`] on, in [`Motion::ALL`] order.
pub fn held_out() -> Vec<Generated> {
    let mut seed = HELD_OUT_FIRST_SEED;
    let mut v = Vec::new();
    for m in Motion::ALL {
        for _ in 0..m.held_out_count() {
            v.push(generate(m, seed, ScenarioSet::HeldOut));
            seed += 1;
        }
    }
    v
}

/// A tuning ensemble from the same generator: `per_motion` draws of each motion in `motions`,
/// seeds [`TUNING_FIRST_SEED`] on (each motion its own block of 1000 seeds).
pub fn tuning_ensemble(motions: &[Motion], per_motion: u64) -> Vec<Generated> {
    let mut v = Vec::new();
    for &m in motions {
        let block = Motion::ALL.iter().position(|&x| x == m).unwrap_or(0) as u64;
        for i in 0..per_motion.min(1000) {
            v.push(generate(
                m,
                TUNING_FIRST_SEED + 1000 * block + i,
                ScenarioSet::Tuning,
            ));
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_held_out_set_is_drawn_within_its_ranges_from_new_seeds() {
        let set = held_out();
        let expected: u64 = Motion::ALL.iter().map(|m| m.held_out_count()).sum();
        assert_eq!(set.len() as u64, expected);
        let r = RANGES;
        let within = |v: f64, (lo, hi): Range| (lo - 1e-12..=hi + 1e-12).contains(&v);
        for g in &set {
            assert_eq!(g.set, ScenarioSet::HeldOut);
            // Not a seed of the tuning set, the validation set or the ensemble bench.
            assert!(g.seed >= HELD_OUT_FIRST_SEED, "{}", g.id);
            assert_eq!(g.scenario.profile.at(0.0), (0.0, 0.0, 0.0, 0.0));
            if g.motion == Motion::Free {
                assert!(g.scenario.objects.is_empty() && g.calibration.is_none());
                continue;
            }
            let d = g.drawn;
            let o = g.scenario.objects[0];
            assert_eq!(
                (o.depth_m, o.width_m, o.mass_kg),
                (d.depth_m, d.width_m, d.mass_kg)
            );
            assert!(within(d.depth_m, r.depth_m), "{}: depth", g.id);
            assert!(within(d.width_m, r.width_m), "{}: width", g.id);
            assert!(within(d.mass_kg, r.mass_kg) && within(d.floor_mu, r.floor_mu));
            assert!(within(d.from_left_m, r.from_left_m));
            assert!(o.contact_t_s >= 3.0, "{}: free motion first", g.id);
            assert_eq!(g.scenario.contact.bumper_friction, d.bumper_mu);
            match g.motion {
                Motion::Slide => {
                    assert!(within(d.bumper_mu, r.slide_bumper_mu));
                    assert!(within(d.width_m, r.slide_width_m));
                }
                _ => assert!(within(d.bumper_mu, r.bumper_mu)),
            }
            match g.motion {
                Motion::Creep => {
                    assert!(within(d.grade.abs(), r.creep_grade));
                    assert_eq!(g.scenario.contact.floor_grade_y, d.grade);
                    assert!(g.scenario.contact.bumper_creep_m_s_per_n > 0.0);
                }
                _ => {
                    assert_eq!(g.scenario.contact.floor_grade_y, 0.0);
                    assert_eq!(g.scenario.contact.bumper_creep_m_s_per_n, 0.0);
                }
            }
            assert!(g.calibration.is_some());
        }
        // The ids are unique, and the same seed draws the same scenario.
        let ids: std::collections::BTreeSet<_> = set.iter().map(|g| g.id.clone()).collect();
        assert_eq!(ids.len(), set.len());
        let again = generate(set[3].motion, set[3].seed, ScenarioSet::HeldOut);
        assert_eq!(again.scenario, set[3].scenario);
    }

    #[test]
    fn the_tuning_ensemble_shares_no_seed_with_the_held_out_set() {
        let held: std::collections::BTreeSet<u64> = held_out().iter().map(|g| g.seed).collect();
        for g in tuning_ensemble(&Motion::ALL, 20) {
            assert_eq!(g.set, ScenarioSet::Tuning);
            assert!(!held.contains(&g.seed), "{}", g.id);
        }
    }

    #[test]
    fn the_draws_spread_over_their_ranges() {
        // Uniform draws: over 200 arcs the depths reach both ends of their range, and the
        // radius takes both signs.
        let arcs = tuning_ensemble(&[Motion::Arc], 200);
        let depths: Vec<f64> = arcs.iter().map(|g| g.drawn.depth_m).collect();
        let (lo, hi) = RANGES.depth_m;
        let span = hi - lo;
        assert!(depths.iter().any(|&a| a < lo + 0.1 * span));
        assert!(depths.iter().any(|&a| a > hi - 0.1 * span));
        let mean = depths.iter().sum::<f64>() / depths.len() as f64;
        assert!((mean - 0.5 * (lo + hi)).abs() < 0.1 * span, "mean {mean}");
        assert!(arcs.iter().any(|g| g.drawn.radius_m > 0.0));
        assert!(arcs.iter().any(|g| g.drawn.radius_m < 0.0));
    }
}
