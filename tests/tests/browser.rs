//! The web viewer (`cpe-viewer demo --web`) in a real browser: Debian's chromium, headless,
//! driven by playwright-core (`tests/browser/check.mjs`; `npm ci --prefix tests/browser`).
//!
//! The demo runs in-process (`cpe_demo::demo::run_with_web`, the code behind `cpe-viewer demo
//! --web`: sim → pty → bridge → estimator → logger → gRPC server, and the page beside it) on
//! loopback ports the OS picks. The browser has its background networking off, resolves only loopback
//! names, and aborts every request that is not to loopback; the script records them, and the
//! requests the page's Content-Security-Policy refused before they left. The test asserts:
//!
//! * the bare page redirects to our gRPC stream and the viewer starts;
//! * live data arrives: the viewer's own state (its `mbed_time` range) grows;
//! * the contact plot is drawn: in its region of the screenshot, next to no colored pixels
//!   before the scenario's first contact (the baseline, taken in the same run) and many, of at
//!   least two series, in contact; and the region changes as the data comes in;
//! * not one request left the page for another host: none to `tel.rerun.io` (the telemetry
//!   compiled into rerun's Wasm), none to any other host (fonts, `app.rerun.io`).
//!
//! The screenshot is written to `$CPE_WEB_SCREENSHOT` if set (the README's
//! `viewer-config/docs/web.png` is one), else into the test's temp dir; the one before the
//! first contact beside it (`-baseline.png`). A failed pixel check copies both to
//! `$CARGO_TARGET_TMPDIR/browser-failure/`.

use std::path::PathBuf;
use std::time::Duration;

use cpe_tests::env::{is_root, require};
use cpe_tests::net::workspace_root;
use cpe_viewer::web::{WebOptions, WebViewer};
use tokio_util::sync::CancellationToken;

/// How long the browser may take to load and start the 40 MB Wasm viewer and see live data
/// (software rendering on a loaded 2-core machine).
const BROWSER_TIMEOUT_S: u64 = 420;

/// The demo's default scenario: free motion first, then a long push.
const SCENARIO: &str = "demo";

/// The baseline screenshot is asked for this long before the first contact, and the checked one
/// this long after it, MBED seconds. Live data keeps coming while a shot is taken: `shoot` in
/// check.mjs takes 4.5 s, 2.25 MBED s at the demo's half speed, and the viewer may be a second or
/// two behind the demo when its wait ends. With 2 s here a quiet machine's baseline already held
/// the contact's first 0.25 s (its range reached 9.27 s for an onset at 9.04 s); the test now
/// also checks the range after the baseline shot.
const BEFORE_S: f64 = 5.0;
const AFTER_S: f64 = 3.0;

fn playwright_installed(dir: &std::path::Path) -> bool {
    if dir
        .join("node_modules/playwright-core/package.json")
        .exists()
    {
        return true;
    }
    assert!(
        !is_root(),
        "playwright-core is not installed: run `PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci \
         --prefix tests/browser` (.ci/run does)"
    );
    eprintln!("SKIPPED: tests/browser/node_modules is missing (npm ci --prefix tests/browser)");
    false
}

fn hosts(report: &serde_json::Value, key: &str) -> Vec<String> {
    report[key]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|h| h.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_browser_shows_the_live_robot_and_sends_nothing_to_other_hosts() {
    if !require(&["chromium", "node"], "chromium nodejs npm") {
        return;
    }
    let browser_dir = workspace_root().join("tests/browser");
    if !playwright_installed(&browser_dir) {
        return;
    }
    let tmp = tempfile::tempdir().expect("temp dir");
    let screenshot = std::env::var_os("CPE_WEB_SCREENSHOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().join("web.png"));
    // The scenario's first contact, on the MBED clock: the contact plot is empty before it.
    let scenario = cpe_sim::scenario::Scenario::by_name(SCENARIO).expect("the demo scenario");
    let onset_s = scenario
        .objects
        .iter()
        .map(|o| o.contact_t_s)
        .fold(f64::INFINITY, f64::min);
    assert!(
        onset_s.is_finite() && onset_s > BEFORE_S + 1.0,
        "{SCENARIO} has a contact late enough for a baseline: {onset_s}"
    );
    // Ports the OS picks: the viewer says which it got, and serves once it returns.
    let web = WebOptions {
        web_port: 0,
        grpc_port: 0,
        ..WebOptions::default()
    };
    assert_eq!(web.bind_ip, "127.0.0.1", "loopback by default");
    let viewer = WebViewer::start(&web).await.expect("the web viewer starts");
    let (web_port, grpc_port) = (viewer.web_port(), viewer.grpc_port());
    let opts = cpe_demo::demo::DemoOptions {
        scenario: Some(SCENARIO.into()),
        save: tmp.path().join("demo.rrd"),
        print: false,
        // Half speed: the robot is still moving while the browser compiles the Wasm.
        speed: 0.5,
        web: Some(web),
        ..cpe_demo::demo::DemoOptions::default()
    };
    let cancel = CancellationToken::new();
    let demo = tokio::spawn(cpe_demo::demo::run_with_web(opts, viewer, cancel.clone()));

    // The page is served already (`WebViewer::start` returns once both servers accept).
    let page = format!("http://127.0.0.1:{web_port}/");

    let script = browser_dir.join("check.mjs");
    let shot = screenshot.clone();
    let output = tokio::task::spawn_blocking(move || {
        std::process::Command::new("node")
            .arg(&script)
            .args([
                "--url",
                &page,
                "--timeout-s",
                &BROWSER_TIMEOUT_S.to_string(),
                "--baseline-mbed-s",
                &(onset_s - BEFORE_S).to_string(),
                "--until-mbed-s",
                &(onset_s + AFTER_S).to_string(),
            ])
            .arg("--screenshot")
            .arg(&shot)
            .output()
    })
    .await
    .expect("join")
    .expect("run node");
    cancel.cancel();
    let demo_report = tokio::time::timeout(Duration::from_secs(120), demo)
        .await
        .expect("the demo stops")
        .expect("join")
        .expect("the demo ran");

    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!("{stdout}");
    eprintln!("{}", String::from_utf8_lossy(&output.stderr));
    let report: serde_json::Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("check.mjs printed no report ({e}): {stdout}"));
    assert!(
        report["error"].is_null(),
        "the browser check failed: {}",
        report["error"]
    );
    assert!(output.status.success(), "check.mjs: {}", output.status);

    // Nothing left the page for another host: the CSP refused it first.
    let external = hosts(&report, "external_hosts");
    assert!(
        !external.iter().any(|h| h.ends_with("rerun.io")),
        "requests to rerun's servers reached the network layer: {external:?}"
    );
    assert!(
        external.is_empty(),
        "requests to other hosts reached the network layer: {:#}",
        report["external"]
    );
    eprintln!(
        "refused by the page's CSP before they left: {:?}",
        hosts(&report, "csp_blocked_hosts")
    );

    // The page opened our gRPC stream, and live data came in.
    let final_url = report["final_url"].as_str().unwrap_or_default();
    assert!(
        final_url.contains(&format!("url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy")),
        "{final_url}"
    );
    let first = report["live"]["first"]["max"]
        .as_f64()
        .expect("first range");
    let later = report["live"]["later"]["max"]
        .as_f64()
        .expect("later range");
    assert!(later > first, "mbed_time did not grow: {first} → {later}");

    // The contact plot: empty before the first contact (while the torque plot above it already
    // shows its series, so the method sees series where there are some), then series drawn in
    // it (estimate, ±1σ, truth), and they move.
    let fraction = |key: &str| {
        report[key]["colored_fraction"]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {}", report[key]))
    };
    // When a pixel check fails, both screenshots are copied out of the temp dir (which goes
    // with the test) and the message names where.
    let keep_shots = |what: String| -> String {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-failure");
        let baseline = baseline_path(&screenshot);
        let copied = std::fs::create_dir_all(&dir).is_ok()
            && [&screenshot, &baseline].iter().all(|p| {
                p.file_name()
                    .is_some_and(|n| std::fs::copy(p, dir.join(n)).is_ok())
            });
        if copied {
            format!("{what}; both screenshots are kept in {}", dir.display())
        } else {
            format!("{what}; (the screenshots could not be kept)")
        }
    };
    // The baseline is what it claims to be: the viewer had no data from the contact yet.
    let baseline_upto_s = report["baseline_shot_mbed_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("no baseline range: {}", report["baseline_shot_mbed_s"]));
    assert!(
        baseline_upto_s < onset_s,
        "{}",
        keep_shots(format!(
            "the baseline shot came too late: the viewer had data up to {baseline_upto_s} s, the \
             contact begins at {onset_s} s (BEFORE_S is too short for this machine)"
        ))
    );
    let (before, torque_before) = (fraction("contact_baseline"), fraction("torque_baseline"));
    let (after, torque_after) = (fraction("contact"), fraction("torque"));
    eprintln!(
        "colored pixels: contact plot {before:.4} before the contact, {after:.4} in it; torque \
         plot {torque_before:.4} and {torque_after:.4}"
    );
    assert!(
        torque_before > 0.002,
        "{}",
        keep_shots(format!(
            "the torque plot shows no series before the contact: {}",
            report["torque_baseline"]
        ))
    );
    assert!(
        after > 0.002 && after > 5.0 * before,
        "{}",
        keep_shots(format!(
            "the contact plot's region shows no series in contact: {} (before: {})",
            report["contact"], report["contact_baseline"]
        ))
    );
    let hue_bins = report["contact"]["hue_bins"].as_u64().expect("hues");
    assert!(
        hue_bins >= 2,
        "{}",
        keep_shots(format!(
            "one color only in the contact plot: {}",
            report["contact"]
        ))
    );
    let change = report["contact_change"].as_f64().expect("change");
    assert!(
        change > 0.0005,
        "{}",
        keep_shots(format!("the contact plot did not move: {change}"))
    );
    let png = std::fs::read(&screenshot).expect("screenshot");
    assert!(png.starts_with(b"\x89PNG"), "screenshot is a PNG");

    assert!(
        demo_report.samples > 1000,
        "the estimator published {} samples",
        demo_report.samples
    );
}

/// Where check.mjs writes the screenshot taken before the first contact: beside `shot`, with
/// `-baseline` before its `.png`.
fn baseline_path(shot: &std::path::Path) -> PathBuf {
    let s = shot.to_string_lossy();
    PathBuf::from(format!(
        "{}-baseline.png",
        s.strip_suffix(".png").unwrap_or(&s)
    ))
}
