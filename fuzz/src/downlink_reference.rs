//! A reference decoder of the downlink (host → MBED), written from docs/interface.md §1.2 alone,
//! as plainly as possible: the whole stream at once, split at `\n`, each line checked in the
//! documented order with the standard library (`str::parse` and its error kinds). It shares the
//! data types of `cpe_protocol::downlink` (so verdicts compare with `==`) and none of its logic.
//! The `command` fuzz target checks that `CommandDecoder`, fed the same bytes in arbitrary
//! chunks, and the firmware's C reader, fed them byte by byte, agree with it.

use std::num::IntErrorKind;

use cpe_protocol::downlink::{Command, CommandError, Field, Verdict, WheelSpeeds};

/// "A line is at most 64 bytes before its line ending."
pub const MAX_LINE: usize = 64;
/// "The speeds are at most 100000 mrad/s either way."
pub const MAX_SPEED: i32 = 100_000;

/// What the reference makes of a whole stream.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Decoded {
    /// Every verdict, in order.
    pub verdicts: Vec<Verdict>,
    /// The unterminated tail (empty if it is too long already).
    pub pending: Vec<u8>,
}

/// Decode a whole stream.
pub fn decode(stream: &[u8]) -> Decoded {
    let mut lines: Vec<&[u8]> = stream.split(|&b| b == b'\n').collect();
    // The last piece has no `\n` after it: an incomplete line, not a line.
    let tail = lines.pop().unwrap_or_default();
    let mut verdicts: Vec<Verdict> = lines.into_iter().map(classify).collect();
    // "A line longer than that is refused as soon as it is": a tail past 64 bytes and the one
    // `\r` a line may end with.
    let pending = if tail.len() > MAX_LINE + 1 {
        verdicts.push(Verdict::Refused(CommandError::TooLong));
        Vec::new()
    } else {
        tail.to_vec()
    };
    Decoded { verdicts, pending }
}

/// One complete line, without its `\n`.
pub fn classify(line: &[u8]) -> Verdict {
    match check(line) {
        Ok(Some(c)) => Verdict::Command(c),
        Ok(None) => Verdict::Blank,
        Err(e) => Verdict::Refused(e),
    }
}

fn check(line: &[u8]) -> Result<Option<Command>, CommandError> {
    // "The line ending is `\n`; one `\r` before it is accepted."
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    // too_long
    if line.len() > MAX_LINE {
        return Err(CommandError::TooLong);
    }
    // "An empty line is ignored."
    if line.is_empty() {
        return Ok(None);
    }
    // garbage: "a byte that is not printable ASCII (0x20–0x7E)".
    if line.iter().any(|&b| !(b' '..=b'~').contains(&b)) {
        return Err(CommandError::Garbage);
    }
    // Printable ASCII from here on, so a &str.
    let text = std::str::from_utf8(line).map_err(|_| CommandError::Garbage)?;
    // not_a_sentence: "does not start with `$`".
    let body = text.strip_prefix('$').ok_or(CommandError::NotASentence)?;
    // missing_checksum: "no `*` and two hex digits at the end".
    if body.len() < 3 {
        return Err(CommandError::MissingChecksum);
    }
    let (payload, trailer) = body.split_at(body.len() - 3);
    let hex = trailer
        .strip_prefix('*')
        .ok_or(CommandError::MissingChecksum)?;
    if !hex.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(CommandError::MissingChecksum);
    }
    let cs = u8::from_str_radix(hex, 16).map_err(|_| CommandError::MissingChecksum)?;
    // bad_checksum: "XOR of every byte strictly between `$` and `*`".
    if payload.bytes().fold(0u8, |a, b| a ^ b) != cs {
        return Err(CommandError::BadChecksum);
    }
    // "The tag is what comes before the first comma."
    let (tag, fields) = match payload.split_once(',') {
        Some((t, f)) => (t, Some(f)),
        None => (payload, None),
    };
    match tag {
        "STOP" if fields.is_none() => Ok(Some(Command::Stop)),
        "STOP" => Err(CommandError::FieldCount),
        "CMD1" => {
            let fields: Vec<&str> = fields.map(|f| f.split(',').collect()).unwrap_or_default();
            if fields.len() != 3 {
                return Err(CommandError::FieldCount);
            }
            let seq = syntax(fields[0], false, Field::Seq)?
                .parse::<u32>()
                .map_err(|e| field_error(&e.kind(), Field::Seq))?;
            let speed = |s: &str, f: Field| -> Result<i32, CommandError> {
                let v = syntax(s, true, f)?
                    .parse::<i32>()
                    .map_err(|e| field_error(&e.kind(), f))?;
                if v.unsigned_abs() > MAX_SPEED.unsigned_abs() {
                    return Err(CommandError::OutOfRange(f));
                }
                Ok(v)
            };
            let wl = speed(fields[1], Field::Left)?;
            let wr = speed(fields[2], Field::Right)?;
            Ok(Some(Command::Wheels(WheelSpeeds {
                seq,
                wl_mrad_s: wl,
                wr_mrad_s: wr,
            })))
        }
        _ => Err(CommandError::UnknownSentence),
    }
}

/// not_a_number: "not `[+]digits` (seq) or `[+-]digits` (speeds)". Checked before `str::parse`,
/// which reports an overflow as soon as the value is past the range, even if a stray character
/// follows.
fn syntax(s: &str, signed: bool, f: Field) -> Result<&str, CommandError> {
    let digits = match s.strip_prefix('+') {
        Some(rest) => rest,
        None if signed => s.strip_prefix('-').unwrap_or(s),
        None => s,
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
        return Err(CommandError::NotANumber(f));
    }
    Ok(s)
}

/// out_of_range: "a number past its range", what `str::parse` says of a well-formed field.
fn field_error(kind: &IntErrorKind, f: Field) -> CommandError {
    match kind {
        IntErrorKind::PosOverflow | IntErrorKind::NegOverflow => CommandError::OutOfRange(f),
        _ => CommandError::NotANumber(f),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::downlink::EncodedCommand;

    #[test]
    fn encoded_commands_and_each_refusal() {
        let w = Command::Wheels(WheelSpeeds {
            seq: 1,
            wl_mrad_s: -2,
            wr_mrad_s: 3,
        });
        let mut stream = EncodedCommand::new(&w)
            .expect("in range")
            .as_bytes()
            .to_vec();
        stream.extend_from_slice(b"$STOP*18\n\r\n$STOP*19\n$GO*19\nhi\n\x01\n$CMD1,1*00\n");
        // Found by the fuzz target: str::parse says overflow before it sees the stray '+'.
        stream.extend_from_slice(b"$CMD1,42949672960+,2,3*43\n");
        stream.extend_from_slice(&[b'y'; 70]);
        let d = decode(&stream);
        assert_eq!(
            d.verdicts,
            vec![
                Verdict::Command(w),
                Verdict::Command(Command::Stop),
                Verdict::Blank,
                Verdict::Refused(CommandError::BadChecksum),
                Verdict::Refused(CommandError::BadChecksum),
                Verdict::Refused(CommandError::NotASentence),
                Verdict::Refused(CommandError::Garbage),
                Verdict::Refused(CommandError::BadChecksum),
                Verdict::Refused(CommandError::NotANumber(Field::Seq)),
                Verdict::Refused(CommandError::TooLong),
            ]
        );
        assert!(d.pending.is_empty());
    }
}
