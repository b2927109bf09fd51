//! The output and server flags of `cpe-viewer`, run as real processes: `offline --save` and
//! `log --save` refuse an existing file (left byte for byte) unless `--force` and a missing
//! folder (never created); `log --serve` on a busy port, `log` with no sink, and a viewer URL
//! given to `--connect` are errors at start-up naming the flags; `offline` refuses a capture
//! whose boot banner contradicts the config (a WARN with `--ignore-banner`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-viewer");

/// A short capture, its nominal config and a config with a quarter of its encoder counts.
fn capture(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let wire = dir.join("capture.raw");
    let mut w = std::fs::File::create(&wire).expect("wire");
    cpe_sim::write_capture("straight_paper", 5, &mut w, &mut std::io::sink()).expect("capture");
    let sim = cpe_sim::Simulator::new("straight_paper", 5).expect("sim");
    let mut cfg = sim.nominal_config(cpe_protocol::RobotId::new("r1").expect("robot id"));
    let config = dir.join("r1.toml");
    std::fs::write(&config, cfg.to_toml_string().expect("toml")).expect("config");
    cfg.left.counts_per_rev /= 4;
    cfg.right.counts_per_rev /= 4;
    let wrong = dir.join("wrong.toml");
    std::fs::write(&wrong, cfg.to_toml_string().expect("toml")).expect("config");
    (wire, config, wrong)
}

fn viewer(args: &[&Path]) -> Output {
    Command::new(BIN)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run cpe-viewer")
}

fn p(s: &str) -> &Path {
    Path::new(s)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn offline_save_refuses_to_overwrite_unless_forced_and_never_creates_a_folder() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, config, _) = capture(dir);
    let rrd = dir.join("out.rrd");
    let old = b"an older recording".to_vec();
    std::fs::write(&rrd, &old).expect("old");
    let offline = |save: &Path, force: bool| {
        let mut a = vec![p("offline"), p("--config"), &config, p("--input"), &wire];
        a.extend([p("--save"), save]);
        if force {
            a.push(p("--force"));
        }
        viewer(&a)
    };
    let o = offline(&rrd, false);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("out.rrd") && err.contains("--force"), "{err}");
    assert_eq!(
        std::fs::read(&rrd).expect("read"),
        old,
        "the old file changed"
    );

    let o = offline(&rrd, true);
    assert!(o.status.success(), "{}", stderr(&o));
    let new = std::fs::read(&rrd).expect("read");
    assert!(new.len() > 10_000 && new != old, "{} bytes", new.len());

    let nested = dir.join("nonexistent").join("dir").join("out.rrd");
    let o = offline(&nested, true);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!dir.join("nonexistent").exists(), "the folder was created");
    let mut left: Vec<String> = std::fs::read_dir(dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["capture.raw", "out.rrd", "r1.toml", "wrong.toml"]);
}

#[test]
fn offline_refuses_a_banner_that_contradicts_the_config_unless_ignored() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (wire, _, wrong) = capture(dir);
    let rrd = dir.join("out.rrd");
    let base = [
        p("offline"),
        p("--config"),
        &wrong,
        p("--input"),
        &wire,
        p("--save"),
        &rrd,
    ];
    let o = viewer(&base);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("boot banner") && err.contains("--ignore-banner"),
        "{err}"
    );
    assert!(!rrd.exists(), "a refused run left a recording");
    let mut ignored = base.to_vec();
    ignored.push(p("--ignore-banner"));
    let o = viewer(&ignored);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("WARN") && err.contains("boot banner"), "{err}");
    assert!(rrd.exists());
}

#[test]
fn log_start_up_errors_name_the_flags() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();

    // No sink at all.
    let o = viewer(&[p("log"), p("--robot"), p("r1")]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    for flag in ["--save", "--rerun", "--serve", "--web"] {
        assert!(err.contains(flag), "no {flag} in: {err}");
    }
    assert!(!err.contains("--connect"), "advises --connect: {err}");

    // A viewer URL to --connect (the Zenoh endpoint): an error that says --rerun, and no file.
    let rrd = dir.join("s.rrd");
    let o = viewer(&[
        p("log"),
        p("--robot"),
        p("r1"),
        p("--save"),
        &rrd,
        p("--connect"),
        p("rerun+http://127.0.0.1:9/proxy"),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("--rerun"), "{err}");
    assert!(!rrd.exists(), "a refused start left {}", rrd.display());

    // A bad --rerun URL: an error, and no file either.
    let o = viewer(&[
        p("log"),
        p("--robot"),
        p("r1"),
        p("--save"),
        &rrd,
        p("--rerun"),
        p("http://"),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("--rerun"), "{err}");
    assert!(!rrd.exists(), "a refused start left {}", rrd.display());

    // An existing --save is kept byte for byte.
    std::fs::write(&rrd, b"yesterday").expect("old");
    let o = viewer(&[p("log"), p("--robot"), p("r1"), p("--save"), &rrd]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("s.rrd") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&rrd).expect("read"), b"yesterday");

    // With rotation, the first numbered file is the one that may not be overwritten.
    let first = dir.join("s-0001.rrd");
    std::fs::write(&first, b"rotated").expect("old");
    let o = viewer(&[
        p("log"),
        p("--robot"),
        p("r1"),
        p("--save"),
        &dir.join("s.rrd"),
        p("--rotate-mb"),
        p("1"),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("s-0001.rrd") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&first).expect("read"), b"rotated");

    // A missing folder.
    let o = viewer(&[
        p("log"),
        p("--robot"),
        p("r1"),
        p("--save"),
        &dir.join("nope").join("s.rrd"),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!dir.join("nope").exists());
}

#[test]
fn log_serve_on_a_busy_port_is_an_error_naming_the_flag_and_the_port() {
    let busy = cpe_runtime::testing::ReservedPort::new()
        .expect("port")
        .listen()
        .expect("listen");
    let port = busy.local_addr().expect("addr").port().to_string();
    let o = viewer(&[
        p("log"),
        p("--robot"),
        p("r1"),
        p("--serve"),
        p("--serve-port"),
        p(&port),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("--serve") && err.contains(&port), "{err}");
}

#[test]
fn blueprint_out_refuses_to_overwrite_unless_forced() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let rbl = tmp.path().join("cpe.rbl");
    std::fs::write(&rbl, b"old layout").expect("old");
    let o = viewer(&[p("blueprint"), p("--out"), &rbl]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cpe.rbl") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&rbl).expect("read"), b"old layout");
    let o = viewer(&[p("blueprint"), p("--out"), &rbl, p("--force")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(std::fs::read(&rbl).expect("read"), b"old layout");
    let o = viewer(&[
        p("blueprint"),
        p("--out"),
        &tmp.path().join("no").join("x.rbl"),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(!tmp.path().join("no").exists());
}
