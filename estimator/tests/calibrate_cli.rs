//! The `cpe-estimator calibrate` command line, run as a real process on simulated captures:
//! what it writes, and what it refuses to write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cpe_protocol::config::RobotConfig;

const BIN: &str = env!("CARGO_BIN_EXE_cpe-estimator");

/// Write the capture of `scenario` and its nominal config into `dir`.
fn capture(dir: &Path, scenario: &str) -> (PathBuf, PathBuf) {
    let wire = dir.join(format!("{scenario}.raw"));
    let config = dir.join("nominal.toml");
    let mut w = std::fs::File::create(&wire).expect("wire");
    cpe_sim::write_capture(scenario, 5, &mut w, &mut std::io::sink()).expect("capture");
    let sim = cpe_sim::Simulator::new(scenario, 5).expect("sim");
    let text = sim
        .nominal_config(cpe_protocol::RobotId::new("r1").expect("robot id"))
        .to_toml_string()
        .expect("toml");
    std::fs::write(&config, text).expect("config");
    (wire, config)
}

fn calibrate(config: &Path, input: &Path, output: &Path) -> Output {
    Command::new(BIN)
        .arg("calibrate")
        .arg("--config")
        .arg(config)
        .arg("--input")
        .arg(input)
        .arg("--output")
        .arg(output)
        .output()
        .expect("run cpe-estimator")
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn calibrate_writes_a_config_that_loads_and_prints_each_value_with_its_std() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (wire, config) = capture(tmp.path(), "calibration");
    let out = tmp.path().join("calibrated.toml");
    let o = calibrate(&config, &wire, &out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for key in [
        "left.torque_constant_nm_per_a",
        "right.current_offset_ma",
        "left.gear_loss_fraction",
        "robot.yaw_inertia_kg_m2",
        "fit residual",
    ] {
        assert!(stdout.contains(key), "{key} in {stdout}");
    }
    let nominal = RobotConfig::load(&config).expect("nominal");
    let cal = RobotConfig::load(&out).expect("the calibrated config loads");
    assert_eq!(cal.robot.mass_kg, nominal.robot.mass_kg, "the mass is kept");
    assert_eq!(cal.robot.id, nominal.robot.id);
    assert_ne!(
        cal.left.coulomb_nm, nominal.left.coulomb_nm,
        "values identified"
    );
    // No temporary file is left behind.
    assert_eq!(
        files(tmp.path()),
        ["calibrated.toml", "calibration.raw", "nominal.toml"]
    );
    // The calibrated config drives the offline estimator.
    let o = Command::new(BIN)
        .args(["offline", "--config"])
        .arg(&out)
        .arg("--input")
        .arg(&wire)
        .arg("--output")
        .arg(tmp.path().join("est.jsonl"))
        .output()
        .expect("offline");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn calibrate_refuses_to_overwrite_its_inputs_and_writes_nothing_when_refused() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (wire, config) = capture(tmp.path(), "calibration_straight");
    let wire_before = std::fs::read(&wire).expect("wire");
    let config_before = std::fs::read(&config).expect("config");
    for target in [&wire, &config] {
        let o = calibrate(&config, &wire, target);
        assert!(!o.status.success());
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains("refusing to overwrite"), "{stderr}");
    }
    // The same file through another path is still the same file.
    let sneaky = tmp.path().join(".").join(wire.file_name().expect("name"));
    assert!(!calibrate(&config, &wire, &sneaky).status.success());
    assert_eq!(std::fs::read(&wire).expect("wire"), wire_before);
    assert_eq!(std::fs::read(&config).expect("config"), config_before);
    // A straight-only run is refused, naming the yaw inertia, and no output appears.
    let out = tmp.path().join("calibrated.toml");
    let o = calibrate(&config, &wire, &out);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("robot.yaw_inertia_kg_m2"), "{stderr}");
    assert_eq!(
        files(tmp.path()),
        ["calibration_straight.raw", "nominal.toml"]
    );
}

#[test]
fn calibrate_with_a_centred_push_fits_the_torque_constant_ratio() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (wire, config) = capture(tmp.path(), "kt_calibration");
    let (push, _) = capture(tmp.path(), "kt_calibration_push");
    let out = tmp.path().join("calibrated.toml");
    // Without the push: the ratio is kept, and the note says what to record.
    let o = calibrate(&config, &wire, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("--centred-push"), "{stdout}");
    let kept = RobotConfig::load(&out).expect("loads");
    assert_eq!(
        kept.left.torque_constant_nm_per_a,
        kept.right.torque_constant_nm_per_a
    );
    // With it: the left drive is the stronger one (+4.5 % against −3.5 %).
    let o = Command::new(BIN)
        .arg("calibrate")
        .arg("--config")
        .arg(&config)
        .arg("--input")
        .arg(&wire)
        .arg("--centred-push")
        .arg(&push)
        .arg("--output")
        .arg(&out)
        .arg("--force")
        .output()
        .expect("run cpe-estimator");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cal = RobotConfig::load(&out).expect("loads");
    let ratio = cal.left.torque_constant_nm_per_a / cal.right.torque_constant_nm_per_a;
    assert!((ratio - 1.045 / 0.965).abs() < 0.015, "ratio {ratio}");
    // A push that is not a file is refused before anything is read.
    let o = Command::new(BIN)
        .args(["calibrate", "--centred-push", "-", "--config"])
        .arg(&config)
        .arg("--input")
        .arg(&wire)
        .arg("--output")
        .arg(tmp.path().join("x.toml"))
        .output()
        .expect("run");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--centred-push"));
}

/// A push that is not centred, given as `--centred-push`, is refused naming the push and how
/// far off the centre its contact is, not a parameter of the free run (which calibrates fine
/// on its own).
#[test]
fn an_off_centre_push_is_refused_naming_the_push() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (wire, config) = capture(tmp.path(), "kt_calibration");
    // The same robot, its box pushed straight at 0.24 m from the left: 52 mm right of centre.
    let (push, _) = capture(tmp.path(), "kt_push_tuning");
    let out = tmp.path().join("calibrated.toml");
    let o = Command::new(BIN)
        .arg("calibrate")
        .arg("--config")
        .arg(&config)
        .arg("--input")
        .arg(&wire)
        .arg("--centred-push")
        .arg(&push)
        .arg("--output")
        .arg(&out)
        .output()
        .expect("run cpe-estimator");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("the --centred-push capture is not a centred push"),
        "{err}"
    );
    let mm: f64 = err
        .split("its contact is ")
        .nth(1)
        .and_then(|rest| rest.split(" mm").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no offset in: {err}"));
    assert!((mm - 52.0).abs() < 15.0, "offset {mm} mm: {err}");
    assert!(err.contains("right of the bumper's centre"), "{err}");
    assert!(!out.exists(), "nothing written");
}
