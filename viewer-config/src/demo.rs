//! `cpe-viewer demo`: the whole pipeline in one process, on a simulated robot.
//!
//! ```text
//! live sim ──wire lines──▶ pty A ─┐ relay ┌─▶ pty B ──▶ serial bridge ──raw──▶ estimator
//!     └──────────── truth ────────┴───────┴──── Zenoh on 127.0.0.1 ────────────┘   │
//!                                                   logger (.rrd) ◀── torque/pose/contact
//! ```
//!
//! The simulator writes to the slave of pseudo-terminal A (a path, as on real hardware); a
//! relay thread copies A's master to B's master, and the bridge reads B's slave as its serial
//! port. The estimator's session listens on a free loopback port; every other session connects
//! to it explicitly (no scouting). A monitor subscribes to `contact` and `truth`, prints
//! progress once a second, and at the end [`summarize`] matches estimates to truth by sample
//! sequence number to give, per contact, the true and estimated position, the error and the
//! detection latency.

use std::io::{Read, Write};

use serialport::SerialPort as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_bridge::msg::{ContactMsg, TruthMsg};
use cpe_bridge::net::ZenohArgs;
use cpe_bridge::sim::Simulator;
use cpe_estimator::config::RobotConfig;
use tokio_util::sync::CancellationToken;

use crate::logger::{self, LogOptions, LogReport};
use crate::writer::{Geometry, WriterOptions};

/// Baud rate of the demo's pseudo-terminals (a pty ignores it; 1 kHz of lines needs > 500 kbit/s
/// on a real UART).
pub const DEMO_BAUD: u32 = 921_600;

/// Options of the demo.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Stop after this many seconds (default: when the scenario ends).
    pub seconds: Option<f64>,
    /// Scenario (default `demo` if the simulator has it, else `straight_paper`).
    pub scenario: Option<String>,
    /// Output recording.
    pub save: PathBuf,
    /// Also stream to a viewer at this URL.
    pub connect: Option<String>,
    /// Simulator seed.
    pub seed: u64,
    /// Robot id.
    pub robot: String,
    /// Real-time factor of the simulator.
    pub speed: f64,
    /// Print progress once a second and the summary table.
    pub print: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            seconds: None,
            scenario: None,
            save: PathBuf::from("cpe-demo.rrd"),
            connect: None,
            seed: 1,
            robot: "r1".into(),
            speed: 1.0,
            print: true,
        }
    }
}

/// One truth sample, as the monitor keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthPoint {
    /// Wire sequence number (mod 2^32).
    pub seq: u32,
    /// MBED time, s.
    pub t_s: f64,
    /// Object touching the bumper.
    pub in_contact: bool,
    /// True position from the left wheel, m.
    pub from_left_m: Option<f64>,
}

/// One estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstPoint {
    /// Sequence number (mod 2^32).
    pub seq: u32,
    /// Gate closed.
    pub in_contact: bool,
    /// Estimated position from the left wheel, m.
    pub from_left_m: Option<f64>,
}

/// The result for one true contact.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactSummary {
    /// Start of the contact (truth), MBED s.
    pub t_start_s: f64,
    /// End of the contact (truth), MBED s.
    pub t_end_s: f64,
    /// True position (median over the contact), m.
    pub true_from_left_m: f64,
    /// Median estimate over the settled (second) half of the contact, m.
    pub est_from_left_m: Option<f64>,
    /// Estimate − truth, m.
    pub error_m: Option<f64>,
    /// From the true onset to the first in-contact estimate, s.
    pub latency_s: Option<f64>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// Per true contact (a run of in-contact truth samples), the estimate against the truth,
/// matching samples by sequence number.
pub fn summarize(truth: &[TruthPoint], est: &[EstPoint]) -> Vec<ContactSummary> {
    let by_seq: std::collections::HashMap<u32, EstPoint> =
        est.iter().map(|e| (e.seq, *e)).collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < truth.len() {
        if !truth[i].in_contact {
            i += 1;
            continue;
        }
        let start = i;
        while i < truth.len() && truth[i].in_contact {
            i += 1;
        }
        let run = &truth[start..i];
        let Some(true_x) = median(run.iter().filter_map(|t| t.from_left_m).collect()) else {
            continue;
        };
        let (t0, t1) = (run[0].t_s, run[run.len() - 1].t_s);
        let t_settled = t0 + 0.5 * (t1 - t0);
        let est_x = median(
            run.iter()
                .filter(|t| t.t_s >= t_settled)
                .filter_map(|t| by_seq.get(&t.seq))
                .filter(|e| e.in_contact)
                .filter_map(|e| e.from_left_m)
                .collect(),
        );
        let latency_s = run
            .iter()
            .find(|t| by_seq.get(&t.seq).is_some_and(|e| e.in_contact))
            .map(|t| t.t_s - t0);
        out.push(ContactSummary {
            t_start_s: t0,
            t_end_s: t1,
            true_from_left_m: true_x,
            est_from_left_m: est_x,
            error_m: est_x.map(|e| e - true_x),
            latency_s,
        });
    }
    out
}

/// What the demo did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoReport {
    /// Scenario run.
    pub scenario: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Estimates received by the monitor.
    pub samples: u64,
    /// Gaps in the estimate sequence numbers.
    pub lost: u64,
    /// Truth samples received by the monitor.
    pub truth_samples: u64,
    /// Per-contact results.
    pub contacts: Vec<ContactSummary>,
    /// The logger's report.
    pub log: LogReport,
    /// The recording.
    pub file: PathBuf,
}

#[derive(Default)]
struct Monitor {
    truth: Vec<TruthPoint>,
    est: Vec<EstPoint>,
    last_contact: Option<ContactMsg>,
    last_truth: Option<TruthMsg>,
    samples: u64,
    lost: u64,
    last_seq: Option<u64>,
    viewer_dropped: u64,
}

/// The default scenario: `demo` if the simulator has it, else `straight_paper`.
pub fn default_scenario() -> String {
    let names = Simulator::scenario_names();
    if names.contains(&"demo") {
        "demo".into()
    } else {
        "straight_paper".into()
    }
}

fn free_port() -> anyhow::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("no free loopback port")?;
    Ok(l.local_addr()?.port())
}

/// Copies pty A's master to pty B's master until `stop`. Returns bytes copied.
fn relay(mut from: serialport::TTYPort, mut to: serialport::TTYPort, stop: Arc<AtomicBool>) -> u64 {
    let mut buf = [0u8; 4096];
    let mut total = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match from.read(&mut buf) {
            Ok(0) => std::thread::sleep(Duration::from_millis(5)),
            Ok(n) => {
                if let Err(err) = to.write_all(&buf[..n]) {
                    tracing::warn!(cause = %err, "pty relay write failed");
                    std::thread::sleep(Duration::from_millis(5));
                } else {
                    total += n as u64;
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::Interrupted
                ) => {}
            Err(e) => {
                tracing::warn!(cause = %e, "pty relay read failed");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    total
}

async fn session(listen: Option<u16>, connect: Option<u16>) -> anyhow::Result<zenoh::Session> {
    let args = ZenohArgs {
        listen: listen
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .into_iter()
            .collect(),
        connect: connect
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .into_iter()
            .collect(),
        ..ZenohArgs::default()
    };
    args.open().await
}

fn fmt_opt_m(v: Option<f64>) -> String {
    v.map(|x| format!("{x:7.3} m"))
        .unwrap_or_else(|| "    —    ".into())
}

/// Run the demo until the scenario ends, `--seconds` pass, or `cancel` fires.
pub async fn run(opts: DemoOptions, cancel: CancellationToken) -> anyhow::Result<DemoReport> {
    let scenario = opts.scenario.clone().unwrap_or_else(default_scenario);
    let sim = Simulator::new(&scenario, opts.seed).with_context(|| {
        format!(
            "scenario {scenario:?} (known: {:?})",
            Simulator::scenario_names()
        )
    })?;
    let config = RobotConfig::from_toml_str(&sim.nominal_config_toml(&opts.robot))
        .context("the simulator's nominal config does not load")?;
    drop(sim);

    // Two pseudo-terminals and a relay: the sim writes to A's slave, the bridge reads B's slave.
    let (master_a, slave_a) =
        serialport::TTYPort::pair().context("cannot create pseudo-terminal A")?;
    let (master_b, slave_b) =
        serialport::TTYPort::pair().context("cannot create pseudo-terminal B")?;
    let path_a = PathBuf::from(slave_a.name().context("pty A has no path")?);
    let path_b = PathBuf::from(slave_b.name().context("pty B has no path")?);
    let stop_relay = Arc::new(AtomicBool::new(false));
    let relay_thread = {
        let stop = Arc::clone(&stop_relay);
        std::thread::Builder::new()
            .name("cpe-demo-pty-relay".into())
            .spawn(move || relay(master_a, master_b, stop))
            .context("cannot start the pty relay")?
    };
    tracing::info!(sim_writes = %path_a.display(), bridge_reads = %path_b.display(), "pseudo-terminals ready");

    let port = free_port()?;
    let est_session = session(Some(port), None)
        .await
        .context("estimator session")?;
    let bridge_session = session(None, Some(port)).await.context("bridge session")?;
    let sim_session = session(None, Some(port))
        .await
        .context("simulator session")?;
    let log_session = session(None, Some(port)).await.context("logger session")?;
    let mon_session = session(None, Some(port)).await.context("monitor session")?;

    let services = CancellationToken::new();
    let sim_cancel = CancellationToken::new();

    let log_opts = LogOptions {
        robot: opts.robot.clone(),
        save: Some(opts.save.clone()),
        connect: opts.connect.clone().into_iter().collect(),
        writer: WriterOptions {
            geometry: Geometry::from_config(&config),
            ..WriterOptions::default()
        },
        ..LogOptions::default()
    };
    let logger_task = tokio::spawn(logger::run(log_session, log_opts, services.clone()));
    let est_task = tokio::spawn(cpe_estimator::service::run(
        est_session,
        vec![config.clone()],
        cpe_estimator::service::ServiceOptions::default(),
        services.clone(),
    ));
    let bridge_task = tokio::spawn(cpe_bridge::serial::run(
        bridge_session,
        cpe_bridge::serial::SerialOptions {
            port: path_b.clone(),
            baud: DEMO_BAUD,
            robot: opts.robot.clone(),
            record: None,
            ..cpe_bridge::serial::SerialOptions::default()
        },
        services.clone(),
    ));

    // The monitor: contact + truth (+ the viewer's status for its drop counter).
    let monitor = Arc::new(Mutex::new(Monitor::default()));
    let mut subs = Vec::new();
    for topic in ["contact", "truth", "status"] {
        let m = Arc::clone(&monitor);
        let key = format!("cpe/{}/{topic}", opts.robot);
        let sub = mon_session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                let Ok(mut st) = m.lock() else { return };
                match topic {
                    "contact" => {
                        if let Ok(c) = serde_json::from_slice::<ContactMsg>(&bytes) {
                            if let Some(last) = st.last_seq {
                                st.lost += c.seq.saturating_sub(last + 1);
                            }
                            st.last_seq = Some(c.seq);
                            st.samples += 1;
                            st.est.push(EstPoint {
                                seq: c.seq as u32,
                                in_contact: c.in_contact,
                                from_left_m: c.from_left_m,
                            });
                            st.last_contact = Some(c);
                        }
                    }
                    "truth" => {
                        if let Ok(t) = serde_json::from_slice::<TruthMsg>(&bytes) {
                            st.truth.push(TruthPoint {
                                seq: t.seq as u32,
                                t_s: t.t_s,
                                in_contact: t.in_contact,
                                from_left_m: t.from_left_m,
                            });
                            st.last_truth = Some(t);
                        }
                    }
                    _ => {
                        if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) {
                            if v["service"] == "viewer" {
                                st.viewer_dropped = v["dropped"].as_u64().unwrap_or(0);
                            }
                        }
                    }
                }
            })
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("cannot subscribe to {key}"))?;
        subs.push(sub);
    }

    // Let the sessions connect and the services subscribe before the robot starts moving.
    tokio::time::sleep(Duration::from_millis(800)).await;
    let sim_task = tokio::spawn(cpe_bridge::live::run(
        sim_session,
        cpe_bridge::live::LiveSimOptions {
            scenario: scenario.clone(),
            seed: opts.seed,
            robot: opts.robot.clone(),
            serial_out: Some(path_a.clone()),
            speed: opts.speed,
            baud: DEMO_BAUD,
            ..cpe_bridge::live::LiveSimOptions::default()
        },
        sim_cancel.clone(),
    ));
    if opts.print {
        println!(
            "cpe demo: scenario {scenario:?}, robot {}, recording {}",
            opts.robot,
            opts.save.display()
        );
    }

    let started = Instant::now();
    let limit = opts.seconds.map(Duration::from_secs_f64);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.tick().await;
    let mut failure: Option<anyhow::Error> = None;
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = tick.tick() => {}
        }
        if sim_task.is_finished() {
            break;
        }
        if est_task.is_finished() || bridge_task.is_finished() || logger_task.is_finished() {
            failure = Some(anyhow::anyhow!("a pipeline service stopped early"));
            break;
        }
        if opts.print {
            if let Ok(st) = monitor.lock() {
                let c = st.last_contact;
                let t = st.last_truth;
                let est = c.filter(|c| c.in_contact).and_then(|c| c.from_left_m);
                let std_mm = c
                    .and_then(|c| c.std_m)
                    .filter(|_| est.is_some())
                    .map(|s| format!("±{:4.1} mm", s * 1e3))
                    .unwrap_or_else(|| "         ".into());
                println!(
                    "t={:6.1} s  est {} {}  truth {}  force {:6.1} N (truth {:6.1} N)  samples {:7}  lost {:4}  viewer dropped {}",
                    c.map(|c| c.t_s).unwrap_or(0.0),
                    fmt_opt_m(est),
                    std_mm,
                    fmt_opt_m(t.filter(|t| t.in_contact).and_then(|t| t.from_left_m)),
                    c.map(|c| c.force_n).unwrap_or(0.0),
                    t.map(|t| t.force_n).unwrap_or(0.0),
                    st.samples,
                    st.lost,
                    st.viewer_dropped,
                );
            }
        }
        if limit.is_some_and(|l| started.elapsed() >= l) {
            break;
        }
    }

    // Stop the robot, let the last samples through, then stop the services (they drain).
    sim_cancel.cancel();
    let sim_result = tokio::time::timeout(Duration::from_secs(10), sim_task).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    services.cancel();
    let wait = Duration::from_secs(60);
    let bridge_result = tokio::time::timeout(wait, bridge_task).await;
    let est_result = tokio::time::timeout(wait, est_task).await;
    let log_result = tokio::time::timeout(wait, logger_task).await;
    drop(subs);
    stop_relay.store(true, Ordering::Relaxed);
    let _ = relay_thread.join();
    drop((slave_a, slave_b));

    fn check<T>(
        what: &str,
        r: Result<Result<anyhow::Result<T>, tokio::task::JoinError>, tokio::time::error::Elapsed>,
    ) -> anyhow::Result<T> {
        match r {
            Ok(Ok(Ok(v))) => Ok(v),
            Ok(Ok(Err(e))) => Err(e.context(format!("{what} failed"))),
            Ok(Err(e)) => Err(anyhow::anyhow!("{what} panicked: {e}")),
            Err(_) => Err(anyhow::anyhow!("{what} did not stop in time")),
        }
    }
    let sim_r = check("simulated robot (cpe_bridge::live)", sim_result);
    let bridge_r = check("serial bridge (cpe_bridge::serial)", bridge_result);
    let est_r = check("estimator (cpe_estimator::service)", est_result);
    let log = check("rerun logger", log_result)?;
    sim_r?;
    bridge_r?;
    est_r?;
    if let Some(f) = failure {
        return Err(f);
    }

    let (samples, lost, truth_samples, contacts) = {
        let st = monitor
            .lock()
            .map_err(|_| anyhow::anyhow!("monitor poisoned"))?;
        (
            st.samples,
            st.lost,
            st.truth.len() as u64,
            summarize(&st.truth, &st.est),
        )
    };
    let report = DemoReport {
        scenario,
        wall_s: started.elapsed().as_secs_f64(),
        samples,
        lost,
        truth_samples,
        contacts,
        file: opts.save.clone(),
        log,
    };
    if opts.print {
        print_summary(&report);
    }
    Ok(report)
}

/// Print the per-contact table.
pub fn print_summary(r: &DemoReport) {
    println!();
    println!(
        "contacts ({} scenario, {} estimates, {} lost, viewer dropped {}):",
        r.scenario,
        r.samples,
        r.lost,
        r.log.dropped()
    );
    println!("  #   from      to   true (m)   est (m)   error (mm)   latency (ms)");
    for (i, c) in r.contacts.iter().enumerate() {
        println!(
            "  {:<2} {:6.2} s {:6.2} s   {:7.3}   {}   {}   {}",
            i + 1,
            c.t_start_s,
            c.t_end_s,
            c.true_from_left_m,
            c.est_from_left_m
                .map(|x| format!("{x:7.3}"))
                .unwrap_or_else(|| "      —".into()),
            c.error_m
                .map(|e| format!("{:10.1}", e * 1e3))
                .unwrap_or_else(|| "         —".into()),
            c.latency_s
                .map(|l| format!("{:12.0}", l * 1e3))
                .unwrap_or_else(|| "           —".into()),
        );
    }
    if r.contacts.is_empty() {
        println!("  (no contact in this run)");
    }
    for f in r.log.files() {
        println!(
            "recording: {}  (open it with `rerun {}`)",
            f.display(),
            f.display()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(seq: u32, in_contact: bool, x: f64) -> TruthPoint {
        TruthPoint {
            seq,
            t_s: seq as f64 * 0.001,
            in_contact,
            from_left_m: in_contact.then_some(x),
        }
    }

    #[test]
    fn summary_matches_by_seq_and_uses_the_settled_half() {
        // Truth: contact 1 over seq 100..300 at 0.10 m, contact 2 over 500..700 at 0.30 m.
        let t: Vec<TruthPoint> = (0..800)
            .map(|s| {
                let c1 = (100..300).contains(&s);
                let c2 = (500..700).contains(&s);
                truth(s, c1 || c2, if c1 { 0.10 } else { 0.30 })
            })
            .collect();
        // Estimate: detects contact 1 at seq 120 with a transient (0.5 m) until 150, then 0.102;
        // never detects contact 2.
        let e: Vec<EstPoint> = (0..800)
            .map(|s| {
                let on = (120..300).contains(&s);
                EstPoint {
                    seq: s,
                    in_contact: on,
                    from_left_m: on.then_some(if s < 150 { 0.5 } else { 0.102 }),
                }
            })
            .collect();
        let sum = summarize(&t, &e);
        assert_eq!(sum.len(), 2);
        assert!((sum[0].true_from_left_m - 0.10).abs() < 1e-12);
        let est = sum[0].est_from_left_m.expect("estimate");
        assert!((est - 0.102).abs() < 1e-12, "transient excluded: {est}");
        assert!((sum[0].error_m.expect("error") - 0.002).abs() < 1e-9);
        assert!((sum[0].latency_s.expect("latency") - 0.020).abs() < 1e-9);
        assert_eq!(sum[1].est_from_left_m, None);
        assert_eq!(sum[1].latency_s, None);
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }
}
