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
mod tests;
