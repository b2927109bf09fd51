//! Who is there: the endpoints a session really listens on, and waiting for services'
//! liveliness tokens instead of sleeping.
//!
//! * [`listening_endpoints`]: the locators a session bound, with the port the OS chose for a
//!   `:0` listener (so nothing needs a "free port" picked in advance).
//! * [`wait_until_alive`]: wait until named services of a robot hold their
//!   `cpe/<robot>/alive/<service>` tokens (docs/interface.md: wait for a service's token before
//!   publishing to it).

use std::time::{Duration, Instant};

use cpe_protocol::{keys, RobotId, RobotPattern};
use tokio_util::sync::CancellationToken;

use crate::error::ZenohContext;

/// The endpoints `session` listens on, as `proto/addr:port` strings, with the real port of a
/// listener that asked for port 0.
pub async fn listening_endpoints(session: &zenoh::Session) -> Vec<String> {
    session
        .info()
        .locators()
        .await
        .iter()
        .map(ToString::to_string)
        .collect()
}

/// The first TCP endpoint `session` listens on (what a test or an in-process pipeline gives
/// its other sessions to `--connect`).
pub async fn tcp_endpoint(session: &zenoh::Session) -> anyhow::Result<String> {
    let all = listening_endpoints(session).await;
    all.iter()
        .find(|e| e.starts_with("tcp/"))
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("the session listens on no tcp endpoint ({all:?})"))
}

/// Wait until each of `services` of `robot` holds its liveliness token
/// (`cpe/<robot>/alive/<service>`), or fail after `timeout` naming the missing ones, or when
/// `cancel` fires.
pub async fn wait_until_alive(
    session: &zenoh::Session,
    robot: &RobotId,
    services: &[&str],
    timeout: Duration,
    cancel: &CancellationToken,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    let key = keys::alive_pattern(&RobotPattern::One(robot.clone()));
    loop {
        let replies = session
            .liveliness()
            .get(&key)
            .timeout(Duration::from_millis(500))
            .await
            .zenoh_context(|| format!("cannot query {key}"))?;
        let mut alive = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                alive.push(sample.key_expr().to_string());
            }
        }
        let missing: Vec<&str> = services
            .iter()
            .copied()
            .filter(|s| !alive.contains(&keys::alive(robot, s)))
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "these services of {robot} did not come up within {timeout:?}: {missing:?}"
        );
        if cancel.is_cancelled() {
            anyhow::bail!("cancelled while waiting for {missing:?}");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The `--connect` endpoints each open session was given (by zid), for messages that say
/// where a service is waiting.
static CONNECT: std::sync::Mutex<Vec<(zenoh::session::ZenohId, Vec<String>)>> =
    std::sync::Mutex::new(Vec::new());

/// Remember the endpoints `session` connects to ([`crate::ZenohArgs::open`] does it).
pub fn remember_connect(session: &zenoh::Session, connect: Vec<String>) {
    let mut all = CONNECT.lock().unwrap_or_else(|p| p.into_inner());
    all.retain(|(zid, _)| *zid != session.zid());
    all.push((session.zid(), connect));
}

/// The endpoints `session` connects to (empty if it was not opened by
/// [`crate::ZenohArgs::open`] or connects nowhere).
pub fn connect_endpoints(session: &zenoh::Session) -> Vec<String> {
    let all = CONNECT.lock().unwrap_or_else(|p| p.into_inner());
    all.iter()
        .find(|(zid, _)| *zid == session.zid())
        .map(|(_, c)| c.clone())
        .unwrap_or_default()
}

/// How many routers and peers `session` has a link with.
pub async fn linked(session: &zenoh::Session) -> usize {
    let info = session.info();
    info.routers_zid().await.count() + info.peers_zid().await.count()
}

/// Where `session` is, in words: `listening on [...], connecting to [...], linked to N`.
pub async fn whereabouts(session: &zenoh::Session) -> String {
    format!(
        "listening on {:?}, connecting to {:?}, linked to {} router(s)/peer(s)",
        listening_endpoints(session).await,
        connect_endpoints(session),
        linked(session).await
    )
}

/// The robots that hold a `cpe/<robot>/alive/<service>` token, sorted (an empty list if the
/// query fails or nobody answers within 500 ms).
pub async fn alive_robots(session: &zenoh::Session, service: &str) -> Vec<String> {
    let key = format!("{}/*/alive/{service}", keys::PREFIX);
    let Ok(replies) = session
        .liveliness()
        .get(&key)
        .timeout(Duration::from_millis(500))
        .await
    else {
        return Vec::new();
    };
    let mut robots = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if let Some(robot) = sample.key_expr().as_str().split('/').nth(1) {
                robots.push(robot.to_owned());
            }
        }
    }
    robots.sort();
    robots.dedup();
    robots
}

/// Watch for the counterpart of `robot`'s `me` service (the bridge's estimator, the
/// estimator's bridge): if no `cpe/<robot>/alive/<want>` token shows up within `after`, WARN
/// once, naming the robots that *do* have one (a `--robot`/`robot.id` mismatch) and where this
/// session is; INFO when it appears. Runs until it appears or `cancel` fires.
pub async fn warn_until_alive(
    session: zenoh::Session,
    robot: RobotId,
    want: &'static [&'static str],
    after: Duration,
    hint: &'static str,
    cancel: CancellationToken,
) {
    let started = Instant::now();
    let mut warned = false;
    loop {
        tokio::select! {
            () = cancel.cancelled() => return,
            () = tokio::time::sleep(Duration::from_millis(500)) => {}
        }
        if session.is_closed() {
            return;
        }
        let mut others = Vec::new();
        for service in want {
            let robots = alive_robots(&session, service).await;
            if robots.iter().any(|r| r == robot.as_str()) {
                if warned {
                    tracing::info!(%robot, key = %keys::alive(&robot, service), "{service} for {robot} is up");
                }
                return;
            }
            others.extend(robots.into_iter().map(|r| format!("{r} ({service})")));
        }
        if !warned && started.elapsed() >= after {
            warned = true;
            let key = keys::alive(&robot, want[0]);
            let mismatch = if others.is_empty() {
                String::from("none for any robot")
            } else {
                format!(
                    "only for other robots: {}; is the robot id the same on both sides?",
                    others.join(", ")
                )
            };
            tracing::warn!(%robot, key = %key,
                "no {} for robot {robot} after {} s (no {key} token; {mismatch}). {hint}; this \
                 session is {}",
                want.join("/"), after.as_secs(), whereabouts(&session).await);
        }
    }
}
