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
//!   at open (zenoh's default `listen/exit_on_failure = true` is kept). An endpoint that cannot
//!   be valid (a port above 65535, no port, a link protocol this build lacks) is an error naming
//!   its flag, for `--connect` as for `--listen`.
//! * **One host works with no flags** (the command line only, [`ZenohArgs::or_default_for`]):
//!   a command given none of `--connect`, `--listen`, `--mode`, `--zenoh-config` takes its
//!   [`Role`]'s place in the one documented topology. The bridge is the robot's *router* on
//!   [`ROBOT_ROUTER_ENDPOINT`]; every other service is a *peer* that connects to it (and listens
//!   on `tcp/127.0.0.1:0`, so that local peers also link directly). [`ZenohArgs::default`] and
//!   [`ZenohArgs::loopback`] keep their meaning (a loopback peer on a port the OS picks): the
//!   tests and the in-process demo never touch the fixed port.
//! * **Nothing waits in silence.** [`ZenohArgs::open_watched`] says at WARN, once, when a
//!   session has reached none of its `--connect` endpoints after [`CONNECT_WARN_AFTER`] (a
//!   client still waiting for its router, a peer whose router is not there), naming them, and
//!   at INFO when it gets through.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::error::{without_source_locations, ZenohContext};

/// First retry delay for unreachable connect endpoints, ms.
pub const RETRY_INIT_MS: i64 = 250;
/// Largest retry delay for unreachable connect endpoints, ms.
pub const RETRY_MAX_MS: i64 = 2000;

/// The robot's router on one host: where the bridge listens and every other service connects
/// when given no Zenoh flag.
pub const ROBOT_ROUTER_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// How long a session may have reached none of its `--connect` endpoints before it says so.
pub const CONNECT_WARN_AFTER: Duration = Duration::from_secs(3);

/// The link protocols this build of zenoh has (the workspace's `transport_*` features).
pub const LINK_PROTOCOLS: &[&str] = &["tcp", "udp", "tls", "unixsock-stream"];

/// A command's place in the one-host topology, used only when it is given no Zenoh flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The robot's router (`cpe-bridge serial|replay|sim`): router mode, listening on
    /// [`ROBOT_ROUTER_ENDPOINT`].
    Router,
    /// Everything else (estimator, query, logger, pusher): a peer connecting to
    /// [`ROBOT_ROUTER_ENDPOINT`].
    ConnectsToRouter,
}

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
    /// Compress this session's links (Zenoh's transport compression, LZ4 per batch). Only a
    /// link whose two ends both ask for it is compressed; with one end alone, the link stays
    /// uncompressed and works as before (docs/interface.md, "Encodings").
    #[arg(long)]
    pub compress: bool,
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

    /// Whether none of `--connect`, `--listen`, `--mode`, `--zenoh-config` was given.
    pub fn is_unset(&self) -> bool {
        self.connect.is_empty()
            && self.listen.is_empty()
            && self.mode.is_none()
            && self.zenoh_config.is_none()
    }

    /// The command line's defaults: when [`ZenohArgs::is_unset`], the place of `role` in the
    /// one-host topology (the bridge a router on [`ROBOT_ROUTER_ENDPOINT`], the others peers
    /// connecting to it); else the flags exactly as given.
    pub fn or_default_for(mut self, role: Role) -> Self {
        if self.is_unset() {
            match role {
                Role::Router => {
                    self.mode = Some(Mode::Router);
                    self.listen = vec![ROBOT_ROUTER_ENDPOINT.to_owned()];
                }
                Role::ConnectsToRouter => {
                    self.connect = vec![ROBOT_ROUTER_ENDPOINT.to_owned()];
                }
            }
        }
        self
    }

    /// The session mode (peer unless `--mode` or the file says otherwise).
    fn mode_name(&self, config: &zenoh::Config) -> String {
        match self.mode {
            Some(m) => m.as_str().to_owned(),
            None => config
                .get_json("mode")
                .ok()
                .and_then(|v| serde_json::from_str::<Option<String>>(&v).ok().flatten())
                .unwrap_or_else(|| "peer".to_owned()),
        }
    }

    /// Build the zenoh configuration.
    pub fn to_config(&self) -> anyhow::Result<zenoh::Config> {
        for (flag, endpoints) in [("--connect", &self.connect), ("--listen", &self.listen)] {
            for ep in endpoints {
                check_endpoint(flag, ep)?;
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
        if self.compress {
            set(
                &mut config,
                "transport/unicast/compression/enabled",
                "true".into(),
            )?;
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
        let mode = self.mode_name(&config);
        let connect = json_list(&config, "connect/endpoints");
        tracing::info!(
            mode = %mode,
            listen = ?json_list(&config, "listen/endpoints"),
            connect = ?connect,
            "opening zenoh session"
        );
        let (tx, rx) = tokio::sync::oneshot::channel();
        std::thread::Builder::new()
            .name("zenoh-open".into())
            .spawn(move || {
                let _ = tx.send(zenoh::Wait::wait(zenoh::open(config)));
            })
            .context("cannot start a thread to open the zenoh session")?;
        // A client waits in there for its router: say so, naming it, instead of nothing.
        tokio::pin!(rx);
        let mut waited = false;
        let opened = loop {
            tokio::select! {
                r = &mut rx => break r,
                () = tokio::time::sleep(CONNECT_WARN_AFTER), if !waited => {
                    waited = true;
                    tracing::warn!(mode = %mode, connect = ?connect,
                        "no zenoh router answers at {} after {} s: is it up (on one host: \
                         the robot's cpe-bridge), and does --connect name it? Still trying",
                        connect.join(", "), CONNECT_WARN_AFTER.as_secs());
                }
            }
        }
        .context("the thread opening the zenoh session ended without a result")?;
        let session = opened.zenoh_context(|| {
            format!(
                "cannot open zenoh session (mode {mode}, listen {:?}, connect {:?})",
                self.listen, self.connect,
            )
        })?;
        if waited {
            tracing::info!(connect = ?connect, "reached the zenoh router; connected");
        }
        crate::presence::remember_connect(&session, connect.clone());
        // The addresses really bound (a `:0` listener's port, a router's default 7447), not
        // the flags: what another process on this host or the lab must connect to.
        let listening = crate::presence::listening_endpoints(&session).await;
        tracing::info!(
            mode = %mode,
            listening = ?listening,
            connect = ?connect,
            "zenoh session open"
        );
        Ok(session)
    }

    /// [`ZenohArgs::open`], then, until `cancel` fires, watch the session's links: if it has
    /// `--connect` endpoints and has reached none of them after [`CONNECT_WARN_AFTER`], say so
    /// once at WARN naming them; say at INFO when it gets through. (A peer opens at once and
    /// connects in the background, so without this it would wait in silence.)
    pub async fn open_watched(
        &self,
        cancel: tokio_util::sync::CancellationToken,
    ) -> anyhow::Result<zenoh::Session> {
        let session = self.open().await?;
        let connect = crate::presence::connect_endpoints(&session);
        if !connect.is_empty() {
            tokio::spawn(watch_links(session.clone(), connect, cancel));
        }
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
            opened = self.open_watched(cancel.clone()) => opened.map(Some),
        }
    }
}

/// Until `cancel` or the session's close: WARN once if no router or peer is linked after
/// [`CONNECT_WARN_AFTER`], INFO when one is (after such a warning).
async fn watch_links(
    session: zenoh::Session,
    connect: Vec<String>,
    cancel: tokio_util::sync::CancellationToken,
) {
    let started = Instant::now();
    let mut warned = false;
    loop {
        tokio::select! {
            () = cancel.cancelled() => return,
            () = tokio::time::sleep(Duration::from_millis(200)) => {}
        }
        if session.is_closed() {
            return;
        }
        let links = crate::presence::linked(&session).await;
        if links > 0 {
            if warned {
                tracing::info!(connect = ?connect, links, "zenoh connected");
            } else {
                tracing::debug!(connect = ?connect, links, "zenoh connected");
            }
            return;
        }
        if !warned && started.elapsed() >= CONNECT_WARN_AFTER {
            warned = true;
            tracing::warn!(connect = ?connect,
                "nothing answers at {} after {} s: no zenoh router or peer reached. Is it up (on \
                 one host: the robot's cpe-bridge), and does --connect name it? Still trying",
                connect.join(", "), CONNECT_WARN_AFTER.as_secs());
        }
    }
}

/// The string list at `key` of `config` (empty if absent).
fn json_list(config: &zenoh::Config, key: &str) -> Vec<String> {
    config
        .get_json(key)
        .ok()
        .and_then(|v| serde_json::from_str(&v).ok())
        .unwrap_or_default()
}

/// Reject at start-up what cannot be an endpoint: malformed, a link protocol this build lacks,
/// an IP endpoint without a port or with one above 65535.
fn check_endpoint(flag: &str, ep: &str) -> anyhow::Result<()> {
    let parsed = match ep.parse::<zenoh::config::EndPoint>() {
        Ok(parsed) => parsed,
        Err(e) => anyhow::bail!(
            "{flag} {ep}: not a zenoh endpoint ({}); expected e.g. tcp/192.168.1.10:7447",
            without_source_locations(&e.to_string())
        ),
    };
    let protocol = parsed.protocol();
    let protocol = protocol.as_str();
    anyhow::ensure!(
        LINK_PROTOCOLS.contains(&protocol),
        "{flag} {ep}: unknown link protocol {protocol:?}; this build speaks {}",
        LINK_PROTOCOLS.join(", ")
    );
    if protocol != "unixsock-stream" {
        let address = parsed.address();
        let address = address.as_str();
        let port = address.rsplit_once(':').map(|(_, p)| p);
        match port {
            Some(p) if p.parse::<u16>().is_ok() => {}
            Some(p) if !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) => anyhow::bail!(
                "{flag} {ep}: port {p} is out of range (a TCP/UDP port is 0 to 65535)"
            ),
            _ => anyhow::bail!(
                "{flag} {ep}: no port in {address:?}; expected e.g. {protocol}/192.168.1.10:7447"
            ),
        }
    }
    Ok(())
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
    fn the_command_line_defaults_apply_only_without_any_zenoh_flag() {
        let router = ZenohArgs::default().or_default_for(Role::Router);
        assert_eq!(router.mode, Some(Mode::Router));
        assert_eq!(router.listen, vec![ROBOT_ROUTER_ENDPOINT.to_owned()]);
        let peer = ZenohArgs::default().or_default_for(Role::ConnectsToRouter);
        assert_eq!(peer.mode, None);
        assert_eq!(peer.connect, vec![ROBOT_ROUTER_ENDPOINT.to_owned()]);
        let c = peer.to_config().expect("config");
        assert_eq!(
            json(&c, "listen/endpoints"),
            serde_json::json!(["tcp/127.0.0.1:0"])
        );
        assert_eq!(json(&c, "scouting/multicast/enabled"), false);
        // Any flag: used exactly as given.
        for given in [
            ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[]),
            ZenohArgs::loopback(&[], &["tcp/10.0.0.1:7447"]),
            ZenohArgs::default().with_mode(Mode::Peer),
        ] {
            for role in [Role::Router, Role::ConnectsToRouter] {
                let after = given.clone().or_default_for(role);
                assert_eq!(
                    (after.mode, &after.listen, &after.connect),
                    (given.mode, &given.listen, &given.connect)
                );
            }
        }
        // Not in the in-process defaults: tests and the demo keep ports the OS picks.
        assert!(ZenohArgs::default().connect.is_empty());
    }

    #[test]
    fn impossible_endpoints_are_rejected_with_the_flag() {
        for (listen, connect, says) in [
            (
                &[][..],
                &["tcp/127.0.0.1:99999"][..],
                "--connect tcp/127.0.0.1:99999: port 99999 is out of range",
            ),
            (
                &["tcp/127.0.0.1:99999"][..],
                &[][..],
                "--listen tcp/127.0.0.1:99999: port 99999",
            ),
            (
                &[][..],
                &["quic/127.0.0.1:7447"][..],
                "unknown link protocol \"quic\"",
            ),
            (&[][..], &["tcp/127.0.0.1"][..], "no port"),
        ] {
            let err = ZenohArgs::loopback(listen, connect)
                .to_config()
                .expect_err("must fail");
            assert!(format!("{err:#}").contains(says), "{err:#}");
        }
        for ok in [
            "udp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tls/localhost:7447",
            "tcp/127.0.0.1:0",
        ] {
            ZenohArgs::loopback(&[], &[ok]).to_config().expect(ok);
        }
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
