//! The wire codec's tests: round trips, malformed input, and the SSE2 path against the scalar one.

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
    mut read: impl FnMut(&mut LineDecoder, &[u8], usize, &mut Vec<Frame>) -> Result<(), TestCaseError>,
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
    let line = with_cs("CPE1,+7,000000000004294967000,-0002147483648,+2147483647,-250,300,0,-1");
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
    (any::<[u32; 2]>(), any::<[i32; 6]>()).prop_map(|([seq, t_us], [a, b, c, d, e, f])| Sample {
        seq,
        t_us,
        enc_l: a,
        enc_r: b,
        i_l_ma: c,
        i_r_ma: d,
        iref_l_ma: e,
        iref_r_ma: f,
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
