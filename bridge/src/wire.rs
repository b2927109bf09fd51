//! The MBED serial wire format, v1 (interface §1), as a sans-IO parser and an encoder.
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

use std::fmt;

/// Longest accepted line in bytes, excluding the `\n` (interface §1).
pub const MAX_LINE_BYTES: usize = 256;

/// The talker/sentence tag that starts a v1 sample line, after the `$`.
pub const TAG: &[u8] = b"CPE1";

/// One raw MBED sample, exactly as the firmware reported it (no unwrapping, no units changed).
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
}

/// What [`LineDecoder::next_frame`] yields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// A valid sample.
    Sample(Sample),
    /// A firmware text line (lossily decoded as UTF-8).
    Text(String),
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

/// Parse an unsigned decimal field with overflow checks.
fn parse_u32(field: &[u8]) -> Option<u32> {
    if field.is_empty() || field.len() > 10 {
        return None;
    }
    let mut v: u64 = 0;
    for &b in field {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v * 10 + u64::from(b - b'0');
    }
    u32::try_from(v).ok()
}

/// Parse a signed decimal field (optional leading `-` or `+`) with overflow checks.
fn parse_i32(field: &[u8]) -> Option<i32> {
    let (neg, digits) = match field.first() {
        Some(b'-') => (true, &field[1..]),
        Some(b'+') => (false, &field[1..]),
        _ => (false, field),
    };
    if digits.is_empty() || digits.len() > 10 {
        return None;
    }
    let mut v: i64 = 0;
    for &b in digits {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v * 10 + i64::from(b - b'0');
    }
    i32::try_from(if neg { -v } else { v }).ok()
}

/// Classify one complete line. `line` excludes the `\n`; a trailing `\r` is accepted.
pub fn parse_line(line: &[u8]) -> Result<Line<'_>, LineError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() > MAX_LINE_BYTES {
        return Err(LineError::TooLong);
    }
    if line.first() != Some(&b'$') {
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
    if n < 3 || body[n - 3] != b'*' {
        return Err(LineError::MissingChecksum);
    }
    let (Some(hi), Some(lo)) = (hex_val(body[n - 2]), hex_val(body[n - 1])) else {
        return Err(LineError::MissingChecksum);
    };
    let payload = &body[..n - 3];
    if !payload.is_ascii() {
        return Err(LineError::Binary);
    }
    if checksum(payload) != (hi << 4 | lo) {
        return Err(LineError::BadChecksum);
    }
    let mut fields = payload.split(|&b| b == b',');
    if fields.next() != Some(TAG) {
        return Err(LineError::UnknownTag);
    }
    let mut f = [&[][..]; 8];
    let mut count = 0usize;
    for field in fields {
        if count == 8 {
            return Err(LineError::FieldCount);
        }
        f[count] = field;
        count += 1;
    }
    if count != 8 {
        return Err(LineError::FieldCount);
    }
    let u = |i: usize| parse_u32(f[i]).ok_or(LineError::BadNumber(i as u8));
    let s = |i: usize| parse_i32(f[i]).ok_or(LineError::BadNumber(i as u8));
    Ok(Line::Sample(Sample {
        seq: u(0)?,
        t_us: u(1)?,
        enc_l: s(2)?,
        enc_r: s(3)?,
        i_l_ma: s(4)?,
        i_r_ma: s(5)?,
        iref_l_ma: s(6)?,
        iref_r_ma: s(7)?,
    }))
}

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
    /// Dropped lines, every [`LineError`] kind together.
    pub bad_lines: u64,
    /// Of `bad_lines`: checksum mismatches.
    pub bad_checksum: u64,
    /// Of `bad_lines`: over-long lines.
    pub too_long: u64,
}

impl DecodeStats {
    /// Count one frame.
    pub fn record(&mut self, frame: &Frame) {
        match frame {
            Frame::Sample(_) => self.samples += 1,
            Frame::Text(_) => self.text_lines += 1,
            Frame::Bad(e) => {
                self.bad_lines += 1;
                match e {
                    LineError::BadChecksum => self.bad_checksum += 1,
                    LineError::TooLong => self.too_long += 1,
                    _ => {}
                }
            }
        }
    }
}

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

    /// The next complete frame, or `None` if more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            let rest = &self.buf[self.start..];
            match rest.iter().position(|&b| b == b'\n') {
                Some(nl) => {
                    let line_start = self.start;
                    self.start += nl + 1;
                    if self.skipping {
                        self.skipping = false;
                        continue;
                    }
                    let line = &self.buf[line_start..line_start + nl];
                    let frame = match parse_line(line) {
                        Ok(Line::Sample(s)) => Frame::Sample(s),
                        Ok(Line::Text(t)) => Frame::Text(t.to_owned()),
                        Err(e) => Frame::Bad(e),
                    };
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

    fn decode_all(bytes: &[u8]) -> Vec<Frame> {
        let mut d = LineDecoder::new();
        d.extend(bytes);
        std::iter::from_fn(|| d.next_frame()).collect()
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
        assert_eq!(parse_line(b""), Ok(Line::Text("")));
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
        assert_eq!(d.stats.too_long, 1);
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

    proptest! {
        #[test]
        fn prop_encode_parse_round_trip(
            seq: u32, t_us: u32, enc_l: i32, enc_r: i32,
            i_l_ma: i32, i_r_ma: i32, iref_l_ma: i32, iref_r_ma: i32,
        ) {
            let s = Sample { seq, t_us, enc_l, enc_r, i_l_ma, i_r_ma, iref_l_ma, iref_r_ma };
            let line = encode(&s);
            prop_assert!(line.len() <= MAX_LINE_BYTES + 2);
            let frames = decode_all(line.as_bytes());
            prop_assert_eq!(frames, vec![Frame::Sample(s)]);
        }

        #[test]
        fn prop_arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let mut d = LineDecoder::new();
            d.extend(&bytes);
            let n = std::iter::from_fn(|| d.next_frame()).count() as u64;
            let st = d.stats;
            prop_assert_eq!(n, st.samples + st.text_lines + st.bad_lines);
        }
    }
}
