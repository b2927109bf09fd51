//! The common case of [`LineDecoder`](super::LineDecoder), sixteen bytes at a time with SSE2:
//! a line `$CPE1,<eight fields>*HH\r\n` whose checksum matches and whose every field is a
//! plain valid number is found and read in one pass over its blocks (its `\n`, its checksum,
//! its commas and digits at once), then each field from its known bounds. Anything else is
//! left to memchr and the portable [`parse_line`](super::parse_line), which finds the exact
//! error; so [`sample_line`] never decides an error and never reads a line differently. The
//! tests `sse2_equals_the_portable_parser` (near-valid lines, each with what follows it in the
//! read) and `sse2_leaves_every_near_miss_to_the_portable_parser` check this, and the `wire`
//! fuzz target checks the whole decoder against an independent reference.
//!
//! SSE2 is part of every x86_64 target (this module is compiled only where the build's target
//! features include it), so the one `unsafe` below, the call of a `#[target_feature]`
//! function, is sound: the CPU that runs this code has the feature. Nothing else here is
//! `unsafe`; every load goes through a bounds-checked slice of the input.
//!
//! Measured by callgrind on the throughput bench's capture (instructions per sample): the
//! parser alone 995 → 723, parse + estimate (kalman) 1877 → 1604. Tried on the way and not
//! kept: the same scan over a zero-padded copy of the payload inside `parse_line` (784: the
//! copy, memchr and `parse_line`'s own checks stay), a hex-digit table (+41), and counting the
//! commas with `count_ones` (+15: `popcnt` is not in the x86_64 baseline, and its emulation
//! costs more than checking the last field).

use std::arch::x86_64::{
    __m128i, _mm_and_si128, _mm_cmpeq_epi8, _mm_cmplt_epi8, _mm_cvtsi128_si64, _mm_min_epu8,
    _mm_movemask_epi8, _mm_set1_epi8, _mm_set_epi64x, _mm_set_epi8, _mm_setzero_si128,
    _mm_sub_epi8, _mm_unpackhi_epi64, _mm_xor_si128,
};

use super::{digits_value, hex_val, le_word, Sample, POW10, TAG};

/// The longest field text (after `CPE1,`) read here: its bytes are bits of a u64. A valid
/// line's is 15–93 bytes, and 40–60 from a robot; a longer one goes the portable way.
const MAX_FIELDS: usize = 64;
/// Where the fields start in a line: after `$CPE1,`.
const FIELDS_AT: usize = 1 + TAG.len() + 1;
/// The blocks that hold the longest line read here, `$CPE1,`, the fields, `*HH\r\n`.
const BLOCKS: usize = (FIELDS_AT + MAX_FIELDS + 5).div_ceil(16);

/// The sample line at the start of `input` and the bytes it takes, its `\n` included, if it
/// is a plain valid one; else `None`, and the portable parser decides (what is wrong, or that
/// a field of more than ten digits is still valid). `None` too where `input` ends less than a
/// block after the line (the last line of a read, usually): every load here is a whole
/// 16-byte block or an 8-byte word of `input`.
#[inline]
pub(super) fn sample_line(input: &[u8]) -> Option<(Sample, usize)> {
    if input.first() != Some(&b'$') {
        return None;
    }
    // SAFETY: this module is compiled only for targets with SSE2 (see `wire.rs`), so the CPU
    // running it has the feature `scan` is compiled for.
    #[allow(unsafe_code)]
    let scan = unsafe { scan(input) }?;
    let line = &input[..scan.newline];
    let (line, cr) = match line.strip_suffix(b"\r") {
        Some(l) => (l, b'\r'),
        None => (line, 0),
    };
    let n = line.len();
    // `$CPE1,`, eight digits and seven commas at least, `*HH`.
    if !(FIELDS_AT + 15 + 3..=FIELDS_AT + MAX_FIELDS + 3).contains(&n) || line[n - 3] != b'*' {
        return None;
    }
    let (hi, lo) = (line[n - 2], line[n - 1]);
    let checksum = hex_val(hi)? << 4 | hex_val(lo)?;
    if line[1..=TAG.len()] != *TAG || line[TAG.len() + 1] != b',' {
        return None;
    }
    // The scan's XOR is of every byte before the '\n': the payload's is that without the '$',
    // the trailer and the '\r'.
    if scan.xor ^ b'$' ^ b'*' ^ hi ^ lo ^ cr != checksum {
        return None;
    }
    let len = n - 3 - FIELDS_AT;
    let in_fields = u64::MAX >> (MAX_FIELDS - len);
    let commas = (scan.commas >> FIELDS_AT) as u64 & in_fields;
    // Not a digit and not a comma: only a sign at a field's start may be one. (So a '\r' or a
    // byte that is not ASCII, which the portable way looks for first, is never read here.)
    let other = !(commas | (scan.digits >> FIELDS_AT) as u64) & in_fields;
    // (The fields check that there are seven commas: `popcnt` is not in the baseline x86_64,
    // and its emulation cost more than the check.)
    if other & !(commas << 1 | 1) != 0 {
        return None;
    }
    let mut at = Fields {
        input,
        start: 0,
        commas,
        len,
    };
    let sample = Sample {
        seq: at.next(false, false)? as u32,
        t_us: at.next(false, false)? as u32,
        enc_l: at.next(true, false)? as i32,
        enc_r: at.next(true, false)? as i32,
        i_l_ma: at.next(true, false)? as i32,
        i_r_ma: at.next(true, false)? as i32,
        iref_l_ma: at.next(true, false)? as i32,
        iref_r_ma: at.next(true, true)? as i32,
    };
    Some((sample, scan.newline + 1))
}

/// What one pass over a line's blocks finds, up to its `\n`.
struct Scan {
    /// Where the `\n` is.
    newline: usize,
    /// XOR of every byte before it.
    xor: u8,
    /// Bit i: byte i is a comma (garbage from the `\n` on).
    commas: u128,
    /// Bit i: byte i is an ASCII digit (garbage from the `\n` on).
    digits: u128,
}

/// The eight bytes of `b` at `i` as a little-endian word, if `b` has them.
#[inline(always)]
fn word(b: &[u8], i: usize) -> Option<u64> {
    b.get(i..i + 8).map(le_word)
}

/// One pass over the blocks of `input` to the first `\n`; `None` if there is none in the first
/// [`BLOCKS`] blocks, or `input` ends before the block that holds it.
#[target_feature(enable = "sse2")]
fn scan(input: &[u8]) -> Option<Scan> {
    let (newline, comma, zero, nine) = (
        _mm_set1_epi8(b'\n' as i8),
        _mm_set1_epi8(b',' as i8),
        _mm_set1_epi8(b'0' as i8),
        _mm_set1_epi8(9),
    );
    let iota = _mm_set_epi8(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
    let mut x = _mm_setzero_si128();
    // Each block's commas and digits, 16 bits each (a u128 shifted by 16·j per block would
    // cost more than the block's compares).
    let (mut commas, mut digits) = ([0u16; BLOCKS], [0u16; BLOCKS]);
    for j in 0..BLOCKS {
        let at = 16 * j;
        let b = input.get(at..at + 16)?;
        let (lo, hi) = (le_word(b), le_word(&b[8..]));
        let v: __m128i = _mm_set_epi64x(hi as i64, lo as i64);
        commas[j] = _mm_movemask_epi8(_mm_cmpeq_epi8(v, comma)) as u16;
        // b − '0' ≤ 9, unsigned.
        let d = _mm_sub_epi8(v, zero);
        digits[j] = _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(d, nine), d)) as u16;
        let nl = _mm_movemask_epi8(_mm_cmpeq_epi8(v, newline));
        if nl != 0 {
            // The bytes before the '\n' only.
            let r = nl.trailing_zeros();
            let v = _mm_and_si128(v, _mm_cmplt_epi8(iota, _mm_set1_epi8(r as i8)));
            let x = _mm_xor_si128(x, v);
            let x =
                _mm_cvtsi128_si64(x) as u64 ^ _mm_cvtsi128_si64(_mm_unpackhi_epi64(x, x)) as u64;
            let x = x ^ (x >> 32);
            let x = x ^ (x >> 16);
            let x = x ^ (x >> 8);
            return Some(Scan {
                newline: at + r as usize,
                xor: x as u8,
                commas: bits(&commas),
                digits: bits(&digits),
            });
        }
        x = _mm_xor_si128(x, v);
    }
    None
}

/// The blocks' 16-bit masks as one, block j's at bit 16·j (constant shifts only).
#[inline(always)]
fn bits(m: &[u16; BLOCKS]) -> u128 {
    m.iter()
        .enumerate()
        .fold(0, |all, (j, &b)| all | u128::from(b) << (16 * j))
}

/// The fields of a line that passed [`sample_line`]'s checks: exactly seven commas, and every
/// byte a digit or a comma but for a possible sign at a field's start.
struct Fields<'a> {
    /// The input the line starts.
    input: &'a [u8],
    /// The next field's first byte, from the fields' start.
    start: usize,
    /// The commas not yet passed.
    commas: u64,
    /// The fields' length.
    len: usize,
}

impl Fields<'_> {
    /// The next field: in range for a u32, or an i32 if `signed`; `last` for the eighth, which
    /// ends at the end. `None` for a sign that the field may not have, no digits, more than ten
    /// (leading zeros) or out of range.
    #[inline(always)]
    fn next(&mut self, signed: bool, last: bool) -> Option<i64> {
        let end = if last {
            // No comma left: it would be inside this field, where the digit check does not
            // look (commas are not "other").
            if self.commas != 0 {
                return None;
            }
            self.len
        } else {
            // Too few commas: then `end` is 64 (no bit set), past the fields, and the next
            // field starts past their end, where its digit count wraps round and it fails.
            let end = self.commas.trailing_zeros() as usize;
            self.commas &= self.commas.wrapping_sub(1);
            end
        };
        let start = self.start;
        self.start = end + 1;
        let mut digits = start;
        let mut neg = false;
        let b = *self.input.get(FIELDS_AT + start)?;
        if b.wrapping_sub(b'0') >= 10 {
            match b {
                b'+' => {}
                b'-' if signed => neg = true,
                _ => return None,
            }
            digits += 1;
        }
        // 1–10 digits (a sign alone wraps round to a huge k).
        let k = end.wrapping_sub(digits);
        if k.wrapping_sub(1) >= 10 {
            return None;
        }
        let at = FIELDS_AT + digits;
        let v = if k <= 8 {
            digits_value(word(self.input, at)?, k as u32)
        } else {
            digits_value(word(self.input, at)?, 8) * POW10[k - 8]
                + digits_value(word(self.input, at + 8)?, k as u32 - 8)
        };
        let max = if !signed {
            u64::from(u32::MAX)
        } else if neg {
            1 << 31
        } else {
            (1 << 31) - 1
        };
        if v > max {
            return None;
        }
        Some(if neg { -(v as i64) } else { v as i64 })
    }
}
