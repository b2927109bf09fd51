//! The `cpe-viewer offline` command line, run as a real process: a simulated capture becomes a
//! complete `.rrd` with a summary on stderr; bad input (a missing capture, a capture with no
//! sample, a bad truth file, an unwritable `--save`) is one clear error and exit code 1, and
//! leaves no recording behind. (What the recording holds is checked with rerun-sdk in
//! `tests/tests/viewer_rrd.rs`.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-viewer");

/// A short scenario's capture, truth and nominal config in `dir`.
fn capture(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (wire, truth, config) = (
        dir.join("capture.raw"),
        dir.join("truth.jsonl"),
        dir.join("r1.toml"),
    );
    let mut w = std::fs::File::create(&wire).expect("wire");
    let mut t = std::fs::File::create(&truth).expect("truth");
    let summary = cpe_sim::write_capture("straight_paper", 5, &mut w, &mut t).expect("capture");
    assert!(summary.samples > 1000);
    let sim = cpe_sim::Simulator::new("straight_paper", 5).expect("sim");
    let text = sim
        .nominal_config(cpe_protocol::RobotId::new("r1").expect("robot id"))
        .to_toml_string()
        .expect("toml");
    std::fs::write(&config, text).expect("config");
    (wire, truth, config)
}

fn offline(args: &[&Path]) -> Output {
    Command::new(BIN)
        .arg("offline")
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run cpe-viewer")
}

fn flags<'a>(
    config: &'a Path,
    input: &'a Path,
    truth: Option<&'a Path>,
    save: &'a Path,
) -> Vec<&'a Path> {
    let mut v = vec![
        Path::new("--config"),
        config,
        Path::new("--input"),
        input,
        Path::new("--save"),
        save,
    ];
    if let Some(t) = truth {
        v.extend([Path::new("--truth"), t]);
    }
    v
}

#[test]
fn a_capture_becomes_a_complete_recording_with_a_summary() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, truth, config) = capture(dir);
    std::fs::create_dir(dir.join("out")).expect("mkdir"); // never created by the command
    let rrd = dir.join("out").join("capture.rrd");
    let o = offline(&flags(&config, &wire, Some(&truth), &rrd));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    for word in [
        "samples",
        "rows",
        "truth rows",
        "contacts",
        "rows/s",
        "MBED time",
    ] {
        assert!(stderr.contains(word), "summary lacks {word:?}: {stderr}");
    }
    let len = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    assert!(len > 100_000, "{} holds {len} bytes", rrd.display());
}

#[test]
fn bad_input_is_one_clear_error_and_exit_1() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, truth, config) = capture(dir);
    let garbage = dir.join("garbage.raw");
    std::fs::write(
        &garbage,
        (0..50_000u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .expect("garbage");
    let bad_truth = dir.join("bad-truth.jsonl");
    std::fs::write(&bad_truth, "{\"t_s\": 0.0}\nnot json\n").expect("bad truth");
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, b"x").expect("blocker");
    let missing = dir.join("missing.raw");
    let rrd = dir.join("x.rrd");
    let unwritable = blocker.join("x.rrd");
    let cases: [(&str, Vec<&Path>, &[&str]); 5] = [
        (
            "missing capture",
            flags(&config, &missing, None, &rrd),
            &["cannot open input", "missing.raw"],
        ),
        (
            "garbage capture",
            flags(&config, &garbage, None, &rrd),
            &["no sample decoded", "garbage.raw"],
        ),
        (
            "the truth file as the capture",
            flags(&config, &truth, None, &rrd),
            &["no sample decoded"],
        ),
        (
            "bad truth line",
            flags(&config, &wire, Some(&bad_truth), &rrd),
            &["bad-truth.jsonl", "line 1"],
        ),
        (
            "unwritable --save",
            flags(&config, &wire, None, &unwritable),
            &["cannot write", "x.rrd"],
        ),
    ];
    for (what, args, words) in cases {
        let o = offline(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{what}: {stderr}");
        for w in words {
            assert!(stderr.contains(w), "{what}: no {w:?} in {stderr}");
        }
        assert!(
            !stderr.contains("panicked"),
            "{what}: a panic, not an error: {stderr}"
        );
        assert!(
            !rrd.exists(),
            "{what}: a recording was left behind at {}",
            rrd.display()
        );
    }
}
