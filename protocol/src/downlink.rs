//! The MBED serial line's downlink, host → MBED (docs/interface.md §1.2): a check-first decoder
//! on bytes and an encoder into the caller's buffer.
//!
//! Two sentences, with the uplink's XOR checksum ([`crate::wire::checksum`]):
//!
//! ```text
//! $CMD1,<seq>,<wl_mrad_s>,<wr_mrad_s>*<CS>\r\n      wheel speeds
//! $STOP*<CS>\r\n                                    ramp both wheels down, then zero current
//! ```
//!
//! * [`WheelSpeeds`]: `seq` is a u32 that wraps; the speeds are i32 decimal mrad/s, positive
//!   when the wheel rolls forward, and on the wire at most [`MAX_WHEEL_SPEED_MRAD_S`] either way.
//!   The left wheel is the one at y = +W/2.
//! * [`decode`] looks at the front of a buffer and tells a complete [`Command`], a blank line,
//!   each kind of malformed line ([`CommandError`]) and an incomplete line apart. Nothing is
//!   parsed before the line is complete and its checksum holds.
//! * [`CommandDecoder`] owns the buffer: feed it whatever the port returned
//!   ([`CommandDecoder::extend`]) and pull [`Verdict`]s ([`CommandDecoder::next_verdict`]);
//!   `None` means *incomplete*. Memory is bounded: an over-long line is refused once and the
//!   rest of it skipped up to its `\n`.
//! * [`encode`] writes a command into a caller's buffer (at most [`MAX_ENCODED_BYTES`]), with no
//!   allocation; [`EncodedCommand`] is the same on the stack.
//!
//! The firmware's C decoder (`firmware/cpe_cmd.c`) is held to this module by the property tests
//! of `cpe-firmware`, and the `command` fuzz target holds both to a reference written from the
//! docs.

use std::fmt;

use crate::wire::checksum;

/// Longest accepted line in bytes, before its line ending (`\n`, or `\r\n`).
pub const MAX_LINE_BYTES: usize = 64;

/// The largest wheel speed a `$CMD1` line may carry, either way, mrad/s (100 rad/s: 5 m/s on a
/// 5 cm wheel). A firmware may refuse less (its own limit, `over_limit`).
pub const MAX_WHEEL_SPEED_MRAD_S: i32 = 100_000;

/// The longest line [`encode`] writes, `\r\n` included: `$CMD1,` + a 10-digit seq + two
/// 7-character speeds (`-100000`) + 2 commas + `*CS` + `\r\n` = 37 bytes.
pub const MAX_ENCODED_BYTES: usize = 6 + 10 + 2 * 7 + 2 + 3 + 2;

/// The sentence tag of a wheel-speed command, after the `$`.
pub const WHEELS_TAG: &[u8] = b"CMD1";

/// The sentence tag of a stop, after the `$`.
pub const STOP_TAG: &[u8] = b"STOP";

/// A `$CMD1` line: the speed each wheel should turn at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct WheelSpeeds {
    /// Command counter, chosen by the sender; wraps at 2^32. The firmware refuses a `seq` that
    /// is not newer than the last one it took while it is driving (`stale`).
    pub seq: u32,
    /// Left wheel (y = +W/2), mrad/s, positive when it rolls forward.
    pub wl_mrad_s: i32,
    /// Right wheel, mrad/s, positive when it rolls forward.
    pub wr_mrad_s: i32,
}

/// One host → MBED command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `$CMD1`: drive the wheels at these speeds (the firmware ramps to them).
    Wheels(WheelSpeeds),
    /// `$STOP`: ramp both wheels down to 0, then zero current.
    Stop,
}

/// A numeric field of `$CMD1`, in line order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// `seq`.
    Seq,
    /// `wl_mrad_s`.
    Left,
    /// `wr_mrad_s`.
    Right,
}

impl Field {
    /// The three fields in line order.
    pub const ALL: [Field; 3] = [Field::Seq, Field::Left, Field::Right];

    /// The field's name on the wire and in the firmware's reports.
    pub fn name(self) -> &'static str {
        match self {
            Field::Seq => "seq",
            Field::Left => "wl_mrad_s",
            Field::Right => "wr_mrad_s",
        }
    }

    /// The field's position after the tag, 0–2.
    pub fn index(self) -> usize {
        match self {
            Field::Seq => 0,
            Field::Left => 1,
            Field::Right => 2,
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a line is refused. A line with several faults is refused for the first that applies, in
/// the order of [`CommandError::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum CommandError {
    /// Longer than [`MAX_LINE_BYTES`] before its line ending.
    #[error("line longer than {MAX_LINE_BYTES} bytes")]
    TooLong,
    /// A byte that is not printable ASCII (0x20–0x7E), other than the one `\r` before the `\n`.
    #[error("a byte that is not printable ASCII")]
    Garbage,
    /// Printable, but does not start with `$` (the firmware takes such lines as bring-up
    /// commands: `I`, `D`, `S`, `?`).
    #[error("not a sentence (does not start with '$')")]
    NotASentence,
    /// No `*` and two hex digits at the end.
    #[error("missing or malformed checksum")]
    MissingChecksum,
    /// The checksum does not match the bytes between `$` and `*`.
    #[error("checksum mismatch")]
    BadChecksum,
    /// The tag (up to the first `,`) is neither `CMD1` nor `STOP`.
    #[error("unknown sentence")]
    UnknownSentence,
    /// `$CMD1` without exactly three fields, or `$STOP` with any.
    #[error("wrong field count")]
    FieldCount,
    /// The field is not a decimal number (`[+]digits` for seq, `[+-]digits` for the speeds).
    #[error("{0} is not a number")]
    NotANumber(Field),
    /// The field is a number beyond its wire range (seq > 4294967295, |speed| > 100000).
    #[error("{0} is out of range")]
    OutOfRange(Field),
}

impl CommandError {
    /// How many kinds there are.
    pub const KINDS: usize = 9;

    /// One of each kind, in the order a line's faults are checked (the field kinds with
    /// [`Field::Seq`]).
    pub const ALL: [CommandError; Self::KINDS] = [
        Self::TooLong,
        Self::Garbage,
        Self::NotASentence,
        Self::MissingChecksum,
        Self::BadChecksum,
        Self::UnknownSentence,
        Self::FieldCount,
        Self::NotANumber(Field::Seq),
        Self::OutOfRange(Field::Seq),
    ];

    /// A dense index of the kind, `0..KINDS` (for counter arrays).
    pub fn index(self) -> usize {
        match self {
            Self::TooLong => 0,
            Self::Garbage => 1,
            Self::NotASentence => 2,
            Self::MissingChecksum => 3,
            Self::BadChecksum => 4,
            Self::UnknownSentence => 5,
            Self::FieldCount => 6,
            Self::NotANumber(_) => 7,
            Self::OutOfRange(_) => 8,
        }
    }

    /// The kind's name, as counters and the firmware's `cpe-fw: cmd refused <name>` reports
    /// spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::TooLong => "too_long",
            Self::Garbage => "garbage",
            Self::NotASentence => "not_a_sentence",
            Self::MissingChecksum => "missing_checksum",
            Self::BadChecksum => "bad_checksum",
            Self::UnknownSentence => "unknown_sentence",
            Self::FieldCount => "field_count",
            Self::NotANumber(_) => "not_a_number",
            Self::OutOfRange(_) => "out_of_range",
        }
    }

    /// The field at fault, for the field kinds.
    pub fn field(self) -> Option<Field> {
        match self {
            Self::NotANumber(f) | Self::OutOfRange(f) => Some(f),
            _ => None,
        }
    }
}

/// What one complete line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verdict {
    /// A valid command.
    Command(Command),
    /// Nothing but the line ending: ignored, neither a command nor refused.
    Blank,
    /// A refused line and why.
    Refused(CommandError),
}

/// What [`decode`] finds at the front of a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded {
    /// No `\n` yet, and not too long yet: wait for more bytes.
    Incomplete,
    /// A complete line, `len` bytes with its `\n`.
    Line {
        /// Bytes the line takes, its `\n` included.
        len: usize,
        /// What the line is.
        verdict: Verdict,
    },
    /// The buffer holds more than [`MAX_LINE_BYTES`] (+ an optional `\r`) without a `\n`: the
    /// line is refused as [`CommandError::TooLong`] already. Drop these `len` bytes and every
    /// byte up to the next `\n` ([`CommandDecoder`] does).
    Overlong {
        /// Bytes to drop now (the whole buffer).
        len: usize,
    },
}

/// Look at the line at the front of `buf`, check-first: it is only parsed once its `\n` is
/// there.
pub fn decode(buf: &[u8]) -> Decoded {
    match memchr::memchr(b'\n', buf) {
        Some(nl) => Decoded::Line {
            len: nl + 1,
            verdict: parse_line(&buf[..nl]),
        },
        // +1: the optional '\r' before the '\n'.
        None if buf.len() > MAX_LINE_BYTES + 1 => Decoded::Overlong { len: buf.len() },
        None => Decoded::Incomplete,
    }
}

/// Classify one complete line; `line` excludes the `\n`, and one trailing `\r` is accepted.
pub fn parse_line(line: &[u8]) -> Verdict {
    match classify(line) {
        Ok(Some(c)) => Verdict::Command(c),
        Ok(None) => Verdict::Blank,
        Err(e) => Verdict::Refused(e),
    }
}

fn classify(line: &[u8]) -> Result<Option<Command>, CommandError> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() > MAX_LINE_BYTES {
        return Err(CommandError::TooLong);
    }
    if line.is_empty() {
        return Ok(None);
    }
    if !line.iter().all(|b| (0x20..=0x7e).contains(b)) {
        return Err(CommandError::Garbage);
    }
    let Some(body) = line.strip_prefix(b"$") else {
        return Err(CommandError::NotASentence);
    };
    // The trailer `*HH` first, then the checksum, before any field is looked at.
    let n = body.len();
    if n < 3 || body[n - 3] != b'*' {
        return Err(CommandError::MissingChecksum);
    }
    let (Some(hi), Some(lo)) = (hex_val(body[n - 2]), hex_val(body[n - 1])) else {
        return Err(CommandError::MissingChecksum);
    };
    let payload = &body[..n - 3];
    if checksum(payload) != (hi << 4 | lo) {
        return Err(CommandError::BadChecksum);
    }
    let (tag, fields) = match memchr::memchr(b',', payload) {
        Some(comma) => (&payload[..comma], Some(&payload[comma + 1..])),
        None => (payload, None),
    };
    match (tag, fields) {
        (STOP_TAG, None) => Ok(Some(Command::Stop)),
        (STOP_TAG, Some(_)) => Err(CommandError::FieldCount),
        (WHEELS_TAG, Some(fields)) => wheel_fields(fields).map(|w| Some(Command::Wheels(w))),
        (WHEELS_TAG, None) => Err(CommandError::FieldCount),
        _ => Err(CommandError::UnknownSentence),
    }
}

/// The three fields of `$CMD1` (what follows `CMD1,`): the count first, then field by field
/// its syntax and its range.
fn wheel_fields(fields: &[u8]) -> Result<WheelSpeeds, CommandError> {
    let mut parts = fields.split(|&b| b == b',');
    let (Some(seq), Some(wl), Some(wr), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(CommandError::FieldCount);
    };
    let seq = number(seq, Field::Seq, false, u64::from(u32::MAX))?;
    let limit = MAX_WHEEL_SPEED_MRAD_S.unsigned_abs().into();
    let wl = number(wl, Field::Left, true, limit)?;
    let wr = number(wr, Field::Right, true, limit)?;
    // The ranges were checked: the casts are exact.
    Ok(WheelSpeeds {
        seq: seq as u32,
        wl_mrad_s: wl as i32,
        wr_mrad_s: wr as i32,
    })
}

/// A decimal field: an optional `+` (or `-` if `signed`), one or more digits, leading zeros
/// allowed (what `str::parse` reads), and a magnitude of at most `max`.
fn number(f: &[u8], field: Field, signed: bool, max: u64) -> Result<i64, CommandError> {
    let (neg, digits) = match f.split_first() {
        Some((b'+', rest)) => (false, rest),
        Some((b'-', rest)) if signed => (true, rest),
        _ => (false, f),
    };
    if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
        return Err(CommandError::NotANumber(field));
    }
    // Saturating: any value past `max` is out of range, however many digits it has.
    let magnitude = digits.iter().fold(0u64, |v, d| {
        v.saturating_mul(10).saturating_add(u64::from(d - b'0'))
    });
    if magnitude > max {
        return Err(CommandError::OutOfRange(field));
    }
    // max ≤ u32::MAX, so the magnitude fits an i64.
    let v = magnitude as i64;
    Ok(if neg { -v } else { v })
}

fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Why [`encode`] wrote nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A speed beyond [`MAX_WHEEL_SPEED_MRAD_S`]: the line would be refused.
    #[error("{0} is beyond ±{MAX_WHEEL_SPEED_MRAD_S} mrad/s")]
    OutOfRange(Field),
    /// The buffer is shorter than this line.
    #[error("the line needs {needed} bytes")]
    BufferTooSmall {
        /// The line's length, `\r\n` included.
        needed: usize,
    },
}

/// A command encoded on the stack: a complete line, `\r\n` included.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct EncodedCommand {
    buf: [u8; MAX_ENCODED_BYTES],
    len: usize,
}

impl EncodedCommand {
    /// Encode `cmd`.
    pub fn new(cmd: &Command) -> Result<Self, EncodeError> {
        if let Command::Wheels(w) = cmd {
            for (field, v) in [(Field::Left, w.wl_mrad_s), (Field::Right, w.wr_mrad_s)] {
                if v.unsigned_abs() > MAX_WHEEL_SPEED_MRAD_S.unsigned_abs() {
                    return Err(EncodeError::OutOfRange(field));
                }
            }
        }
        let mut out = Self {
            buf: [0; MAX_ENCODED_BYTES],
            len: 0,
        };
        out.push(b'$');
        match cmd {
            Command::Stop => out.extend(STOP_TAG),
            Command::Wheels(w) => {
                out.extend(WHEELS_TAG);
                out.push(b',');
                out.decimal(i64::from(w.seq));
                out.push(b',');
                out.decimal(i64::from(w.wl_mrad_s));
                out.push(b',');
                out.decimal(i64::from(w.wr_mrad_s));
            }
        }
        let cs = checksum(&out.buf[1..out.len]);
        const HEX: &[u8; 16] = b"0123456789ABCDEF";
        out.extend(&[
            b'*',
            HEX[usize::from(cs >> 4)],
            HEX[usize::from(cs & 0xf)],
            b'\r',
            b'\n',
        ]);
        Ok(out)
    }

    /// The line's bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn push(&mut self, b: u8) {
        self.buf[self.len] = b;
        self.len += 1;
    }

    fn extend(&mut self, bytes: &[u8]) {
        self.buf[self.len..self.len + bytes.len()].copy_from_slice(bytes);
        self.len += bytes.len();
    }

    /// `v` in plain decimal: `-` and digits, no leading zeros.
    fn decimal(&mut self, v: i64) {
        if v < 0 {
            self.push(b'-');
        }
        let mut m = v.unsigned_abs();
        let mut digits = [0u8; 20];
        let mut n = 0;
        loop {
            digits[n] = b'0' + (m % 10) as u8;
            n += 1;
            m /= 10;
            if m == 0 {
                break;
            }
        }
        for k in (0..n).rev() {
            self.push(digits[k]);
        }
    }
}

impl fmt::Debug for EncodedCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "EncodedCommand({:?})",
            String::from_utf8_lossy(self.as_bytes())
        )
    }
}

/// Write `cmd` as a complete line (`$…*CS\r\n`, upper-case hex) into `buf`; returns its length.
/// Nothing is written on an error. A buffer of [`MAX_ENCODED_BYTES`] always suffices.
pub fn encode(cmd: &Command, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let line = EncodedCommand::new(cmd)?;
    let bytes = line.as_bytes();
    let dst = buf
        .get_mut(..bytes.len())
        .ok_or(EncodeError::BufferTooSmall {
            needed: bytes.len(),
        })?;
    dst.copy_from_slice(bytes);
    Ok(bytes.len())
}

/// Counters of what a [`CommandDecoder`] has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CommandStats {
    /// Valid `$CMD1` lines.
    pub wheels: u64,
    /// Valid `$STOP` lines.
    pub stops: u64,
    /// Blank lines.
    pub blank_lines: u64,
    /// Refused lines, every kind together.
    pub refused: u64,
    /// Refused lines by kind, indexed by [`CommandError::index`].
    pub refused_by_kind: [u64; CommandError::KINDS],
}

impl CommandStats {
    /// Count one verdict.
    pub fn record(&mut self, v: &Verdict) {
        match v {
            Verdict::Command(Command::Wheels(_)) => self.wheels += 1,
            Verdict::Command(Command::Stop) => self.stops += 1,
            Verdict::Blank => self.blank_lines += 1,
            Verdict::Refused(e) => {
                self.refused += 1;
                self.refused_by_kind[e.index()] += 1;
            }
        }
    }

    /// The non-zero refusal kinds as `kind=n, …` (empty if none), for messages to people.
    pub fn describe_refused(&self) -> String {
        CommandError::ALL
            .iter()
            .zip(self.refused_by_kind)
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| format!("{}={n}", k.name()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A buffered, sans-IO decoder of the downlink. It owns its buffer; the caller owns the port.
///
/// Every `\n` yields one [`Verdict`], except the one that ends an over-long line, which was
/// refused as soon as it was too long.
#[derive(Debug, Default)]
pub struct CommandDecoder {
    buf: Vec<u8>,
    /// Start of the unconsumed bytes in `buf`.
    start: usize,
    /// Inside an over-long line that was already refused: drop bytes up to its `\n`.
    skipping: bool,
    /// Counters of every verdict so far.
    pub stats: CommandStats,
}

impl CommandDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append bytes read from the port.
    pub fn extend(&mut self, bytes: &[u8]) {
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes buffered that do not form a complete line yet.
    pub fn pending(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// Forget any partial line (for example after the port was lost). Returns true if one was
    /// discarded.
    pub fn reset(&mut self) -> bool {
        let had = self.start < self.buf.len() && !self.skipping;
        self.buf.clear();
        self.start = 0;
        self.skipping = false;
        had
    }

    /// The next complete line's verdict, or `None` if more bytes are needed.
    pub fn next_verdict(&mut self) -> Option<Verdict> {
        loop {
            let rest = &self.buf[self.start..];
            if self.skipping {
                match memchr::memchr(b'\n', rest) {
                    Some(nl) => {
                        self.start += nl + 1;
                        self.skipping = false;
                        continue;
                    }
                    None => {
                        self.buf.truncate(self.start);
                        return None;
                    }
                }
            }
            let verdict = match decode(rest) {
                Decoded::Incomplete => return None,
                Decoded::Line { len, verdict } => {
                    self.start += len;
                    verdict
                }
                Decoded::Overlong { .. } => {
                    self.buf.truncate(self.start);
                    self.skipping = true;
                    Verdict::Refused(CommandError::TooLong)
                }
            };
            self.stats.record(&verdict);
            return Some(verdict);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wheels(seq: u32, wl: i32, wr: i32) -> Command {
        Command::Wheels(WheelSpeeds {
            seq,
            wl_mrad_s: wl,
            wr_mrad_s: wr,
        })
    }

    fn line_of(cmd: &Command) -> Vec<u8> {
        EncodedCommand::new(cmd)
            .expect("in range")
            .as_bytes()
            .to_vec()
    }

    /// `$payload*CS\n` with the payload's own checksum.
    fn with_cs(payload: &str) -> Vec<u8> {
        format!("${payload}*{:02X}\n", checksum(payload.as_bytes())).into_bytes()
    }

    fn decode_all(bytes: &[u8]) -> Vec<Verdict> {
        let mut d = CommandDecoder::new();
        d.extend(bytes);
        std::iter::from_fn(|| d.next_verdict()).collect()
    }

    #[test]
    fn encoded_lines_have_the_documented_form() {
        let line = line_of(&wheels(12, 1500, -1500));
        // XOR of "CMD1,12,1500,-1500", worked out independently of `checksum`.
        let payload = b"CMD1,12,1500,-1500";
        let cs = payload.iter().fold(0u8, |a, b| a ^ b);
        assert_eq!(
            line,
            format!("$CMD1,12,1500,-1500*{cs:02X}\r\n").into_bytes()
        );
        // "STOP": 0x53 ^ 0x54 ^ 0x4F ^ 0x50 = 0x18.
        assert_eq!(line_of(&Command::Stop), b"$STOP*18\r\n");
    }

    #[test]
    fn the_longest_line_is_max_encoded_bytes() {
        let cmd = wheels(u32::MAX, -MAX_WHEEL_SPEED_MRAD_S, -MAX_WHEEL_SPEED_MRAD_S);
        let line = line_of(&cmd);
        assert_eq!(line.len(), MAX_ENCODED_BYTES);
        assert!(line.len() - 2 <= MAX_LINE_BYTES);
        assert_eq!(parse_line(&line[..line.len() - 1]), Verdict::Command(cmd));
    }

    #[test]
    fn encode_refuses_a_short_buffer_and_out_of_range_speeds() {
        let cmd = wheels(7, 100, -100);
        let need = line_of(&cmd).len();
        let mut buf = [0xAAu8; MAX_ENCODED_BYTES];
        assert_eq!(
            encode(&cmd, &mut buf[..need - 1]),
            Err(EncodeError::BufferTooSmall { needed: need })
        );
        assert!(
            buf.iter().all(|&b| b == 0xAA),
            "nothing written on an error"
        );
        assert_eq!(encode(&cmd, &mut buf[..need]), Ok(need));
        assert_eq!(
            EncodedCommand::new(&wheels(0, MAX_WHEEL_SPEED_MRAD_S + 1, 0)),
            Err(EncodeError::OutOfRange(Field::Left))
        );
        assert_eq!(
            EncodedCommand::new(&wheels(0, 0, i32::MIN)),
            Err(EncodeError::OutOfRange(Field::Right))
        );
    }

    #[test]
    fn checksum_hex_is_case_insensitive_and_cr_optional() {
        // Find a command whose checksum has a hex letter, then lower-case it.
        let (cmd, line) = (0..64u32)
            .map(|seq| {
                let c = wheels(seq, 10, 20);
                (c, line_of(&c))
            })
            .find(|(_, l)| {
                l[l.len() - 4..l.len() - 2]
                    .iter()
                    .any(u8::is_ascii_alphabetic)
            })
            .expect("a checksum with a letter among 64");
        let mut lower = line.clone();
        let n = lower.len();
        lower[n - 4..n - 2].make_ascii_lowercase();
        assert_eq!(decode_all(&lower), vec![Verdict::Command(cmd)]);
        let bare = [&line[..n - 2], b"\n"].concat();
        assert_eq!(decode_all(&bare), vec![Verdict::Command(cmd)]);
    }

    /// Every kind of malformed line is refused for the right reason and skipped, never a panic,
    /// and the commands around it survive (after zenoh-codec's malformed_inputs tests).
    #[test]
    fn malformed_inputs_are_refused_and_skipped() {
        use CommandError::*;
        let good = line_of(&wheels(1, 2, 3));
        let mut bad_cs = good.clone();
        let star = bad_cs.iter().position(|&b| b == b'*').expect("star");
        bad_cs[star + 1] = if bad_cs[star + 1] == b'0' { b'1' } else { b'0' };
        let cases: Vec<(Vec<u8>, CommandError)> = vec![
            (bad_cs, BadChecksum),
            (b"$STOP*19\n".to_vec(), BadChecksum),
            (with_cs("CMD1,1,2"), FieldCount),
            (with_cs("CMD1,1,2,3,4"), FieldCount),
            (with_cs("CMD1,1,2,3,"), FieldCount),
            (with_cs("CMD1"), FieldCount),
            (with_cs("CMD1,"), FieldCount),
            (with_cs("STOP,1"), FieldCount),
            (with_cs("STOP,"), FieldCount),
            (with_cs("CMD1,x,2,3"), NotANumber(Field::Seq)),
            (with_cs("CMD1,,2,3"), NotANumber(Field::Seq)),
            (with_cs("CMD1,-1,2,3"), NotANumber(Field::Seq)),
            (with_cs("CMD1,-0,2,3"), NotANumber(Field::Seq)),
            (with_cs("CMD1,1,+,3"), NotANumber(Field::Left)),
            (with_cs("CMD1,1,2,-"), NotANumber(Field::Right)),
            (with_cs("CMD1,1,2,3.5"), NotANumber(Field::Right)),
            (with_cs("CMD1,1,2, 3"), NotANumber(Field::Right)),
            (with_cs("CMD1,1,0x10,3"), NotANumber(Field::Left)),
            (with_cs("CMD1,4294967296,2,3"), OutOfRange(Field::Seq)),
            (with_cs("CMD1,1,100001,3"), OutOfRange(Field::Left)),
            (with_cs("CMD1,1,2,-100001"), OutOfRange(Field::Right)),
            (
                with_cs("CMD1,1,2,99999999999999999999999999"),
                OutOfRange(Field::Right),
            ),
            // Field by field: the first bad field decides, syntax before range.
            (with_cs("CMD1,99999999999,x,3"), OutOfRange(Field::Seq)),
            (with_cs("CMD1,1,x,100001"), NotANumber(Field::Left)),
            // Within a field too: a stray character after a value already past the range.
            (with_cs("CMD1,42949672960+,2,3"), NotANumber(Field::Seq)),
            (with_cs("CMD2,1,2,3"), UnknownSentence),
            (with_cs("cmd1,1,2,3"), UnknownSentence),
            (with_cs("STOPX"), UnknownSentence),
            (with_cs(""), UnknownSentence),
            (with_cs("CPE1,1,2,3,4,5,6,7,8"), UnknownSentence),
            (b"$CMD1,1,2,3\n".to_vec(), MissingChecksum),
            (b"$CMD1,1,2,3*G1\n".to_vec(), MissingChecksum),
            (b"$CMD1,1,2,3*5\n".to_vec(), MissingChecksum),
            (b"$*\n".to_vec(), MissingChecksum),
            (b"$\n".to_vec(), MissingChecksum),
            (b"I 300 0\n".to_vec(), NotASentence),
            (b"STOP*18\n".to_vec(), NotASentence),
            (b"\x00\xff\xfe\x01garbage\n".to_vec(), Garbage),
            (b"$STOP*18\t\n".to_vec(), Garbage),
            (b"$ST\rOP*18\n".to_vec(), Garbage),
            (b"$STOP*18\r\r\n".to_vec(), Garbage),
            (b"$CMD1,1,2,3*00\x7f\n".to_vec(), Garbage),
            // Length is checked first, whatever the line holds.
            (
                [vec![b'9'; MAX_LINE_BYTES + 1], b"\n".to_vec()].concat(),
                TooLong,
            ),
            ([vec![0xff; 200], b"\n".to_vec()].concat(), TooLong),
            (
                with_cs(&format!("CMD1,{}1,2,3", "0".repeat(MAX_LINE_BYTES))),
                TooLong,
            ),
        ];
        for (input, want) in cases {
            let mut stream = good.clone();
            stream.extend_from_slice(&input);
            stream.extend_from_slice(&good);
            assert_eq!(
                decode_all(&stream),
                vec![
                    Verdict::Command(wheels(1, 2, 3)),
                    Verdict::Refused(want),
                    Verdict::Command(wheels(1, 2, 3)),
                ],
                "input {:?}",
                String::from_utf8_lossy(&input)
            );
        }
    }

    #[test]
    fn numbers_read_as_str_parse_reads_them() {
        // '+' on every field, '-0' on a speed, leading zeros, and the ends of each range.
        assert_eq!(
            decode_all(&with_cs("CMD1,+0004294967295,-0,+100000")),
            vec![Verdict::Command(wheels(u32::MAX, 0, 100_000))]
        );
        assert_eq!(
            decode_all(&with_cs("CMD1,0,-100000,00000000000000000007")),
            vec![Verdict::Command(wheels(0, -100_000, 7))]
        );
    }

    #[test]
    fn a_line_of_exactly_max_bytes_is_taken() {
        // Pad seq with leading zeros until the line (before its ending) is MAX_LINE_BYTES.
        let base = "CMD1,5,-7,8";
        let pad = MAX_LINE_BYTES - (base.len() + 4);
        let payload = format!("CMD1,{}5,-7,8", "0".repeat(pad));
        let line = with_cs(&payload);
        assert_eq!(line.len() - 1, MAX_LINE_BYTES);
        let crlf = [&line[..line.len() - 1], b"\r\n"].concat();
        assert_eq!(decode_all(&crlf), vec![Verdict::Command(wheels(5, -7, 8))]);
        let longer = with_cs(&format!("CMD1,0{}5,-7,8", "0".repeat(pad)));
        assert_eq!(
            decode_all(&longer),
            vec![Verdict::Refused(CommandError::TooLong)]
        );
    }

    #[test]
    fn missing_newline_is_incomplete_not_malformed() {
        let line = line_of(&Command::Stop);
        let (head, nl) = line.split_at(line.len() - 1);
        assert_eq!(decode(head), Decoded::Incomplete);
        let mut d = CommandDecoder::new();
        d.extend(head);
        assert_eq!(d.next_verdict(), None);
        assert_eq!(d.stats, CommandStats::default());
        assert_eq!(d.pending(), head);
        d.extend(nl);
        assert_eq!(d.next_verdict(), Some(Verdict::Command(Command::Stop)));
        assert!(d.pending().is_empty());
        assert_eq!(
            decode(&line),
            Decoded::Line {
                len: line.len(),
                verdict: Verdict::Command(Command::Stop)
            }
        );
    }

    #[test]
    fn blank_lines_are_neither_commands_nor_refused() {
        let mut d = CommandDecoder::new();
        d.extend(b"\n\r\n");
        d.extend(&line_of(&Command::Stop));
        let got: Vec<Verdict> = std::iter::from_fn(|| d.next_verdict()).collect();
        assert_eq!(
            got,
            vec![
                Verdict::Blank,
                Verdict::Blank,
                Verdict::Command(Command::Stop)
            ]
        );
        assert_eq!(
            (d.stats.blank_lines, d.stats.stops, d.stats.refused),
            (2, 1, 0)
        );
    }

    #[test]
    fn an_over_long_line_is_refused_once_and_memory_stays_bounded() {
        let mut d = CommandDecoder::new();
        let mut verdicts = Vec::new();
        for _ in 0..1000 {
            d.extend(&[b'x'; 100]);
            verdicts.extend(std::iter::from_fn(|| d.next_verdict()));
            assert!(d.pending().len() <= MAX_LINE_BYTES + 100);
        }
        assert_eq!(verdicts, vec![Verdict::Refused(CommandError::TooLong)]);
        d.extend(b"tail\n");
        d.extend(&line_of(&wheels(9, 1, 1)));
        assert_eq!(d.next_verdict(), Some(Verdict::Command(wheels(9, 1, 1))));
        assert_eq!(d.next_verdict(), None);
        assert_eq!(d.stats.refused_by_kind[CommandError::TooLong.index()], 1);
        assert_eq!(d.stats.describe_refused(), "too_long=1");
    }

    #[test]
    fn reset_forgets_a_partial_line() {
        let mut d = CommandDecoder::new();
        d.extend(b"$CMD1,1,");
        assert!(d.reset());
        d.extend(&line_of(&Command::Stop));
        assert_eq!(d.next_verdict(), Some(Verdict::Command(Command::Stop)));
        assert!(!d.reset());
    }

    #[test]
    fn kinds_have_distinct_indices_and_names() {
        for (i, k) in CommandError::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
        let mut names: Vec<&str> = CommandError::ALL.iter().map(|k| k.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), CommandError::KINDS);
    }

    fn any_command() -> impl Strategy<Value = Command> {
        let speed = || {
            prop_oneof![
                -MAX_WHEEL_SPEED_MRAD_S..=MAX_WHEEL_SPEED_MRAD_S,
                Just(MAX_WHEEL_SPEED_MRAD_S),
                Just(-MAX_WHEEL_SPEED_MRAD_S),
                -10i32..10,
            ]
        };
        prop_oneof![
            8 => (any::<u32>(), speed(), speed()).prop_map(|(s, l, r)| wheels(s, l, r)),
            1 => Just(Command::Stop),
        ]
    }

    /// One line of a plausible stream: a command, a corrupted command, text, a blank, an
    /// over-long line or arbitrary bytes (which may hold newlines of their own).
    fn stream_line() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            4 => any_command().prop_map(|c| line_of(&c)),
            2 => (any_command(), any::<usize>(), any::<u8>()).prop_map(|(c, at, b)| {
                let mut l = line_of(&c);
                let n = l.len();
                l[at % (n - 1)] = b;
                l
            }),
            1 => "[ -~]{0,40}\r?\n".prop_map(String::into_bytes),
            1 => Just(b"\r\n".to_vec()),
            1 => (MAX_LINE_BYTES..3 * MAX_LINE_BYTES).prop_map(|n| {
                let mut v = vec![b'7'; n];
                v.push(b'\n');
                v
            }),
            1 => proptest::collection::vec(any::<u8>(), 0..80),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2048))]

        #[test]
        fn prop_encode_decode_round_trip(cmd in any_command()) {
            let mut buf = [0u8; MAX_ENCODED_BYTES];
            let n = encode(&cmd, &mut buf).expect("in range, and the buffer suffices");
            let line = &buf[..n];
            prop_assert!(line.ends_with(b"\r\n"));
            prop_assert!(n - 2 <= MAX_LINE_BYTES);
            prop_assert_eq!(decode(line), Decoded::Line { len: n, verdict: Verdict::Command(cmd) });
        }

        #[test]
        fn prop_any_single_byte_change_is_refused_or_decodes_to_what_it_says(
            cmd in any_command(), at in any::<usize>(), b in any::<u8>(),
        ) {
            let mut line = line_of(&cmd);
            let n = line.len();
            let at = at % (n - 2); // not the line ending
            prop_assume!(line[at] != b);
            line[at] = b;
            // The XOR checksum catches every single-byte change of the payload; a change in the
            // trailer or the '$' is refused too, except a hex digit's case. Nothing decodes to
            // a different command.
            match parse_line(&line[..n - 1]) {
                Verdict::Refused(_) => {}
                Verdict::Command(c) if c == cmd => {}
                other => prop_assert!(false, "{:?} became {:?}", String::from_utf8_lossy(&line), other),
            }
        }

        #[test]
        fn prop_chunked_decoding_equals_one_pass(
            lines in proptest::collection::vec(stream_line(), 0..40),
            cuts in proptest::collection::vec(1usize..50, 1..10),
        ) {
            let stream: Vec<u8> = lines.concat();
            let mut whole = CommandDecoder::new();
            whole.extend(&stream);
            let want: Vec<Verdict> = std::iter::from_fn(|| whole.next_verdict()).collect();
            let mut d = CommandDecoder::new();
            let mut got = Vec::new();
            let (mut at, mut k) = (0, 0);
            while at < stream.len() {
                let end = (at + cuts[k % cuts.len()]).min(stream.len());
                d.extend(&stream[at..end]);
                got.extend(std::iter::from_fn(|| d.next_verdict()));
                at = end;
                k += 1;
            }
            prop_assert_eq!(&got, &want);
            prop_assert_eq!(d.stats, whole.stats);
            prop_assert_eq!(d.pending(), whole.pending());
            let total = d.stats.wheels + d.stats.stops + d.stats.blank_lines + d.stats.refused;
            prop_assert_eq!(total as usize, got.len());
        }

        #[test]
        fn prop_arbitrary_bytes_never_panic_and_each_verdict_ends_a_line(
            bytes in proptest::collection::vec(any::<u8>(), 0..1024),
        ) {
            let mut d = CommandDecoder::new();
            d.extend(&bytes);
            let n = std::iter::from_fn(|| d.next_verdict()).count();
            let newlines = bytes.iter().filter(|&&b| b == b'\n').count();
            // One verdict per '\n', except that an over-long line is refused before its '\n'
            // (and its '\n' yields nothing), or without one at the end.
            prop_assert!(n <= newlines + 1);
            prop_assert!(d.pending().len() <= MAX_LINE_BYTES + 1);
        }
    }
}
