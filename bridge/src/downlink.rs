//! The Zenoh side of the downlink: `cpe/<robot>/cmd`, `cpe/<robot>/estop` and the commanders'
//! liveliness tokens into the [`CommandGate`], and its lines out to a [`LineSink`] (the serial
//! port's writer, or the live simulator).
//!
//! Every `cmd` and `estop` sample goes through the gate in the subscriber's callback, under one
//! lock, so each one is counted, and a taken command's line is handed to the sink at once (put →
//! line in well under a millisecond; the sink's own write follows). A task ticks the gate every
//! [`gate::TICK`] (watchdog, ramp, the `$STOP` keep-alive) and copies its counters into the
//! status. The clock is the bridge's own monotonic one: a sender's clock never counts.
//!
//! Nothing here caches or replays a command: the subscribers are plain (no zenoh-ext history),
//! so a link that comes back delivers only commands sent after it did, and those are stale
//! unless newer than what was taken (docs/interface.md, "Commands").

use std::sync::{Arc, Mutex};
use std::time::Instant;

use cpe_protocol::command::{CmdMsg, EstopMsg};
use cpe_protocol::downlink::Command;
use cpe_protocol::status::CommandStats;
use cpe_protocol::{keys, RobotId};
use cpe_runtime::ZenohContext;
use tokio_util::sync::CancellationToken;
use zenoh::sample::SampleKind;

use crate::gate::{self, CommandGate, GateConfig};
use crate::status::Counters;

/// Where the gate's lines go. `send` must not block for long (it runs in zenoh's callback):
/// hand the line to a writer thread, or to the simulator's queue. It says whether the line was
/// taken (`false`: the port is closed, the queue full).
pub trait LineSink: Send + Sync + 'static {
    /// Hand one line on.
    fn send(&self, cmd: &Command) -> bool;
}

impl LineSink for std::sync::mpsc::SyncSender<Command> {
    fn send(&self, cmd: &Command) -> bool {
        self.try_send(*cmd).is_ok()
    }
}

/// The gate, its sink and its clock, shared by the callbacks and the ticker.
struct Shared<S> {
    gate: Mutex<CommandGate>,
    sink: S,
    start: Instant,
    robot: RobotId,
}

impl<S: LineSink> Shared<S> {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Run `f` on the gate and send the line it returns.
    fn with_gate(&self, f: impl FnOnce(&mut CommandGate, f64) -> Option<Command>) {
        let Ok(mut gate) = self.gate.lock() else {
            return;
        };
        let now_s = self.now_s();
        if let Some(line) = f(&mut gate, now_s) {
            let written = self.sink.send(&line);
            gate.count_written(written);
        }
    }
}

/// The declared subscribers of a downlink; [`Downlink::run`] ticks its gate.
pub struct Downlink<S: LineSink> {
    shared: Arc<Shared<S>>,
    counters: Arc<Counters>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl<S: LineSink> Downlink<S> {
    /// Subscribe to `cmd`, `estop` and the commanders' liveliness for `robot`, feeding a gate of
    /// `cfg` whose lines go to `sink` and whose counters go into `counters` (the status). Declare
    /// it before the service's liveliness token, so that a commander that waits for the token
    /// (docs/interface.md) finds the subscribers there.
    pub async fn declare(
        session: &zenoh::Session,
        robot: &RobotId,
        cfg: GateConfig,
        sink: S,
        counters: Arc<Counters>,
    ) -> anyhow::Result<Self> {
        let shared = Arc::new(Shared {
            gate: Mutex::new(CommandGate::new(cfg)),
            sink,
            start: Instant::now(),
            robot: robot.clone(),
        });
        counters.set_commands(CommandStats::default());
        let subscribers = vec![
            subscribe_cmd(session, &shared).await?,
            subscribe_estop(session, &shared).await?,
            subscribe_alive(session, &shared).await?,
        ];
        Ok(Self {
            shared,
            counters,
            _subscribers: subscribers,
        })
    }

    /// Tick the gate every [`gate::TICK`] until `cancel`, then stop the wheels.
    pub async fn run(self, cancel: CancellationToken) -> anyhow::Result<()> {
        let shared = self.shared;
        let mut tick = tokio::time::interval(gate::TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut watchdog_stops = 0;
        loop {
            tokio::select! {
                () = cancel.cancelled() => break,
                _ = tick.tick() => {}
            }
            shared.with_gate(|gate, now_s| gate.tick(now_s));
            if let Ok(gate) = shared.gate.lock() {
                let stats = gate.stats();
                if stats.watchdog_stops > watchdog_stops {
                    watchdog_stops = stats.watchdog_stops;
                    tracing::warn!(robot = %shared.robot, "watchdog: no fresh command within the timeout; $STOP written");
                }
                self.counters.set_commands(stats.clone());
            }
        }
        // Leaving: stop the wheels (the firmware's own watchdog would, later).
        shared.with_gate(|gate, now_s| Some(gate.stop_now(now_s)));
        if let Ok(gate) = shared.gate.lock() {
            self.counters.set_commands(gate.stats().clone());
        }
        Ok(())
    }
}

async fn subscribe_cmd<S: LineSink>(
    session: &zenoh::Session,
    shared: &Arc<Shared<S>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = keys::cmd(&shared.robot);
    let shared = Arc::clone(shared);
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let cmd = serde_json::from_slice::<CmdMsg>(&bytes);
            shared.with_gate(|gate, now_s| {
                match gate.on_cmd(cmd.as_ref().map_err(|_| ()), now_s) {
                    Ok(line) => Some(line),
                    Err(why) => {
                        tracing::trace!(robot = %shared.robot, why = why.name(), "command refused");
                        None
                    }
                }
            });
        })
        .await
        .zenoh_context(|| format!("cannot subscribe to {key}"))
}

async fn subscribe_estop<S: LineSink>(
    session: &zenoh::Session,
    shared: &Arc<Shared<S>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = keys::estop(&shared.robot);
    let shared = Arc::clone(shared);
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let msg = serde_json::from_slice::<EstopMsg>(&bytes);
            shared.with_gate(|gate, now_s| {
                let line = gate.on_estop(msg.as_ref().map_err(|_| ()), now_s);
                match &msg {
                    Ok(m) if m.engage => tracing::warn!(robot = %shared.robot,
                        reason = m.reason.as_deref().unwrap_or(""),
                        "e-stop engaged: the wheels stop; commands are refused until a release"),
                    Ok(_) => tracing::warn!(robot = %shared.robot,
                        "e-stop released: the robot moves again on fresh commands"),
                    Err(e) => tracing::warn!(robot = %shared.robot, cause = %e,
                        "malformed estop message refused"),
                }
                line
            });
        })
        .await
        .zenoh_context(|| format!("cannot subscribe to {key}"))
}

/// The commanders' tokens: the dead-man switch. History: tokens declared before the bridge
/// started are known too (only their disappearance matters).
async fn subscribe_alive<S: LineSink>(
    session: &zenoh::Session,
    shared: &Arc<Shared<S>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = keys::alive_pattern(&shared.robot.clone().into());
    let prefix = keys::alive(&shared.robot, "");
    let shared = Arc::clone(shared);
    session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample| {
            if sample.kind() != SampleKind::Delete {
                return;
            }
            let Some(source) = sample.key_expr().as_str().strip_prefix(prefix.as_str()) else {
                return;
            };
            shared.with_gate(|gate, now_s| {
                let line = gate.on_commander_gone(source, now_s);
                if line.is_some() {
                    tracing::warn!(robot = %shared.robot, commander = source,
                        "dead-man switch: the commander that was driving went away; e-stop engaged until released");
                }
                line
            });
        })
        .await
        .zenoh_context(|| format!("cannot subscribe to the liveliness of {key}"))
}
