//! Bridge counters and the `cpe/<robot>/status` payload of the bridge-side services.
//!
//! * [`SeqTracker`] is pure: it turns the stream of wire `seq` values into lost-sample counts
//!   (gaps), telling a gap from a firmware restart or a duplicate.
//! * [`Counters`] are the live counters, shared (lock-free) between a reader thread and the
//!   async tasks of one service; [`Counters::snapshot`] freezes them as [`BridgeStats`].
//! * [`BridgeStatus`] is the JSON object published about once a second on `cpe/<robot>/status`
//!   by `cpe-bridge serial`, `replay` and `sim`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use crate::wire::LineError;

/// What one observed `seq` means, relative to the previous sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqEvent {
    /// The first sample seen.
    First,
    /// Exactly the next one.
    InOrder,
    /// `n` samples are missing before this one.
    Gap(u64),
    /// The same seq again, or seq went backwards (a firmware restart): not counted as lost.
    Restart,
}

/// Detects seq gaps (wrap-aware, modulo 2^32).
#[derive(Debug, Clone, Copy, Default)]
pub struct SeqTracker {
    last: Option<u32>,
}

impl SeqTracker {
    /// A tracker that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Observe the next sample's seq.
    pub fn observe(&mut self, seq: u32) -> SeqEvent {
        let prev = self.last.replace(seq);
        let Some(prev) = prev else {
            return SeqEvent::First;
        };
        match seq.wrapping_sub(prev) {
            1 => SeqEvent::InOrder,
            // A forward jump of less than half the counter range is a gap; anything else
            // (zero, or "backwards") is a restart of the firmware counter.
            d if (2..=1 << 31).contains(&d) => SeqEvent::Gap(u64::from(d - 1)),
            _ => SeqEvent::Restart,
        }
    }
}

/// Dropped lines by [`LineError`] kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BadLineCounts {
    /// Longer than 256 bytes.
    pub too_long: u64,
    /// `$` but not `$CPE1,`.
    pub unknown_tag: u64,
    /// No valid `*HH` trailer.
    pub missing_checksum: u64,
    /// Checksum mismatch.
    pub bad_checksum: u64,
    /// Not eight fields.
    pub field_count: u64,
    /// A field that is not a number of its type.
    pub bad_number: u64,
    /// Binary garbage.
    pub binary: u64,
}

/// Counters of a bridge-side service (the serial bridge, replay or the live simulator).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeStats {
    /// Samples published on `cpe/<robot>/raw` (or, for `sim --serial-out`, written).
    pub samples: u64,
    /// Samples missing from the seq sequence seen at the bridge (gaps), e.g. while unplugged.
    pub lost: u64,
    /// Times seq went backwards or repeated (firmware restart); not counted as lost.
    pub seq_restarts: u64,
    /// Dropped lines, all kinds together.
    pub bad_lines: u64,
    /// Dropped lines by kind.
    pub bad_by_kind: BadLineCounts,
    /// Firmware text lines (logged and published on `cpe/<robot>/log`).
    pub text_lines: u64,
    /// Samples (and firmware text lines) dropped because the local queue to the publisher was
    /// full (data loss; logged at ERROR).
    pub dropped: u64,
    /// Times the serial port was reopened after it was lost.
    pub reconnects: u64,
}

/// Lock-free live counters shared by the threads and tasks of one service.
#[derive(Debug, Default)]
pub struct Counters {
    samples: AtomicU64,
    lost: AtomicU64,
    seq_restarts: AtomicU64,
    bad: [AtomicU64; 7],
    text_lines: AtomicU64,
    dropped: AtomicU64,
    reconnects: AtomicU64,
    port_connected: AtomicBool,
}

fn bad_index(e: LineError) -> usize {
    match e {
        LineError::TooLong => 0,
        LineError::UnknownTag => 1,
        LineError::MissingChecksum => 2,
        LineError::BadChecksum => 3,
        LineError::FieldCount => 4,
        LineError::BadNumber(_) => 5,
        LineError::Binary => 6,
    }
}

impl Counters {
    /// All zero, port not connected.
    pub fn new() -> Self {
        Self::default()
    }
    /// One sample published.
    pub fn add_sample(&self) {
        self.samples.fetch_add(1, Ordering::Relaxed);
    }
    /// Count what a [`SeqTracker`] reported.
    pub fn add_seq_event(&self, ev: SeqEvent) {
        match ev {
            SeqEvent::Gap(n) => {
                self.lost.fetch_add(n, Ordering::Relaxed);
            }
            SeqEvent::Restart => {
                self.seq_restarts.fetch_add(1, Ordering::Relaxed);
            }
            SeqEvent::First | SeqEvent::InOrder => {}
        }
    }
    /// One dropped line.
    pub fn add_bad(&self, e: LineError) {
        self.bad[bad_index(e)].fetch_add(1, Ordering::Relaxed);
    }
    /// One firmware text line.
    pub fn add_text(&self) {
        self.text_lines.fetch_add(1, Ordering::Relaxed);
    }
    /// One sample or text line dropped locally (queue full).
    pub fn add_dropped(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }
    /// The port was reopened after a loss.
    pub fn add_reconnect(&self) {
        self.reconnects.fetch_add(1, Ordering::Relaxed);
    }
    /// Whether the port is open now.
    pub fn set_port_connected(&self, up: bool) {
        self.port_connected.store(up, Ordering::Relaxed);
    }
    /// Whether the port is open now.
    pub fn port_connected(&self) -> bool {
        self.port_connected.load(Ordering::Relaxed)
    }

    /// The counters now.
    pub fn snapshot(&self) -> BridgeStats {
        let b = |i: usize| self.bad[i].load(Ordering::Relaxed);
        let bad_by_kind = BadLineCounts {
            too_long: b(0),
            unknown_tag: b(1),
            missing_checksum: b(2),
            bad_checksum: b(3),
            field_count: b(4),
            bad_number: b(5),
            binary: b(6),
        };
        BridgeStats {
            samples: self.samples.load(Ordering::Relaxed),
            lost: self.lost.load(Ordering::Relaxed),
            seq_restarts: self.seq_restarts.load(Ordering::Relaxed),
            bad_lines: (0..7).map(b).sum(),
            bad_by_kind,
            text_lines: self.text_lines.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            reconnects: self.reconnects.load(Ordering::Relaxed),
        }
    }
}

/// `cpe/<robot>/status` as published by the bridge-side services.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeStatus {
    /// `"bridge"` for the services that publish `raw` (serial, replay, sim); `"sim"` for
    /// `sim --serial-out`, which only writes a serial device.
    pub service: String,
    /// Where the samples come from: `"serial"`, `"replay"` or `"sim"`.
    pub source: String,
    /// The robot id.
    pub robot: String,
    /// The counters (flattened into the object).
    #[serde(flatten)]
    pub stats: BridgeStats,
    /// Whether the serial port is open (replay and sim: whether the source is open).
    pub port_connected: bool,
    /// Samples per second published since the previous status.
    pub rate_hz: f64,
    /// Seconds since the service started.
    pub uptime_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seq_gaps_are_counted_modulo_2_pow_32() {
        let mut t = SeqTracker::new();
        assert_eq!(t.observe(u32::MAX - 1), SeqEvent::First);
        assert_eq!(t.observe(u32::MAX), SeqEvent::InOrder);
        assert_eq!(t.observe(0), SeqEvent::InOrder);
        assert_eq!(t.observe(5), SeqEvent::Gap(4));
        assert_eq!(t.observe(5), SeqEvent::Restart);
        assert_eq!(t.observe(2), SeqEvent::Restart);
        assert_eq!(t.observe(3), SeqEvent::InOrder);
    }

    #[test]
    fn counters_snapshot_sums_bad_kinds() {
        let c = Counters::new();
        c.add_bad(LineError::BadChecksum);
        c.add_bad(LineError::BadChecksum);
        c.add_bad(LineError::BadNumber(3));
        c.add_seq_event(SeqEvent::Gap(7));
        c.add_seq_event(SeqEvent::Restart);
        let s = c.snapshot();
        assert_eq!(s.bad_lines, 3);
        assert_eq!(s.bad_by_kind.bad_checksum, 2);
        assert_eq!(s.bad_by_kind.bad_number, 1);
        assert_eq!(s.lost, 7);
        assert_eq!(s.seq_restarts, 1);
    }

    #[test]
    fn status_json_is_flat_and_names_the_service() {
        let st = BridgeStatus {
            service: "bridge".into(),
            source: "serial".into(),
            robot: "r1".into(),
            stats: BridgeStats {
                samples: 3,
                ..BridgeStats::default()
            },
            port_connected: true,
            rate_hz: 1000.0,
            uptime_s: 1.5,
        };
        let v = serde_json::to_value(&st).expect("json");
        assert_eq!(v["service"], "bridge");
        assert_eq!(v["samples"], 3);
        assert_eq!(v["bad_by_kind"]["bad_checksum"], 0);
        let back: BridgeStatus = serde_json::from_value(v).expect("round trip");
        assert_eq!(back, st);
    }
}
