//! Boot order does not matter: a subscriber whose peer (or router) is not up yet keeps retrying
//! and receives once the other side appears, in peer and in client mode, and again after the
//! other side restarts. Loopback only, explicit endpoints, scouting off.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_runtime::testing::ReservedPort;
use cpe_runtime::{Mode, ZenohArgs};

type Inbox = Arc<Mutex<Vec<String>>>;

async fn subscribe(session: &zenoh::Session, key: &str) -> (zenoh::pubsub::Subscriber<()>, Inbox) {
    let inbox: Inbox = Arc::default();
    let sink = inbox.clone();
    let sub = session
        .declare_subscriber(key.to_owned())
        .callback(move |s| {
            let text = s
                .payload()
                .try_to_string()
                .map(|t| t.into_owned())
                .unwrap_or_default();
            sink.lock().expect("inbox").push(text);
        })
        .await
        .expect("subscriber");
    (sub, inbox)
}

/// Publish `tag-<n>` every 20 ms until `inbox` holds a message with `tag`, or `timeout`.
async fn publish_until_received(
    publisher: &zenoh::Session,
    key: &str,
    tag: &str,
    inbox: &Inbox,
    timeout: Duration,
) -> bool {
    let deadline = Instant::now() + timeout;
    let mut n = 0u32;
    while Instant::now() < deadline {
        publisher
            .put(key.to_owned(), format!("{tag}-{n}"))
            .await
            .expect("put");
        n += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
        if inbox
            .lock()
            .expect("inbox")
            .iter()
            .any(|m| m.starts_with(tag))
        {
            return true;
        }
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn peer_subscriber_started_before_its_publisher_receives() {
    // Held for the whole test: refused until the publisher listens there, and no other test can
    // take it while the publisher restarts.
    let port = ReservedPort::new().expect("reserve a port");
    // The subscriber connects to an endpoint nobody listens on yet: open must still succeed.
    let sub_session = ZenohArgs {
        connect: vec![port.endpoint()],
        ..ZenohArgs::default()
    }
    .open()
    .await
    .expect("a peer opens even though its connect endpoint is down");
    let (_sub, inbox) = subscribe(&sub_session, "cpe/boot/peer").await;
    // The scenario's timing (wall clock on purpose): the subscriber is refused for 1.5 s, a few
    // retries, before its publisher comes up.
    tokio::time::sleep(Duration::from_millis(1500)).await;

    let pub_args = ZenohArgs {
        listen: vec![port.endpoint()],
        ..ZenohArgs::default()
    };
    let publisher = pub_args.open().await.expect("publisher");
    assert!(
        publish_until_received(
            &publisher,
            "cpe/boot/peer",
            "first",
            &inbox,
            Duration::from_secs(15)
        )
        .await,
        "the early subscriber never received"
    );

    // The publisher restarts on the same port: the subscriber reconnects by itself.
    publisher.close().await.expect("close");
    // Down for half a second (wall clock on purpose), then back on the same port.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let publisher = pub_args.open().await.expect("publisher again");
    assert!(
        publish_until_received(
            &publisher,
            "cpe/boot/peer",
            "second",
            &inbox,
            Duration::from_secs(15)
        )
        .await,
        "no reconnection after the publisher restarted"
    );
    publisher.close().await.expect("close");
    sub_session.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_started_before_its_router_keeps_retrying_and_receives() {
    // Refused until the router listens there.
    let port = ReservedPort::new().expect("reserve a port");
    let client_args = ZenohArgs {
        connect: vec![port.endpoint()],
        ..ZenohArgs::default()
    }
    .with_mode(Mode::Client);
    // Zenoh's default would fail at once here; ours waits for the router.
    let opening = tokio::spawn(async move { client_args.open().await });
    // Wall clock on purpose: the claim is that the client still waits after 1.5 s of refusals.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert!(
        !opening.is_finished(),
        "the client gave up (or connected to nothing) before the router was up"
    );

    let router = ZenohArgs {
        listen: vec![port.endpoint()],
        ..ZenohArgs::default()
    }
    .with_mode(Mode::Router)
    .open()
    .await
    .expect("router");
    let client = tokio::time::timeout(Duration::from_secs(15), opening)
        .await
        .expect("the client connected once the router was up")
        .expect("join")
        .expect("client session");
    let (_sub, inbox) = subscribe(&client, "cpe/boot/client").await;
    let publisher = ZenohArgs {
        connect: vec![port.endpoint()],
        ..ZenohArgs::default()
    }
    .with_mode(Mode::Client)
    .open()
    .await
    .expect("publishing client");
    assert!(
        publish_until_received(
            &publisher,
            "cpe/boot/client",
            "via-router",
            &inbox,
            Duration::from_secs(15)
        )
        .await,
        "nothing arrived through the router"
    );
    publisher.close().await.expect("close");
    client.close().await.expect("close");
    router.close().await.expect("close");
}
