// This crate exists to call the firmware's C core from Rust tests, which needs FFI; the
// workspace denies `unsafe_code` everywhere else. Each `unsafe` block below is a single call
// into the C core (or the reading of a static name string it returned) and states why its
// pointer arguments are valid.
#![allow(unsafe_code)]
//! The MBED firmware's portable C core (`cpe_wire.c`, `cpe_cmd.c`, `cpe_drive.c`), compiled for
//! the host by `build.rs` and wrapped safely, so that tests can hold it against the Rust
//! references [`cpe_protocol::wire`], [`cpe_protocol::downlink`] and [`cpe_sim::speed_loop`].
//!
//! * [`encode`] / [`encode_into`]: the C line encoder (`cpe_wire_encode`).
//! * [`checksum`]: the C checksum (`cpe_wire_checksum`).
//! * [`count_to_i32`]: the C two's-complement reading of a wrapping counter.
//! * [`Counter16`]: a 16-bit hardware counter extended to a wrapping 32-bit count.
//! * [`Quad`]: the x4 quadrature decoder the firmware's encoder interrupts use.
//! * [`parse_command`], [`CmdReader`], [`report`]: the C command decoder (`cpe_cmd_parse`), its
//!   line assembler and its text reports, giving a [`CmdVerdict`].
//! * [`Drive`]: the C wheel-speed loop and watchdog (`cpe_drive_t`), stepped like
//!   [`cpe_sim::speed_loop::SpeedLoop`].

use std::ffi::{c_char, c_int, c_uint, CStr};

use cpe_protocol::downlink::WheelSpeeds;
use cpe_protocol::wire::Sample;
use cpe_sim::speed_loop::SpeedLoopParams;

// `cpe_sample_t` is eight 32-bit fields; `Sample` is `repr(C)` with the same eight.
const _: () = assert!(std::mem::size_of::<Sample>() == 32 && std::mem::align_of::<Sample>() == 4);

/// Longest line the C encoder can produce, `\r\n` included (`CPE_WIRE_MAX_LINE`).
pub const MAX_LINE: usize = 104;

/// `cpe_counter16_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CCounter16 {
    count: u32,
    last: u16,
}

/// `cpe_quad_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CQuad {
    count: u32,
    errors: u32,
    ab: u8,
}

/// `CPE_CMD_MAX_LINE` + 1: the reader's line buffer.
const CMD_LINE_BUF: usize = 65;
/// `CPE_DRIVE_WINDOW_MAX` + 1: the speed window's ring.
const DRIVE_RING: usize = 17;
/// `CPE_CMD_REPORT_MAX`.
const REPORT_MAX: usize = 128;

/// `cpe_cmd_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct CCmd {
    seq: u32,
    wl_mrad_s: i32,
    wr_mrad_s: i32,
    field: u8,
}

/// `cpe_cmd_reader_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CCmdReader {
    line: [u8; CMD_LINE_BUF],
    len: u8,
    skipping: u8,
    done: u8,
}

/// `cpe_drive_params_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CDriveParams {
    counts_per_rev: u32,
    max_speed_mrad_s: i32,
    max_accel_mrad_s2: i32,
    max_decel_mrad_s2: i32,
    max_current_ma: i32,
    timeout_us: u32,
    kp_ua_per_rad_s: i32,
    ki_ua_per_rad: i32,
    kv_ua_per_rad_s: i32,
    ka_ua_per_rad_s2: i32,
    coulomb_ua: i32,
    speed_window: u8,
}

/// `cpe_drive_wheel_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CDriveWheel {
    last_count: i32,
    hist_counts: [u32; DRIVE_RING],
    target_urad_s: i64,
    ref_urad_s: i64,
    angle_err: i64,
}

/// `cpe_drive_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
struct CDrive {
    params: CDriveParams,
    mode: u8,
    head: u8,
    filled: u8,
    last_step_us: u32,
    last_cmd_us: u32,
    last_seq: u32,
    hist_t_us: [u32; DRIVE_RING],
    wheel: [CDriveWheel; 2],
}

/// `cpe_drive_out_t`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct CDriveOut {
    iref_l_ma: i32,
    iref_r_ma: i32,
    ref_l_urad_s: i32,
    ref_r_urad_s: i32,
    timeout_after_us: u32,
    mode: u8,
    events: u8,
}

unsafe extern "C" {
    fn cpe_cmd_parse(line: *const u8, len: usize, limit_mrad_s: i32, out: *mut CCmd) -> c_int;
    fn cpe_cmd_status_name(s: c_int) -> *const c_char;
    fn cpe_cmd_field_name(field: c_uint) -> *const c_char;
    fn cpe_cmd_is_refusal(s: c_int) -> c_int;
    fn cpe_cmd_reader_init(r: *mut CCmdReader);
    fn cpe_cmd_reader_feed(
        r: *mut CCmdReader,
        byte: u8,
        limit_mrad_s: i32,
        out: *mut CCmd,
    ) -> c_int;
    fn cpe_cmd_report(
        buf: *mut u8,
        cap: usize,
        s: c_int,
        cmd: *const CCmd,
        line: *const u8,
        line_len: usize,
    ) -> usize;
    fn cpe_drive_params_check(p: *const CDriveParams) -> c_int;
    fn cpe_drive_init(
        d: *mut CDrive,
        p: *const CDriveParams,
        now_us: u32,
        enc_l: i32,
        enc_r: i32,
    ) -> c_int;
    fn cpe_drive_wheels(d: *mut CDrive, cmd: *const CCmd, now_us: u32) -> c_int;
    fn cpe_drive_stop(d: *mut CDrive);
    fn cpe_drive_release(d: *mut CDrive);
    fn cpe_drive_step(d: *mut CDrive, enc_l: i32, enc_r: i32, now_us: u32) -> CDriveOut;
    fn cpe_seq_newer(seq: u32, last: u32) -> c_int;
    fn cpe_wire_encode(s: *const Sample, buf: *mut u8, cap: usize) -> usize;
    fn cpe_wire_checksum(payload: *const u8, n: usize) -> u8;
    fn cpe_count_to_i32(count: u32) -> i32;
    fn cpe_counter16_init(c: *mut CCounter16, raw: u16, start: i32);
    fn cpe_counter16_update(c: *mut CCounter16, raw: u16) -> i32;
    fn cpe_quad_init(q: *mut CQuad, a: c_uint, b: c_uint);
    fn cpe_quad_edge(q: *mut CQuad, a: c_uint, b: c_uint) -> c_int;
}

/// Encode `sample` into `buf` with the C encoder. Returns the line's length, or `None` if
/// `buf` is too short for this line (then `buf`'s contents are unspecified).
pub fn encode_into(sample: &Sample, buf: &mut [u8]) -> Option<usize> {
    // SAFETY: `Sample` is `repr(C)` with the fields of `cpe_sample_t` in the same order and
    // types (see `cpe_protocol::wire::Sample`); the C side only reads it, and writes at most
    // `buf.len()` bytes through `buf`'s pointer, which is valid for that many.
    let n = unsafe { cpe_wire_encode(sample, buf.as_mut_ptr(), buf.len()) };
    (n != 0).then_some(n)
}

/// Encode `sample` as a complete wire line with the C encoder.
pub fn encode(sample: &Sample) -> String {
    let mut buf = [0u8; MAX_LINE];
    let n = encode_into(sample, &mut buf).expect("every line fits in CPE_WIRE_MAX_LINE bytes");
    // The C encoder emits ASCII only; mapping bytes to chars keeps any stray byte visible
    // (as a different character) to the tests instead of panicking here.
    buf[..n].iter().map(|&b| char::from(b)).collect()
}

/// XOR of every byte of `payload`, computed by the C core.
pub fn checksum(payload: &[u8]) -> u8 {
    // SAFETY: the pointer is valid for `payload.len()` bytes, which the C side only reads.
    unsafe { cpe_wire_checksum(payload.as_ptr(), payload.len()) }
}

/// The two's-complement reading of a wrapping 32-bit counter, computed by the C core.
pub fn count_to_i32(count: u32) -> i32 {
    // SAFETY: no pointers; a pure function.
    unsafe { cpe_count_to_i32(count) }
}

/// A free-running 16-bit hardware counter extended to a wrapping 32-bit count
/// (`cpe_counter16_t`). Between updates the hardware must move by less than 2^15 counts.
#[derive(Debug, Clone, Copy)]
pub struct Counter16(CCounter16);

impl Counter16 {
    /// Track a hardware counter that now reads `raw`, starting at count `start`.
    pub fn new(raw: u16, start: i32) -> Self {
        let mut c = CCounter16 { count: 0, last: 0 };
        // SAFETY: `c` is a valid, exclusively borrowed `cpe_counter16_t`.
        unsafe { cpe_counter16_init(&mut c, raw, start) };
        Self(c)
    }

    /// The hardware counter now reads `raw`; returns the new cumulative count.
    pub fn update(&mut self, raw: u16) -> i32 {
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_counter16_t`.
        unsafe { cpe_counter16_update(&mut self.0, raw) }
    }

    /// The cumulative count.
    pub fn count(&self) -> i32 {
        count_to_i32(self.0.count)
    }
}

/// The C core's x4 quadrature decoder (`cpe_quad_t`): A leading B counts up.
#[derive(Debug, Clone, Copy)]
pub struct Quad(CQuad);

impl Quad {
    /// Start at count 0 from the current channel levels.
    pub fn new(a: bool, b: bool) -> Self {
        let mut q = CQuad {
            count: 0,
            errors: 0,
            ab: 0,
        };
        // SAFETY: `q` is a valid, exclusively borrowed `cpe_quad_t`.
        unsafe { cpe_quad_init(&mut q, a.into(), b.into()) };
        Self(q)
    }

    /// Start at `count` (firmware may preset `cpe_quad_t::count` after `cpe_quad_init`).
    pub fn with_count(a: bool, b: bool, count: i32) -> Self {
        let mut q = Self::new(a, b);
        q.0.count = count as u32;
        q
    }

    /// Feed the channel levels after an edge; returns the step taken (-1, 0 or +1).
    pub fn edge(&mut self, a: bool, b: bool) -> i32 {
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_quad_t`.
        unsafe { cpe_quad_edge(&mut self.0, a.into(), b.into()) }
    }

    /// The cumulative count.
    pub fn count(&self) -> i32 {
        count_to_i32(self.0.count)
    }

    /// Illegal transitions seen (both channels changed at once: an edge was missed).
    pub fn errors(&self) -> u32 {
        self.0.errors
    }
}

/// A static C string from the core (a name table entry), as `&str`.
fn c_name(p: *const c_char) -> &'static str {
    // SAFETY: the core's name functions return pointers to static, NUL-terminated ASCII
    // literals, never NULL.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().unwrap_or("<not utf-8>")
}

/// The `cpe_cmd_status_t` codes.
pub mod status {
    /// No complete line yet (the reader only).
    pub const NONE: i32 = 0;
    /// A valid `$CMD1` (taken, from [`super::Drive::wheels`]).
    pub const WHEELS: i32 = 1;
    /// A valid `$STOP`.
    pub const STOP: i32 = 2;
    /// An empty line.
    pub const BLANK: i32 = 3;
    /// Over the firmware's speed limit.
    pub const OVER_LIMIT: i32 = 13;
    /// `seq` not newer while driving.
    pub const STALE: i32 = 14;
}

/// What the C decoder made of a line: its `cpe_cmd_status_t` and the `cpe_cmd_t` it filled.
#[derive(Debug, Clone, Copy)]
pub struct CmdVerdict {
    /// The `cpe_cmd_status_t` code ([`status`]).
    pub status: i32,
    /// The command (meaningful for [`status::WHEELS`]).
    pub wheels: WheelSpeeds,
    /// The field at fault (0 seq, 1 wl, 2 wr), for the field kinds.
    pub field: u8,
}

impl CmdVerdict {
    fn new(status: c_int, c: &CCmd) -> Self {
        Self {
            status,
            wheels: WheelSpeeds {
                seq: c.seq,
                wl_mrad_s: c.wl_mrad_s,
                wr_mrad_s: c.wr_mrad_s,
            },
            field: c.field,
        }
    }

    /// The status's name (`cpe_cmd_status_name`): `wheels`, `stop`, `blank`, or the refusal's.
    pub fn name(&self) -> &'static str {
        status_name(self.status)
    }

    /// Whether the line was refused (`cpe_cmd_is_refusal`).
    pub fn is_refusal(&self) -> bool {
        // SAFETY: no pointers; a pure function.
        unsafe { cpe_cmd_is_refusal(self.status) != 0 }
    }

    /// The name of the field at fault (`cpe_cmd_field_name`).
    pub fn field_name(&self) -> &'static str {
        // SAFETY: no pointer arguments; the result is a static string (see `c_name`).
        c_name(unsafe { cpe_cmd_field_name(c_uint::from(self.field)) })
    }

    fn c_cmd(&self) -> CCmd {
        CCmd {
            seq: self.wheels.seq,
            wl_mrad_s: self.wheels.wl_mrad_s,
            wr_mrad_s: self.wheels.wr_mrad_s,
            field: self.field,
        }
    }
}

/// The name of a `cpe_cmd_status_t` code.
pub fn status_name(status: i32) -> &'static str {
    // SAFETY: no pointer arguments; the result is a static string (see `c_name`).
    c_name(unsafe { cpe_cmd_status_name(status) })
}

/// Classify one complete line (without its `\n`) with the C decoder; speeds beyond
/// `limit_mrad_s` are `over_limit`.
pub fn parse_command(line: &[u8], limit_mrad_s: i32) -> CmdVerdict {
    let mut c = CCmd::default();
    // SAFETY: `line` is valid for `line.len()` bytes, which the C side only reads; `c` is a
    // valid, exclusively borrowed `cpe_cmd_t`.
    let st = unsafe { cpe_cmd_parse(line.as_ptr(), line.len(), limit_mrad_s, &mut c) };
    CmdVerdict::new(st, &c)
}

/// The firmware's report of a verdict (`cpe_cmd_report`), without the `cpe-fw: ` prefix; empty
/// for `none` and `blank`.
pub fn report(v: &CmdVerdict, line: &[u8]) -> String {
    let mut buf = [0u8; REPORT_MAX];
    let c = v.c_cmd();
    // SAFETY: `buf` is valid for `REPORT_MAX` bytes written, `c` is a valid `cpe_cmd_t` and
    // `line` is valid for `line.len()` bytes, both only read.
    let n = unsafe {
        cpe_cmd_report(
            buf.as_mut_ptr(),
            buf.len(),
            v.status,
            &c,
            line.as_ptr(),
            line.len(),
        )
    };
    buf[..n].iter().map(|&b| char::from(b)).collect()
}

/// The C line assembler (`cpe_cmd_reader_t`), fed byte by byte.
#[derive(Debug, Clone)]
pub struct CmdReader(CCmdReader);

impl Default for CmdReader {
    fn default() -> Self {
        Self::new()
    }
}

impl CmdReader {
    /// An empty reader.
    pub fn new() -> Self {
        let mut r = CCmdReader {
            line: [0; CMD_LINE_BUF],
            len: 0,
            skipping: 0,
            done: 0,
        };
        // SAFETY: `r` is a valid, exclusively borrowed `cpe_cmd_reader_t`.
        unsafe { cpe_cmd_reader_init(&mut r) };
        Self(r)
    }

    /// Feed one byte; `Some` when it ended a line (or made it over-long).
    pub fn feed(&mut self, byte: u8, limit_mrad_s: i32) -> Option<CmdVerdict> {
        let mut c = CCmd::default();
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_cmd_reader_t`, and `c` a
        // valid `cpe_cmd_t`.
        let st = unsafe { cpe_cmd_reader_feed(&mut self.0, byte, limit_mrad_s, &mut c) };
        (st != status::NONE).then(|| CmdVerdict::new(st, &c))
    }

    /// The line of the last verdict (`r->line[0 .. r->len)`).
    pub fn line(&self) -> &[u8] {
        &self.0.line[..usize::from(self.0.len).min(CMD_LINE_BUF)]
    }
}

/// Whether `seq` is newer than `last` (`cpe_seq_newer`).
pub fn seq_newer(seq: u32, last: u32) -> bool {
    // SAFETY: no pointers; a pure function.
    unsafe { cpe_seq_newer(seq, last) != 0 }
}

impl From<&SpeedLoopParams> for CDriveParams {
    fn from(p: &SpeedLoopParams) -> Self {
        Self {
            counts_per_rev: p.counts_per_rev,
            max_speed_mrad_s: p.max_speed_mrad_s,
            max_accel_mrad_s2: p.max_accel_mrad_s2,
            max_decel_mrad_s2: p.max_decel_mrad_s2,
            max_current_ma: p.max_current_ma,
            timeout_us: p.timeout_us,
            kp_ua_per_rad_s: p.kp_ua_per_rad_s,
            ki_ua_per_rad: p.ki_ua_per_rad,
            kv_ua_per_rad_s: p.kv_ua_per_rad_s,
            ka_ua_per_rad_s2: p.ka_ua_per_rad_s2,
            coulomb_ua: p.coulomb_ua,
            speed_window: p.speed_window,
        }
    }
}

/// `cpe_drive_params_check`: 0 if every parameter is in range, else the 1-based position of the
/// first that is not.
pub fn drive_params_check(p: &SpeedLoopParams) -> i32 {
    let c = CDriveParams::from(p);
    // SAFETY: `c` is a valid `cpe_drive_params_t`, only read.
    unsafe { cpe_drive_params_check(&c) }
}

/// One step of the C loop (`cpe_drive_out_t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveOut {
    /// Left current reference, mA.
    pub iref_l_ma: i32,
    /// Right current reference, mA.
    pub iref_r_ma: i32,
    /// Left reference speed after the ramp, µrad/s.
    pub ref_l_urad_s: i32,
    /// Right reference speed after the ramp, µrad/s.
    pub ref_r_urad_s: i32,
    /// With [`DriveOut::TIMEOUT`]: the time since the last taken command, µs.
    pub timeout_after_us: u32,
    /// `cpe_drive_mode_t`: 0 idle, 1 running, 2 stopping.
    pub mode: u8,
    /// `CPE_DRIVE_EV_*` bits.
    pub events: u8,
}

impl DriveOut {
    /// `CPE_DRIVE_EV_TIMEOUT`: the watchdog fired in this step.
    pub const TIMEOUT: u8 = 1;
    /// `CPE_DRIVE_EV_STOPPED`: a stop finished in this step.
    pub const STOPPED: u8 = 2;
}

/// The C wheel-speed loop and watchdog (`cpe_drive_t`).
#[derive(Debug, Clone)]
pub struct Drive(Box<CDrive>);

impl Drive {
    /// `cpe_drive_init`; `Err` with `cpe_drive_params_check`'s position if a parameter is out of
    /// range.
    pub fn new(p: &SpeedLoopParams, now_us: u32, enc_l: i32, enc_r: i32) -> Result<Self, i32> {
        let params = CDriveParams::from(p);
        let wheel = CDriveWheel {
            last_count: 0,
            hist_counts: [0; DRIVE_RING],
            target_urad_s: 0,
            ref_urad_s: 0,
            angle_err: 0,
        };
        let mut d = Box::new(CDrive {
            params,
            mode: 0,
            head: 0,
            filled: 0,
            last_step_us: 0,
            last_cmd_us: 0,
            last_seq: 0,
            hist_t_us: [0; DRIVE_RING],
            wheel: [wheel; 2],
        });
        // SAFETY: `d` is a valid, exclusively borrowed `cpe_drive_t`, `params` a valid
        // `cpe_drive_params_t`, only read.
        let bad = unsafe { cpe_drive_init(&mut *d, &params, now_us, enc_l, enc_r) };
        if bad == 0 {
            Ok(Self(d))
        } else {
            Err(bad)
        }
    }

    /// `cpe_drive_wheels`: a decoded `$CMD1` at `now_us`; returns the status code
    /// ([`status::WHEELS`] if taken, [`status::OVER_LIMIT`], [`status::STALE`]).
    pub fn wheels(&mut self, w: &WheelSpeeds, now_us: u32) -> i32 {
        let c = CCmd {
            seq: w.seq,
            wl_mrad_s: w.wl_mrad_s,
            wr_mrad_s: w.wr_mrad_s,
            field: 0,
        };
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_drive_t`; `c` is only read.
        unsafe { cpe_drive_wheels(&mut *self.0, &c, now_us) }
    }

    /// `cpe_drive_stop`.
    pub fn stop(&mut self) {
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_drive_t`.
        unsafe { cpe_drive_stop(&mut *self.0) }
    }

    /// `cpe_drive_release`.
    pub fn release(&mut self) {
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_drive_t`.
        unsafe { cpe_drive_release(&mut *self.0) }
    }

    /// `cpe_drive_step`.
    pub fn step(&mut self, enc_l: i32, enc_r: i32, now_us: u32) -> DriveOut {
        // SAFETY: `self.0` is a valid, exclusively borrowed `cpe_drive_t`.
        let o = unsafe { cpe_drive_step(&mut *self.0, enc_l, enc_r, now_us) };
        DriveOut {
            iref_l_ma: o.iref_l_ma,
            iref_r_ma: o.iref_r_ma,
            ref_l_urad_s: o.ref_l_urad_s,
            ref_r_urad_s: o.ref_r_urad_s,
            timeout_after_us: o.timeout_after_us,
            mode: o.mode,
            events: o.events,
        }
    }

    /// The last taken `seq`.
    pub fn last_seq(&self) -> u32 {
        self.0.last_seq
    }
}
