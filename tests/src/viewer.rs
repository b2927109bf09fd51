//! Helpers for the Rerun logger tests and the viewer benchmark.
//!
//! [`synthetic_robot`] generates, without the simulator or the estimator, the messages one robot
//! would publish at 1 kHz: a straight push at 0.2 m/s with one contact at a known position,
//! as `(key, JSON bytes)` pairs for `torque`, `pose`, `contact` and `truth` per sample, plus a
//! status line every second and a firmware text line every 2 s. [`publish`] puts them on a
//! Zenoh session at a given rate. The estimate is the truth plus a deterministic, decaying
//! offset, so a test can check that "the contact series ends near the truth".

use std::time::{Duration, Instant};

use cpe_protocol::keys;
use cpe_protocol::msg::{
    ContactMsg, LogMsg, PoseMsg, TorqueMsg, TruthMsg, WheelTorque, ENCODING_JSON,
};
use cpe_protocol::status::StatusMsg;
use cpe_runtime::ZenohContext;

/// The scripted contact of [`synthetic_robot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticContact {
    /// Contact starts, s.
    pub start_s: f64,
    /// Contact ends, s (exclusive).
    pub end_s: f64,
    /// True position from the left wheel, m.
    pub from_left_m: f64,
    /// True force, N.
    pub force_n: f64,
}

impl Default for SyntheticContact {
    fn default() -> Self {
        Self {
            start_s: 1.0,
            end_s: f64::INFINITY,
            from_left_m: 0.15,
            force_n: 12.0,
        }
    }
}

/// One Zenoh message: key and JSON payload.
pub type Msg = (String, Vec<u8>);

/// Messages of one robot over `samples` periods of 1 ms, in publish order.
pub fn synthetic_robot(robot: &str, samples: u64, contact: SyntheticContact) -> Vec<Msg> {
    let mut out = Vec::with_capacity(samples as usize * 4 + 16);
    let robot = &crate::net::robot(robot);
    let (k_torque, k_pose, k_contact, k_truth) = (
        keys::torque(robot),
        keys::pose(robot),
        keys::contact(robot),
        keys::truth(robot),
    );
    let w_m = 0.375;
    let v_m_s = 0.2;
    for seq in 0..samples {
        let t_s = seq as f64 * 0.001;
        let in_contact = t_s >= contact.start_s && t_s < contact.end_s;
        let x_true = in_contact.then_some(contact.from_left_m);
        let force = if in_contact { contact.force_n } else { 0.0 };
        // The estimate converges on the truth: offset 50 mm · e^{−(t−t0)/0.3 s}.
        let x_est = x_true.map(|x| x + 0.05 * (-(t_s - contact.start_s) / 0.3).exp());
        let tau_r = force * 0.05 * contact.from_left_m / w_m;
        let tau_l = force * 0.05 - tau_r;
        let wheel = |reaction_nm: f64| WheelTorque {
            command_nm: 0.1 + reaction_nm,
            disturbance_nm: 0.05 + reaction_nm,
            reaction_nm,
        };
        let torque = TorqueMsg {
            t_s,
            seq,
            left: wheel(tau_l * f64::from(u8::from(in_contact))),
            right: wheel(tau_r),
        };
        let pose = PoseMsg {
            t_s,
            seq,
            x_m: v_m_s * t_s,
            y_m: 0.0,
            heading_rad: 0.0,
            v_m_s,
            omega_rad_s: 0.0,
        };
        let c = ContactMsg {
            t_s,
            seq,
            in_contact,
            force_n: force,
            from_left_m: x_est,
            from_right_m: x_est.map(|x| w_m - x),
            std_m: in_contact.then_some(0.002),
            object_depth_m: in_contact.then_some(0.1),
            object_depth_std_m: in_contact.then_some(0.05),
            force_magnitude_n: in_contact.then_some(force),
        };
        let truth = TruthMsg {
            t_s,
            seq,
            in_contact,
            from_left_m: x_true,
            force_n: force,
            x_m: v_m_s * t_s,
            y_m: 0.0,
            heading_rad: 0.0,
            object_depth_m: in_contact.then_some(0.1),
            v_m_s,
            ..TruthMsg::default()
        };
        let json = |v: &dyn erased::Ser| v.to_vec();
        out.push((k_torque.clone(), json(&torque)));
        out.push((k_pose.clone(), json(&pose)));
        out.push((k_contact.clone(), json(&c)));
        out.push((k_truth.clone(), json(&truth)));
        if seq % 1000 == 999 {
            let status = serde_json::json!({"service": "synthetic", "samples": seq + 1, "lost": 0});
            out.push((keys::status(robot), status.to_string().into_bytes()));
        }
        if seq % 2000 == 0 {
            let log = LogMsg {
                rx_unix_ns: 1_700_000_000_000_000_000 + seq * 1_000_000,
                text: format!("dbg: seq={seq}"),
            };
            out.push((
                keys::log(robot),
                serde_json::to_vec(&log).unwrap_or_default(),
            ));
        }
    }
    out
}

mod erased {
    /// Object-safe JSON serialization of the payload structs.
    pub trait Ser {
        fn to_vec(&self) -> Vec<u8>;
    }
    impl<T: serde::Serialize> Ser for T {
        fn to_vec(&self) -> Vec<u8> {
            serde_json::to_vec(self).unwrap_or_default()
        }
    }
}

/// The messages of several robots interleaved sample by sample (as they would arrive).
pub fn synthetic_fleet(robots: usize, samples: u64) -> Vec<Msg> {
    let per: Vec<Vec<Msg>> = (0..robots)
        .map(|i| {
            let c = SyntheticContact {
                from_left_m: 0.05 + 0.01 * (i % 25) as f64,
                ..SyntheticContact::default()
            };
            synthetic_robot(&format!("r{}", i + 1), samples, c)
        })
        .collect();
    let mut out = Vec::with_capacity(per.iter().map(Vec::len).sum());
    let mut iters: Vec<_> = per.into_iter().map(|v| v.into_iter().peekable()).collect();
    loop {
        let mut any = false;
        for it in iters.iter_mut() {
            // 4 messages per sample (+ occasional status/log): take up to 4 at a time.
            for _ in 0..4 {
                if let Some(m) = it.next() {
                    out.push(m);
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
    }
    out
}

/// Publish `msgs` on `session`, `per_ms` messages per millisecond of wall time (paced), with
/// congestion control `Block`.
pub async fn publish(session: &zenoh::Session, msgs: &[Msg], per_ms: usize) -> anyhow::Result<()> {
    let start = Instant::now();
    for (i, chunk) in msgs.chunks(per_ms.max(1)).enumerate() {
        for (key, bytes) in chunk {
            session
                .put(key.as_str(), bytes.clone())
                .encoding(ENCODING_JSON)
                // Block instead of Zenoh's default drop under congestion: the tests and the
                // bench count every message, so a receiver that cannot keep up must show.
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .await
                .zenoh_context(|| format!("put {key}"))?;
        }
        let due = start + Duration::from_millis(i as u64 + 1);
        let now = Instant::now();
        if due > now {
            tokio::time::sleep(due - now).await;
        }
    }
    Ok(())
}

/// The per-sample messages (torque, pose, contact, truth) among `msgs`: what a logger's
/// `per_sample` counter must reach once it has everything.
pub fn per_sample_count(msgs: &[Msg]) -> u64 {
    msgs.iter()
        .filter(|(key, _)| {
            ["/torque", "/pose", "/contact", "/truth"]
                .iter()
                .any(|t| key.ends_with(t))
        })
        .count() as u64
}

/// Wait until a subscriber for `key` is known to `session` (a publisher there matches it).
pub async fn wait_subscribed(
    session: &zenoh::Session,
    key: &str,
    timeout: Duration,
) -> anyhow::Result<()> {
    let publisher = session
        .declare_publisher(key.to_owned())
        .await
        .zenoh_context(|| format!("cannot declare a publisher on {key}"))?;
    let deadline = Instant::now() + timeout;
    loop {
        let matching = publisher
            .matching_status()
            .await
            .zenoh_context(|| format!("matching status of {key}"))?;
        if matching.matching() {
            return Ok(());
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "nobody subscribed to {key} within {timeout:?}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Wait until every distinct key among `msgs` has a subscriber known to `session`.
///
/// Waiting for the first key alone races: a logger declares its subscribers one after the
/// other (the advanced `contact`, `pose` and `torque` ones, then the plain one that takes
/// `truth`), so the first key can match while a later one still has nobody, and that key's
/// first messages are lost. (CI saw this once: the logger never counted every message.)
pub async fn wait_subscribed_all(
    session: &zenoh::Session,
    msgs: &[Msg],
    timeout: Duration,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    let mut keys: Vec<&str> = msgs.iter().map(|(key, _)| key.as_str()).collect();
    keys.sort_unstable();
    keys.dedup();
    for key in keys {
        let left = deadline.saturating_duration_since(Instant::now());
        wait_subscribed(session, key, left).await?;
    }
    Ok(())
}

/// Wait until a logger's status (on `cpe/*/status`, seen from `session`) counts `per_sample`
/// per-sample messages received: then everything published before has arrived.
pub async fn wait_logged(
    session: &zenoh::Session,
    per_sample: u64,
    timeout: Duration,
) -> anyhow::Result<()> {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _sub = session
        .declare_subscriber("cpe/*/status")
        .callback(move |s| {
            if let Ok(StatusMsg::Viewer(v)) = serde_json::from_slice(&s.payload().to_bytes()) {
                let _ = tx.send(v.counts.per_sample);
            }
        })
        .await
        .zenoh_context(|| "cannot subscribe to cpe/*/status")?;
    let wait = async {
        while let Some(n) = rx.recv().await {
            if n >= per_sample {
                return Ok(());
            }
        }
        anyhow::bail!("the status subscription ended")
    };
    tokio::time::timeout(timeout, wait).await.map_err(|_| {
        anyhow::anyhow!("the logger did not count {per_sample} messages within {timeout:?}")
    })?
}

/// Run `tests/python/check_rrd.py` on `rrd` with `args`; returns its JSON line. Fails with the
/// install hint when rerun-sdk is missing (never skips).
pub fn check_rrd(rrd: &std::path::Path, args: &[&str]) -> anyhow::Result<serde_json::Value> {
    let script = crate::net::workspace_root().join("tests/python/check_rrd.py");
    let out = std::process::Command::new(crate::net::python())
        .arg(&script)
        .arg(rrd)
        .args(args)
        .output()
        .map_err(|e| {
            anyhow::anyhow!("cannot run {} ({e}); set $CPE_PYTHON", crate::net::python())
        })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(2) {
        anyhow::bail!(
            "the Python rerun-sdk is missing: pip install -r tests/python/requirements.txt\n{stderr}"
        );
    }
    let line = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(line)
        .map_err(|e| anyhow::anyhow!("check_rrd.py printed no JSON ({e}): {stdout}\n{stderr}"))?;
    if !out.status.success() {
        anyhow::bail!("check_rrd.py failed on {}: {v}\n{stderr}", rrd.display());
    }
    Ok(v)
}
