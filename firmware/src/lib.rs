// This crate exists to call the firmware's C core from Rust tests, which needs FFI; the
// workspace denies `unsafe_code` everywhere else. Each `unsafe` block below is a single call
// into `cpe_wire.c` and states why its pointer arguments are valid.
#![allow(unsafe_code)]
//! The MBED firmware's portable C core (`cpe_wire.c`), compiled for the host by `build.rs`
//! and wrapped safely, so that tests can hold it against the Rust reference
//! [`cpe_protocol::wire`].
//!
//! * [`encode`] / [`encode_into`]: the C line encoder (`cpe_wire_encode`).
//! * [`checksum`]: the C checksum (`cpe_wire_checksum`).
//! * [`count_to_i32`]: the C two's-complement reading of a wrapping counter.
//! * [`Counter16`]: a 16-bit hardware counter extended to a wrapping 32-bit count.
//! * [`Quad`]: the x4 quadrature decoder the firmware's encoder interrupts use.

use std::ffi::{c_int, c_uint};

use cpe_protocol::wire::Sample;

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

unsafe extern "C" {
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
