//! The bridge-side services' counters.
//!
//! * [`SeqTracker`] is pure: it turns the stream of wire `seq` values into lost-sample counts
//!   (gaps), telling a gap from a firmware restart or a duplicate.
//! * [`Counters`] are the live counters, shared (lock-free) between a reader thread and the
//!   async tasks of one service; [`Counters::snapshot`] freezes them as
//!   [`BridgeStats`], the counters of the [`cpe_protocol::status::BridgeStatus`] payload that
//!   `cpe-bridge serial`, `replay` and `sim` publish on `cpe/<robot>/status`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use cpe_protocol::status::{BadLineCounts, BridgeStats};
use cpe_protocol::wire::{Frame, LineError};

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

/// Lock-free live counters shared by the threads and tasks of one service.
#[derive(Debug, Default)]
pub struct Counters {
    samples: AtomicU64,
    lost: AtomicU64,
    seq_restarts: AtomicU64,
    bad: [AtomicU64; LineError::KINDS],
    text_lines: AtomicU64,
    blank_lines: AtomicU64,
    dropped: AtomicU64,
    reconnects: AtomicU64,
    bytes: AtomicU64,
    port_connected: AtomicBool,
    /// The downlink's counters, where the service takes commands.
    commands: std::sync::Mutex<Option<cpe_protocol::status::CommandStats>>,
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
    /// Count a decoded frame that is not a sample (text, blank or bad line); samples are counted
    /// when they are published ([`Counters::add_sample`]) or their seq observed.
    pub fn add_frame(&self, frame: &Frame) {
        match frame {
            Frame::Sample(_) => {}
            Frame::Text(_) => {
                self.text_lines.fetch_add(1, Ordering::Relaxed);
            }
            Frame::Blank => {
                self.blank_lines.fetch_add(1, Ordering::Relaxed);
            }
            Frame::Bad(e) => {
                self.bad[e.index()].fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    /// Bytes read from the source.
    pub fn add_bytes(&self, n: usize) {
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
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

    /// Publish the downlink's counters with the next status.
    pub fn set_commands(&self, stats: cpe_protocol::status::CommandStats) {
        if let Ok(mut slot) = self.commands.lock() {
            *slot = Some(stats);
        }
    }
    /// The downlink's counters (`None` where the service takes no commands).
    pub fn commands(&self) -> Option<cpe_protocol::status::CommandStats> {
        self.commands.lock().ok().and_then(|slot| slot.clone())
    }

    /// The counters now.
    pub fn snapshot(&self) -> BridgeStats {
        let mut bad_by_kind = BadLineCounts::default();
        for e in LineError::ALL {
            *bad_by_kind.slot(e) = self.bad[e.index()].load(Ordering::Relaxed);
        }
        BridgeStats {
            samples: self.samples.load(Ordering::Relaxed),
            lost: self.lost.load(Ordering::Relaxed),
            seq_restarts: self.seq_restarts.load(Ordering::Relaxed),
            bad_lines: bad_by_kind.total(),
            bad_by_kind,
            text_lines: self.text_lines.load(Ordering::Relaxed),
            blank_lines: self.blank_lines.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            reconnects: self.reconnects.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
        }
    }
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
        c.add_frame(&Frame::Bad(LineError::BadChecksum));
        c.add_frame(&Frame::Bad(LineError::BadChecksum));
        c.add_frame(&Frame::Bad(LineError::BadNumber(3)));
        c.add_frame(&Frame::Bad(LineError::StrayCr));
        c.add_frame(&Frame::Blank);
        c.add_frame(&Frame::Text("boot".into()));
        c.add_seq_event(SeqEvent::Gap(7));
        c.add_seq_event(SeqEvent::Restart);
        let s = c.snapshot();
        assert_eq!(s.bad_lines, 4);
        assert_eq!(s.bad_by_kind.bad_checksum, 2);
        assert_eq!(s.bad_by_kind.bad_number, 1);
        assert_eq!(s.bad_by_kind.stray_cr, 1);
        assert_eq!((s.blank_lines, s.text_lines), (1, 1));
        assert_eq!(s.lost, 7);
        assert_eq!(s.seq_restarts, 1);
    }
}
