//! Declaring what every service declares: JSON publishers and liveliness tokens.

use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;

use crate::error::ZenohContext;

/// Declare a JSON (`application/json`) publisher on `key` with `congestion`, with one clear
/// error naming the key.
pub async fn json_publisher(
    session: &zenoh::Session,
    key: String,
    congestion: CongestionControl,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .encoding(Encoding::APPLICATION_JSON)
        .congestion_control(congestion)
        .await
        .zenoh_context(|| format!("cannot declare publisher on {key}"))
}

/// Declare the liveliness token `key` (`cpe/<robot>/alive/<service>`).
pub async fn liveliness_token(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(key.clone())
        .await
        .zenoh_context(|| format!("cannot declare liveliness token {key}"))
}

/// Put `value` as JSON with `publisher`, logging (not returning) a failure: for status and other
/// low-rate messages whose loss is not data loss.
pub async fn put_json_or_warn(
    publisher: &zenoh::pubsub::Publisher<'_>,
    value: &impl serde::Serialize,
) {
    match serde_json::to_vec(value) {
        Ok(payload) => {
            if let Err(e) = publisher.put(payload).await {
                tracing::warn!(key = %publisher.key_expr(), cause = %e, "cannot publish");
            }
        }
        Err(e) => tracing::warn!(key = %publisher.key_expr(), cause = %e, "cannot encode"),
    }
}

/// Wait until every declaration `from` has made so far (subscribers, queryables, tokens) is
/// known to `to`, or `timeout` passes: `from` declares a fresh liveliness token and `to` waits
/// until it sees it. Declarations travel in order on a link, so the ones before it have arrived
/// too. This replaces fixed sleeps before publishing to freshly declared subscribers.
pub async fn wait_declarations_reach(
    from: &zenoh::Session,
    to: &zenoh::Session,
    timeout: std::time::Duration,
) -> anyhow::Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let key = format!(
        "cpe-sync/{}/{}",
        from.zid(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    );
    let token = liveliness_token(from, key.clone()).await?;
    let deadline = std::time::Instant::now() + timeout;
    loop {
        let replies = to
            .liveliness()
            .get(&key)
            .timeout(std::time::Duration::from_millis(200))
            .await
            .zenoh_context(|| format!("cannot query {key}"))?;
        if replies.recv_async().await.is_ok() {
            break;
        }
        anyhow::ensure!(
            std::time::Instant::now() < deadline,
            "declarations of session {} did not reach session {} within {timeout:?}",
            from.zid(),
            to.zid()
        );
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    token
        .undeclare()
        .await
        .zenoh_context(|| format!("cannot undeclare {key}"))
}
