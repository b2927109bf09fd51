//! The output flags and the boot-banner check of `cpe-estimator offline` and `calibrate`, run
//! as real processes: an existing `--output` is refused (left byte for byte) unless `--force`,
//! a missing folder is an error and is not created, a failed run leaves no output, and a
//! capture whose boot banner contradicts the config is an error (a WARN with
//! `--ignore-banner`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-estimator");

/// The `straight_paper` capture, its nominal config, and the same config with a quarter of the
/// encoder counts per revolution (a config for another robot).
fn capture(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let wire = dir.join("capture.raw");
    let mut w = std::fs::File::create(&wire).expect("wire");
    cpe_sim::write_capture("straight_paper", 7, &mut w, &mut std::io::sink()).expect("capture");
    let sim = cpe_sim::Simulator::new("straight_paper", 7).expect("sim");
    let mut cfg = sim.nominal_config(cpe_protocol::RobotId::new("r1").expect("robot id"));
    let config = dir.join("r1.toml");
    std::fs::write(&config, cfg.to_toml_string().expect("toml")).expect("config");
    cfg.left.counts_per_rev /= 4;
    cfg.right.counts_per_rev /= 4;
    let wrong = dir.join("wrong.toml");
    std::fs::write(&wrong, cfg.to_toml_string().expect("toml")).expect("config");
    (wire, config, wrong)
}

fn run(args: &[&Path]) -> Output {
    Command::new(BIN)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run cpe-estimator")
}

fn p(s: &str) -> &Path {
    Path::new(s)
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn offline_output_is_never_overwritten_without_force_nor_left_empty() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config, _) = capture(dir);
    let out = dir.join("est.jsonl");
    std::fs::write(&out, b"the previous run\n").expect("old output");
    let offline = |out: &Path, extra: &[&Path]| {
        let mut a = vec![p("offline"), p("--config"), &config, p("--input"), &wire];
        a.extend([p("--output"), out]);
        a.extend(extra);
        run(&a)
    };

    let o = offline(&out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("est.jsonl") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&out).expect("read"), b"the previous run\n");

    let o = offline(&out, &[p("--force")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).expect("read");
    assert!(
        text.lines().count() > 1000,
        "{} lines",
        text.lines().count()
    );
    assert!(text.starts_with('{'));

    let missing = dir.join("no-such-dir").join("est.jsonl");
    let o = offline(&missing, &[p("--force")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("does not exist") && err.contains("no-such-dir"),
        "{err}"
    );
    assert!(!dir.join("no-such-dir").exists(), "the folder was created");

    // An empty capture: an error, and no (empty) output file.
    let empty = dir.join("empty.raw");
    std::fs::write(&empty, b"").expect("empty");
    let fresh = dir.join("fresh.jsonl");
    let o = run(&[
        p("offline"),
        p("--config"),
        &config,
        p("--input"),
        &empty,
        p("--output"),
        &fresh,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("no sample decoded"), "{err}");
    assert_eq!(
        names(dir),
        [
            "capture.raw",
            "empty.raw",
            "est.jsonl",
            "r1.toml",
            "wrong.toml"
        ],
        "a failed run left something behind"
    );
}

#[test]
fn a_boot_banner_that_contradicts_the_config_is_an_error_unless_ignored() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, _, wrong) = capture(dir);
    let out = dir.join("est.jsonl");
    let base = [
        p("offline"),
        p("--config"),
        &wrong,
        p("--input"),
        &wire,
        p("--output"),
        &out,
    ];
    let o = run(&base);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("boot banner") && err.contains("cpr 4096/4096"),
        "{err}"
    );
    assert!(err.contains("counts_per_rev = 1024"), "{err}");
    assert!(err.contains("--ignore-banner"), "{err}");
    assert!(!out.exists(), "no output from a refused run");

    let mut ignored = base.to_vec();
    ignored.push(p("--ignore-banner"));
    let o = run(&ignored);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("WARN") && err.contains("boot banner") && err.contains("--ignore-banner"),
        "{err}"
    );
    assert!(out.exists());
}

#[test]
fn calibrate_refuses_an_existing_output_or_a_missing_folder_before_reading_anything() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let out = dir.join("calibrated.toml");
    std::fs::write(&out, b"# kept\n").expect("old");
    // Neither the config nor the capture exists: the output is checked first.
    let (config, input) = (dir.join("nominal.toml"), dir.join("free.raw"));
    let calibrate = |out: &Path| {
        run(&[
            p("calibrate"),
            p("--config"),
            &config,
            p("--input"),
            &input,
            p("--output"),
            out,
        ])
    };
    let o = calibrate(&out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("calibrated.toml") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&out).expect("read"), b"# kept\n");
    let o = calibrate(&dir.join("nope").join("c.toml"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!dir.join("nope").exists());
}
