//! Pipeline benchmark: `cargo bench -p cpe-tests --bench pipeline`.
//!
//! In one run, on loopback:
//! * **(a) bare hop**: one Zenoh hop between two sessions for a raw-sample-sized JSON payload
//!   (a real `RawMsg`), at 1 kHz; p50 and p99 of publish → subscriber callback.
//! * **(b) pipeline**: a publisher acting as the bridge puts `cpe/bench/raw` (simulated
//!   `straight_paper` samples, 1 kHz) into `service::run`; a third session receives
//!   `cpe/bench/contact`; latency matched by seq. Same process and runtime as (a), interleaved
//!   with it in 500-sample chunks, so the ratio pipeline/bare compares like with like under the
//!   same machine load (two hops plus estimation vs one hop).
//! * **(c) capacity**, in two series over the same steps, each stopping at its own first
//!   failure (the second runs whatever the first did). N robots at 1 kHz: 4 publisher sessions
//!   (bridges) put N × 1 kHz simulated samples, paced in 5 ms batches, for 10 s. N sustains if
//!   publishing kept pace (≤ 10.5 s) and every robot's status reports all 10 000 samples with
//!   zero lost and zero dropped within 3 s after ("publishing fell behind" means the bench's own
//!   publishers, on the same two cores, became the limit). A step that errors (a child that
//!   does not start, a subscription that never arrives) is not sustained, the error its note.
//!   - **one process**: `target/release/cpe-estimator run` as a child process with N robot
//!     configs, listening on `tcp/127.0.0.1:0`; the bench's sessions are its peers, connected
//!     to it directly; a viewer session watches one robot's contact.
//!   - **two processes behind one router**: a Zenoh router as a child process (this bench
//!     binary run again with `CPE_BENCH_ROUTER_CHILD=1`: cpe_runtime's `ZenohArgs` in
//!     `Mode::Router` on `tcp/127.0.0.1:0`, printing its endpoint), and two
//!     `cpe-estimator run --mode client --connect <router>` children, each with its own half
//!     of the N configs (its own config folder); the publishers and the monitor are clients of
//!     the router too, a viewer watches one robot of each estimator, and the criterion is the
//!     same over all N robots. Every sample crosses the router: one more hop than in the
//!     one-process series, on the same two cores.
//!
//!   Steps: 25, 50, 100, 150, 200, 300, 400, 500, 600, 800, 1000, or the comma-separated
//!   robot counts of `CPE_BENCH_STEPS` (each ≥ 2; e.g. `CPE_BENCH_STEPS=25` for a smoke run).
//!   Each step reports publish time, lost/dropped/missing, each estimator's CPU (cores, over
//!   publishing and drain) and VmRSS/VmHWM, the router's CPU and RSS, the bench process's own
//!   CPU (publishers and monitor) and the whole machine's busy cores (`/proc/stat`, every
//!   process): whether the 2 cores were saturated. The one-process estimator's VmRSS is also
//!   reported at 100 robots. `CPE_BENCH_ONLY=capacity` runs (c) alone, skipping (a), (b), (d);
//!   `CPE_BENCH_CACHE_SAMPLES=N` gives the estimators `--cache-samples N` (0: the lean lab's
//!   setting; by default their 30 000 per-sample caches grow by about 1 MB per robot-second).
//!
//! * **(d) TLS vs TCP**: the deployment of `deploy/` (a router; the estimator and the bridge as
//!   its clients; a lab client receiving contact), raw → contact as in (b), once over plain TCP
//!   and once over TLS with mTLS and the ACL (the shipped config files, certificates from
//!   `deploy/make-certs.sh`; skipped without openssl), interleaved in 500-sample chunks.
//!
//! Prints a table (both capacity series), then one JSON line with `bare_hop_p50_us`,
//! `bare_hop_p99_us`, `pipeline_p50_us`, `pipeline_p99_us` (null when skipped),
//! `max_robots_1khz` (one process), `max_robots_1khz_two_processes`,
//! `ratio_two_processes_one_process` (their ratio; null when one process sustained none),
//! `max_robots_1khz_is_last_step` and `…_two_processes_is_last_step` (the limit may be higher),
//! `rss_mb_100_robots`, `capacity_steps` (every step of both series, with the figures above),
//! `deployment` (TCP and TLS p50/p95/p99) and the ratios (`ratio_tls_tcp_p50`,
//! `ratio_tls_tcp_p95`).

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_estimator::service::{self, ServiceOptions};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::keys;
use cpe_protocol::msg::{ContactMsg, RawMsg, ENCODING_JSON};
use cpe_protocol::status::{EstimatorStatus, StatusMsg};
use cpe_protocol::RobotId;
use cpe_runtime::{Mode, ZenohArgs, ZenohContext};
use cpe_sim::Simulator;
use cpe_tests::net::{open_listener, open_peer, robot, workspace_root};
use cpe_tests::secure::{self, Deployment, Role};
use tokio_util::sync::CancellationToken;
use zenoh::qos::CongestionControl;

const LATENCY_SAMPLES: usize = 4000;
const WARMUP: usize = 300;
const CAPACITY_S: u64 = 10;
const STEPS: [usize; 11] = [25, 50, 100, 150, 200, 300, 400, 500, 600, 800, 1000];
const PUBLISHER_SESSIONS: usize = 4;
const BATCH_MS: u64 = 5;

fn json_encoding() -> zenoh::bytes::Encoding {
    zenoh::bytes::Encoding::from(ENCODING_JSON)
}

/// Simulated samples of `straight_paper` (seed 1), `n` at most, as delivered on the wire.
fn sim_samples(n: usize) -> anyhow::Result<Vec<RawMsg>> {
    let mut sim = Simulator::new("straight_paper", 1)?;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let Some(o) = sim.next_sample() else { break };
        if let Some(s) = o.sample {
            out.push(RawMsg::new(&s, cpe_runtime::io::unix_ns_now()));
        }
    }
    Ok(out)
}

/// Table rows: a path's name, its latency percentiles and how many samples never arrived.
fn print_rows(rows: &[(&str, Percentiles, usize)]) {
    for (name, p, missing) in rows {
        println!(
            "{:<34} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
            name, p.p50_us, p.p90_us, p.p95_us, p.p99_us, p.max_us, missing
        );
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Percentiles {
    n: usize,
    p50_us: f64,
    p90_us: f64,
    p95_us: f64,
    p99_us: f64,
    max_us: f64,
}

fn percentiles(mut v: Vec<f64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles::default();
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() as f64 * q) as usize).min(v.len() - 1)];
    Percentiles {
        n: v.len(),
        p50_us: at(0.50),
        p90_us: at(0.90),
        p95_us: at(0.95),
        p99_us: at(0.99),
        max_us: v[v.len() - 1],
    }
}

/// Send/receive clocks per seq, ns since `base`.
struct Clocks {
    base: Instant,
    sent: Vec<AtomicU64>,
    received: Vec<AtomicU64>,
}

impl Clocks {
    fn new(n: usize) -> Arc<Self> {
        Arc::new(Self {
            base: Instant::now(),
            sent: (0..n).map(|_| AtomicU64::new(0)).collect(),
            received: (0..n).map(|_| AtomicU64::new(0)).collect(),
        })
    }
    fn now_ns(&self) -> u64 {
        self.base.elapsed().as_nanos() as u64
    }
    fn mark_received(&self, seq: usize) {
        if let Some(slot) = self.received.get(seq) {
            // Only the first arrival counts.
            let _ = slot.compare_exchange(0, self.now_ns(), Ordering::Relaxed, Ordering::Relaxed);
        }
    }
    /// Latencies (µs) of the seqs sent after the warm-up, and how many never arrived.
    fn latencies(&self, seqs: &[usize]) -> (Vec<f64>, usize) {
        let mut v = Vec::new();
        let mut missing = 0;
        for &seq in seqs.iter().skip(WARMUP) {
            let s = self.sent[seq].load(Ordering::Relaxed);
            let r = self.received[seq].load(Ordering::Relaxed);
            if r == 0 {
                missing += 1;
            } else {
                v.push(r.saturating_sub(s) as f64 / 1e3);
            }
        }
        (v, missing)
    }
}

/// Put each payload at 1 kHz (one per 1 ms tick), stamping the send time just before the put.
async fn paced_puts(
    publisher: &zenoh::pubsub::Publisher<'static>,
    samples: &[RawMsg],
    clocks: &Clocks,
) -> anyhow::Result<()> {
    let mut tick = tokio::time::interval(Duration::from_millis(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    for raw in samples {
        tick.tick().await;
        let payload = serde_json::to_vec(raw)?;
        clocks.sent[raw.sample.seq as usize].store(clocks.now_ns(), Ordering::Relaxed);
        publisher.put(payload).await.zenoh_context(|| "put")?;
    }
    Ok(())
}

async fn raw_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key)
        .encoding(json_encoding())
        .congestion_control(CongestionControl::Block)
        .await
        .zenoh_context(|| "declare publisher")
}

async fn wait_matched(publisher: &zenoh::pubsub::Publisher<'static>) -> anyhow::Result<()> {
    for _ in 0..1000 {
        if publisher
            .matching_status()
            .await
            .map(|m| m.matching())
            .unwrap_or(false)
        {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    anyhow::bail!("nobody subscribed to {} within 10 s", publisher.key_expr())
}

/// Latency percentiles, and how many samples never arrived.
type Latency = (Percentiles, usize);

/// The highest seq of the capture, and the seqs in the order they are sent.
fn seq_order(samples: &[RawMsg]) -> (usize, Vec<usize>) {
    let seqs: Vec<usize> = samples.iter().map(|s| s.sample.seq as usize).collect();
    (seqs.iter().copied().max().unwrap_or(0), seqs)
}

/// (a) and (b), interleaved in chunks so that machine load (other builds on the same two cores)
/// hits both alike: one hop publisher → subscriber, and bridge → estimator service → contact.
async fn latencies(
    samples: &[RawMsg],
) -> anyhow::Result<((Percentiles, usize), (Percentiles, usize))> {
    let (max_seq, seqs) = seq_order(samples);

    // (a) bare: two sessions, one hop.
    let (bare_rx, bare_port) = open_listener().await;
    let bare_tx = open_peer(&[bare_port]).await;
    let bare_clocks = Clocks::new(max_seq + 1);
    let c = Arc::clone(&bare_clocks);
    let _bare_sub = bare_rx
        .declare_subscriber("bench/bare/raw")
        .callback(move |sample| {
            if let Ok(raw) = serde_json::from_slice::<RawMsg>(&sample.payload().to_bytes()) {
                c.mark_received(raw.sample.seq as usize);
            }
        })
        .await
        .zenoh_context(|| "subscriber")?;
    let bare_pub = raw_publisher(&bare_tx, "bench/bare/raw".into()).await?;

    // (b) pipeline: bridge session → estimator session (service::run) → client session.
    let (est, port) = open_listener().await;
    let client = open_peer(&[port]).await;
    let bridge = open_peer(&[port]).await;
    let pipe = ContactPath::start(vec![est, client, bridge], "bench", max_seq).await?;
    wait_matched(&bare_pub).await?;
    pipe.ready().await?;

    for chunk in samples.chunks(500) {
        paced_puts(&bare_pub, chunk, &bare_clocks).await?;
        paced_puts(&pipe.publisher, chunk, &pipe.clocks).await?;
    }
    // A wall-clock bound on purpose: a sample not there 300 ms after the last put counts as
    // missing.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (bare_lat, bare_missing) = bare_clocks.latencies(&seqs);
    let pipe_result = pipe.finish(&seqs).await?;
    drop(bare_pub);
    for s in [bare_tx, bare_rx] {
        s.close().await.zenoh_context(|| "zenoh")?;
    }
    Ok(((percentiles(bare_lat), bare_missing), pipe_result))
}

/// raw → `service::run` → `contact`, timed by seq: `sessions` are the estimator's, the
/// contact subscriber's and the bridge's (the raw publisher), in that order, connected to each
/// other directly or through a router (then the router's session comes fourth, closed last).
struct ContactPath {
    clocks: Arc<Clocks>,
    publisher: zenoh::pubsub::Publisher<'static>,
    sessions: Vec<zenoh::Session>,
    cancel: CancellationToken,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl ContactPath {
    async fn start(
        sessions: Vec<zenoh::Session>,
        id: &str,
        max_seq: usize,
    ) -> anyhow::Result<Self> {
        anyhow::ensure!(sessions.len() >= 3, "estimator, client and bridge sessions");
        let id = robot(id);
        let mut cfg = RobotConfig::reference();
        cfg.robot.id = id.clone();
        let cancel = CancellationToken::new();
        let task = tokio::spawn(service::run(
            sessions[0].clone(),
            vec![cfg],
            ServiceOptions::default(),
            cancel.clone(),
        ));
        let clocks = Clocks::new(max_seq + 1);
        let c = Arc::clone(&clocks);
        let sub = sessions[1]
            .declare_subscriber(keys::contact(&id))
            .callback(move |sample| {
                if let Ok(contact) =
                    serde_json::from_slice::<ContactMsg>(&sample.payload().to_bytes())
                {
                    c.mark_received(contact.seq as u32 as usize);
                }
            })
            .await
            .zenoh_context(|| "subscriber")?;
        let publisher = raw_publisher(&sessions[2], keys::raw(&id)).await?;
        Ok(Self {
            clocks,
            publisher,
            sessions,
            cancel,
            task,
            _sub: sub,
        })
    }

    /// Wait until the estimator subscribes to raw, and the contact subscription reaches it.
    async fn ready(&self) -> anyhow::Result<()> {
        wait_matched(&self.publisher).await?;
        cpe_runtime::publish::wait_declarations_reach(
            &self.sessions[1],
            &self.sessions[0],
            Duration::from_secs(10),
        )
        .await
    }

    /// Stop the estimator, close the sessions, and return the latencies of `seqs`.
    async fn finish(self, seqs: &[usize]) -> anyhow::Result<(Percentiles, usize)> {
        let (lat, missing) = self.clocks.latencies(seqs);
        self.cancel.cancel();
        self.task.await.context("service task")??;
        drop(self.publisher);
        for s in self.sessions {
            s.close().await.zenoh_context(|| "zenoh")?;
        }
        Ok((percentiles(lat), missing))
    }
}

/// (d) The deployment of `deploy/`: a router, the estimator and the bridge as its clients, a
/// lab client receiving contact; once over plain TCP, once over TLS with mTLS and the ACL
/// (the shipped config files, certificates from `deploy/make-certs.sh`). Interleaved in
/// 500-sample chunks like (a) and (b). `None` when openssl is missing (not root).
async fn tls_vs_tcp(samples: &[RawMsg]) -> anyhow::Result<Option<(Latency, Latency)>> {
    let Some(deployment) = Deployment::make() else {
        return Ok(None);
    };
    let (max_seq, seqs) = seq_order(samples);
    let tcp_router = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .with_mode(Mode::Router)
        .open()
        .await?;
    let tcp_endpoint = cpe_runtime::presence::tcp_endpoint(&tcp_router).await?;
    let tcp_client = ZenohArgs::loopback(&[], &[tcp_endpoint.as_str()]).with_mode(Mode::Client);
    let tcp_sessions = vec![
        tcp_client.open().await?,
        tcp_client.open().await?,
        tcp_client.open().await?,
        tcp_router,
    ];
    let tcp = ContactPath::start(tcp_sessions, secure::ROBOT, max_seq).await?;

    let (tls_router, tls_port) = deployment.open_router(true).await;
    let tls_sessions = vec![
        deployment.open_client(Role::RobotService, tls_port).await,
        deployment.open_client(Role::Lab, tls_port).await,
        deployment.open_client(Role::RobotService, tls_port).await,
        tls_router,
    ];
    // Another robot id would need other certificates: both paths estimate r1, on two routers.
    let tls = ContactPath::start(tls_sessions, secure::ROBOT, max_seq).await?;
    tcp.ready().await?;
    tls.ready().await?;

    for chunk in samples.chunks(500) {
        paced_puts(&tcp.publisher, chunk, &tcp.clocks).await?;
        paced_puts(&tls.publisher, chunk, &tls.clocks).await?;
    }
    // As in (a) and (b): a sample not there 300 ms after the last put counts as missing.
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok(Some((tcp.finish(&seqs).await?, tls.finish(&seqs).await?)))
}

/// Fields of /proc/<pid>/status, kB.
fn proc_status_kb(pid: u32, field: &str) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

/// utime + stime of a process, s.
fn proc_cpu_s(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = text.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Busy and total time of all the machine's CPUs together, in jiffies (`/proc/stat`).
fn machine_jiffies() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().next()?.strip_prefix("cpu ")?;
    // user nice system idle iowait irq softirq steal (guest time is inside user and nice).
    let v: Vec<u64> = line
        .split_whitespace()
        .take(8)
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    let total: u64 = v.iter().sum();
    Some((total - v.get(3)? - v.get(4)?, total))
}

fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0)
}

/// The two series of (c).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Series {
    /// One `cpe-estimator run` with all N robots; the bench's sessions are its peers.
    #[default]
    OneProcess,
    /// Two `cpe-estimator run`, N/2 robots each, and the bench's sessions: all clients of one
    /// router (a child process).
    TwoProcesses,
}

impl Series {
    fn name(self) -> &'static str {
        match self {
            Series::OneProcess => "one_process",
            Series::TwoProcesses => "two_processes",
        }
    }
    fn label(self) -> &'static str {
        match self {
            Series::OneProcess => "1 process",
            Series::TwoProcesses => "2 + router",
        }
    }
}

/// CPU (cores, over the step: publishing and drain) and memory of one child process.
#[derive(Debug, Clone, Copy, Default)]
struct ProcUse {
    cores: f64,
    rss_mb: f64,
    hwm_mb: f64,
}

impl ProcUse {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({ "cores": self.cores, "rss_mb": self.rss_mb, "hwm_mb": self.hwm_mb })
    }
}

#[derive(Debug, Clone, Default)]
struct Step {
    series: Series,
    robots: usize,
    sustained: bool,
    publish_s: f64,
    samples_ok: usize,
    lost: u64,
    dropped: u64,
    missing: u64,
    /// One per estimator process.
    estimators: Vec<ProcUse>,
    /// The router of the two-process series.
    router: Option<ProcUse>,
    /// CPU of the bench process itself (publishers and status monitor), cores.
    bench_cores: f64,
    /// The whole machine's busy CPU (every process, the bench's and any other), cores.
    machine_busy_cores: f64,
    note: String,
}

impl Step {
    fn estimators_text(&self, f: impl Fn(&ProcUse) -> f64, precision: usize) -> String {
        let v: Vec<String> = self
            .estimators
            .iter()
            .map(|e| format!("{:.precision$}", f(e)))
            .collect();
        if v.is_empty() {
            "-".into()
        } else {
            v.join("+")
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "series": self.series.name(),
            "robots": self.robots,
            "sustained": self.sustained,
            "publish_s": self.publish_s,
            "robots_complete": self.samples_ok,
            "lost": self.lost,
            "dropped": self.dropped,
            "missing": self.missing,
            "estimators": self.estimators.iter().map(ProcUse::json).collect::<Vec<_>>(),
            "router": self.router.map(|r| r.json()),
            "bench_cores": self.bench_cores,
            "machine_busy_cores": self.machine_busy_cores,
            "note": self.note,
        })
    }
}

fn terminate(mut child: Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The child processes of a capacity step and their files: stopped (last started first) and
/// removed when dropped, whatever happened.
#[derive(Default)]
struct StepProcesses {
    children: Vec<Child>,
    paths: Vec<PathBuf>,
    logs: Vec<PathBuf>,
}

impl StepProcesses {
    /// The last lines of every child's stderr (for an error).
    fn log_tails(&self) -> String {
        let mut out = String::new();
        for log in &self.logs {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            out.push_str(&format!("--- {}\n", log.display()));
            for l in &lines[lines.len().saturating_sub(5)..] {
                out.push_str(l);
                out.push('\n');
            }
        }
        out
    }
}

impl Drop for StepProcesses {
    fn drop(&mut self) {
        while let Some(child) = self.children.pop() {
            terminate(child);
        }
        for p in self.paths.iter().chain(&self.logs) {
            let _ = std::fs::remove_dir_all(p);
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Set in the environment of the router child of the two-process series: this binary, run
/// with it, is that router and nothing else.
const ROUTER_CHILD_ENV: &str = "CPE_BENCH_ROUTER_CHILD";

/// The router child: a Zenoh router (cpe_runtime's `ZenohArgs`, `Mode::Router`) listening on
/// `tcp/127.0.0.1:0`; prints its endpoint on stdout, then runs until its stdin closes or it is
/// terminated.
async fn router_child() -> anyhow::Result<()> {
    let router = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .with_mode(Mode::Router)
        .open()
        .await?;
    let endpoint = cpe_runtime::presence::tcp_endpoint(&router).await?;
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{endpoint}")?;
        out.flush()?;
    }
    tokio::task::spawn_blocking(|| {
        let mut line = String::new();
        while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
            line.clear();
        }
    })
    .await
    .context("join")?;
    router.close().await.zenoh_context(|| "zenoh")?;
    Ok(())
}

/// Start the router child (this binary again) and return its endpoint.
async fn start_router(procs: &mut StepProcesses, log: PathBuf) -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("current_exe")?;
    let mut child = Command::new(&exe)
        .env(ROUTER_CHILD_ENV, "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log)?)
        .spawn()
        .with_context(|| format!("cannot start the router ({})", exe.display()))?;
    procs.logs.push(log);
    let stdout = child.stdout.take().context("router stdout")?;
    procs.children.push(child);
    // If the router dies, its stdout closes and the read ends.
    let read = tokio::task::spawn_blocking(move || {
        let mut line = String::new();
        std::io::BufReader::new(stdout)
            .read_line(&mut line)
            .map(|_| line)
    });
    let line = tokio::time::timeout(Duration::from_secs(30), read)
        .await
        .context("the router printed no endpoint within 30 s")?
        .context("join")??;
    let endpoint = line.trim().to_owned();
    anyhow::ensure!(
        endpoint.starts_with("tcp/"),
        "the router printed no endpoint ({line:?})"
    );
    Ok(endpoint)
}

/// Wait until a child's log says its Zenoh session is open (a client's lists no endpoint).
async fn wait_session_open(log: &std::path::Path, timeout: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    loop {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if cpe_runtime::testing::reported_endpoints(&text).is_some() {
            return Ok(());
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "no `zenoh session open` line in {} within {timeout:?}:\n{text}",
            log.display()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// (c) One step: N robots at 1 kHz for 10 s into one child `cpe-estimator run` (listening,
/// the bench's sessions its peers), or into two (N/2 robots each, their own config folders)
/// that are clients of a router child, like the bench's sessions. An error (a child that
/// would not start, a subscription that never arrived) is a step not sustained, its note the
/// error.
async fn capacity_step(
    bin: &PathBuf,
    n: usize,
    samples: &Arc<Vec<Vec<u8>>>,
    series: Series,
) -> Step {
    let mut step = Step {
        series,
        robots: n,
        ..Step::default()
    };
    let mut procs = StepProcesses::default();
    if let Err(e) = capacity_run(bin, samples, &mut step, &mut procs).await {
        step.sustained = false;
        step.note = format!("error: {e:#}");
        eprintln!(
            "  {} {n} robots: {}\n{}",
            series.label(),
            step.note,
            procs.log_tails()
        );
    }
    step
}

async fn capacity_run(
    bin: &PathBuf,
    samples: &Arc<Vec<Vec<u8>>>,
    step: &mut Step,
    procs: &mut StepProcesses,
) -> anyhow::Result<()> {
    let n = step.robots;
    let base = std::env::temp_dir().join(format!(
        "cpe-bench-pipeline-{}-{}-{n}",
        std::process::id(),
        step.series.name()
    ));
    let ids: Vec<RobotId> = (0..n).map(|i| robot(&format!("b{i:03}"))).collect();
    // The robots of each estimator process.
    let halves: Vec<&[RobotId]> = match step.series {
        Series::OneProcess => vec![&ids[..]],
        Series::TwoProcesses => {
            anyhow::ensure!(n >= 2, "two estimators need 2 robots at least");
            vec![&ids[..n / 2], &ids[n / 2..]]
        }
    };
    let router = match step.series {
        Series::OneProcess => None,
        Series::TwoProcesses => {
            let endpoint = start_router(procs, base.with_extension("router.stderr")).await?;
            let pid = procs.children.last().map(Child::id).context("router")?;
            Some((endpoint, pid))
        }
    };
    let mut pids = Vec::new();
    let mut logs = Vec::new();
    for (k, half) in halves.iter().enumerate() {
        let dir = base.with_extension(k.to_string());
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        procs.paths.push(dir.clone());
        for id in *half {
            let mut cfg = RobotConfig::reference();
            cfg.robot.id = id.clone();
            std::fs::write(dir.join(format!("{id}.toml")), cfg.to_toml_string()?)?;
        }
        // The one process listens on a port the OS picks and says which in its log (the one
        // INFO line kept); the two are clients of the router.
        let log = dir.with_extension(format!("{k}.stderr"));
        let mut cmd = Command::new(bin);
        cmd.args(["run", "--config"]).arg(&dir);
        match &router {
            None => cmd.args(["--listen", "tcp/127.0.0.1:0"]),
            Some((endpoint, _)) => cmd.args(["--mode", "client", "--connect", endpoint]),
        };
        // `CPE_BENCH_CACHE_SAMPLES=N`: the children's `--cache-samples` (default: theirs, 30 000;
        // 0 is the lean lab's setting, whose memory does not grow with the per-sample caches).
        if let Ok(n) = std::env::var("CPE_BENCH_CACHE_SAMPLES") {
            cmd.args(["--cache-samples", n.as_str()]);
        }
        let child = cmd
            .args(["--status-interval-s", "0.25"])
            .env("RUST_LOG", "warn,cpe_runtime=info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log)?)
            .spawn()
            .with_context(|| format!("cannot start {}", bin.display()))?;
        procs.logs.push(log.clone());
        pids.push(child.id());
        procs.children.push(child);
        logs.push(log);
    }
    let peer = match &router {
        None => {
            let log = logs[0].clone();
            let listening = tokio::task::spawn_blocking(move || {
                cpe_runtime::testing::wait_reported_endpoint(&log, "tcp", Duration::from_secs(30))
            })
            .await
            .context("join")??;
            ZenohArgs::loopback(&[], &[listening.as_str()])
        }
        Some((endpoint, _)) => {
            for log in &logs {
                wait_session_open(log, Duration::from_secs(30)).await?;
            }
            ZenohArgs::loopback(&[], &[endpoint.as_str()]).with_mode(Mode::Client)
        }
    };
    let monitor = peer.open().await?;
    // A viewer watching one robot's contact per estimator, declared before the status
    // subscriber: a first status received from each says both subscriptions have reached it.
    let mut viewers = Vec::new();
    for half in &halves {
        viewers.push(
            monitor
                .declare_subscriber(keys::contact(&half[0]))
                .callback(|_| {})
                .await
                .zenoh_context(|| "zenoh")?,
        );
    }
    let statuses: Arc<Mutex<HashMap<RobotId, EstimatorStatus>>> = Arc::default();
    let st = Arc::clone(&statuses);
    let _status_sub = monitor
        .declare_subscriber("cpe/*/status")
        .callback(move |sample| {
            if let Ok(StatusMsg::Estimator(s)) =
                serde_json::from_slice::<StatusMsg>(&sample.payload().to_bytes())
            {
                if let Ok(mut map) = st.lock() {
                    map.insert(s.robot.clone(), s);
                }
            }
        })
        .await
        .zenoh_context(|| "zenoh")?;
    let mut bridges = Vec::new();
    for _ in 0..PUBLISHER_SESSIONS.min(n) {
        bridges.push(peer.open().await?);
    }
    let mut groups: Vec<Vec<zenoh::pubsub::Publisher<'static>>> =
        (0..bridges.len()).map(|_| Vec::new()).collect();
    for (i, id) in ids.iter().enumerate() {
        let p = raw_publisher(&bridges[i % bridges.len()], keys::raw(id)).await?;
        groups[i % bridges.len()].push(p);
    }
    for g in &groups {
        for p in g {
            wait_matched(p).await?;
        }
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let heard = {
            let map = statuses.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
            halves
                .iter()
                .filter(|h| h.iter().any(|id| map.contains_key(id)))
                .count()
        };
        if heard == halves.len() {
            break;
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "no status from {} of {} estimators within 10 s",
            halves.len() - heard,
            halves.len()
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let router_pid = router.as_ref().map(|(_, pid)| *pid);
    let cpu0: Vec<Option<f64>> = pids.iter().map(|&p| proc_cpu_s(p)).collect();
    let router_cpu0 = router_pid.and_then(proc_cpu_s);
    let bench_cpu0 = proc_cpu_s(std::process::id());
    let machine0 = machine_jiffies();
    let t0 = Instant::now();
    let total = (CAPACITY_S * 1000) as usize;
    let per_batch = BATCH_MS as usize;
    let mut tasks = Vec::new();
    for g in groups {
        let samples = Arc::clone(samples);
        tasks.push(tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(BATCH_MS));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
            let mut next = 0usize;
            while next < total {
                tick.tick().await;
                let end = (next + per_batch).min(total);
                for p in &g {
                    for payload in &samples[next..end] {
                        p.put(payload.clone()).await.zenoh_context(|| "put")?;
                    }
                }
                next = end;
            }
            anyhow::Ok(g)
        }));
    }
    let mut keep = Vec::new();
    for t in tasks {
        keep.push(t.await.context("publisher task")??);
    }
    step.publish_s = t0.elapsed().as_secs_f64();
    // Drain: every robot must report all samples, with nothing lost or dropped.
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let done = {
            let map = statuses.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
            ids.iter()
                .filter(|id| map.get(*id).is_some_and(|s| s.samples >= total as u64))
                .count()
        };
        if done == n || Instant::now() > deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let elapsed_s = t0.elapsed().as_secs_f64();
    let usage = |pid: u32, c0: Option<f64>| ProcUse {
        cores: match (c0, proc_cpu_s(pid)) {
            (Some(c0), Some(c1)) => (c1 - c0) / elapsed_s,
            _ => 0.0,
        },
        rss_mb: proc_status_kb(pid, "VmRSS:").unwrap_or(0) as f64 / 1024.0,
        hwm_mb: proc_status_kb(pid, "VmHWM:").unwrap_or(0) as f64 / 1024.0,
    };
    step.estimators = pids
        .iter()
        .zip(&cpu0)
        .map(|(&p, &c0)| usage(p, c0))
        .collect();
    step.router = router_pid.map(|p| usage(p, router_cpu0));
    if let (Some(c0), Some(c1)) = (bench_cpu0, proc_cpu_s(std::process::id())) {
        step.bench_cores = (c1 - c0) / elapsed_s;
    }
    if let (Some((busy0, all0)), Some((busy1, all1))) = (machine0, machine_jiffies()) {
        if all1 > all0 {
            step.machine_busy_cores =
                (busy1 - busy0) as f64 / (all1 - all0) as f64 * cores() as f64;
        }
    }
    {
        let map = statuses.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
        for id in &ids {
            match map.get(id) {
                Some(s) => {
                    if s.samples >= total as u64 {
                        step.samples_ok += 1;
                    } else {
                        step.missing += total as u64 - s.samples;
                    }
                    step.lost += s.lost;
                    step.dropped += s.dropped.bad_payload + s.dropped.publish_error;
                }
                None => step.missing += total as u64,
            }
        }
    }
    let pace_ok = step.publish_s <= CAPACITY_S as f64 * 1.05;
    step.sustained = pace_ok && step.samples_ok == n && step.lost == 0 && step.dropped == 0;
    if !pace_ok {
        step.note = format!(
            "publishing fell behind ({:.2} s for {} s)",
            step.publish_s, CAPACITY_S
        );
    } else if step.samples_ok < n {
        step.note = format!(
            "{} of {n} robots incomplete, {} samples short",
            n - step.samples_ok,
            step.missing
        );
    }
    drop(keep);
    for b in bridges {
        let _ = b.close().await;
    }
    drop(viewers);
    let _ = monitor.close().await;
    Ok(())
}

/// The capacity steps: `CPE_BENCH_STEPS` (comma-separated robot counts) or [`STEPS`].
fn capacity_steps() -> anyhow::Result<(Vec<usize>, &'static str)> {
    match std::env::var("CPE_BENCH_STEPS") {
        Ok(v) if !v.trim().is_empty() => {
            let steps = v
                .split(',')
                .map(|s| {
                    s.trim()
                        .parse::<usize>()
                        .ok()
                        .filter(|&n| n >= 2)
                        .with_context(|| {
                            format!("CPE_BENCH_STEPS={v:?}: {s:?} is not a robot count >= 2")
                        })
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Ok((steps, "CPE_BENCH_STEPS"))
        }
        _ => Ok((STEPS.to_vec(), "default")),
    }
}

/// Runs `series` over `steps`, stopping at its first failure.
async fn capacity_series(
    bin: &PathBuf,
    steps: &[usize],
    payloads: &Arc<Vec<Vec<u8>>>,
    series: Series,
) -> Vec<Step> {
    let mut out = Vec::new();
    for &n in steps {
        let step = capacity_step(bin, n, payloads, series).await;
        eprintln!(
            "  {} {n:>4} robots: {} (publish {:.2} s, lost {}, dropped {}, missing {}, estimator cores {}, RSS {} MB, bench {:.2} cores, machine {:.2} of {} cores busy) {}",
            series.label(),
            if step.sustained { "sustained" } else { "NOT sustained" },
            step.publish_s,
            step.lost,
            step.dropped,
            step.missing,
            step.estimators_text(|e| e.cores, 2),
            step.estimators_text(|e| e.rss_mb, 1),
            step.bench_cores,
            step.machine_busy_cores,
            cores(),
            step.note
        );
        let ok = step.sustained;
        out.push(step);
        if !ok {
            break;
        }
    }
    out
}

/// The most robots sustained, and whether that was the last step (the real limit is higher).
fn max_sustained(steps: &[Step], tried: &[usize]) -> (usize, bool) {
    let max = steps
        .iter()
        .take_while(|s| s.sustained)
        .map(|s| s.robots)
        .last()
        .unwrap_or(0);
    (max, max > 0 && tried.last() == Some(&max))
}

fn main() -> anyhow::Result<()> {
    if std::env::var_os(ROUTER_CHILD_ENV).is_some() {
        return tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()?
            .block_on(router_child());
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async_main())
}

/// The 1-minute load average: other work on the same cores shows up in the latency tails.
fn loadavg_1m() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|t| t.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

/// Results of (a) and (b).
type Latencies = ((Percentiles, usize), (Percentiles, usize));

async fn async_main() -> anyhow::Result<()> {
    let only_capacity = match std::env::var("CPE_BENCH_ONLY") {
        Ok(v) if v == "capacity" => true,
        Ok(v) if v.is_empty() => false,
        Ok(v) => anyhow::bail!("CPE_BENCH_ONLY={v:?}: only `capacity` is known"),
        Err(_) => false,
    };
    let (step_list, steps_from) = capacity_steps()?;
    let load_start = loadavg_1m();
    let mut lat: Option<Latencies> = None;
    let mut deployment = None;
    if !only_capacity {
        let samples = sim_samples(LATENCY_SAMPLES + WARMUP)?;
        lat = Some(latencies(&samples).await?);
        deployment = tls_vs_tcp(&samples).await?;
    }

    let bin = workspace_root().join("target/release/cpe-estimator");
    let mut one = Vec::new();
    let mut two = Vec::new();
    let bin_note;
    if bin.is_file() {
        let age_s = std::fs::metadata(&bin)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .map(|d| d.as_secs());
        bin_note = format!("{} (built {} s ago)", bin.display(), age_s.unwrap_or(0));
        let cap_raw = sim_samples((CAPACITY_S * 1000) as usize)?;
        anyhow::ensure!(
            cap_raw.len() == (CAPACITY_S * 1000) as usize,
            "the scenario is shorter than {CAPACITY_S} s"
        );
        // Every robot runs the same stream; the payloads are encoded once, with seq 0..N.
        let payloads: Vec<Vec<u8>> = cap_raw
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut r = *r;
                r.sample.seq = i as u32;
                serde_json::to_vec(&r)
            })
            .collect::<Result<_, _>>()?;
        let payloads = Arc::new(payloads);
        one = capacity_series(&bin, &step_list, &payloads, Series::OneProcess).await;
        two = capacity_series(&bin, &step_list, &payloads, Series::TwoProcesses).await;
    } else {
        bin_note = format!(
            "{} missing: run `cargo build --release -p cpe-estimator` first",
            bin.display()
        );
        eprintln!("capacity step skipped: {bin_note}");
    }

    let (max_robots, max_capped) = max_sustained(&one, &step_list);
    let (max_two, max_two_capped) = max_sustained(&two, &step_list);
    let ratio_two_one = (max_robots > 0).then(|| max_two as f64 / max_robots as f64);
    let at_100 = one
        .iter()
        .find(|s| s.robots == 100)
        .and_then(|s| s.estimators.first().copied());
    let ratio_p50 = lat.map(|((bare, _), (pipe, _))| pipe.p50_us / bare.p50_us);
    let ratio_p99 = lat.map(|((bare, _), (pipe, _))| pipe.p99_us / bare.p99_us);

    match lat {
        Some(((bare, bare_missing), (pipe, pipe_missing))) => {
            println!(
                "pipeline benchmark (loopback, 1 kHz, {} latency samples after {} warm-up)",
                bare.n, WARMUP
            );
            println!(
                "{:<34} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
                "path", "p50 µs", "p90 µs", "p95 µs", "p99 µs", "max µs", "missing"
            );
            print_rows(&[
                ("(a) bare hop raw → subscriber", bare, bare_missing),
                ("(b) raw → estimator → contact", pipe, pipe_missing),
            ]);
        }
        None => println!("pipeline benchmark: (a), (b) and (d) skipped (CPE_BENCH_ONLY=capacity)"),
    }
    println!(
        "machine load average (1 min): {load_start:.2} at start, {:.2} at end, on {} cores",
        loadavg_1m(),
        cores()
    );
    if let (Some(r50), Some(r99)) = (ratio_p50, ratio_p99) {
        println!(
            "ratio pipeline/bare: p50 {r50:.2}x (target <= 2.5x), p99 {r99:.2}x (target <= 3x)"
        );
    }
    let (tls_json, tls_ratio_p50, tls_ratio_p95) = match deployment {
        Some(((tcp, tcp_missing), (tls, tls_missing))) => {
            println!(
                "(d) deployment: router + estimator, bridge and lab as its clients, raw → contact"
            );
            print_rows(&[
                ("    plain TCP, no ACL", tcp, tcp_missing),
                ("    TLS + mTLS + ACL (deploy/)", tls, tls_missing),
            ]);
            let r50 = tls.p50_us / tcp.p50_us;
            let r95 = tls.p95_us / tcp.p95_us;
            println!("ratio TLS/TCP: p50 {r50:.2}x (expected <= 1.3x), p95 {r95:.2}x");
            (
                serde_json::json!({
                    "tcp_p50_us": tcp.p50_us,
                    "tcp_p95_us": tcp.p95_us,
                    "tcp_p99_us": tcp.p99_us,
                    "tls_p50_us": tls.p50_us,
                    "tls_p95_us": tls.p95_us,
                    "tls_p99_us": tls.p99_us,
                    "tcp_missing": tcp_missing,
                    "tls_missing": tls_missing,
                }),
                Some(r50),
                Some(r95),
            )
        }
        None if only_capacity => (serde_json::Value::Null, None, None),
        None => {
            println!("(d) TLS vs TCP skipped: openssl missing (deploy/make-certs.sh needs it)");
            (serde_json::Value::Null, None, None)
        }
    };
    println!("(c) capacity, child {bin_note}; steps {step_list:?} ({steps_from})");
    println!(
        "{:<10} {:>6} {:>9} {:>9} {:>6} {:>7} {:>8} {:>11} {:>11} {:>11} {:>12} {:>6} {:>8}  note",
        "series",
        "robots",
        "sustained",
        "publish s",
        "lost",
        "dropped",
        "missing",
        "est. cores",
        "est. RSS MB",
        "est. HWM MB",
        "router c/MB",
        "bench",
        "machine"
    );
    for s in one.iter().chain(&two) {
        let router = s
            .router
            .map(|r| format!("{:.2}/{:.1}", r.cores, r.rss_mb))
            .unwrap_or_else(|| "-".into());
        println!(
            "{:<10} {:>6} {:>9} {:>9.2} {:>6} {:>7} {:>8} {:>11} {:>11} {:>11} {:>12} {:>6.2} {:>8.2}  {}",
            s.series.label(),
            s.robots,
            s.sustained,
            s.publish_s,
            s.lost,
            s.dropped,
            s.missing,
            s.estimators_text(|e| e.cores, 2),
            s.estimators_text(|e| e.rss_mb, 1),
            s.estimators_text(|e| e.hwm_mb, 1),
            router,
            s.bench_cores,
            s.machine_busy_cores,
            s.note
        );
    }
    let plus = |capped: bool| if capped { "+ (the last step)" } else { "" };
    println!(
        "(cores over each step: estimator, router, bench = this process's publishers and \
         monitor, machine = all CPUs busy, of {})",
        cores()
    );
    println!(
        "max robots at 1 kHz: one process {max_robots}{}, two processes behind one router \
         {max_two}{}, ratio two/one {}",
        plus(max_capped),
        plus(max_two_capped),
        ratio_two_one.map_or("-".into(), |r| format!("{r:.2}x"))
    );
    let json = serde_json::json!({
        "bare_hop_p50_us": lat.map(|((b, _), _)| b.p50_us),
        "bare_hop_p99_us": lat.map(|((b, _), _)| b.p99_us),
        "pipeline_p50_us": lat.map(|(_, (p, _))| p.p50_us),
        "pipeline_p99_us": lat.map(|(_, (p, _))| p.p99_us),
        "bare_hop_p95_us": lat.map(|((b, _), _)| b.p95_us),
        "pipeline_p95_us": lat.map(|(_, (p, _))| p.p95_us),
        "loadavg_1m_start": load_start,
        "loadavg_1m_end": loadavg_1m(),
        "ratio_p50": ratio_p50,
        "ratio_p99": ratio_p99,
        "bare_missing": lat.map(|((_, m), _)| m),
        "pipeline_missing": lat.map(|(_, (_, m))| m),
        "max_robots_1khz": max_robots,
        "max_robots_1khz_two_processes": max_two,
        "max_robots_1khz_is_last_step": max_capped,
        "max_robots_1khz_two_processes_is_last_step": max_two_capped,
        "ratio_two_processes_one_process": ratio_two_one,
        "rss_mb_100_robots": at_100.map(|e| e.rss_mb),
        "hwm_mb_100_robots": at_100.map(|e| e.hwm_mb),
        "estimator_cores_100_robots": at_100.map(|e| e.cores),
        "steps_tried": one.iter().map(|s| s.robots).collect::<Vec<_>>(),
        "steps_tried_two_processes": two.iter().map(|s| s.robots).collect::<Vec<_>>(),
        "capacity_steps": one.iter().chain(&two).map(Step::json).collect::<Vec<_>>(),
        "machine_cores": cores(),
        "deployment": tls_json,
        "ratio_tls_tcp_p50": tls_ratio_p50,
        "ratio_tls_tcp_p95": tls_ratio_p95,
    });
    println!("{json}");
    Ok(())
}
