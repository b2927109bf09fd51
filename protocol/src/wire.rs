//! The MBED serial wire format, v1 (docs/interface.md §1), as a sans-IO parser and an encoder.
//!
//! A sample is one NMEA-style ASCII line:
//!
//! ```text
//! $CPE1,<seq>,<t_us>,<enc_l>,<enc_r>,<i_l_ma>,<i_r_ma>,<iref_l_ma>,<iref_r_ma>*<CS>\r\n
//! ```
//!
//! * [`parse_line`] classifies one complete line (without its `\n`) as a [`Line::Sample`], a
//!   [`Line::Text`] (firmware prints: anything not starting with `$`) or a [`LineError`].
//! * [`LineDecoder`] owns a byte buffer. Feed it whatever the port returned
//!   ([`LineDecoder::extend`]) and pull [`Frame`]s out of it ([`LineDecoder::next_frame`]).
//!   `None` means *incomplete*: wait for more bytes. Malformed input is a distinct outcome
//!   ([`Frame::Bad`]) and never a panic; the decoder resynchronises at the next `\n`.
//! * [`encode`] writes a sample back as a wire line, checksum and `\r\n` included.
//!
//! On x86_64 the decoder reads a plain valid sample line with SSE2 (`wire/sse2.rs`): its
//! newline, checksum, commas and digits in one pass over 16-byte blocks. Every other line, and
//! every line on other targets, goes through memchr and [`parse_line`]; the two read every line
//! the same (tests and the `wire` fuzz target).

use std::fmt;

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod sse2;

/// Longest accepted line in bytes, excluding the `\n` (docs/interface.md §1).
pub const MAX_LINE_BYTES: usize = 256;

/// The talker/sentence tag that starts a v1 sample line, after the `$`.
pub const TAG: &[u8] = b"CPE1";

/// One raw MBED sample, exactly as the firmware reported it (no unwrapping, no units changed).
///
/// `repr(C)`: it has the layout of the firmware's `cpe_sample_t` (`firmware/cpe_wire.h`), so
/// the host tests hand it to the C encoder as it is.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Sample counter; +1 per sample, wraps at 2^32.
    pub seq: u32,
    /// MBED microsecond ticker; wraps at 2^32.
    pub t_us: u32,
    /// Cumulative left encoder counts, two's-complement wrapping.
    pub enc_l: i32,
    /// Cumulative right encoder counts, two's-complement wrapping.
    pub enc_r: i32,
    /// Measured left motor current, mA.
    pub i_l_ma: i32,
    /// Measured right motor current, mA.
    pub i_r_ma: i32,
    /// Left current reference, mA.
    pub iref_l_ma: i32,
    /// Right current reference, mA.
    pub iref_r_ma: i32,
}

/// A complete line, classified.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Line<'a> {
    /// A well-formed sample line.
    Sample(Sample),
    /// Firmware text (the line does not start with `$`), without its line ending.
    Text(&'a str),
    /// Nothing but the line ending.
    Blank,
}

/// Why a line was rejected. Every variant is counted and the line dropped; none is fatal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum LineError {
    /// Longer than [`MAX_LINE_BYTES`].
    #[error("line longer than {MAX_LINE_BYTES} bytes")]
    TooLong,
    /// Starts with `$` but not `$CPE1,`.
    #[error("unknown sentence tag")]
    UnknownTag,
    /// No `*` followed by exactly two hex digits at the end.
    #[error("missing or malformed checksum")]
    MissingChecksum,
    /// Checksum does not match the payload.
    #[error("checksum mismatch")]
    BadChecksum,
    /// Not exactly eight numeric fields.
    #[error("wrong field count")]
    FieldCount,
    /// A field is empty, not a decimal number, or out of its type's range.
    #[error("field {0} is not a valid number")]
    BadNumber(u8),
    /// Non-ASCII or control bytes where text was expected.
    #[error("binary garbage")]
    Binary,
    /// A carriage return that is not the one optional `\r` before the `\n` (for example a
    /// `\r\r\n` line ending).
    #[error("stray carriage return (a line must end in \\n or \\r\\n)")]
    StrayCr,
}

impl LineError {
    /// How many kinds there are.
    pub const KINDS: usize = 8;
    /// One of each kind ([`LineError::BadNumber`] with field 0).
    pub const ALL: [LineError; Self::KINDS] = [
        Self::TooLong,
        Self::UnknownTag,
        Self::MissingChecksum,
        Self::BadChecksum,
        Self::FieldCount,
        Self::BadNumber(0),
        Self::Binary,
        Self::StrayCr,
    ];

    /// A dense index of the kind, `0..KINDS` (for counter arrays).
    pub fn index(self) -> usize {
        match self {
            Self::TooLong => 0,
            Self::UnknownTag => 1,
            Self::MissingChecksum => 2,
            Self::BadChecksum => 3,
            Self::FieldCount => 4,
            Self::BadNumber(_) => 5,
            Self::Binary => 6,
            Self::StrayCr => 7,
        }
    }
}

/// What [`LineDecoder::next_frame`] yields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// A valid sample.
    Sample(Sample),
    /// A firmware text line.
    Text(String),
    /// An empty line (`\n` or `\r\n` alone): neither a sample nor text.
    Blank,
    /// A dropped line and the reason.
    Bad(LineError),
}

/// XOR of every byte in `payload` (the bytes strictly between `$` and `*`).
pub fn checksum(payload: &[u8]) -> u8 {
    payload.iter().fold(0u8, |acc, b| acc ^ b)
}

fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Classify one complete line. `line` excludes the `\n`; a trailing `\r` is accepted.
pub fn parse_line(line: &[u8]) -> Result<Line<'_>, LineError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() > MAX_LINE_BYTES {
        return Err(LineError::TooLong);
    }
    if line.is_empty() {
        return Ok(Line::Blank);
    }
    // A stray '\r' anywhere is reported before anything else is looked at. On a sample line the
    // payload's scan below finds it on the way; the other paths ask memchr.
    let stray_cr = || memchr::memchr(b'\r', line).is_some();
    if line.first() != Some(&b'$') {
        if stray_cr() {
            return Err(LineError::StrayCr);
        }
        // Firmware text: printable ASCII/UTF-8 and tabs only.
        let text = std::str::from_utf8(line).map_err(|_| LineError::Binary)?;
        if text.chars().any(|c| c.is_control() && c != '\t') {
            return Err(LineError::Binary);
        }
        return Ok(Line::Text(text));
    }
    let body = &line[1..];
    // Check first: the checksum trailer `*HH`.
    let n = body.len();
    let missing = || {
        Err(if stray_cr() {
            LineError::StrayCr
        } else {
            LineError::MissingChecksum
        })
    };
    if n < 3 || body[n - 3] != b'*' {
        return missing();
    }
    let (Some(hi), Some(lo)) = (hex_val(body[n - 2]), hex_val(body[n - 1])) else {
        return missing();
    };
    // '$', '*' and two hex digits: a '\r' can only be in the payload now.
    let payload = &body[..n - 3];
    // Check first: the whole payload must be ASCII and match the checksum before any field is
    // looked at. One pass over 8-byte words does both, and looks for '\r'.
    let (xor, high_bits, has_cr) = scan_payload(payload);
    if has_cr {
        return Err(LineError::StrayCr);
    }
    if high_bits != 0 {
        return Err(LineError::Binary);
    }
    if xor != (hi << 4 | lo) {
        return Err(LineError::BadChecksum);
    }
    let Some(fields) = payload.strip_prefix(TAG).and_then(|r| r.strip_prefix(b",")) else {
        return Err(LineError::UnknownTag);
    };
    parse_fields(fields).map(Line::Sample)
}

/// XOR of all bytes, the OR of their high bits (non-zero if any byte is not ASCII), and whether
/// any byte is '\r': eight bytes at a time, the last partial word as the final eight bytes
/// shifted down (the zeros shifted in change no XOR, no OR and are not '\r').
#[inline]
fn scan_payload(bytes: &[u8]) -> (u8, u8, bool) {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    const CRS: u64 = 0x0d0d_0d0d_0d0d_0d0d;
    let (mut x, mut hi, mut cr) = (0u64, 0u64, 0u64);
    let mut add = |v: u64| {
        x ^= v;
        hi |= v;
        // A zero byte of v ^ CRS (exact as a test of "any").
        let c = v ^ CRS;
        cr |= c.wrapping_sub(ONES) & !c;
    };
    let n = bytes.len();
    let mut words = bytes.chunks_exact(8);
    for w in &mut words {
        add(le_word(w));
    }
    let rest = words.remainder().len();
    if rest > 0 {
        if n >= 8 {
            add(le_word(&bytes[n - 8..]) >> (8 * (8 - rest)));
        } else {
            let mut t = [0u8; 8];
            t[..n].copy_from_slice(bytes);
            add(le_word(&t));
        }
    }
    // (c − 1…) & !c & 0x80… is non-zero exactly when c has a zero byte: a borrow only starts at
    // a zero byte, and !c drops the high bits of bytes ≥ 0x80.
    let has_cr = cr & HIGH != 0;
    let x = x ^ (x >> 32);
    let x = x ^ (x >> 16);
    let x = x ^ (x >> 8);
    (x as u8, if hi & HIGH != 0 { 0x80 } else { 0 }, has_cr)
}

/// The first eight bytes of `w` (which has at least eight) as a little-endian word: the one
/// load of the parser's word-at-a-time paths.
#[inline(always)]
fn le_word(w: &[u8]) -> u64 {
    u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]])
}

/// The bytes `b[i..i + 8]` as a little-endian word; past the end of `b` the bytes are 0 (not a
/// digit, so a digit run stops there).
#[inline(always)]
fn word_at(b: &[u8], i: usize) -> u64 {
    let load = |j: usize| le_word(&b[j..j + 8]);
    let n = b.len();
    if i + 8 <= n {
        load(i)
    } else if n >= 8 && i < n {
        // The last eight bytes, shifted down so that b[i] comes first; zeros come in above.
        load(n - 8) >> (8 * (i + 8 - n))
    } else {
        let mut t = [0u8; 8];
        let rest = b.get(i..).unwrap_or(&[]);
        t[..rest.len()].copy_from_slice(rest);
        u64::from_le_bytes(t)
    }
}

/// How many of the word's bytes, from the first, are ASCII digits (0–8). The payload's high
/// bits were checked before (every byte < 0x80), so the byte-wise additions carry nothing
/// across bytes.
#[inline(always)]
fn digit_run(w: u64) -> u32 {
    const HI: u64 = 0x8080_8080_8080_8080;
    // Bit 7 set where the byte is ≥ b'0' (b + 0x50 ≥ 0x80) and ≤ b'9' (b + 0x46 < 0x80).
    let digits = w.wrapping_add(0x5050_5050_5050_5050) & !w.wrapping_add(0x4646_4646_4646_4646);
    ((!digits & HI).trailing_zeros()) / 8
}

/// The value of the first `k` (1–8) ASCII digits of `w`, the first byte the most significant
/// (fast_float's eight-digit conversion, with the digits moved up so that the missing ones are
/// leading zeros).
#[inline(always)]
fn digits_value(w: u64, k: u32) -> u64 {
    debug_assert!((1..=8).contains(&k));
    // Only the first k bytes are digits; a borrow from a later byte runs upwards (to later
    // bytes), and the shift drops those.
    let d = w.wrapping_sub(0x3030_3030_3030_3030) << (8 * (8 - k));
    let d = (d.wrapping_mul(10)).wrapping_add(d >> 8) & 0x00FF_00FF_00FF_00FF;
    let d = (d.wrapping_mul(100)).wrapping_add(d >> 16) & 0x0000_FFFF_0000_FFFF;
    (d.wrapping_mul(10_000)).wrapping_add(d >> 32) & 0xFFFF_FFFF
}

/// Parse the eight comma-separated decimal fields in one pass, eight digits at a time.
///
/// A field is what `str::parse` of its type reads: an optional `+` (or `-` on the signed
/// fields), then one or more digits, leading zeros allowed. (The byte-at-a-time parser this
/// replaced is kept in the tests as the reference: `fast_fields_equal_the_bytewise_reference`.)
/// The eight fields are eight calls of [`field`], not a loop over them: each call knows its
/// field's type and place, so no index, sign rule or range is looked up per field.
#[inline]
fn parse_fields(fields: &[u8]) -> Result<Sample, LineError> {
    let i = &mut 0usize;
    Ok(Sample {
        seq: field(fields, i, 0, false)? as u32,
        t_us: field(fields, i, 1, false)? as u32,
        enc_l: field(fields, i, 2, true)? as i32,
        enc_r: field(fields, i, 3, true)? as i32,
        i_l_ma: field(fields, i, 4, true)? as i32,
        i_r_ma: field(fields, i, 5, true)? as i32,
        iref_l_ma: field(fields, i, 6, true)? as i32,
        iref_r_ma: field(fields, i, 7, true)? as i32,
    })
}

/// Field `idx` (0–7) starting at `fields[*i]`: its value, range-checked for a u32, or an i32 if
/// `signed`. `*i` is left on the next field. Fields 0–6 must end in a comma and field 7 at the
/// end of the line, else the line has the wrong field count.
#[inline(always)]
fn field(fields: &[u8], i: &mut usize, idx: u8, signed: bool) -> Result<i64, LineError> {
    let bad = LineError::BadNumber(idx);
    let n = fields.len();
    // The sign is the first word's first byte; after one, the word is shifted down past it
    // (a zero comes in on top, so it holds at most seven digits).
    let mut w = word_at(fields, *i);
    let mut avail = 8;
    let neg = signed && w as u8 == b'-';
    if neg || w as u8 == b'+' {
        *i += 1;
        w >>= 8;
        avail = 7;
    }
    let mut v: u64 = 0;
    // Whether the field had a digit (a flag, not `i` against the run's start: that compare
    // cost about 100 instructions per line, by callgrind).
    let mut any = false;
    loop {
        let k = digit_run(w);
        if k == 0 {
            break;
        }
        any = true;
        // 10^k · v + the new digits; v ≤ 2^32 here, so this cannot overflow.
        v = v * POW10[k as usize] + digits_value(w, k);
        *i += k as usize;
        // Past every field's range: stop (leading zeros keep v small and go on).
        if v > 1 << 32 {
            return Err(bad);
        }
        if k < avail {
            break;
        }
        w = word_at(fields, *i);
        avail = 8;
    }
    let at_end = *i == n;
    if !any || !(at_end || fields[*i] == b',') {
        // Empty, sign only, or a stray character.
        return Err(bad);
    }
    let v = if neg { -(v as i64) } else { v as i64 };
    let in_range = if signed {
        (i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&v)
    } else {
        v <= i64::from(u32::MAX)
    };
    if !in_range {
        return Err(bad);
    }
    if at_end != (idx == 7) {
        return Err(LineError::FieldCount);
    }
    *i += 1; // the comma (or past the end after the last field, where nothing reads)
    Ok(v)
}

/// 10^k for a digit run of k = 0–8.
const POW10: [u64; 9] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
];

/// The payload of a sample line, between `$` and `*`.
struct Payload<'a>(&'a Sample);

impl fmt::Display for Payload<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0;
        write!(
            f,
            "CPE1,{},{},{},{},{},{},{},{}",
            s.seq, s.t_us, s.enc_l, s.enc_r, s.i_l_ma, s.i_r_ma, s.iref_l_ma, s.iref_r_ma
        )
    }
}

/// Encode a sample as a complete wire line, `$…*CS\r\n`.
pub fn encode(sample: &Sample) -> String {
    let payload = Payload(sample).to_string();
    let cs = checksum(payload.as_bytes());
    format!("${payload}*{cs:02X}\r\n")
}

/// Counters of what a [`LineDecoder`] has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DecodeStats {
    /// Valid samples.
    pub samples: u64,
    /// Firmware text lines.
    pub text_lines: u64,
    /// Empty lines.
    pub blank_lines: u64,
    /// Dropped lines, every [`LineError`] kind together.
    pub bad_lines: u64,
    /// Dropped lines by kind.
    pub bad_by_kind: BadLineCounts,
}

impl DecodeStats {
    /// Count one frame.
    pub fn record(&mut self, frame: &Frame) {
        match frame {
            Frame::Sample(_) => self.samples += 1,
            Frame::Text(_) => self.text_lines += 1,
            Frame::Blank => self.blank_lines += 1,
            Frame::Bad(e) => {
                self.bad_lines += 1;
                self.bad_by_kind.add(*e);
            }
        }
    }
}

/// Dropped lines by [`LineError`] kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
    /// A stray carriage return inside the line or before its end (e.g. `\r\r\n` endings).
    #[serde(default)]
    pub stray_cr: u64,
}

impl BadLineCounts {
    /// Count one dropped line.
    pub fn add(&mut self, e: LineError) {
        *self.slot(e) += 1;
    }

    /// The counter of kind `e`.
    pub fn slot(&mut self, e: LineError) -> &mut u64 {
        match e {
            LineError::TooLong => &mut self.too_long,
            LineError::UnknownTag => &mut self.unknown_tag,
            LineError::MissingChecksum => &mut self.missing_checksum,
            LineError::BadChecksum => &mut self.bad_checksum,
            LineError::FieldCount => &mut self.field_count,
            LineError::BadNumber(_) => &mut self.bad_number,
            LineError::Binary => &mut self.binary,
            LineError::StrayCr => &mut self.stray_cr,
        }
    }

    /// All kinds together.
    pub fn total(&self) -> u64 {
        self.kinds().iter().map(|(_, n)| n).sum()
    }

    /// Each kind with its JSON name, in [`LineError::ALL`]'s order.
    pub fn kinds(&self) -> [(&'static str, u64); LineError::KINDS] {
        [
            ("too_long", self.too_long),
            ("unknown_tag", self.unknown_tag),
            ("missing_checksum", self.missing_checksum),
            ("bad_checksum", self.bad_checksum),
            ("field_count", self.field_count),
            ("bad_number", self.bad_number),
            ("binary", self.binary),
            ("stray_cr", self.stray_cr),
        ]
    }

    /// The non-zero kinds as `kind=n, …` (empty if none), for messages to people.
    pub fn describe(&self) -> String {
        self.kinds()
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| format!("{k}={n}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The frame of one complete line (without its `\n`).
fn frame_of(line: &[u8]) -> Frame {
    match parse_line(line) {
        Ok(Line::Sample(s)) => Frame::Sample(s),
        Ok(Line::Text(t)) => Frame::Text(t.to_owned()),
        Ok(Line::Blank) => Frame::Blank,
        Err(e) => Frame::Bad(e),
    }
}

/// A batch size for [`LineDecoder::next_frames`] (a quarter of the samples of a 64 KiB read).
pub const FRAME_BATCH: usize = 256;

/// A buffered, sans-IO line decoder. It owns its buffer; the caller owns the port.
///
/// Memory is bounded: a line that grows past [`MAX_LINE_BYTES`] without a `\n` is reported once
/// as [`LineError::TooLong`] and the rest of it is discarded up to the next `\n`.
#[derive(Debug, Default)]
pub struct LineDecoder {
    buf: Vec<u8>,
    /// Start of unconsumed data in `buf`.
    start: usize,
    /// Inside an over-long line that was already reported: skip to the next `\n`.
    skipping: bool,
    /// Counters of every frame yielded so far.
    pub stats: DecodeStats,
}

impl LineDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append bytes read from the port.
    pub fn extend(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes buffered but not yet forming a complete line.
    pub fn pending(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// Forget any partial line (for example after the port was lost: its tail will never come).
    /// Returns true if a partial line was discarded.
    pub fn reset(&mut self) -> bool {
        let had = self.start < self.buf.len() && !self.skipping;
        self.buf.clear();
        self.start = 0;
        self.skipping = false;
        had
    }

    /// Appends up to `max` complete frames to `out`, in order, and returns how many; fewer
    /// than `max` means more bytes are needed. Decoding a batch and then handling it keeps each
    /// loop's code hot: the offline loop (decode, then step the estimator) measured about 16 %
    /// faster in batches of [`FRAME_BATCH`] than frame by frame.
    pub fn next_frames(&mut self, out: &mut Vec<Frame>, max: usize) -> usize {
        let before = out.len();
        while out.len() - before < max {
            match self.next_frame() {
                Some(f) => out.push(f),
                None => break,
            }
        }
        out.len() - before
    }

    /// [`next_frames`](Self::next_frames) straight from the bytes just read, without copying
    /// them into the decoder first: the same frames, counters and [`pending`](Self::pending)
    /// bytes as [`extend`](Self::extend)`(input)` and then pulling, for any split of the stream.
    ///
    /// Appends up to `max` frames to `out` and advances `input` past the bytes it used. Only a
    /// line that `input` leaves unfinished is copied (to be completed by the next read), and a
    /// buffered partial line is completed from `input` first. Fewer than `max` frames means
    /// `input` is used up; `max` of them means call again with what is left of it.
    pub fn next_frames_from(
        &mut self,
        input: &mut &[u8],
        out: &mut Vec<Frame>,
        max: usize,
    ) -> usize {
        let before = out.len();
        while out.len() - before < max {
            if self.start < self.buf.len() || self.skipping {
                // What an earlier read left: its complete lines first, then its partial line
                // (or the over-long one being skipped) completed from `input`.
                if let Some(frame) = self.next_frame() {
                    out.push(frame);
                    continue;
                }
                if input.is_empty() {
                    break;
                }
                let take = memchr::memchr(b'\n', input).map_or(input.len(), |nl| nl + 1);
                self.extend(&input[..take]);
                *input = &input[take..];
                continue;
            }
            // A plain valid sample line, read in one pass where SSE2 is there; any other line
            // (and every line elsewhere) by memchr and `parse_line`.
            #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
            if let Some((s, used)) = fast_sample(&mut self.stats, input) {
                *input = &input[used..];
                out.push(Frame::Sample(s));
                continue;
            }
            match memchr::memchr(b'\n', input) {
                Some(nl) => {
                    let frame = frame_of(&input[..nl]);
                    *input = &input[nl + 1..];
                    self.stats.record(&frame);
                    out.push(frame);
                }
                None if input.is_empty() => break,
                // A line this read leaves unfinished: buffered (and cut if over-long) above.
                None => {
                    self.extend(input);
                    *input = &[];
                }
            }
        }
        out.len() - before
    }

    /// The next complete frame, or `None` if more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            let rest = &self.buf[self.start..];
            #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
            if !self.skipping {
                if let Some((s, used)) = fast_sample(&mut self.stats, rest) {
                    self.start += used;
                    return Some(Frame::Sample(s));
                }
            }
            match memchr::memchr(b'\n', rest) {
                Some(nl) => {
                    let line_start = self.start;
                    self.start += nl + 1;
                    if self.skipping {
                        self.skipping = false;
                        continue;
                    }
                    let frame = frame_of(&self.buf[line_start..line_start + nl]);
                    self.stats.record(&frame);
                    return Some(frame);
                }
                None => {
                    // +1 allows the optional '\r' before '\n'.
                    if !self.skipping && rest.len() > MAX_LINE_BYTES + 1 {
                        self.skipping = true;
                        self.buf.truncate(self.start);
                        let frame = Frame::Bad(LineError::TooLong);
                        self.stats.record(&frame);
                        return Some(frame);
                    }
                    if self.skipping {
                        self.buf.truncate(self.start);
                    }
                    return None;
                }
            }
        }
    }
}

/// The plain valid sample line at the start of `input`, read by SSE2 ([`sse2::sample_line`])
/// and counted in `stats` (as [`DecodeStats::record`] counts a sample), with the bytes it
/// takes; `None` leaves the line to memchr and [`parse_line`]. It takes the counters alone so
/// that the decoder can call it on a slice of its own buffer, and returns the sample, not its
/// [`Frame`]: building the frame here cost 4 instructions per line more (callgrind).
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
#[inline(always)]
fn fast_sample(stats: &mut DecodeStats, input: &[u8]) -> Option<(Sample, usize)> {
    let line = sse2::sample_line(input)?;
    stats.samples += 1;
    Some(line)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> Sample {
        Sample {
            seq: 7,
            t_us: 4_294_967_000,
            enc_l: -2_147_483_648,
            enc_r: 2_147_483_647,
            i_l_ma: -250,
            i_r_ma: 300,
            iref_l_ma: 0,
            iref_r_ma: -1,
        }
    }

    /// One line of a plausible stream: a sample, a text line, a blank one, an over-long one or
    /// arbitrary bytes (which may hold newlines of their own).
    fn stream_line() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            4 => any::<[i32; 8]>().prop_map(|v| encode(&Sample {
                seq: v[0] as u32,
                t_us: v[1] as u32,
                enc_l: v[2],
                enc_r: v[3],
                i_l_ma: v[4],
                i_r_ma: v[5],
                iref_l_ma: v[6],
                iref_r_ma: v[7],
            })
            .into_bytes()),
            1 => "[ -~]{0,60}\r?\n".prop_map(String::into_bytes),
            1 => Just(b"\r\n".to_vec()),
            1 => (MAX_LINE_BYTES..3 * MAX_LINE_BYTES).prop_map(|n| {
                let mut v = vec![b'7'; n];
                v.push(b'\n');
                v
            }),
            1 => proptest::collection::vec(any::<u8>(), 0..80),
        ]
    }

    /// `stream` handed to `read(decoder, bytes, k, frames)` in reads of the sizes `cuts`
    /// (cycled; `k` counts the reads), then every frame still buffered pulled: the decoder and
    /// all the frames.
    fn decode_in_reads(
        stream: &[u8],
        cuts: &[usize],
        mut read: impl FnMut(
            &mut LineDecoder,
            &[u8],
            usize,
            &mut Vec<Frame>,
        ) -> Result<(), TestCaseError>,
    ) -> Result<(LineDecoder, Vec<Frame>), TestCaseError> {
        let mut d = LineDecoder::new();
        let mut got = Vec::new();
        let (mut at, mut k) = (0, 0);
        while at < stream.len() {
            let end = (at + cuts[k % cuts.len()]).min(stream.len());
            read(&mut d, &stream[at..end], k, &mut got)?;
            at = end;
            k += 1;
        }
        got.extend(std::iter::from_fn(|| d.next_frame()));
        Ok((d, got))
    }

    /// One pass over `stream`: `extend` it all, then pull every frame.
    fn one_pass(stream: &[u8]) -> (LineDecoder, Vec<Frame>) {
        let mut d = LineDecoder::new();
        d.extend(stream);
        let frames = std::iter::from_fn(|| d.next_frame()).collect();
        (d, frames)
    }

    fn decode_all(bytes: &[u8]) -> Vec<Frame> {
        one_pass(bytes).1
    }

    #[test]
    fn encode_then_parse_round_trips() {
        let line = encode(&sample());
        assert!(line.ends_with("\r\n"));
        let got = parse_line(line.trim_end_matches('\n').as_bytes());
        assert_eq!(got, Ok(Line::Sample(sample())));
    }

    #[test]
    fn checksum_hex_is_case_insensitive_and_cr_optional() {
        let line = encode(&sample());
        let lower = line
            .trim_end()
            .to_ascii_lowercase()
            .replace("$cpe1", "$CPE1");
        assert_eq!(parse_line(lower.as_bytes()), Ok(Line::Sample(sample())));
    }

    #[test]
    fn firmware_text_is_kept_as_text() {
        assert_eq!(
            parse_line(b"boot ok, fw 1.2\r"),
            Ok(Line::Text("boot ok, fw 1.2"))
        );
        assert_eq!(parse_line(b""), Ok(Line::Blank));
        assert_eq!(parse_line(b"\r"), Ok(Line::Blank));
    }

    /// Every kind of malformed input is classified, counted and skipped, never a panic, and
    /// the samples around it survive (after zenoh-codec's malformed_inputs tests).
    #[test]
    fn malformed_inputs_are_counted_and_skipped() {
        let good = encode(&sample());
        let mut bad_cs = good.clone().into_bytes();
        let star = bad_cs.iter().position(|&b| b == b'*').expect("star");
        bad_cs[star + 1] = if bad_cs[star + 1] == b'0' { b'1' } else { b'0' };
        let with_cs = |payload: &str| format!("${payload}*{:02X}\n", checksum(payload.as_bytes()));
        let cases: Vec<(Vec<u8>, LineError)> = vec![
            (bad_cs, LineError::BadChecksum),
            (with_cs("CPE1,1,2,3,4,5,6,7").into(), LineError::FieldCount),
            (
                with_cs("CPE1,1,2,3,4,5,6,7,8,9").into(),
                LineError::FieldCount,
            ),
            (
                with_cs("CPE1,1,2,x,4,5,6,7,8").into(),
                LineError::BadNumber(2),
            ),
            (
                with_cs("CPE1,1,2,3,4,5,6,7,").into(),
                LineError::BadNumber(7),
            ),
            (
                with_cs("CPE1,4294967296,2,3,4,5,6,7,8").into(),
                LineError::BadNumber(0),
            ),
            (
                with_cs("CPE1,1,2,2147483648,4,5,6,7,8").into(),
                LineError::BadNumber(2),
            ),
            (
                with_cs("CPE1,-1,2,3,4,5,6,7,8").into(),
                LineError::BadNumber(0),
            ),
            (
                with_cs("CPE1,1,2,3,4,5,6,7,-").into(),
                LineError::BadNumber(7),
            ),
            (
                with_cs("CPE1,1,+,3,4,5,6,7,8").into(),
                LineError::BadNumber(1),
            ),
            (
                with_cs("CPE1,1,2,3,4,5,6,7,-2147483649").into(),
                LineError::BadNumber(7),
            ),
            (
                with_cs("CPE1,1,2,3,4,5,6,7,99999999999999999999").into(),
                LineError::BadNumber(7),
            ),
            (
                with_cs("GPGGA,1,2,3,4,5,6,7,8").into(),
                LineError::UnknownTag,
            ),
            (
                b"$CPE1,1,2,3,4,5,6,7,8\n".to_vec(),
                LineError::MissingChecksum,
            ),
            (
                b"$CPE1,1,2,3,4,5,6,7,8*G1\n".to_vec(),
                LineError::MissingChecksum,
            ),
            (b"\x00\xff\xfe\x01garbage\n".to_vec(), LineError::Binary),
            (
                good.replace("\r\n", "\r\r\n").into_bytes(),
                LineError::StrayCr,
            ),
            (b"boot\rok\n".to_vec(), LineError::StrayCr),
            // A '\r' wins over every later check, wherever it is on a sample line.
            (b"$CPE1,1,2,3,4,5,6,7,8*\r1\n".to_vec(), LineError::StrayCr),
            (b"$CPE1,1,2,3,4,5,6,7,8\r9\n".to_vec(), LineError::StrayCr),
            (with_cs("CPE1,1,2,3,\r4,5,6,7,8").into(), LineError::StrayCr),
            (b"$CPE1,1,2,3,\r4,5,6,7,8*00\n".to_vec(), LineError::StrayCr),
            (
                b"$CPE1,1,2,3,\r4,5,\xff6,7,8*00\n".to_vec(),
                LineError::StrayCr,
            ),
            (
                format!("${}\n", "9".repeat(400)).into_bytes(),
                LineError::TooLong,
            ),
            (
                format!("{}\n", "t".repeat(300)).into_bytes(),
                LineError::TooLong,
            ),
        ];
        for (input, want) in cases {
            let mut stream = good.clone().into_bytes();
            stream.extend_from_slice(&input);
            stream.extend_from_slice(good.as_bytes());
            let frames = decode_all(&stream);
            assert_eq!(
                frames,
                vec![
                    Frame::Sample(sample()),
                    Frame::Bad(want),
                    Frame::Sample(sample())
                ],
                "input {:?}",
                String::from_utf8_lossy(&input)
            );
        }
    }

    /// Found by the `wire` fuzz target against its reference decoder: a field is a number as
    /// `str::parse` of its type reads it. A `+` on an unsigned field and leading zeros past ten
    /// digits were refused as `bad_number`.
    #[test]
    fn numbers_read_as_str_parse_reads_them() {
        let with_cs = |payload: &str| format!("${payload}*{:02X}", checksum(payload.as_bytes()));
        let line =
            with_cs("CPE1,+7,000000000004294967000,-0002147483648,+2147483647,-250,300,0,-1");
        assert_eq!(parse_line(line.as_bytes()), Ok(Line::Sample(sample())));
        let line = with_cs("CPE1,-0,2,3,4,5,6,7,8");
        assert_eq!(parse_line(line.as_bytes()), Err(LineError::BadNumber(0)));
    }

    #[test]
    fn missing_newline_is_incomplete_not_malformed() {
        let good = encode(&sample());
        let mut d = LineDecoder::new();
        d.extend(good.trim_end_matches('\n').as_bytes());
        assert_eq!(d.next_frame(), None);
        assert_eq!(d.stats, DecodeStats::default());
        d.extend(b"\n");
        assert_eq!(d.next_frame(), Some(Frame::Sample(sample())));
    }

    #[test]
    fn over_long_line_without_newline_is_bounded_and_reported_once() {
        let mut d = LineDecoder::new();
        for _ in 0..1000 {
            d.extend(&[b'x'; 100]);
            while d.next_frame().is_some() {}
        }
        assert!(d.pending().len() <= MAX_LINE_BYTES + 101);
        assert_eq!(d.stats.bad_by_kind.too_long, 1);
        d.extend(b"tail\n");
        d.extend(encode(&sample()).as_bytes());
        assert_eq!(d.next_frame(), Some(Frame::Sample(sample())));
    }

    #[test]
    fn byte_at_a_time_feeding_gives_the_same_frames() {
        let mut stream = Vec::new();
        for i in 0..50u32 {
            let s = Sample { seq: i, ..sample() };
            stream.extend_from_slice(encode(&s).as_bytes());
            if i % 7 == 0 {
                stream.extend_from_slice(b"dbg: hello\n$CPE1,bad*00\n");
            }
        }
        let whole = decode_all(&stream);
        let mut d = LineDecoder::new();
        let mut bytewise = Vec::new();
        for b in &stream {
            d.extend(std::slice::from_ref(b));
            bytewise.extend(std::iter::from_fn(|| d.next_frame()));
        }
        assert_eq!(whole, bytewise);
        assert_eq!(d.stats.samples, 50);
        assert_eq!(d.stats.text_lines, 8);
        assert_eq!(d.stats.bad_lines, 8);
    }

    #[test]
    fn blank_lines_are_counted_apart_from_text() {
        let mut d = LineDecoder::new();
        d.extend(b"\n\r\n\nboot\r\n");
        let frames: Vec<Frame> = std::iter::from_fn(|| d.next_frame()).collect();
        assert_eq!(
            frames,
            vec![
                Frame::Blank,
                Frame::Blank,
                Frame::Blank,
                Frame::Text("boot".into())
            ]
        );
        assert_eq!(d.stats.blank_lines, 3);
        assert_eq!(d.stats.text_lines, 1);
    }

    #[test]
    fn bad_line_kinds_are_counted_by_name() {
        let mut b = BadLineCounts::default();
        b.add(LineError::BadChecksum);
        b.add(LineError::BadChecksum);
        b.add(LineError::BadNumber(3));
        b.add(LineError::StrayCr);
        assert_eq!(b.total(), 4);
        assert_eq!(b.describe(), "bad_checksum=2, bad_number=1, stray_cr=1");
    }

    /// Whether field `idx` holds `v` in its type's range (`seq` and `t_us` are u32, the rest i32).
    fn field_in_range(idx: usize, v: i64) -> bool {
        if idx < 2 {
            (0..=i64::from(u32::MAX)).contains(&v)
        } else {
            (i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&v)
        }
    }

    /// The sample of eight range-checked field values, in wire order.
    fn sample_of(vals: &[i64; 8]) -> Sample {
        Sample {
            seq: vals[0] as u32,
            t_us: vals[1] as u32,
            enc_l: vals[2] as i32,
            enc_r: vals[3] as i32,
            i_l_ma: vals[4] as i32,
            i_r_ma: vals[5] as i32,
            iref_l_ma: vals[6] as i32,
            iref_r_ma: vals[7] as i32,
        }
    }

    /// The byte-at-a-time field parser that `parse_fields` replaced, kept as its reference.
    fn bytewise_fields(fields: &[u8]) -> Result<Sample, LineError> {
        let mut vals = [0i64; 8];
        let mut idx = 0usize;
        let mut i = 0usize;
        let n = fields.len();
        loop {
            let neg = idx >= 2 && i < n && fields[i] == b'-';
            if i < n && (neg || fields[i] == b'+') {
                i += 1;
            }
            let digits_start = i;
            let mut v: i64 = 0;
            while i < n && fields[i].is_ascii_digit() {
                v = v * 10 + i64::from(fields[i] - b'0');
                i += 1;
                if v > 1 << 32 {
                    return Err(LineError::BadNumber(idx as u8));
                }
            }
            let at_end = i == n;
            if i == digits_start || !(at_end || fields[i] == b',') {
                return Err(LineError::BadNumber(idx as u8));
            }
            let v = if neg { -v } else { v };
            if !field_in_range(idx, v) {
                return Err(LineError::BadNumber(idx as u8));
            }
            vals[idx] = v;
            idx += 1;
            if at_end {
                break;
            }
            i += 1;
            if idx == 8 {
                return Err(LineError::FieldCount);
            }
        }
        if idx != 8 {
            return Err(LineError::FieldCount);
        }
        Ok(sample_of(&vals))
    }

    #[test]
    fn fast_fields_handle_every_digit_run_length() {
        // Each field 1–24 characters long (leading zeros, signs), so a run ends at every
        // position of a word and crosses words.
        for len in 1..=24usize {
            for sign in ["", "+", "-"] {
                for last in ["7", "4294967295", "4294967296", "2147483648", "2147483647"] {
                    let zeros = len.saturating_sub(last.len());
                    let f = format!("{sign}{}{last}", "0".repeat(zeros));
                    let line = [f.as_str(); 8].join(",");
                    assert_eq!(
                        parse_fields(line.as_bytes()),
                        bytewise_fields(line.as_bytes()),
                        "{line}"
                    );
                }
            }
        }
    }

    /// Any sample: every field over its whole range.
    fn any_sample() -> impl Strategy<Value = Sample> {
        (any::<[u32; 2]>(), any::<[i32; 6]>()).prop_map(|([seq, t_us], [a, b, c, d, e, f])| {
            Sample {
                seq,
                t_us,
                enc_l: a,
                enc_r: b,
                i_l_ma: c,
                i_r_ma: d,
                iref_l_ma: e,
                iref_r_ma: f,
            }
        })
    }

    proptest! {
        #[test]
        fn prop_encode_parse_round_trip(s in any_sample()) {
            let line = encode(&s);
            prop_assert!(line.len() <= MAX_LINE_BYTES + 2);
            let frames = decode_all(line.as_bytes());
            prop_assert_eq!(frames, vec![Frame::Sample(s)]);
        }

        #[test]
        fn fast_fields_equal_the_bytewise_reference(f in "[-+0-9,x]{0,120}") {
            prop_assert_eq!(parse_fields(f.as_bytes()), bytewise_fields(f.as_bytes()), "{}", f);
        }

        #[test]
        fn fast_fields_equal_the_reference_on_near_valid_lines(
            vals in proptest::collection::vec((0usize..14, "[-+]?", any::<i64>()), 6..10),
            tail in "[,x+]?",
        ) {
            let f = vals
                .iter()
                .map(|(z, sign, v)| format!("{sign}{}{}", "0".repeat(*z), v.unsigned_abs() >> (v & 31)))
                .collect::<Vec<_>>()
                .join(",")
                + &tail;
            prop_assert_eq!(parse_fields(f.as_bytes()), bytewise_fields(f.as_bytes()), "{}", f);
        }

        #[test]
        fn prop_chunked_decoding_equals_one_pass(
            lines in proptest::collection::vec(stream_line(), 0..300),
            cuts in proptest::collection::vec(1usize..3000, 1..40),
            pull_all in proptest::collection::vec(any::<bool>(), 1..40),
        ) {
            // The buffer is compacted past 4096 consumed bytes and cut at an over-long line:
            // any chunking and any pulling must give what one pass over the stream gives.
            let stream = lines.concat();
            let (d, got) = decode_in_reads(&stream, &cuts, |d, read, k, got| {
                d.extend(read);
                if pull_all[k % pull_all.len()] {
                    got.extend(std::iter::from_fn(|| d.next_frame()));
                } else {
                    got.extend(d.next_frame());
                }
                Ok(())
            })?;
            let (one, want) = one_pass(&stream);
            prop_assert_eq!(&got, &want);
            prop_assert_eq!(d.pending(), one.pending());
        }

        #[test]
        fn prop_batches_are_the_frames_in_order(
            lines in proptest::collection::vec(stream_line(), 0..200),
            max in 1usize..50,
        ) {
            let stream = lines.concat();
            let mut d = LineDecoder::new();
            d.extend(&stream);
            let mut got = Vec::new();
            loop {
                let n = d.next_frames(&mut got, max);
                prop_assert!(n <= max);
                if n < max {
                    break;
                }
            }
            // Nothing is left: a short batch means the decoder needs more bytes.
            prop_assert_eq!(d.next_frame(), None);
            prop_assert_eq!(got, decode_all(&stream));
        }

        #[test]
        fn prop_decoding_from_the_read_equals_extend_then_pull(
            lines in proptest::collection::vec(stream_line(), 0..300),
            cuts in proptest::collection::vec(1usize..3000, 1..40),
            maxes in proptest::collection::vec(1usize..50, 1..40),
            via_extend in proptest::collection::vec(any::<bool>(), 1..40),
        ) {
            // Reads of any size, batches of any size, some reads handed over with extend() and
            // left partly pulled: the frames, their counters and the bytes still pending are
            // those of one pass with extend() and next_frame().
            let stream = lines.concat();
            let (d, got) = decode_in_reads(&stream, &cuts, |d, read, k, got| {
                if via_extend[k % via_extend.len()] {
                    d.extend(read);
                    got.extend(d.next_frame());
                    return Ok(());
                }
                let max = maxes[k % maxes.len()];
                let mut input = read;
                while d.next_frames_from(&mut input, got, max) == max {}
                prop_assert!(input.is_empty(), "a short batch leaves no input behind");
                Ok(())
            })?;
            let (one, want) = one_pass(&stream);
            prop_assert_eq!(&got, &want);
            prop_assert_eq!(d.stats, one.stats);
            prop_assert_eq!(d.pending(), one.pending());
        }

        #[test]
        fn prop_reset_forgets_every_pending_line(
            before in proptest::collection::vec(stream_line(), 0..80),
            after in proptest::collection::vec(stream_line(), 0..80),
            cut in 1usize..700,
        ) {
            // Complete lines not yet pulled are dropped by reset() like a partial one: what
            // follows decodes as on a new decoder.
            let (before, after) = (before.concat(), after.concat());
            let mut d = LineDecoder::new();
            for chunk in before.chunks(cut) {
                d.extend(chunk);
                let _ = d.next_frame();
            }
            d.reset();
            d.extend(&after);
            let got: Vec<Frame> = std::iter::from_fn(|| d.next_frame()).collect();
            prop_assert_eq!(got, decode_all(&after));
        }

        #[test]
        fn scan_payload_equals_the_bytewise_reference(
            bytes in proptest::collection::vec(
                prop_oneof![
                    4 => 0x20u8..0x7f,
                    1 => Just(b'\r'),
                    1 => prop_oneof![Just(0x8du8), Just(0x0c), Just(0x0e), Just(0), Just(0xff)],
                    1 => any::<u8>(),
                ],
                0..70,
            ),
        ) {
            let xor = bytes.iter().fold(0u8, |a, b| a ^ b);
            let high = bytes.iter().fold(0u8, |a, b| a | b) & 0x80;
            let want = (xor, high, bytes.contains(&b'\r'));
            prop_assert_eq!(scan_payload(&bytes), want, "{:?}", bytes);
        }

        #[test]
        fn prop_arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let mut d = LineDecoder::new();
            d.extend(&bytes);
            let n = std::iter::from_fn(|| d.next_frame()).count() as u64;
            let st = d.stats;
            prop_assert_eq!(n, st.samples + st.text_lines + st.blank_lines + st.bad_lines);
            prop_assert_eq!(st.bad_lines, st.bad_by_kind.total());
        }
    }

    /// A line near a valid sample line, and what follows it in the read: fields with signs and
    /// leading zeros (some past ten digits, some lines past 64 bytes of fields), up to two bytes
    /// replaced by ones that matter to the parser, the payload's own checksum three times in
    /// four, `\r\n` or `\n`, and 0–39 bytes after.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    fn near_valid_line() -> impl Strategy<Value = Vec<u8>> {
        let edges = [
            1 << 31,
            (1 << 31) - 1,
            (1 << 31) + 1,
            1 << 32,
            (1 << 32) - 1,
        ];
        let magnitude = prop_oneof![
            20 => 0u64..100_000,
            1 => 0u64..(1 << 33),
            1 => prop::sample::select(edges.to_vec()),
        ];
        let zeros = prop_oneof![16 => Just(0usize), 1 => 1usize..12];
        let sign = prop_oneof![8 => Just(""), 1 => Just("+"), 1 => Just("-")];
        let count = prop_oneof![8 => Just(8usize), 1 => 6usize..10];
        let edit = (any::<prop::sample::Index>(), 0usize..21);
        let edits = prop_oneof![
            2 => Just(Vec::new()),
            2 => proptest::collection::vec(edit, 1..3),
        ];
        let fields = count.prop_flat_map(move |n| {
            proptest::collection::vec((zeros.clone(), sign.clone(), magnitude.clone()), n)
        });
        (
            fields,
            edits,
            any::<u8>(),
            0u8..4,
            any::<bool>(),
            proptest::collection::vec(any::<u8>(), 0..40),
        )
            .prop_map(|(vals, edits, cs, own, cr, after)| {
                let fields = vals
                    .iter()
                    .map(|(z, sign, v)| format!("{sign}{}{v}", "0".repeat(*z)))
                    .collect::<Vec<_>>()
                    .join(",");
                let payload = format!("CPE1,{fields}");
                let cs = if own > 0 {
                    checksum(payload.as_bytes())
                } else {
                    cs
                };
                let end = if cr { "\r\n" } else { "\n" };
                let mut line = format!("${payload}*{cs:02X}{end}").into_bytes();
                for (at, b) in edits {
                    let i = at.index(line.len());
                    line[i] = b"0123456789,+-\r* x\x80\xffC\n"[b];
                }
                line.extend(after);
                line
            })
    }

    /// `sse2::sample_line` of `line` followed by a block of anything: the SSE2 path needs
    /// bytes after the line (a read's last line goes the portable way).
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    fn sse2_line(line: &[u8]) -> Option<(Sample, usize)> {
        let mut input = line.to_vec();
        input.extend_from_slice(b"$CPE1,0,0,0,0,0");
        sse2::sample_line(&input)
    }

    /// Each near miss is left to the portable parser, and each plain valid line is read.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[test]
    fn sse2_leaves_every_near_miss_to_the_portable_parser() {
        let line = |fields: &str| {
            let p = format!("CPE1,{fields}");
            format!("${p}*{:02x}\r\n", checksum(p.as_bytes()))
        };
        let read = |fields: &str| sse2_line(line(fields).as_bytes()).map(|(s, _)| s);
        let max = "4294967295,4294967295,2147483647,-2147483648,+1,-0,007,0";
        let want = Sample {
            seq: u32::MAX,
            t_us: u32::MAX,
            enc_l: i32::MAX,
            enc_r: i32::MIN,
            i_l_ma: 1,
            i_r_ma: 0,
            iref_l_ma: 7,
            iref_r_ma: 0,
        };
        assert_eq!(
            sse2_line(line(max).as_bytes()),
            Some((want, line(max).len()))
        );
        for miss in [
            "4294967296,0,0,0,0,0,0,0",  // past u32
            "0,0,2147483648,0,0,0,0,0",  // past i32
            "0,0,0,-2147483649,0,0,0,0", // below i32
            "-1,0,0,0,0,0,0,0",          // a sign that seq may not have
            "0,0,-,0,0,0,0,0",           // a sign alone
            "0,0,+-1,0,0,0,0,0",         // two signs
            "0,0,1-,0,0,0,0,0",          // a sign after the digits
            "0,,0,0,0,0,0,0",            // an empty field
            "0,0,0,0,0,0,0",             // seven fields
            "0,0,0,0,0,0,0,0,0",         // nine
            "0,0,0,0,0,0,0,0,",          // a trailing comma
            "0,0,0,0,0,0,0,0\r",         // a stray '\r'
            "0,0,0,0,0,0,0,1 ",          // a space
            "0,0,0,0,0,0,0,\u{e9}",      // not ASCII
            "00000000001,0,0,0,0,0,0,0", // eleven digits: valid, read the portable way
            "0,0,0,0,0,0,0,0000000000000000000000000000000000000000000000000000001", // long
        ] {
            assert_eq!(read(miss), None, "{miss:?}");
        }
        let ok = line("0,0,0,0,0,0,0,0");
        assert!(sse2_line(ok.as_bytes()).is_some());
        // Each with the checksum its own payload has (so that only the one fault is there).
        let p = "CPE1,0,0,0,0,0,0,0,0";
        let cs = checksum(p.as_bytes());
        let no_star = format!("${p}0{:02X}\r\n", cs ^ b'0' ^ b'*');
        for (what, bad) in [
            ("a wrong checksum", format!("${p}*{:02X}\r\n", cs ^ 1)),
            ("no '*', the checksum taking the byte for one", no_star),
            (
                "another tag",
                line("0,0,0,0,0,0,0,0")
                    .replace("CPE1", "CPE2")
                    .replace(&format!("{cs:02x}"), &format!("{:02x}", cs ^ b'1' ^ b'2')),
            ),
            (
                "no comma after the tag",
                format!("${}*{:02X}\r\n", p.replacen(',', ";", 1), cs ^ b',' ^ b';'),
            ),
            ("no '$'", ok.replace('$', "")),
            ("a stray '\\r'", ok.replace("\r\n", "\r\r\n")),
        ] {
            let portable = parse_line(bad.trim_end_matches('\n').as_bytes());
            assert!(!matches!(portable, Ok(Line::Sample(_))), "{what}: {bad:?}");
            assert_eq!(sse2_line(bad.as_bytes()), None, "{what}: {bad:?}");
        }
        // A line not finished yet; and the last line of a read, nothing after it to load a block
        // from.
        assert_eq!(sse2_line(ok.replace("\r\n", "\r").as_bytes()), None);
        assert_eq!(sse2::sample_line(ok.as_bytes()), None);
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// The SSE2 path reads a line only if `parse_line` reads it the same, up to its '\n'.
        #[test]
        fn sse2_equals_the_portable_parser(input in near_valid_line()) {
            if let Some((s, used)) = sse2::sample_line(&input) {
                let nl = memchr::memchr(b'\n', &input);
                prop_assert_eq!(nl.map(|nl| nl + 1), Some(used));
                prop_assert_eq!(
                    parse_line(&input[..used - 1]),
                    Ok(Line::Sample(s)),
                    "{:?}",
                    String::from_utf8_lossy(&input)
                );
            }
        }

        /// And it reads every encoded sample whose fields fit in it (so the throughput bench
        /// measures it, and the test above is not vacuous).
        #[test]
        fn sse2_reads_every_encoded_sample_that_fits(s in any_sample()) {
            let line = encode(&s);
            let fields = line.len() - "$CPE1,*HH\r\n".len();
            let want = (fields <= 64).then_some((s, line.len()));
            prop_assert_eq!(sse2_line(line.as_bytes()), want);
        }
    }
}
