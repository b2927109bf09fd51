//! The secure deployment of `deploy/` on loopback: certificates from `deploy/make-certs.sh` and
//! sessions opened from the shipped Zenoh config files (`deploy/zenoh/*.json5`).
//!
//! The shipped files point at `/etc/cpe/certs/…`; [`Deployment`] writes copies whose paths point
//! at its temporary certificate folder instead (and nothing else changed, unless a test asks for
//! an edit with [`Deployment::config_with`]). Endpoints come from the command-line flags, as a
//! user would give them: `--listen tls/127.0.0.1:0` for the router (the OS picks the port, and
//! [`Deployment::open_router`] reads the one it got), `--connect tls/127.0.0.1:<that port>` for
//! the clients.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::Context;
use cpe_runtime::{Mode, ZenohArgs, ZenohContext};

use crate::net::workspace_root;

/// The robot id the shipped files are written for.
pub const ROBOT: &str = "r1";
/// Where the shipped files expect the certificates.
pub const SHIPPED_CERT_DIR: &str = "/etc/cpe/certs";

/// The shipped config files, by role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `robot-router.json5`: the router on the robot (TLS listener, mTLS, ACL).
    Router,
    /// `robot-service.json5`: a service on the robot, client of the router with the robot's
    /// certificate.
    RobotService,
    /// `lab-client.json5`: a lab client with a lab certificate.
    Lab,
    /// `commander-client.json5`: a commander (the pusher, a teleop program) with the
    /// `commander-pc` certificate: the lab's rights, and it may put on `cmd` and `estop`.
    Commander,
}

impl Role {
    /// The file name under `deploy/zenoh/`.
    pub fn file(self) -> &'static str {
        match self {
            Role::Router => "robot-router.json5",
            Role::RobotService => "robot-service.json5",
            Role::Lab => "lab-client.json5",
            Role::Commander => "commander-client.json5",
        }
    }
}

/// `tls/127.0.0.1:<port>`.
pub fn tls_endpoint(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// Certificates made by `deploy/make-certs.sh` in a temporary folder, and the shipped configs
/// rewritten to use them.
pub struct Deployment {
    dir: tempfile::TempDir,
}

impl Deployment {
    /// Run `deploy/make-certs.sh` into a fresh temporary folder. `None` (the test skips) when
    /// `openssl` is missing and this is not root; as root a missing `openssl` fails.
    pub fn make() -> Option<Self> {
        if !crate::env::require(&["openssl"], "openssl") {
            return None;
        }
        let dir = tempfile::tempdir().expect("temp dir");
        let script = workspace_root().join("deploy/make-certs.sh");
        let out = Command::new("bash")
            .arg(&script)
            .arg(dir.path())
            .arg(ROBOT)
            .output()
            .expect("run make-certs.sh");
        assert!(
            out.status.success(),
            "{} failed: {}{}",
            script.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        for f in [
            "ca.pem",
            "r1.pem",
            "r1.key",
            "lab-pc.pem",
            "lab-pc.key",
            "commander-pc.pem",
            "commander-pc.key",
            "stranger.pem",
        ] {
            assert!(dir.path().join(f).is_file(), "make-certs.sh made no {f}");
        }
        Some(Self { dir })
    }

    /// The certificate folder.
    pub fn certs(&self) -> &Path {
        self.dir.path()
    }

    /// The shipped config of `role`, with its certificate paths pointing here.
    pub fn config(&self, role: Role) -> PathBuf {
        self.config_with(role, "", &[])
    }

    /// [`Deployment::config`] with textual `edits` (`from` → `to`, each of which must occur in
    /// the file exactly once), written as `<role>-<tag>.json5`.
    pub fn config_with(&self, role: Role, tag: &str, edits: &[(&str, &str)]) -> PathBuf {
        let shipped = workspace_root().join("deploy/zenoh").join(role.file());
        let mut text = std::fs::read_to_string(&shipped)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", shipped.display()));
        assert!(
            text.contains(SHIPPED_CERT_DIR),
            "{} names no certificate under {SHIPPED_CERT_DIR}",
            shipped.display()
        );
        let certs = self.certs().display().to_string();
        text = text.replace(SHIPPED_CERT_DIR, &certs);
        for (from, to) in edits {
            assert_eq!(
                text.matches(from).count(),
                1,
                "{} should have `{from}` exactly once",
                shipped.display()
            );
            text = text.replace(from, to);
        }
        let path = self.certs().join(format!(
            "{}-{tag}.json5",
            role.file().trim_end_matches(".json5")
        ));
        std::fs::write(&path, text).expect("write config");
        path
    }

    /// The router's flags: `--zenoh-config <file> --listen tls/127.0.0.1:0`.
    pub fn router_args(&self, file: PathBuf) -> ZenohArgs {
        ZenohArgs {
            zenoh_config: Some(file),
            listen: vec![tls_endpoint(0)],
            ..ZenohArgs::default()
        }
    }

    /// A client's flags: `--zenoh-config <file> --connect tls/127.0.0.1:<port>`.
    pub fn client_args(&self, file: PathBuf, port: u16) -> ZenohArgs {
        ZenohArgs {
            zenoh_config: Some(file),
            connect: vec![tls_endpoint(port)],
            ..ZenohArgs::default()
        }
    }

    /// Open the shipped router on `tls/127.0.0.1:<a port the OS picks>`; with `acl == false` the
    /// same file with `access_control.enabled` set to false (the control of the ACL tests).
    /// The session and its TLS port.
    pub async fn open_router(&self, acl: bool) -> (zenoh::Session, u16) {
        let file = if acl {
            self.config(Role::Router)
        } else {
            self.config_with(
                Role::Router,
                "no-acl",
                &[("enabled: true", "enabled: false")],
            )
        };
        let args = self.router_args(file);
        let config = args.to_config().expect("router config");
        assert_eq!(
            config.get_json("mode").expect("mode").trim_matches('"'),
            Mode::Router.as_str()
        );
        let router = args.open().await.expect("open the robot's router");
        let listening = cpe_runtime::presence::listening_endpoints(&router).await;
        let port = listening
            .iter()
            .find(|e| e.starts_with("tls/"))
            .and_then(|e| cpe_runtime::testing::port_of(e).ok())
            .unwrap_or_else(|| panic!("the router listens on no TLS port: {listening:?}"));
        (router, port)
    }

    /// Open a client of the router on `port` with the shipped config of `role` (waits for it).
    pub async fn open_client(&self, role: Role, port: u16) -> zenoh::Session {
        let args = self.client_args(self.config(role), port);
        tokio::time::timeout(Duration::from_secs(10), args.open())
            .await
            .unwrap_or_else(|_| panic!("{} client did not connect within 10 s", role.file()))
            .unwrap_or_else(|e| panic!("{} client: {e:#}", role.file()))
    }
}

/// Open a session from `args`, giving up after `timeout` instead of retrying forever
/// (`connect/timeout_ms`, `connect/exit_on_failure = true`): `Err` with zenoh's reason when the
/// router never accepts it.
pub async fn try_open(args: &ZenohArgs, timeout: Duration) -> anyhow::Result<zenoh::Session> {
    let mut config = args.to_config()?;
    let ms = timeout.as_millis().to_string();
    for (key, value) in [
        ("connect/timeout_ms", ms.as_str()),
        ("connect/exit_on_failure", "true"),
    ] {
        config
            .insert_json5(key, value)
            .zenoh_context(|| format!("invalid zenoh setting `{key}` = {value}"))?;
    }
    let opened = tokio::task::spawn_blocking(move || zenoh::Wait::wait(zenoh::open(config)))
        .await
        .context("the task opening the zenoh session panicked")?;
    opened.zenoh_context(|| format!("cannot open zenoh session (connect {:?})", args.connect))
}
