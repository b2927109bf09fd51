//! `cpe-estimator calibrate` against the simulator's calibration runs: it recovers a simulated
//! robot's true parameters (read from the simulator's own `Robot` types, never from the
//! estimator) within the standard errors it reports, refuses runs that do not excite a
//! parameter, and its config improves the contact estimate on a validation push of that robot.

use cpe_estimator::calibrate::{calibrate_reader, CalibrateError, Calibration};
use cpe_estimator::core::PipelineKind;
use cpe_sim::scenario::{calibration_profile, Robot, Scenario, VALIDATION_SEEDS};
use cpe_sim::Simulator;
use cpe_tests::offline::{
    calibrate, calibrate_free_motion_only, nominal_config, run_pipelines, score,
};

/// Every check allows this many reported standard errors (a 3 σ band: each of the 13 values
/// misses it with probability 0.3 % if the std is honest).
const SIGMAS: f64 = 3.0;

fn value(cal: &Calibration, key: &str) -> (f64, f64) {
    let e = cal
        .get(key)
        .unwrap_or_else(|| panic!("no estimate for {key}"));
    (e.value, e.std)
}

#[test]
fn calibrate_recovers_the_worn_robots_true_parameters_within_their_std() {
    // The worn robot: friction and inertias 15–30 % off, current offsets +5 / −3 mA, mass and
    // mean torque constant as configured (the one scale free motion cannot see; calibrate keeps
    // it as configured).
    let robot = Robot::worn();
    let truth = robot.truth();
    let k = &robot.realism;
    assert_eq!(k.mass_scale, 1.0, "calibrate is given the true mass");
    let eff = |t: f64, g: f64| t / g; // what the torque per measured ampere is
    let want = [
        (
            "left.torque_constant_nm_per_a",
            eff(truth.left.torque_constant_nm_per_a, k.left.sensor.gain),
        ),
        (
            "right.torque_constant_nm_per_a",
            eff(truth.right.torque_constant_nm_per_a, k.right.sensor.gain),
        ),
        ("left.current_offset_ma", k.left.sensor.offset_ma),
        ("right.current_offset_ma", k.right.sensor.offset_ma),
        ("left.inertia_kg_m2", truth.left.inertia_kg_m2),
        ("right.inertia_kg_m2", truth.right.inertia_kg_m2),
        ("left.coulomb_nm", truth.left.coulomb_nm),
        ("right.coulomb_nm", truth.right.coulomb_nm),
        ("left.viscous_nm_s", truth.left.viscous_nm_s),
        ("right.viscous_nm_s", truth.right.viscous_nm_s),
        ("left.gear_loss_fraction", k.left.drive.gear_loss_fraction),
        ("right.gear_loss_fraction", k.right.drive.gear_loss_fraction),
        ("robot.yaw_inertia_kg_m2", truth.yaw_inertia_kg_m2),
    ];
    let mean_kt = 0.5 * (want[0].1 + want[1].1);
    let nominal_mean = 0.5
        * (robot.nominal.left.torque_constant_nm_per_a
            + robot.nominal.right.torque_constant_nm_per_a);
    assert!(
        (mean_kt / nominal_mean - 1.0).abs() < 1e-12,
        "the worn robot's mean torque constant is as configured"
    );
    for seed in [1, 2] {
        let cal = calibrate("calibration", seed).expect("the calibration run calibrates");
        eprintln!("seed {seed}:\n{}", cal.describe());
        for (key, t) in want {
            let (v, std) = value(&cal, key);
            assert!(std > 0.0, "{key}: a fitted value has a std");
            assert!(
                (v - t).abs() <= SIGMAS * std,
                "seed {seed}: {key} = {v} ± {std}, true {t} ({:.1} σ)",
                (v - t) / std
            );
        }
        // The fit explains the data far better than the config, and the std is small enough
        // to matter: each mismatched value of the config is many std from the calibrated one.
        assert!(
            cal.residual_nm < 0.5 * cal.nominal_residual_nm,
            "{} vs {}",
            cal.residual_nm,
            cal.nominal_residual_nm
        );
        for key in [
            "left.inertia_kg_m2",
            "right.coulomb_nm",
            "left.current_offset_ma",
            "robot.yaw_inertia_kg_m2",
        ] {
            let e = cal.get(key).expect(key);
            assert!(
                (e.nominal - e.value).abs() > 5.0 * e.std,
                "{key}: the config's {} is within 5 σ of {} ± {}",
                e.nominal,
                e.value,
                e.std
            );
        }
        // The calibrated config loads back through the config's own parser.
        let text = cal.config.to_toml_string().expect("toml");
        let back = cpe_protocol::config::RobotConfig::from_toml_str(&text).expect("valid config");
        assert_eq!(back, cal.config);
    }
}

#[test]
fn calibrate_finds_the_torque_constant_ratio_of_the_kt_robot() {
    // K_t +4.5 % / −3.5 %: the ratio is what moves a contact; the common scale is invisible, so
    // the calibrated mean stays the config's.
    let robot = Robot::kt();
    let k = &robot.realism;
    let true_ratio = k.left.torque_constant_scale / k.right.torque_constant_scale;
    let cal = calibrate("kt_calibration", 3).expect("kt calibration");
    let (l, l_std) = value(&cal, "left.torque_constant_nm_per_a");
    let (r, _) = value(&cal, "right.torque_constant_nm_per_a");
    let n = &robot.nominal;
    assert!(
        ((l + r) - (n.left.torque_constant_nm_per_a + n.right.torque_constant_nm_per_a)).abs()
            < 1e-5,
        "the mean torque constant stays as configured: {l} + {r}"
    );
    // ratio = (1 + e)/(1 − e): its std is about 2·std(e) = 2·l_std/K_n.
    let ratio_std = 2.0 * l_std / n.left.torque_constant_nm_per_a;
    assert!(
        (l / r - true_ratio).abs() <= SIGMAS * ratio_std,
        "ratio {} ± {ratio_std}, true {true_ratio}",
        l / r
    );
    assert!(ratio_std < 0.01, "ratio std {ratio_std}");
    // The std it reached for the ratio under load (with the gear losses, what moves a contact)
    // goes into the config for `std_m` to carry: far below the uncalibrated default, and honest:
    // the true ratio under load is within SIGMAS of it.
    let written = cal.config.estimator.torque_ratio_std;
    let default = cpe_protocol::config::EstimatorConfig::default().torque_ratio_std;
    let loss = |f: f64| 1.0 - f;
    let true_load = k.left.torque_constant_scale * loss(k.left.drive.gear_loss_fraction)
        / (k.right.torque_constant_scale * loss(k.right.drive.gear_loss_fraction));
    let cal_load = l * loss(cal.config.left.gear_loss_fraction)
        / (r * loss(cal.config.right.gear_loss_fraction));
    assert!(
        written > 0.0 && written < 0.3 * default,
        "torque_ratio_std {written}, default {default}"
    );
    assert!(
        (cal_load / true_load - 1.0).abs() <= SIGMAS * written,
        "ratio under load {cal_load} ± {written}, true {true_load}"
    );
    assert!(cal.notes.iter().any(|n| n.contains("torque_ratio_std")));
}

#[test]
fn without_a_centred_push_the_ratio_is_kept_and_the_note_says_so() {
    // Free motion alone barely sees the ratio on this robot (its wheels' coupling r²(M/4 − J/W²)
    // is small): calibrate keeps the configured torque constants and says what to record.
    let cal = calibrate_free_motion_only("kt_calibration", 3).expect("kt calibration");
    let l = cal.get("left.torque_constant_nm_per_a").expect("left K_t");
    assert!(l.kept, "{l:?}");
    assert_eq!(l.value, l.nominal);
    assert!(
        cal.notes.iter().any(|n| n.contains("--centred-push")),
        "{:?}",
        cal.notes
    );
    assert!(cal.describe().contains("kept"));
    // The fitted values on that wheel then carry the mismatch: the left wheel's Coulomb friction
    // comes out about 4 % low (its torque is 4 % larger than the config says), which the fit
    // with the push gets right.
    let with = calibrate("kt_calibration", 3).expect("with the push");
    let (a, b) = (
        cal.get("left.coulomb_nm").expect("free only"),
        with.get("left.coulomb_nm").expect("with push"),
    );
    assert!(a.value < b.value - 3.0 * b.std, "{a:?} vs {b:?}");
}

#[test]
fn a_push_off_centre_is_not_a_centred_push() {
    // Given an off-centre push as the "centred" one, the equal-torque assumption breaks: either
    // calibrate refuses, or its fit is much worse than with a real centred push.
    let (cfg, free) = cpe_tests::offline::capture("kt_calibration", 3).expect("free run");
    let (_, off) = cpe_tests::offline::capture("kt_push_tuning", 3).expect("off-centre push");
    let (_, centred) = cpe_tests::offline::capture("kt_calibration_push", 3).expect("push");
    let fit = |push: &[u8]| {
        let mut p = push;
        calibrate_reader(&cfg, &mut free.as_slice(), Some(&mut p), |_| {})
    };
    let good = fit(&centred).expect("centred");
    match fit(&off) {
        Err(e) => eprintln!("refused: {e:#}"),
        Ok(bad) => assert!(
            bad.residual_nm > 1.5 * good.residual_nm,
            "off-centre residual {} vs centred {}",
            bad.residual_nm,
            good.residual_nm
        ),
    }
}

fn refusal(cal: anyhow::Result<Calibration>) -> String {
    let err = cal.expect_err("must be refused");
    assert!(
        err.downcast_ref::<CalibrateError>().is_some(),
        "refused by the calibration, not by I/O: {err:#}"
    );
    format!("{err:#}")
}

#[test]
fn calibrate_refuses_a_straight_only_run_naming_the_yaw_inertia() {
    let msg = refusal(calibrate("calibration_straight", 1));
    assert!(msg.contains("robot.yaw_inertia_kg_m2"), "{msg}");
    assert!(msg.contains("turn in place"), "says what to do: {msg}");
}

#[test]
fn calibrate_refuses_a_run_in_one_direction_only_naming_friction_and_offset() {
    // The straight manoeuvre driven forwards only (|v|): no wheel ever turns backwards.
    let base = Scenario::by_name("calibration_straight").expect("scenario");
    let straight = calibration_profile(false);
    let mut s = base.clone();
    let keys: Vec<(f64, f64, f64)> = (0..=180)
        .map(|i| {
            let t = f64::from(i) * 0.1;
            let (v, _, _, _) = straight.at(t);
            (t, v.abs(), 0.0)
        })
        .collect();
    s.profile = cpe_sim::scenario::Profile::new(&keys);
    let mut sim = Simulator::from_scenario(s, 1);
    let cfg = nominal_config(&sim);
    let mut wire = Vec::new();
    while let Some(o) = sim.next_sample() {
        wire.extend_from_slice(&o.wire);
    }
    let msg = refusal(calibrate_reader(&cfg, &mut wire.as_slice(), None, |_| {}));
    for key in [
        "left.coulomb_nm",
        "left.current_offset_ma",
        "right.coulomb_nm",
        "backward 0.0 s",
    ] {
        assert!(msg.contains(key), "{key} in {msg}");
    }
}

#[test]
fn a_calibrated_config_improves_the_validation_kt_push() {
    // The validation push of the torque-constant robot, scored with the nominal config and with
    // the config `calibrate` finds on that robot's calibration run (another seed).
    let cal = calibrate("kt_calibration", 7)
        .expect("kt calibration")
        .config;
    let mut nominal = Vec::new();
    let mut calibrated = Vec::new();
    for seed in VALIDATION_SEEDS {
        let n = run_pipelines("kt_push", seed, &[PipelineKind::DEFAULT], |_| {}).expect("run");
        let c = run_pipelines("kt_push", seed, &[PipelineKind::DEFAULT], |c| {
            *c = cal.clone();
        })
        .expect("run");
        nominal.push(score(&n[0]).median_mm.expect("scored"));
        calibrated.push(score(&c[0]).median_mm.expect("scored"));
    }
    eprintln!("kt_push median error, nominal {nominal:?} mm, calibrated {calibrated:?} mm");
    for (n, c) in nominal.iter().zip(&calibrated) {
        assert!(c < n, "calibrated {c} mm vs nominal {n} mm");
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        mean(&calibrated) < 0.5 * mean(&nominal),
        "calibrated {calibrated:?} vs nominal {nominal:?}"
    );
}
