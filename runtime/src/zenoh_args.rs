//! The Zenoh session flags shared by every cpe service (after zenoh's `examples` `CommonArgs`).
//!
//! [`ZenohArgs`] is flattened into every networked command. [`ZenohArgs::to_config`] builds a
//! [`zenoh::Config`] and [`ZenohArgs::open`] opens the session with one clear error on failure.
//!
//! Policy, applied on top of the defaults or of `--zenoh-config FILE`:
//! * **Multicast scouting is off** unless `--scout` is given: cpe only talks to explicit
//!   endpoints.
//! * **Boot order does not matter.** Zenoh's defaults make a *client* give up at once when its
//!   router is not up (`connect/timeout_ms = 0`, `connect/exit_on_failure = true`). Unless the
//!   file sets them, cpe uses `connect/timeout_ms = -1` (wait forever) and
//!   `connect/exit_on_failure = false` in every mode, with a retry period of
//!   [`RETRY_INIT_MS`] doubling to [`RETRY_MAX_MS`]. A peer opens at once and connects in the
//!   background; a client's [`ZenohArgs::open`] waits until a router answers (race it against
//!   your shutdown signal). Both reconnect by themselves when the other side restarts.
//! * **Loopback unless asked.** Without `--listen` (and without a `--zenoh-config` file) a peer
//!   listens on `tcp/127.0.0.1:0` and a router on `tcp/127.0.0.1:7447`, instead of zenoh's
//!   default of every interface. To be reachable from another host, pass `--listen`.
//! * **Listening is strict.** A listen endpoint that is malformed or already in use is an error
//!   at open (zenoh's default `listen/exit_on_failure = true` is kept).

use std::path::PathBuf;

use anyhow::Context;

use crate::error::{without_source_locations, ZenohContext};

/// First retry delay for unreachable connect endpoints, ms.
pub const RETRY_INIT_MS: i64 = 250;
/// Largest retry delay for unreachable connect endpoints, ms.
pub const RETRY_MAX_MS: i64 = 2000;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer (the default): talks directly to the endpoints it listens on or connects to.
    Peer,
    /// Client of a router: all traffic goes through the router given with `--connect`.
    Client,
    /// Router: forwards between its clients and peers (like `zenohd`).
    Router,
}

impl Mode {
    /// The zenoh name of the mode.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The Zenoh flags of every networked command.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable). An endpoint that is not
    /// up yet is retried (250 ms doubling to 2 s): forever by the services, which do not exit
    /// for it; until its --timeout-ms by `cpe-estimator query`. (`cpe-viewer log` also takes a
    /// Rerun viewer URL here.)
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable). A malformed endpoint or a
    /// port already in use is a startup error.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Session mode: peer (default), client (of a router) or router.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// A zenoh configuration file (JSON5). The flags above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Enable multicast scouting (off by default: cpe only talks to explicit endpoints).
    #[arg(long)]
    pub scout: bool,
    /// A network interface whose links may be slow or cut, e.g. wlan0 (repeatable; for the
    /// robot's router). Every put routed out of it becomes droppable, so a congested or cut
    /// lab link never holds up the robot; the lab recovers the estimates it missed from the
    /// estimator's cache (docs/interface.md, "Lossy links").
    #[arg(long = "lossy-interface", value_name = "IFACE")]
    pub lossy_interfaces: Vec<String>,
    /// Stamp every publication with the session's clock (not a flag: the estimator sets it,
    /// so that a late subscriber's history can be cut by age).
    #[arg(skip)]
    pub timestamps: bool,
}

impl ZenohArgs {
    /// Args for a loopback peer listening on `listen` and connecting to `connect` (tests).
    pub fn loopback(listen: &[&str], connect: &[&str]) -> Self {
        Self {
            connect: connect.iter().map(|s| s.to_string()).collect(),
            listen: listen.iter().map(|s| s.to_string()).collect(),
            ..Self::default()
        }
    }

    /// The same args in another mode (tests and in-process demos).
    pub fn with_mode(mut self, mode: Mode) -> Self {
        self.mode = Some(mode);
        self
    }

    /// Build the zenoh configuration.
    pub fn to_config(&self) -> anyhow::Result<zenoh::Config> {
        for (flag, endpoints) in [("--connect", &self.connect), ("--listen", &self.listen)] {
            for ep in endpoints {
                if let Err(e) = ep.parse::<zenoh::config::EndPoint>() {
                    anyhow::bail!(
                        "{flag} {ep}: not a zenoh endpoint ({}); expected e.g. tcp/192.168.1.10:7447",
                        without_source_locations(&e.to_string())
                    );
                }
            }
        }
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .zenoh_context(|| format!("cannot load zenoh config {}", path.display()))?,
            None => zenoh::Config::default(),
        };
        if let Some(mode) = self.mode {
            set(&mut config, "mode", format!("\"{}\"", mode.as_str()))?;
        }
        if !self.connect.is_empty() {
            set(
                &mut config,
                "connect/endpoints",
                serde_json::to_string(&self.connect)?,
            )?;
        }
        if !self.listen.is_empty() {
            set(
                &mut config,
                "listen/endpoints",
                serde_json::to_string(&self.listen)?,
            )?;
        } else if self.zenoh_config.is_none() {
            // Zenoh's default is to listen on every interface (`tcp/[::]:0` for a peer,
            // `tcp/[::]:7447` for a router) and to gossip those addresses, so that other peers
            // may dial them. cpe listens on loopback only unless told otherwise: local peers
            // still find each other through gossip (the demo and the tests rely on it), and
            // nothing is opened or advertised on a network interface by default.
            let default = match self.mode.unwrap_or(Mode::Peer) {
                Mode::Peer => r#"["tcp/127.0.0.1:0"]"#,
                Mode::Router => r#"["tcp/127.0.0.1:7447"]"#,
                Mode::Client => "[]",
            };
            set(&mut config, "listen/endpoints", default.into())?;
        }
        set(
            &mut config,
            "scouting/multicast/enabled",
            self.scout.to_string(),
        )?;
        // Boot order must not matter: keep retrying unreachable peers/routers instead of exiting,
        // in every mode, unless the user's file decided otherwise.
        set_unless_given(
            &mut config,
            "connect/timeout_ms",
            r#"{"router": -1, "peer": -1, "client": -1}"#.into(),
        )?;
        set_unless_given(&mut config, "connect/exit_on_failure", "false".into())?;
        if self.timestamps {
            set(&mut config, "timestamping/enabled", "true".into())?;
        }
        if !self.lossy_interfaces.is_empty() {
            add_lossy_interfaces(&mut config, &self.lossy_interfaces)?;
        }
        set_unless_given(
            &mut config,
            "connect/retry",
            format!(
                r#"{{"period_init_ms": {RETRY_INIT_MS}, "period_max_ms": {RETRY_MAX_MS}, "period_increase_factor": 2}}"#
            ),
        )?;
        Ok(config)
    }

    /// Open a session, with one clear error if that is impossible (bad endpoint, port in use).
    ///
    /// In client mode this waits until the router answers; race it against a shutdown signal.
    ///
    /// zenoh's `open(…).await` is `ready(open(…).wait())`: it runs synchronously inside the
    /// first poll, and a client's waits there until its router answers, so nothing could race
    /// it (a shutdown signal, a timer). Here it runs on a thread of its own and the returned
    /// future really waits: drop it to give up (the thread ends when zenoh does; a session it
    /// opens after that is closed at once).
    pub async fn open(&self) -> anyhow::Result<zenoh::Session> {
        let config = self.to_config()?;
        let (tx, rx) = tokio::sync::oneshot::channel();
        std::thread::Builder::new()
            .name("zenoh-open".into())
            .spawn(move || {
                let _ = tx.send(zenoh::Wait::wait(zenoh::open(config)));
            })
            .context("cannot start a thread to open the zenoh session")?;
        let opened = rx
            .await
            .context("the thread opening the zenoh session ended without a result")?;
        let session = opened.zenoh_context(|| {
            format!(
                "cannot open zenoh session (mode {}, listen {:?}, connect {:?})",
                self.mode.unwrap_or(Mode::Peer).as_str(),
                self.listen,
                self.connect,
            )
        })?;
        // The addresses really bound (a `:0` listener's port, a router's default 7447), not
        // the flags: what another process on this host or the lab must connect to.
        let listening = crate::presence::listening_endpoints(&session).await;
        tracing::info!(
            mode = self.mode.unwrap_or(Mode::Peer).as_str(),
            listening = ?listening,
            connect = ?self.connect,
            "zenoh session open"
        );
        Ok(session)
    }

    /// [`ZenohArgs::open`], unless `cancel` fires first (Ctrl-C while a client waits for its
    /// router): then `None`. Problems that fail at once (a port in use, a bad endpoint) are
    /// still errors.
    pub async fn open_until_cancelled(
        &self,
        cancel: &tokio_util::sync::CancellationToken,
    ) -> anyhow::Result<Option<zenoh::Session>> {
        tokio::select! {
            () = cancel.cancelled() => Ok(None),
            opened = self.open() => opened.map(Some),
        }
    }
}

/// The id of the QoS rule that `--lossy-interface` adds.
pub const LOSSY_RULE_ID: &str = "cpe-lossy-interfaces";

/// Add to `qos/network` (after any rule of the user's file) the rule that makes every put and
/// delete leaving through `interfaces` droppable (zenoh's QoS overwrite interceptor, egress).
fn add_lossy_interfaces(config: &mut zenoh::Config, interfaces: &[String]) -> anyhow::Result<()> {
    for name in interfaces {
        anyhow::ensure!(
            !name.is_empty() && !name.contains(['/', ' ']),
            "--lossy-interface {name:?}: not an interface name (e.g. wlan0)"
        );
    }
    let mut rules: Vec<serde_json::Value> = config
        .get_json("qos/network")
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or_default();
    rules.push(serde_json::json!({
        "id": LOSSY_RULE_ID,
        "messages": ["put", "delete"],
        "interfaces": interfaces,
        "flows": ["egress"],
        "overwrite": { "congestion_control": "drop" },
    }));
    set(
        config,
        "qos/network",
        serde_json::Value::Array(rules).to_string(),
    )
}

fn set(config: &mut zenoh::Config, key: &str, value: String) -> anyhow::Result<()> {
    config
        .insert_json5(key, &value)
        .zenoh_context(|| format!("invalid zenoh setting `{key}` = {value}"))
}

/// Set `key` unless the configuration (a user's file) already has a value there.
fn set_unless_given(config: &mut zenoh::Config, key: &str, value: String) -> anyhow::Result<()> {
    let given = config
        .get_json(key)
        .map(|v| v.trim() != "null")
        .unwrap_or(false);
    if given {
        return Ok(());
    }
    set(config, key, value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(config: &zenoh::Config, key: &str) -> serde_json::Value {
        let text = config.get_json(key).expect("key exists");
        serde_json::from_str(&text).expect("json")
    }

    #[test]
    fn only_loopback_is_listened_on_unless_asked() {
        for (mode, want) in [
            (None, serde_json::json!(["tcp/127.0.0.1:0"])),
            (Some(Mode::Peer), serde_json::json!(["tcp/127.0.0.1:0"])),
            (Some(Mode::Client), serde_json::json!([])),
            (
                Some(Mode::Router),
                serde_json::json!(["tcp/127.0.0.1:7447"]),
            ),
        ] {
            let c = ZenohArgs {
                mode,
                ..ZenohArgs::default()
            }
            .to_config()
            .expect("config");
            assert_eq!(json(&c, "listen/endpoints"), want, "{mode:?}");
        }
    }

    #[test]
    fn scouting_is_off_unless_asked() {
        let off = ZenohArgs::default().to_config().expect("config");
        assert_eq!(json(&off, "scouting/multicast/enabled"), false);
        let on = ZenohArgs {
            scout: true,
            ..ZenohArgs::default()
        }
        .to_config()
        .expect("config");
        assert_eq!(json(&on, "scouting/multicast/enabled"), true);
    }

    #[test]
    fn clients_keep_retrying_by_default() {
        let c = ZenohArgs::loopback(&[], &["tcp/127.0.0.1:7447"])
            .with_mode(Mode::Client)
            .to_config()
            .expect("config");
        assert_eq!(json(&c, "mode"), "client");
        assert_eq!(json(&c, "connect/exit_on_failure"), false);
        assert_eq!(json(&c, "connect/timeout_ms")["client"], -1);
        assert_eq!(json(&c, "connect/retry")["period_max_ms"], RETRY_MAX_MS);
    }

    #[test]
    fn a_config_file_is_respected_where_flags_do_not_override() {
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("z.json5");
        std::fs::write(
            &file,
            "{ connect: { exit_on_failure: true }, mode: 'router' }",
        )
        .expect("write");
        let args = ZenohArgs {
            zenoh_config: Some(file),
            listen: vec!["tcp/127.0.0.1:0".into()],
            ..ZenohArgs::default()
        };
        let c = args.to_config().expect("config");
        assert_eq!(json(&c, "mode"), "router");
        assert_eq!(json(&c, "connect/exit_on_failure"), true);
        assert_eq!(json(&c, "listen/endpoints")[0], "tcp/127.0.0.1:0");
        assert_eq!(json(&c, "scouting/multicast/enabled"), false);
    }

    #[test]
    fn lossy_interfaces_make_their_egress_droppable() {
        let none = ZenohArgs::default().to_config().expect("config");
        assert_eq!(json(&none, "qos/network"), serde_json::json!([]));
        let args = ZenohArgs {
            lossy_interfaces: vec!["wlan0".into(), "veth1".into()],
            ..ZenohArgs::default()
        };
        let rules = json(&args.to_config().expect("config"), "qos/network");
        let rule = &rules[0];
        assert_eq!(rule["id"], LOSSY_RULE_ID);
        assert_eq!(rule["interfaces"], serde_json::json!(["wlan0", "veth1"]));
        assert_eq!(rule["flows"], serde_json::json!(["egress"]));
        assert_eq!(rule["overwrite"]["congestion_control"], "drop");
        let bad = ZenohArgs {
            lossy_interfaces: vec!["tcp/1.2.3.4:5".into()],
            ..ZenohArgs::default()
        };
        let err = bad.to_config().expect_err("not an interface");
        assert!(format!("{err:#}").contains("--lossy-interface"), "{err:#}");
    }

    #[test]
    fn a_lossy_interface_rule_comes_after_the_files_rules() {
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("z.json5");
        std::fs::write(
            &file,
            r#"{ qos: { network: [ { id: "mine", messages: ["put"], overwrite: { priority: "data" } } ] } }"#,
        )
        .expect("write");
        let args = ZenohArgs {
            zenoh_config: Some(file),
            lossy_interfaces: vec!["wlan0".into()],
            ..ZenohArgs::default()
        };
        let rules = json(&args.to_config().expect("config"), "qos/network");
        assert_eq!(rules[0]["id"], "mine");
        assert_eq!(rules[1]["id"], LOSSY_RULE_ID);
    }

    #[test]
    fn malformed_endpoints_are_rejected_with_the_flag() {
        let err = ZenohArgs::loopback(&["not-an-endpoint"], &[])
            .to_config()
            .expect_err("must fail");
        let text = format!("{err:#}");
        assert!(text.contains("--listen not-an-endpoint"), "{text}");
        assert!(!text.contains(".rs:"), "{text}");
        let err = ZenohArgs::loopback(&[], &["tcp"])
            .to_config()
            .expect_err("must fail");
        assert!(format!("{err:#}").contains("--connect tcp"), "{err:#}");
    }

    #[test]
    fn a_missing_config_file_names_the_file() {
        let args = ZenohArgs {
            zenoh_config: Some("/nonexistent/cpe.json5".into()),
            ..ZenohArgs::default()
        };
        let err = args.to_config().expect_err("must fail");
        assert!(
            format!("{err:#}").contains("/nonexistent/cpe.json5"),
            "{err:#}"
        );
    }
}
