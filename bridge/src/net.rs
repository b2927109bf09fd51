//! Zenoh session flags shared by every cpe service (after zenoh's `examples` `CommonArgs`).
//!
//! [`ZenohArgs`] is flattened into every networked command. [`ZenohArgs::to_config`] builds a
//! [`zenoh::Config`] with **multicast scouting off** unless `--scout` is given, and
//! [`ZenohArgs::open`] opens the session with one clear error on failure.

use std::path::PathBuf;

use anyhow::Context;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer (the default).
    Peer,
    /// Client of a router.
    Client,
    /// Router.
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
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
    /// Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Session mode.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// A zenoh configuration file (JSON5). The flags above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Enable multicast scouting (off by default: cpe only talks to explicit endpoints).
    #[arg(long)]
    pub scout: bool,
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

    /// Build the zenoh configuration.
    pub fn to_config(&self) -> anyhow::Result<zenoh::Config> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("cannot load zenoh config {}", path.display()))?,
            None => zenoh::Config::default(),
        };
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| anyhow::anyhow!("zenoh config `{key}` = {value}: {e}"))
        };
        if let Some(mode) = self.mode {
            set(&mut config, "mode", format!("\"{}\"", mode.as_str()))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", serde_json::to_string(&self.connect)?)?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", serde_json::to_string(&self.listen)?)?;
        }
        set(&mut config, "scouting/multicast/enabled", self.scout.to_string())?;
        // Boot order must not matter: keep retrying unreachable peers/routers instead of exiting.
        set(&mut config, "connect/exit_on_failure", "false".into())?;
        Ok(config)
    }

    /// Open a session, with one clear error if that is impossible (bad endpoint, port in use).
    pub async fn open(&self) -> anyhow::Result<zenoh::Session> {
        let config = self.to_config()?;
        zenoh::open(config).await.map_err(|e| {
            anyhow::anyhow!(
                "cannot open zenoh session (listen {:?}, connect {:?}): {e}",
                self.listen,
                self.connect
            )
        })
    }
}
