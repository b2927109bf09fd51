//! # cpe-bridge: from the MBED serial port to Zenoh
//!
//! The first stage of the pipeline `serial → bridge → Zenoh → estimator → Zenoh → viewer`. The
//! wire format and the payloads are in `cpe-protocol`; the simulated robot in `cpe-sim`.
//!
//! * [`serial`], [`replay`], `live`: the three bridge services (a serial port, a recorded
//!   capture, the simulated robot in real time), each a `run(session, opts, cancel)`. `live`
//!   is behind the default feature `sim`: without it the bridge carries no simulator.
//! * [`gate`]: the command gate, plain math: `cmd`/`estop` in, `$CMD1`/`$STOP` out, within
//!   `[limits]`, with the watchdog and the dead-man switch.
//! * [`downlink`]: its Zenoh side (`cmd`, `estop` and the commanders' liveliness in, lines out
//!   to a [`downlink::LineSink`]).
//! * [`outlet`]: their common Zenoh side (raw/log/truth/status publishers, liveliness);
//!   [`status`]: their live counters and the seq-gap tracker.
//!
//! Data flows: port bytes → [`cpe_protocol::wire::LineDecoder`] → [`cpe_protocol::wire::Sample`]
//! → [`outlet::Event`] → [`cpe_protocol::msg::RawMsg`] on `cpe/<robot>/raw`.

pub mod downlink;
pub mod gate;
#[cfg(feature = "sim")]
pub mod live;
pub mod outlet;
pub mod replay;
pub mod serial;
pub mod status;
