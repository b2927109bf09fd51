//! The firmware's C command decoder (`cpe_cmd.c`) held against the Rust reference,
//! `cpe_protocol::downlink`: the same line must get the same verdict (the same kind, field and
//! values), whole or fed byte by byte, and the firmware's own speed limit must refuse what
//! `cpe_sim::speed_loop::check_limit` refuses.

use cpe_firmware::{parse_command, report, status, CmdReader, CmdVerdict};
use cpe_protocol::downlink::{
    self, Command, CommandDecoder, EncodedCommand, Verdict, WheelSpeeds, MAX_LINE_BYTES,
    MAX_WHEEL_SPEED_MRAD_S,
};
use cpe_protocol::wire::checksum;
use cpe_sim::speed_loop::{check_limit, Refusal};
use proptest::prelude::*;

/// The verdict as (name, field index for the field kinds, command for `$CMD1`).
type Key = (&'static str, Option<u8>, Option<WheelSpeeds>);

fn rust_key(v: &Verdict, limit: i32) -> Key {
    match v {
        Verdict::Command(Command::Wheels(w)) => match check_limit(w, limit) {
            Ok(()) => ("wheels", None, Some(*w)),
            Err(Refusal::OverLimit(f)) => ("over_limit", Some(f.index() as u8), None),
            Err(r) => (r.name(), None, None),
        },
        Verdict::Command(Command::Stop) => ("stop", None, None),
        Verdict::Blank => ("blank", None, None),
        Verdict::Refused(e) => (e.name(), e.field().map(|f| f.index() as u8), None),
    }
}

fn c_key(v: &CmdVerdict) -> Key {
    let field =
        matches!(v.name(), "not_a_number" | "out_of_range" | "over_limit").then_some(v.field);
    let wheels = (v.status == status::WHEELS).then_some(v.wheels);
    (v.name(), field, wheels)
}

fn line_of(cmd: &Command) -> Vec<u8> {
    EncodedCommand::new(cmd)
        .expect("in range")
        .as_bytes()
        .to_vec()
}

/// Rewrite the two bytes after the last `*` with the checksum of what lies between the `$` and
/// it, if the line has that shape: a mutated line then gets past the checksum to its fields.
fn fix_checksum(line: &mut [u8]) {
    let end = line
        .iter()
        .rposition(|&b| b != b'\n' && b != b'\r')
        .map_or(0, |i| i + 1);
    if end >= 4 && line[0] == b'$' && line[end - 3] == b'*' {
        let cs = checksum(&line[1..end - 3]);
        let hex = format!("{cs:02X}");
        line[end - 2..end].copy_from_slice(hex.as_bytes());
    }
}

fn any_speed() -> impl Strategy<Value = i32> {
    prop_oneof![
        -MAX_WHEEL_SPEED_MRAD_S..=MAX_WHEEL_SPEED_MRAD_S,
        Just(MAX_WHEEL_SPEED_MRAD_S),
        Just(-MAX_WHEEL_SPEED_MRAD_S),
        -20i32..20,
    ]
}

fn any_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        8 => (any::<u32>(), any_speed(), any_speed()).prop_map(|(seq, wl, wr)| Command::Wheels(
            WheelSpeeds { seq, wl_mrad_s: wl, wr_mrad_s: wr }
        )),
        1 => Just(Command::Stop),
    ]
}

/// A line near a valid one: an encoded command with a few bytes replaced, inserted or removed
/// (from bytes that matter to the grammar), its checksum fixed up most of the time, without its
/// `\n`.
fn near_valid_line() -> impl Strategy<Value = Vec<u8>> {
    let byte = prop_oneof![
        Just(b'0'),
        Just(b'9'),
        Just(b','),
        Just(b'-'),
        Just(b'+'),
        Just(b'*'),
        Just(b'$'),
        Just(b'\r'),
        Just(b' '),
        Just(b'a'),
        Just(b'S'),
        Just(0u8),
        Just(0x7f),
        Just(0xff),
        any::<u8>(),
    ];
    let edit = (0u8..3, any::<usize>(), byte);
    (
        any_command(),
        proptest::collection::vec(edit, 0..4),
        0u8..4,
        0usize..4,
    )
        .prop_map(|(cmd, edits, fix, zeros)| {
            let mut line = line_of(&cmd);
            line.pop(); // the '\n'
            for (kind, at, b) in edits {
                let at = at % (line.len() + 1);
                match kind {
                    0 if at < line.len() => line[at] = b,
                    1 => line.insert(at, b),
                    _ if at < line.len() => {
                        line.remove(at);
                    }
                    _ => {}
                }
            }
            // Leading zeros after the first comma, to reach the length limit.
            if let Some(comma) = line.iter().position(|&b| b == b',') {
                for _ in 0..zeros * 10 {
                    line.insert(comma + 1, b'0');
                }
            }
            if fix != 0 {
                fix_checksum(&mut line);
            }
            line
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn c_decodes_every_encoded_command(cmd in any_command()) {
        let line = line_of(&cmd);
        let v = parse_command(&line[..line.len() - 1], MAX_WHEEL_SPEED_MRAD_S);
        match cmd {
            Command::Wheels(w) => {
                prop_assert_eq!(v.status, status::WHEELS);
                prop_assert_eq!(v.wheels, w);
            }
            Command::Stop => prop_assert_eq!(v.status, status::STOP),
        }
    }

    #[test]
    fn c_and_rust_agree_on_near_valid_lines(line in near_valid_line()) {
        let want = rust_key(&downlink::parse_line(&line), MAX_WHEEL_SPEED_MRAD_S);
        let got = parse_command(&line, MAX_WHEEL_SPEED_MRAD_S);
        prop_assert_eq!(c_key(&got), want, "line {:?}", String::from_utf8_lossy(&line));
    }

    #[test]
    fn c_and_rust_agree_on_arbitrary_bytes(line in proptest::collection::vec(any::<u8>(), 0..100)) {
        let want = rust_key(&downlink::parse_line(&line), MAX_WHEEL_SPEED_MRAD_S);
        prop_assert_eq!(c_key(&parse_command(&line, MAX_WHEEL_SPEED_MRAD_S)), want);
    }

    #[test]
    fn the_firmware_limit_refuses_what_the_model_refuses(
        cmd in any_command(), limit in prop_oneof![1i32..=MAX_WHEEL_SPEED_MRAD_S, 1i32..100],
    ) {
        let line = line_of(&cmd);
        let line = &line[..line.len() - 1];
        let want = rust_key(&downlink::parse_line(line), limit);
        prop_assert_eq!(c_key(&parse_command(line, limit)), want);
    }

    #[test]
    fn the_c_reader_gives_the_verdicts_of_the_rust_decoder(
        pieces in proptest::collection::vec(prop_oneof![
            4 => any_command().prop_map(|c| line_of(&c)),
            3 => near_valid_line().prop_map(|mut l| { l.push(b'\n'); l }),
            1 => Just(b"\r\n".to_vec()),
            1 => (MAX_LINE_BYTES - 2..3 * MAX_LINE_BYTES).prop_map(|n| [vec![b'7'; n], b"\n".to_vec()].concat()),
            1 => proptest::collection::vec(any::<u8>(), 0..80),
        ], 0..30),
        limit in prop_oneof![Just(MAX_WHEEL_SPEED_MRAD_S), 1i32..=MAX_WHEEL_SPEED_MRAD_S],
    ) {
        let stream = pieces.concat();
        let mut d = CommandDecoder::new();
        d.extend(&stream);
        let want: Vec<Key> = std::iter::from_fn(|| d.next_verdict())
            .map(|v| rust_key(&v, limit))
            .collect();
        let mut r = CmdReader::new();
        let got: Vec<Key> = stream
            .iter()
            .filter_map(|&b| r.feed(b, limit))
            .map(|v| c_key(&v))
            .collect();
        prop_assert_eq!(got, want);
    }

    #[test]
    fn an_accepted_report_reads_back_as_its_command(
        seq: u32, wl in any_speed(), wr in any_speed(),
    ) {
        let w = WheelSpeeds { seq, wl_mrad_s: wl, wr_mrad_s: wr };
        let line = line_of(&Command::Wheels(w));
        let v = parse_command(&line[..line.len() - 1], MAX_WHEEL_SPEED_MRAD_S);
        let text = report(&v, &line);
        let nums: Vec<i64> = text
            .strip_prefix("cmd accepted ")
            .expect("an acceptance")
            .split(' ')
            .map(|kv| kv.split_once('=').expect("key=value").1.parse().expect("a number"))
            .collect();
        prop_assert_eq!(nums, vec![i64::from(seq), i64::from(wl), i64::from(wr)]);
    }
}

/// One line of each kind, the C verdict against the Rust one and against the kind meant.
#[test]
fn every_kind_is_told_apart_alike() {
    let with_cs = |payload: &str| format!("${payload}*{:02X}", checksum(payload.as_bytes()));
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (with_cs("CMD1,1,2,3").into(), "wheels"),
        (with_cs("STOP").into(), "stop"),
        (b"\r".to_vec(), "blank"),
        (vec![b'$'; MAX_LINE_BYTES + 1], "too_long"),
        (b"$STOP*18\x01".to_vec(), "garbage"),
        (b"I 300 0".to_vec(), "not_a_sentence"),
        (b"$STOP".to_vec(), "missing_checksum"),
        (b"$STOP*19".to_vec(), "bad_checksum"),
        (with_cs("GO,1,2,3").into(), "unknown_sentence"),
        (with_cs("CMD1,1,2").into(), "field_count"),
        (with_cs("CMD1,1,2,x").into(), "not_a_number"),
        (with_cs("CMD1,1,2,-100001").into(), "out_of_range"),
        (with_cs("CMD1,1,2,30000").into(), "over_limit"),
    ];
    for (line, kind) in cases {
        let c = parse_command(&line, 20_000);
        assert_eq!(c.name(), kind, "{:?}", String::from_utf8_lossy(&line));
        assert_eq!(c_key(&c), rust_key(&downlink::parse_line(&line), 20_000));
        assert_eq!(c.is_refusal(), !matches!(kind, "wheels" | "stop" | "blank"));
    }
    assert_eq!(cpe_firmware::status_name(status::STALE), "stale");
}

#[test]
fn a_refused_report_names_the_kind_the_field_and_shows_the_line_safely() {
    let line = b"$CMD1,1,2,x*00";
    let v = parse_command(line, MAX_WHEEL_SPEED_MRAD_S);
    assert_eq!(v.name(), "bad_checksum");
    assert_eq!(
        report(&v, line),
        "cmd refused bad_checksum: \"$CMD1,1,2,x*00\""
    );

    let payload = "CMD1,1,2,x";
    let line = format!("${payload}*{:02X}\r", checksum(payload.as_bytes()));
    let v = parse_command(line.as_bytes(), MAX_WHEEL_SPEED_MRAD_S);
    assert_eq!(v.field_name(), "wr_mrad_s");
    let text = report(&v, line.as_bytes());
    assert!(
        text.starts_with("cmd refused not_a_number wr_mrad_s: \"$CMD1,1,2,x*"),
        "{text}"
    );
    assert!(text.ends_with('"') && !text.contains('\r'), "{text}");

    // Unprintable bytes and quotes show as '?', and a long line is cut at 40 bytes.
    let line = [b"a\"\x00\xff".as_slice(), &[b'z'; 60]].concat();
    let v = parse_command(&line, MAX_WHEEL_SPEED_MRAD_S);
    let text = report(&v, &line);
    assert_eq!(
        text,
        format!("cmd refused garbage: \"a???{}...\"", "z".repeat(36))
    );
    assert!(text.len() < 128);
}

#[test]
fn the_reader_keeps_the_line_it_judged_and_starts_anew() {
    let mut r = CmdReader::new();
    let stop = line_of(&Command::Stop);
    let mut verdicts = Vec::new();
    for &b in &stop {
        verdicts.extend(r.feed(b, MAX_WHEEL_SPEED_MRAD_S));
    }
    assert_eq!(verdicts.len(), 1);
    assert_eq!(verdicts[0].status, status::STOP);
    assert_eq!(r.line(), &stop[..stop.len() - 1]);
    // An over-long line: refused at its 66th byte, its '\n' yields nothing, the next is read.
    let mut verdicts = Vec::new();
    for (k, &b) in [vec![b'x'; 100], b"\n".to_vec(), stop.clone()]
        .concat()
        .iter()
        .enumerate()
    {
        if let Some(v) = r.feed(b, MAX_WHEEL_SPEED_MRAD_S) {
            verdicts.push((k, v.name()));
        }
    }
    assert_eq!(
        verdicts,
        vec![(MAX_LINE_BYTES + 1, "too_long"), (100 + stop.len(), "stop")]
    );
}
