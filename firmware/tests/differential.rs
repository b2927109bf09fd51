//! The firmware's C core held against the Rust reference, `cpe_protocol::wire`: the same
//! sample must give the same bytes, and the host's decoder must read the C line back.

use cpe_firmware::{checksum, count_to_i32, encode, encode_into, Counter16, Quad, MAX_LINE};
use cpe_protocol::wire::{self, Frame, LineDecoder, Sample};
use proptest::prelude::*;

fn decode_all(bytes: &[u8]) -> (Vec<Frame>, wire::DecodeStats) {
    let mut d = LineDecoder::new();
    d.extend(bytes);
    let frames = std::iter::from_fn(|| d.next_frame()).collect();
    (frames, d.stats)
}

fn arb_sample() -> impl Strategy<Value = Sample> {
    // Half the time from the extremes, so the longest lines and sign edges come up often.
    let u = || prop_oneof![any::<u32>(), Just(0u32), Just(u32::MAX), 0u32..10];
    let i = || prop_oneof![any::<i32>(), Just(i32::MIN), Just(i32::MAX), -10i32..10];
    (u(), u(), i(), i(), i(), i(), i(), i()).prop_map(
        |(seq, t_us, enc_l, enc_r, i_l_ma, i_r_ma, iref_l_ma, iref_r_ma)| Sample {
            seq,
            t_us,
            enc_l,
            enc_r,
            i_l_ma,
            i_r_ma,
            iref_l_ma,
            iref_r_ma,
        },
    )
}

/// Levels (A, B) at quadrature phase `p`; phase increases with forward motion (A leads B).
fn levels(p: i64) -> (bool, bool) {
    match p.rem_euclid(4) {
        0 => (false, false),
        1 => (true, false),
        2 => (true, true),
        _ => (false, true),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn c_line_is_byte_identical_to_rust(s in arb_sample()) {
        let c = encode(&s);
        prop_assert_eq!(&c, &wire::encode(&s));
        prop_assert!(c.len() <= MAX_LINE);
    }

    #[test]
    fn host_decoder_reads_the_c_line_back(s in arb_sample()) {
        let (frames, stats) = decode_all(encode(&s).as_bytes());
        prop_assert_eq!(frames, vec![Frame::Sample(s)]);
        prop_assert_eq!(stats.samples, 1);
        prop_assert_eq!(stats.bad_lines, 0);
    }

    #[test]
    fn short_buffer_is_refused_and_exact_buffer_suffices(s in arb_sample(), cap in 0usize..=MAX_LINE) {
        let line = wire::encode(&s);
        let mut buf = vec![0u8; cap];
        let got = encode_into(&s, &mut buf);
        if cap < line.len() {
            prop_assert_eq!(got, None);
        } else {
            prop_assert_eq!(got, Some(line.len()));
            prop_assert_eq!(&buf[..line.len()], line.as_bytes());
        }
    }

    #[test]
    fn c_checksum_matches_rust(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        prop_assert_eq!(checksum(&bytes), wire::checksum(&bytes));
    }

    #[test]
    fn count_to_i32_is_twos_complement(u: u32) {
        prop_assert_eq!(count_to_i32(u), u as i32);
    }

    #[test]
    fn counter16_tracks_any_steps_below_half_range(
        start: i32,
        raw0: u16,
        steps in proptest::collection::vec(any::<i16>(), 0..200),
    ) {
        let mut c = Counter16::new(raw0, start);
        prop_assert_eq!(c.count(), start);
        let (mut raw, mut want) = (raw0, start);
        for step in steps {
            raw = raw.wrapping_add(step as u16);
            want = want.wrapping_add(i32::from(step));
            prop_assert_eq!(c.update(raw), want);
            prop_assert_eq!(c.count(), want);
        }
    }

    #[test]
    fn quad_counts_a_random_walk(
        phase0 in 0i64..4,
        start: i32,
        steps in proptest::collection::vec(-1i64..=1, 0..400),
    ) {
        let (a, b) = levels(phase0);
        let mut q = Quad::with_count(a, b, start);
        let (mut p, mut want) = (phase0, start);
        for step in steps {
            p += step;
            want = want.wrapping_add(step as i32);
            let (a, b) = levels(p);
            prop_assert_eq!(i64::from(q.edge(a, b)), step);
            prop_assert_eq!(q.count(), want);
        }
        prop_assert_eq!(q.errors(), 0);
    }

    #[test]
    fn a_c_stream_with_text_decodes_in_order(first in any::<u32>(), n in 1u32..50) {
        let mut stream = b"cpe-fw boot\r\n".to_vec();
        let samples: Vec<Sample> = (0..n)
            .map(|k| Sample {
                seq: first.wrapping_add(k),
                t_us: first.wrapping_mul(7).wrapping_add(k.wrapping_mul(1000)),
                enc_l: (first as i32).wrapping_add(k as i32),
                enc_r: (first as i32).wrapping_sub(k as i32),
                ..Sample::default()
            })
            .collect();
        for s in &samples {
            stream.extend_from_slice(encode(s).as_bytes());
        }
        let (frames, stats) = decode_all(&stream);
        prop_assert_eq!(&frames[0], &Frame::Text("cpe-fw boot".to_owned()));
        let got: Vec<Sample> = frames[1..]
            .iter()
            .filter_map(|f| match f { Frame::Sample(s) => Some(*s), _ => None })
            .collect();
        prop_assert_eq!(got, samples);
        prop_assert_eq!(stats.bad_lines, 0);
    }
}

#[test]
fn zeros_give_the_known_line() {
    // Checksum worked out independently: XOR of "CPE1,0,0,0,0,0,0,0,0".
    let line = encode(&Sample::default());
    assert_eq!(line, "$CPE1,0,0,0,0,0,0,0,0*67\r\n");
    assert_eq!(line, wire::encode(&Sample::default()));
}

#[test]
fn longest_line_is_exactly_max_line() {
    let s = Sample {
        seq: u32::MAX,
        t_us: u32::MAX,
        enc_l: i32::MIN,
        enc_r: i32::MIN,
        i_l_ma: i32::MIN,
        i_r_ma: i32::MIN,
        iref_l_ma: i32::MIN,
        iref_r_ma: i32::MIN,
    };
    let line = encode(&s);
    assert_eq!(line.len(), MAX_LINE);
    assert_eq!(line, wire::encode(&s));
    assert!(line.starts_with("$CPE1,4294967295,4294967295,-2147483648,"));
    let mut short = [0u8; MAX_LINE - 1];
    assert_eq!(encode_into(&s, &mut short), None);
}

#[test]
fn extremes_round_trip_through_the_host_decoder() {
    let s = Sample {
        seq: u32::MAX,
        t_us: 0,
        enc_l: i32::MAX,
        enc_r: i32::MIN,
        i_l_ma: -1,
        i_r_ma: 1,
        iref_l_ma: i32::MIN,
        iref_r_ma: i32::MAX,
    };
    let (frames, _) = decode_all(encode(&s).as_bytes());
    assert_eq!(frames, vec![Frame::Sample(s)]);
}

#[test]
fn checksum_hex_digits_are_upper_case() {
    // Search for a sample whose checksum has a letter digit, then check its case.
    let s = (0..256u32)
        .map(|seq| Sample {
            seq,
            ..Sample::default()
        })
        .find(|s| {
            let line = wire::encode(s);
            let cs = &line[line.len() - 4..line.len() - 2];
            cs.bytes().any(|b| b.is_ascii_alphabetic())
        })
        .expect("some checksum among 256 has a hex letter");
    let line = encode(&s);
    let cs = &line[line.len() - 4..line.len() - 2];
    assert_eq!(cs, cs.to_ascii_uppercase());
    assert_eq!(line, wire::encode(&s));
}

#[test]
fn count_to_i32_at_the_wrap() {
    assert_eq!(count_to_i32(0), 0);
    assert_eq!(count_to_i32(0x7FFF_FFFF), i32::MAX);
    assert_eq!(count_to_i32(0x8000_0000), i32::MIN);
    assert_eq!(count_to_i32(u32::MAX), -1);
}

#[test]
fn counter16_wraps_in_hardware_and_in_32_bits() {
    // The hardware wraps 0xFFFE -> 0x0003 (+5) while the count wraps i32::MAX - 1 -> MIN + 3.
    let mut c = Counter16::new(0xFFFE, i32::MAX - 1);
    assert_eq!(c.update(0x0003), i32::MIN + 3);
    assert_eq!(c.update(0xFFFE), i32::MAX - 1);
    // Largest steps either way.
    let mut c = Counter16::new(0, 0);
    assert_eq!(c.update(0x7FFF), 32767);
    assert_eq!(c.update(0x7FFF), 32767);
    assert_eq!(c.update(0xFFFF), 32767 - 32768);
}

#[test]
fn quad_full_cycles_and_wrap() {
    let mut q = Quad::with_count(false, false, i32::MAX);
    // One edge forward crosses the 32-bit wrap.
    assert_eq!(q.edge(true, false), 1);
    assert_eq!(q.count(), i32::MIN);
    assert_eq!(q.edge(false, false), -1);
    assert_eq!(q.count(), i32::MAX);
    // Four edges forward are one full cycle, four back undo it.
    let mut q = Quad::new(false, false);
    for p in 1..=4 {
        let (a, b) = levels(p);
        assert_eq!(q.edge(a, b), 1);
    }
    assert_eq!(q.count(), 4);
    for p in (0..4).rev() {
        let (a, b) = levels(p);
        assert_eq!(q.edge(a, b), -1);
    }
    assert_eq!(q.count(), 0);
}

#[test]
fn quad_tallies_missed_edges_without_counting() {
    let mut q = Quad::new(false, false);
    // 00 -> 11: both channels changed, the direction is unknowable.
    assert_eq!(q.edge(true, true), 0);
    assert_eq!((q.count(), q.errors()), (0, 1));
    // Decoding resumes from the new levels: 11 -> 01 is forward.
    assert_eq!(q.edge(false, true), 1);
    assert_eq!(q.edge(true, false), 0);
    assert_eq!((q.count(), q.errors()), (1, 2));
}
