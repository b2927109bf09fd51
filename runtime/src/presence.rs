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
