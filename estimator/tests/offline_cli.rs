//! The `cpe-estimator offline` command line, run as a real process on a simulated capture.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-estimator");

/// Write the `straight_paper` capture and its nominal config into `dir`.
fn capture(dir: &Path) -> (PathBuf, PathBuf) {
    let wire = dir.join("capture.raw");
    let truth = dir.join("truth.jsonl");
    let config = dir.join("r1.toml");
    let mut w = std::fs::File::create(&wire).expect("wire");
    let mut t = std::fs::File::create(&truth).expect("truth");
    let summary = cpe_sim::write_capture("straight_paper", 7, &mut w, &mut t).expect("capture");
    assert!(summary.samples > 1000);
    let sim = cpe_sim::Simulator::new("straight_paper", 7).expect("sim");
    let text = sim
        .nominal_config(cpe_protocol::RobotId::new("r1").expect("robot id"))
        .to_toml_string()
        .expect("toml");
    std::fs::write(&config, text).expect("config");
    (wire, config)
}

fn offline(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("offline")
        .args(args)
        .output()
        .expect("run cpe-estimator")
}

#[test]
fn identical_input_gives_identical_output() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config) = capture(dir);
    let (a, b) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    for out in [&a, &b] {
        let o = offline(&[
            "--config",
            config.to_str().expect("utf8"),
            "--input",
            wire.to_str().expect("utf8"),
            "--output",
            out.to_str().expect("utf8"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains("samples") && stderr.contains("contacts"),
            "{stderr}"
        );
    }
    let (ta, tb) = (std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    assert!(!ta.is_empty());
    assert_eq!(ta, tb, "two runs on the same capture differ");
    // The push at 0.215 m from the left is found in the output.
    let text = String::from_utf8(ta).expect("utf8");
    let xs: Vec<f64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["contact"]["from_left_m"].as_f64())
        .collect();
    assert!(xs.len() > 1000, "{} positions", xs.len());
    let mut sorted = xs.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!((median - 0.215).abs() < 0.01, "median from_left {median}");
    // stdout and --pipeline work too, and the pipeline changes the numbers.
    let o = offline(&[
        "--config",
        config.to_str().expect("utf8"),
        "--input",
        wire.to_str().expect("utf8"),
        "--pipeline",
        "paper",
    ]);
    assert!(o.status.success());
    assert_eq!(
        o.stdout.iter().filter(|&&b| b == b'\n').count(),
        text.lines().count()
    );
    assert_ne!(o.stdout, text.as_bytes());
}

/// A JSON line's numbers, and the line with each of them replaced by `#`.
fn split_numbers(line: &str) -> (String, Vec<&str>) {
    let (mut skeleton, mut numbers) = (String::new(), Vec::new());
    let (mut in_string, mut start) = (false, None);
    for (i, c) in line.char_indices() {
        if let Some(s) = start {
            if matches!(c, ',' | '}' | ']') {
                numbers.push(&line[s..i]);
                start = None;
            } else {
                continue;
            }
        }
        if c == '"' {
            in_string = !in_string;
        } else if !in_string && (c == '-' || c.is_ascii_digit()) {
            start = Some(i);
            skeleton.push('#');
            continue;
        }
        skeleton.push(c);
    }
    (skeleton, numbers)
}

/// docs/interface.md §4: one JSON object `{"torque", "pose", "contact"}` per line (the fields
/// of §2, in that order), exactly as serde_json writes a `LatestMsg` without `robot`: each line
/// parses as one, serde_json encodes it back with the same keys, order, nulls and booleans, and
/// every number is serde_json's own encoding of its exact value (checked number by number:
/// serde_json's default parser may land one ulp off, Rust's does not).
#[test]
fn every_line_is_serde_jsons_latest_msg_with_the_documented_fields() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config) = capture(dir);
    for pipeline in ["paper", "coupled", "kalman"] {
        let o = offline(&[
            "--config",
            config.to_str().expect("utf8"),
            "--input",
            wire.to_str().expect("utf8"),
            "--pipeline",
            pipeline,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8(o.stdout).expect("utf8");
        assert!(text.ends_with('\n'));
        let mut in_contact = 0;
        for (k, line) in text.lines().enumerate() {
            let msg: cpe_protocol::msg::LatestMsg =
                serde_json::from_str(line).unwrap_or_else(|e| panic!("line {k}: {e}: {line}"));
            assert!(msg.robot.is_none());
            let again = serde_json::to_string(&msg).expect("json");
            let (skeleton, numbers) = split_numbers(line);
            assert_eq!(skeleton, split_numbers(&again).0, "{pipeline}, line {k}");
            // 18 always (8 torque, 7 pose, 3 contact), and up to 6 in contact.
            assert!((18..=24).contains(&numbers.len()), "{pipeline}, line {k}");
            for n in numbers {
                let canonical = match n.parse::<u64>() {
                    Ok(u) => serde_json::to_string(&u),
                    Err(_) => serde_json::to_string(&n.parse::<f64>().expect("a number")),
                };
                assert_eq!(canonical.expect("json"), n, "{pipeline}, line {k}");
            }
            in_contact += usize::from(msg.contact.in_contact);
        }
        assert!(
            in_contact > 1000,
            "{pipeline}: {in_contact} lines in contact"
        );
        let first: serde_json::Value =
            serde_json::from_str(text.lines().next().expect("a line")).expect("json");
        // The field names (their order is checked by the byte comparison above).
        let keys = |v: &serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(keys(&first), ["contact", "pose", "torque"]);
        assert_eq!(keys(&first["torque"]), ["left", "right", "seq", "t_s"]);
    }
}

#[test]
fn bad_config_or_missing_input_fail_clearly() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config) = capture(dir);
    // A config with an impossible value names the key.
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(&config).expect("config");
    let broken = text.replacen("mass_kg = ", "mass_kg = -", 1);
    assert_ne!(broken, text);
    std::fs::write(&bad, broken).expect("write");
    let o = offline(&[
        "--config",
        bad.to_str().expect("utf8"),
        "--input",
        wire.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("robot.mass_kg"), "{err}");
    assert!(o.stdout.is_empty());
    // A missing input file is named.
    let missing = dir.join("nope.raw");
    let o = offline(&[
        "--config",
        config.to_str().expect("utf8"),
        "--input",
        missing.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("nope.raw"), "{err}");
    // A missing config file is named.
    let o = offline(&[
        "--config",
        "/nonexistent/r9.toml",
        "--input",
        wire.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/r9.toml"));
    // An unwritable output is named.
    let o = offline(&[
        "--config",
        config.to_str().expect("utf8"),
        "--input",
        wire.to_str().expect("utf8"),
        "--output",
        "/nonexistent/dir/out.jsonl",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/dir/out.jsonl"));
    // An unknown pipeline is rejected by the flag parser.
    let o = offline(&[
        "--config",
        config.to_str().expect("utf8"),
        "--input",
        wire.to_str().expect("utf8"),
        "--pipeline",
        "magic",
    ]);
    assert!(!o.status.success());
}

/// Input that holds no sample is an error (so that scripts can tell), and the bad lines are
/// broken down by kind: an empty file, random bytes, a truth file given as the capture, and a
/// capture whose lines end in `\r\r\n`.
#[test]
fn useless_input_exits_non_zero_and_says_why() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config) = capture(dir);
    let truth = dir.join("truth.jsonl");
    let empty = dir.join("empty.raw");
    std::fs::write(&empty, b"").expect("write");
    let random = dir.join("random.raw");
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let bytes: Vec<u8> = (0..1 << 20)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect();
    std::fs::write(&random, bytes).expect("write");
    let crcrlf = dir.join("crcrlf.raw");
    let text = String::from_utf8(std::fs::read(&wire).expect("capture")).expect("ascii");
    std::fs::write(&crcrlf, text.replace("\r\n", "\r\r\n")).expect("write");
    for (input, says) in [
        (&empty, "0 samples"),
        (&random, "binary="),
        (&truth, "text lines"),
        (&crcrlf, "stray_cr="),
    ] {
        let o = offline(&[
            "--config",
            config.to_str().expect("utf8"),
            "--input",
            input.to_str().expect("utf8"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{}: exit 0\n{err}", input.display());
        assert!(
            err.contains("no sample decoded"),
            "{}: {err}",
            input.display()
        );
        assert!(err.contains(says), "{}: {err}", input.display());
    }
}
