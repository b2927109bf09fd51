//! Loopback networking helpers for the end-to-end tests and benches.
//!
//! Every session opened here listens and connects on `tcp/127.0.0.1:<port>` explicitly, with
//! multicast scouting off (through [`cpe_runtime::ZenohArgs`]).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use cpe_protocol::RobotId;
use cpe_runtime::ZenohArgs;

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    cpe_runtime::io::free_loopback_port().expect("bind 127.0.0.1:0")
}

/// The robot id `id` (tests use valid literals).
pub fn robot(id: &str) -> RobotId {
    RobotId::new(id).expect("a valid robot id")
}

/// `tcp/127.0.0.1:<port>`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Zenoh args for a peer that listens on `listen` (if any) and connects to `connect`.
pub fn peer_args(listen: Option<u16>, connect: &[u16]) -> ZenohArgs {
    let listen: Vec<String> = listen.into_iter().map(endpoint).collect();
    let connect: Vec<String> = connect.iter().copied().map(endpoint).collect();
    ZenohArgs {
        listen,
        connect,
        ..ZenohArgs::default()
    }
}

/// Open a loopback peer session.
pub async fn open_peer(listen: Option<u16>, connect: &[u16]) -> zenoh::Session {
    peer_args(listen, connect)
        .open()
        .await
        .expect("open loopback zenoh session")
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
