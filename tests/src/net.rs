//! Loopback networking helpers for the end-to-end tests and benches.
//!
//! Every session opened here listens on `tcp/127.0.0.1:0` (the OS picks the port, and the test
//! reads the one it got) and connects to explicit endpoints, with multicast scouting off
//! (through [`cpe_runtime::ZenohArgs`]). No test guesses a free port: one that must be known
//! before anything listens on it is a [`ReservedPort`].

use std::path::PathBuf;
use std::time::{Duration, Instant};

use cpe_protocol::RobotId;
use cpe_runtime::ZenohArgs;

pub use cpe_runtime::testing::ReservedPort;

/// The robot id `id` (tests use valid literals).
pub fn robot(id: &str) -> RobotId {
    RobotId::new(id).expect("a valid robot id")
}

/// `tcp/127.0.0.1:<port>`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Zenoh args for a loopback peer that listens on a port the OS picks (`tcp/127.0.0.1:0`) and
/// connects to `connect`.
pub fn peer_args(connect: &[u16]) -> ZenohArgs {
    ZenohArgs {
        listen: vec![endpoint(0)],
        connect: connect.iter().copied().map(endpoint).collect(),
        ..ZenohArgs::default()
    }
}

/// Open a loopback peer that connects to `connect` (it listens on a port of its own too).
pub async fn open_peer(connect: &[u16]) -> zenoh::Session {
    peer_args(connect)
        .open()
        .await
        .expect("open loopback zenoh session")
}

/// Open a session from `args` (listening on `tcp/127.0.0.1:0`, e.g. [`peer_args`] in another
/// mode) and return it with the TCP port it got.
pub async fn open_listening(args: ZenohArgs) -> (zenoh::Session, u16) {
    let session = args.open().await.expect("open loopback zenoh session");
    let port = port_of(&session).await;
    (session, port)
}

/// A fresh loopback peer listening on a port the OS picked: the session and that port, for the
/// other sessions to connect to.
pub async fn open_listener() -> (zenoh::Session, u16) {
    open_listening(peer_args(&[])).await
}

/// The TCP port `session` listens on (the real one of a `:0` listener).
pub async fn port_of(session: &zenoh::Session) -> u16 {
    let ep = cpe_runtime::presence::tcp_endpoint(session)
        .await
        .expect("the session listens on tcp");
    cpe_runtime::testing::port_of(&ep).expect("a port")
}

/// Poll `f` every 10 ms until it returns `Some`, or give up after `timeout`.
pub async fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The workspace root (where `Cargo.toml` with `[workspace]` is).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(PathBuf::from)
        .expect("workspace root")
}

/// A Python interpreter for the real-client tests: `$CPE_PYTHON` or `python3`.
pub fn python() -> String {
    std::env::var("CPE_PYTHON").unwrap_or_else(|_| "python3".to_owned())
}

/// A router listening on a loopback port the OS picks, and that port's endpoint. Sessions that
/// are all its clients ([`client_of`]) take the one route through it (peers would also link to
/// each other directly, and a sample sent while such a link comes up can be lost).
pub async fn hub() -> (zenoh::Session, String) {
    let s = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .with_mode(cpe_runtime::Mode::Router)
        .open()
        .await
        .expect("hub session");
    let ep = cpe_runtime::presence::tcp_endpoint(&s)
        .await
        .expect("endpoint");
    (s, ep)
}

/// A client of the router at `endpoint` ([`hub`]).
pub async fn client_of(endpoint: &str) -> zenoh::Session {
    ZenohArgs::loopback(&[], &[endpoint])
        .with_mode(cpe_runtime::Mode::Client)
        .open()
        .await
        .expect("client session")
}
