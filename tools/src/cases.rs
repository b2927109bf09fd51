//! The scored cases of each set, registered or generated, in one shape ([`Case`]).
//!
//! A registered scenario ([`cpe_sim::scenario::REGISTRY`]) is run on its set's seeds and
//! calibrated on the same seed; a generated one ([`cpe_sim::scenario::generated`]) is run on its
//! own seed and calibrated once per robot on [`generated::CALIBRATION_SEED`]. The accuracy bench
//! and the tuning programs both list their cases here, so both read a set the same way.

use cpe_sim::scenario::generated::{self, Generated, Motion};
use cpe_sim::scenario::{Scenario, ScenarioKind, ScenarioSet, REGISTRY, VALIDATION_SEEDS};

/// One scored case: a scenario, the seeds it is run on, and how its robot is calibrated.
#[derive(Debug, Clone)]
pub struct Case {
    /// The registry name, or the generated id (`arc_60009`).
    pub id: String,
    /// Its set.
    pub set: ScenarioSet,
    /// What it exercises.
    pub kind: ScenarioKind,
    /// What a generated case draws (`None` for a registered one).
    pub motion: Option<Motion>,
    /// The calibration run of its robot, if it has one.
    pub calibration: Option<&'static str>,
    /// The seed that calibration is run with: `None` for each run's own seed.
    pub calibration_seed: Option<u64>,
    /// The seeds it is run on.
    pub seeds: Vec<u64>,
    /// The scenario.
    pub scenario: Scenario,
    /// What it is for, one line.
    pub about: String,
}

impl Case {
    /// The half-depth of its boxes, if they all have the same one (a told box's depth).
    pub fn box_depth_m(&self) -> Option<f64> {
        let depths: Vec<f64> = self.scenario.objects.iter().map(|o| o.depth_m).collect();
        match depths.first() {
            Some(&a) if depths.iter().all(|&d| d == a) => Some(a),
            _ => None,
        }
    }

    /// The face width of its boxes, if they all have the same one.
    pub fn box_width_m(&self) -> Option<f64> {
        let widths: Vec<f64> = self.scenario.objects.iter().map(|o| o.width_m).collect();
        match widths.first() {
            Some(&b) if widths.iter().all(|&w| w == b) => Some(b),
            _ => None,
        }
    }

    /// The seed calibration is run with for a run on `seed`.
    pub fn calibration_seed_for(&self, seed: u64) -> u64 {
        self.calibration_seed.unwrap_or(seed)
    }
}

/// A set's name on the command line and in the results (`tuning`, `validation`, `held_out`,
/// `calibration`).
pub fn set_name(set: ScenarioSet) -> &'static str {
    match set {
        ScenarioSet::Tuning => "tuning",
        ScenarioSet::Validation => "validation",
        ScenarioSet::HeldOut => "held_out",
        ScenarioSet::Calibration => "calibration",
    }
}

/// `validation`, `held_out`, `tuning`, `all` (the three), or a comma-separated list of them.
pub fn parse_sets(text: &str) -> Result<Vec<ScenarioSet>, String> {
    let mut sets = Vec::new();
    for part in text.split(',').map(str::trim) {
        let add: &[ScenarioSet] = match part {
            "validation" => &[ScenarioSet::Validation],
            "held_out" => &[ScenarioSet::HeldOut],
            "tuning" => &[ScenarioSet::Tuning],
            "all" => &[
                ScenarioSet::Validation,
                ScenarioSet::HeldOut,
                ScenarioSet::Tuning,
            ],
            other => {
                return Err(format!(
                    "validation, held_out, tuning or all (or a comma-separated list), not {other:?}"
                ))
            }
        };
        for s in add {
            if !sets.contains(s) {
                sets.push(*s);
            }
        }
    }
    Ok(sets)
}

/// The registered scenarios of `set` (tuning or validation), each on `seeds` or, if `None`, its
/// set's default seeds (validation: [`VALIDATION_SEEDS`]; tuning: seed 1).
pub fn registered(set: ScenarioSet, seeds: Option<&[u64]>) -> Vec<Case> {
    REGISTRY
        .iter()
        .filter(|e| e.set == set)
        .map(|e| Case {
            id: e.name.to_owned(),
            set: e.set,
            kind: e.kind,
            motion: None,
            calibration: e.calibration,
            calibration_seed: None,
            seeds: seeds.map_or_else(
                || match set {
                    ScenarioSet::Validation => VALIDATION_SEEDS.to_vec(),
                    _ => vec![1],
                },
                <[u64]>::to_vec,
            ),
            scenario: (e.build)(e.name),
            about: e.about.to_owned(),
        })
        .collect()
}

/// A generated scenario as a case: its own seed, its robot calibrated on
/// [`generated::CALIBRATION_SEED`].
pub fn from_generated(g: Generated) -> Case {
    let d = g.drawn;
    let about = match g.motion {
        Motion::Free => format!("generated free motion, {} robot", g.scenario.robot),
        _ => format!(
            "generated {}: {} robot, half-depth {:.3} m, width {:.3} m, {:.1} kg, μ {:.2}, \
             bumper μ {:.2}, at {:.3} m, {:.2} m/s, R {:.2} m{}",
            g.motion.name(),
            g.scenario.robot,
            d.depth_m,
            d.width_m,
            d.mass_kg,
            d.floor_mu,
            d.bumper_mu,
            d.from_left_m,
            d.speed_m_s,
            d.radius_m,
            if g.motion == Motion::Creep {
                format!(
                    ", grade {:.3}, creep {:.2} m/(s·N)",
                    d.grade, d.creep_m_s_per_n
                )
            } else {
                String::new()
            }
        ),
    };
    Case {
        id: g.id,
        set: g.set,
        kind: g.kind,
        motion: Some(g.motion),
        calibration: g.calibration,
        calibration_seed: Some(generated::CALIBRATION_SEED),
        seeds: vec![g.seed],
        scenario: g.scenario,
        about,
    }
}

/// The generated held-out set ([`generated::held_out`]), as cases.
pub fn held_out() -> Vec<Case> {
    generated::held_out()
        .into_iter()
        .map(from_generated)
        .collect()
}

/// The cases of `set`: registered ones for tuning and validation (on `seeds`, if given), the
/// generated set for held-out.
pub fn of_set(set: ScenarioSet, seeds: Option<&[u64]>) -> Vec<Case> {
    match set {
        ScenarioSet::HeldOut => held_out(),
        other => registered(other, seeds),
    }
}

/// `motion:count,…` (`creep:4,corner:6`): a generated tuning ensemble
/// ([`generated::tuning_ensemble`]), `count` draws of each motion named.
pub fn parse_generated_tuning(text: &str) -> Result<Vec<Case>, String> {
    let mut cases = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, count) = part
            .split_once(':')
            .ok_or_else(|| format!("motion:count, not {part:?}"))?;
        let motion = Motion::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = Motion::ALL.iter().map(|m| m.name()).collect();
                format!("no motion {name:?}; there are {}", names.join(", "))
            })?;
        let count: u64 = count
            .parse()
            .map_err(|_| format!("{part:?}: a count of draws"))?;
        cases.extend(
            generated::tuning_ensemble(&[motion], count)
                .into_iter()
                .map(from_generated),
        );
    }
    Ok(cases)
}
