//! Declaring what every service declares: JSON publishers and liveliness tokens.

use std::time::Duration;

use cpe_protocol::codec::Codec;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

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

/// What an [`advanced_json_publisher`] keeps and announces, so that `zenoh-ext`
/// `AdvancedSubscriber`s see what they missed and can fetch it again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovery {
    /// Samples kept for recovery and late joiners (0: none; misses are still detectable).
    pub cache_samples: usize,
    /// Period of the heartbeat that tells subscribers the last sequence number, so that the
    /// last samples before a silence are recovered too.
    pub heartbeat: Duration,
}

/// Declare a JSON publisher on `key` as a `zenoh-ext` `AdvancedPublisher`: every sample carries
/// a sequence number (sample-miss detection, with a heartbeat every `recovery.heartbeat`), the
/// last `recovery.cache_samples` are kept and served to subscribers that missed them or join
/// late, and the publisher announces itself (publisher detection) so that late joiners find
/// its cache.
pub async fn advanced_json_publisher(
    session: &zenoh::Session,
    key: String,
    congestion: CongestionControl,
    recovery: Recovery,
) -> anyhow::Result<AdvancedPublisher<'static>> {
    advanced_publisher(
        session,
        key,
        Encoding::APPLICATION_JSON,
        congestion,
        recovery,
    )
    .await
}

/// [`advanced_json_publisher`] for payloads in `encoding` (`application/cbor`, …).
pub async fn advanced_publisher(
    session: &zenoh::Session,
    key: String,
    encoding: Encoding,
    congestion: CongestionControl,
    recovery: Recovery,
) -> anyhow::Result<AdvancedPublisher<'static>> {
    let builder = session
        .declare_publisher(key.clone())
        .encoding(encoding)
        .congestion_control(congestion)
        .sample_miss_detection(MissDetectionConfig::default().heartbeat(recovery.heartbeat))
        .publisher_detection();
    let builder = if recovery.cache_samples > 0 {
        builder.cache(CacheConfig::default().max_samples(recovery.cache_samples))
    } else {
        builder
    };
    builder
        .await
        .zenoh_context(|| format!("cannot declare the advanced publisher on {key}"))
}

/// The codec of a received sample's payload, from its Zenoh encoding: the two encodings cpe
/// publishes are compared as they are, without formatting them (this runs on every sample);
/// anything else is read as [`Codec::from_mime`] reads its text.
pub fn codec_of(encoding: &Encoding) -> Codec {
    if *encoding == Encoding::APPLICATION_JSON {
        Codec::Json
    } else if *encoding == Encoding::APPLICATION_CBOR {
        Codec::Cbor
    } else {
        Codec::from_mime(&encoding.to_string())
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_samples_encoding_gives_its_codec() {
        assert_eq!(codec_of(&Encoding::APPLICATION_JSON), Codec::Json);
        assert_eq!(codec_of(&Encoding::APPLICATION_CBOR), Codec::Cbor);
        assert_eq!(
            codec_of(&Encoding::APPLICATION_CBOR.with_schema("contact")),
            Codec::Cbor
        );
        assert_eq!(codec_of(&Encoding::ZENOH_BYTES), Codec::Json);
    }
}
