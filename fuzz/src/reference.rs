//! A reference decoder of the MBED serial line, written from docs/interface.md §1 alone, as
//! plainly as possible: the whole stream at once, split at `\n`, each line checked with the
//! standard library (`str::parse`, `from_utf8`, `char` ranges). It shares the data types of
//! `cpe_protocol::wire` (so frames compare with `==`) and none of its logic. The `wire` fuzz
//! target checks that `LineDecoder`, fed the same bytes in arbitrary chunks, agrees with it.

use cpe_protocol::wire::{Frame, LineError, Sample};

/// Longest line, bytes, before its line ending (`\n` or `\r\n`).
pub const MAX_LINE: usize = 256;

/// What the reference makes of a whole stream.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Decoded {
    /// Every frame, in order.
    pub frames: Vec<Frame>,
    /// The unterminated tail (empty if it was already too long).
    pub pending: Vec<u8>,
    /// Counts of frames by outcome: samples, text, blank, bad.
    pub samples: u64,
    /// Text lines.
    pub text_lines: u64,
    /// Blank lines.
    pub blank_lines: u64,
    /// Bad lines, all kinds.
    pub bad_lines: u64,
    /// Bad lines by kind, in `LineError::ALL` order.
    pub bad_by_kind: [u64; LineError::KINDS],
}

impl Decoded {
    fn push(&mut self, f: Frame) {
        match &f {
            Frame::Sample(_) => self.samples += 1,
            Frame::Text(_) => self.text_lines += 1,
            Frame::Blank => self.blank_lines += 1,
            Frame::Bad(e) => {
                self.bad_lines += 1;
                let kind = LineError::ALL
                    .iter()
                    .position(|k| std::mem::discriminant(k) == std::mem::discriminant(e))
                    .expect("a listed kind");
                self.bad_by_kind[kind] += 1;
            }
        }
        self.frames.push(f);
    }
}

/// Decode a whole stream.
pub fn decode(stream: &[u8]) -> Decoded {
    let mut out = Decoded::default();
    let mut lines: Vec<&[u8]> = stream.split(|&b| b == b'\n').collect();
    // The last piece has no `\n` after it: an incomplete line, not a line.
    let tail = lines.pop().unwrap_or_default();
    for line in lines {
        out.push(classify(line));
    }
    // A tail longer than a line may be (with its optional `\r`) is too long already.
    if tail.len() > MAX_LINE + 1 {
        out.push(Frame::Bad(LineError::TooLong));
    } else {
        out.pending = tail.to_vec();
    }
    out
}

/// One complete line, without its `\n`.
pub fn classify(line: &[u8]) -> Frame {
    match classify_inner(line) {
        Ok(f) => f,
        Err(e) => Frame::Bad(e),
    }
}

fn classify_inner(line: &[u8]) -> Result<Frame, LineError> {
    // "Lines end in `\n`; one `\r` before it is accepted."
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    // "too_long (> 256 bytes before the line ending)"
    if line.len() > MAX_LINE {
        return Err(LineError::TooLong);
    }
    // "An empty line is neither a sample nor text"
    if line.is_empty() {
        return Ok(Frame::Blank);
    }
    // "Any other carriage return is a bad line (`stray_cr`)"
    if line.contains(&b'\r') {
        return Err(LineError::StrayCr);
    }
    match line.strip_prefix(b"$") {
        None => text(line),
        Some(body) => sentence(body).map(Frame::Sample),
    }
}

/// "A line that does not start with `$` is firmware text"; `binary`: control (other than a
/// tab) or non-UTF-8 bytes.
fn text(line: &[u8]) -> Result<Frame, LineError> {
    let s = std::str::from_utf8(line).map_err(|_| LineError::Binary)?;
    let control = |c: char| (c < ' ' && c != '\t') || ('\u{7f}'..='\u{9f}').contains(&c);
    if s.chars().any(control) {
        return Err(LineError::Binary);
    }
    Ok(Frame::Text(s.to_owned()))
}

/// `CPE1,<8 fields>*HH` (after the `$`), checked in the documented order.
fn sentence(body: &[u8]) -> Result<Sample, LineError> {
    // missing_checksum: no `*HH` (two hex digits, either case) at the end.
    let split = body
        .len()
        .checked_sub(3)
        .ok_or(LineError::MissingChecksum)?;
    let (payload, trailer) = body.split_at(split);
    let hex = &trailer[1..];
    if trailer[0] != b'*' || !hex.iter().all(u8::is_ascii_hexdigit) {
        return Err(LineError::MissingChecksum);
    }
    let hex = std::str::from_utf8(hex).map_err(|_| LineError::MissingChecksum)?;
    let cs = u8::from_str_radix(hex, 16).map_err(|_| LineError::MissingChecksum)?;
    // binary: a byte that is not ASCII.
    if !payload.is_ascii() {
        return Err(LineError::Binary);
    }
    // bad_checksum: XOR of every byte strictly between `$` and `*`.
    if payload.iter().fold(0u8, |a, b| a ^ b) != cs {
        return Err(LineError::BadChecksum);
    }
    // unknown_tag: `$` but not `$CPE1,`.
    let fields = payload
        .strip_prefix(b"CPE1,")
        .ok_or(LineError::UnknownTag)?;
    let fields: Vec<&str> = std::str::from_utf8(fields)
        .map_err(|_| LineError::Binary)?
        .split(',')
        .collect();
    // bad_number: the first of the eight fields that is not a number of its type; then
    // field_count: not exactly eight.
    let mut vals = [0i64; 8];
    for (i, f) in fields.iter().take(8).enumerate() {
        let v = if i < 2 {
            f.parse::<u32>().map(i64::from)
        } else {
            f.parse::<i32>().map(i64::from)
        };
        vals[i] = v.map_err(|_| LineError::BadNumber(i as u8))?;
    }
    if fields.len() != 8 {
        return Err(LineError::FieldCount);
    }
    Ok(Sample {
        seq: vals[0] as u32,
        t_us: vals[1] as u32,
        enc_l: vals[2] as i32,
        enc_r: vals[3] as i32,
        i_l_ma: vals[4] as i32,
        i_r_ma: vals[5] as i32,
        iref_l_ma: vals[6] as i32,
        iref_r_ma: vals[7] as i32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::wire::encode;

    #[test]
    fn encoded_samples_and_each_bad_kind() {
        let s = Sample {
            seq: 1,
            t_us: 2,
            enc_l: -3,
            enc_r: 4,
            i_l_ma: 5,
            i_r_ma: -6,
            iref_l_ma: 7,
            iref_r_ma: 8,
        };
        let mut stream = encode(&s).into_bytes();
        stream.extend_from_slice(b"boot\t1\n\n$CPE1,1*00\n$X*58\nx\x01\n\xff\n$CPE1,1,2*1C\r\r\n");
        stream.extend_from_slice(&[b'y'; 300]);
        let d = decode(&stream);
        assert_eq!(
            d.frames,
            vec![
                Frame::Sample(s),
                Frame::Text("boot\t1".into()),
                Frame::Blank,
                Frame::Bad(LineError::BadChecksum),
                Frame::Bad(LineError::UnknownTag),
                Frame::Bad(LineError::Binary),
                Frame::Bad(LineError::Binary),
                Frame::Bad(LineError::StrayCr),
                Frame::Bad(LineError::TooLong),
            ]
        );
        assert_eq!(
            (d.samples, d.text_lines, d.blank_lines, d.bad_lines),
            (1, 1, 1, 6)
        );
    }
}
