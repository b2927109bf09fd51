//! Test support for the services' tests (feature `testing`): ports that no other test can take,
//! and the endpoints a child process reports in its log. No test picks a port that "was free
//! a moment ago".
//!
//! * A service under test listens on `tcp/127.0.0.1:0`; an in-process test reads the port it got
//!   with [`crate::presence::tcp_endpoint`], and a test that runs the real binary reads it from
//!   the binary's log with [`wait_reported_endpoint`] (every session logs `zenoh session open`
//!   with `listening=[…]` at INFO, [`crate::ZenohArgs::open`]).
//! * A test that needs a port *before* anything listens on it (a client started before its
//!   router, "nothing answers there") holds a [`ReservedPort`].

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;

/// A TCP port on 127.0.0.1 held for one test: bound, but not listening.
///
/// * **Nobody else gets it** while this lives: the OS never hands a bound port to another
///   socket's `:0`, nor to a connection as its source port, so tests running in parallel
///   cannot take it.
/// * **A connection to it is refused at once** (nobody listens), so it stands for "a peer that
///   is not up (yet)" and fails the same way every time.
/// * **The other side can still come up on it.** The socket has `SO_REUSEADDR`, as zenoh's TCP
///   listener, tokio's and std's `TcpListener` have, and Linux lets such a socket bind an
///   address whose other sockets are not listening (`socket(7)`). So a zenoh session can
///   `--listen` on [`ReservedPort::endpoint`] later, close and listen there again: the port is
///   never free in between. (Two listeners still cannot share it: a busy port stays an error.)
/// * [`ReservedPort::listen`] turns the reservation itself into a listener.
#[derive(Debug)]
pub struct ReservedPort {
    socket: socket2::Socket,
    port: u16,
}

impl ReservedPort {
    /// Reserve a port the OS picks on 127.0.0.1.
    pub fn new() -> std::io::Result<Self> {
        let socket = socket2::Socket::new(
            socket2::Domain::IPV4,
            socket2::Type::STREAM,
            Some(socket2::Protocol::TCP),
        )?;
        socket.set_reuse_address(true)?;
        socket.bind(&SocketAddr::from((Ipv4Addr::LOCALHOST, 0)).into())?;
        let port = socket
            .local_addr()?
            .as_socket()
            .map(|a| a.port())
            .ok_or_else(|| std::io::Error::other("a TCP socket without an IP address"))?;
        Ok(Self { socket, port })
    }

    /// The port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// `tcp/127.0.0.1:<port>`, for `--connect` or `--listen`.
    pub fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// `127.0.0.1:<port>`.
    pub fn addr(&self) -> SocketAddr {
        SocketAddrV4::new(Ipv4Addr::LOCALHOST, self.port).into()
    }

    /// Start listening on the reserved port: from now on connections to it are accepted.
    pub fn listen(self) -> std::io::Result<std::net::TcpListener> {
        self.socket.listen(128)?;
        Ok(self.socket.into())
    }
}

/// The endpoints of the last `zenoh session open` line in `log` (what [`crate::ZenohArgs::open`]
/// logs at INFO: `listening=["tcp/127.0.0.1:40123", …]`), or `None` if there is no such line.
pub fn reported_endpoints(log: &str) -> Option<Vec<String>> {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("zenoh session open"))?;
    let start = line.find("listening=[")? + "listening=[".len();
    let end = start + line[start..].find(']')?;
    Some(
        line[start..end]
            .split(',')
            .map(|e| e.trim().trim_matches('"').to_owned())
            .filter(|e| !e.is_empty())
            .collect(),
    )
}

/// Wait until the log file at `log` (a child's stderr, `RUST_LOG` at least `cpe_runtime=info`)
/// reports its session's endpoints, and return the first one of `proto` (`tcp`, `tls`), or
/// fail after `timeout` with the log so far.
pub fn wait_reported_endpoint(
    log: &Path,
    proto: &str,
    timeout: Duration,
) -> anyhow::Result<String> {
    let deadline = Instant::now() + timeout;
    let prefix = format!("{proto}/");
    loop {
        let text = std::fs::read_to_string(log)
            .with_context(|| format!("cannot read the log {}", log.display()))?;
        if let Some(all) = reported_endpoints(&text) {
            return all
                .iter()
                .find(|e| e.starts_with(&prefix))
                .cloned()
                .with_context(|| format!("the session listens on no {proto} endpoint: {all:?}"));
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "no `zenoh session open` line in {} within {timeout:?}:\n{text}",
            log.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The port of an endpoint `proto/host:port`.
pub fn port_of(endpoint: &str) -> anyhow::Result<u16> {
    endpoint
        .rsplit_once(':')
        .and_then(|(_, port)| port.parse().ok())
        .with_context(|| format!("no port in the endpoint {endpoint:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_endpoints_of_the_session_open_line_are_read_back() {
        let log = "2026-12-25T07:00:00.000001Z  INFO cpe_runtime::zenoh_args: zenoh session open \
                   mode=\"router\" listening=[\"tcp/127.0.0.1:40123\", \"tls/127.0.0.1:40124\"] \
                   connect=[]\n2026-12-25T07:00:00.1Z  INFO cpe_bridge: running\n";
        assert_eq!(
            reported_endpoints(log),
            Some(vec![
                "tcp/127.0.0.1:40123".to_owned(),
                "tls/127.0.0.1:40124".to_owned()
            ])
        );
        assert_eq!(reported_endpoints("INFO other: hello\n"), None);
        assert_eq!(port_of("tcp/127.0.0.1:40123").ok(), Some(40123));
        assert!(port_of("tcp/127.0.0.1").is_err());
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_reserved_port_refuses_connections_is_never_handed_out_and_can_be_listened_on() {
        let reserved = ReservedPort::new().expect("reserve");
        let refused = std::net::TcpStream::connect(reserved.addr()).expect_err("nobody listens");
        assert_eq!(refused.kind(), std::io::ErrorKind::ConnectionRefused);
        // The OS does not hand it out to a `:0` listener...
        for _ in 0..200 {
            let other = std::net::TcpListener::bind("127.0.0.1:0").expect("bind :0");
            assert_ne!(other.local_addr().expect("addr").port(), reserved.port());
        }
        // ...while a zenoh session can listen on it, twice in a row, with no gap.
        let args = crate::ZenohArgs::loopback(&[&reserved.endpoint()], &[]);
        for _ in 0..2 {
            let session = args.open().await.expect("a listener on the reserved port");
            assert_eq!(
                crate::presence::tcp_endpoint(&session).await.expect("tcp"),
                reserved.endpoint()
            );
            session.close().await.expect("close");
        }
        let listener = reserved.listen().expect("listen");
        let addr = listener.local_addr().expect("addr");
        std::net::TcpStream::connect(addr).expect("accepted once listening");
    }
}
