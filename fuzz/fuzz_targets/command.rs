//! The downlink decoders against the reference (`cpe_fuzz::downlink_reference`, written from
//! docs/interface.md §1.2): the same bytes must give the same verdicts in the same order (each
//! command with its values, each refusal with its kind and field), both from
//! `cpe_protocol::downlink::CommandDecoder` fed in arbitrary chunks (`cpe_fuzz::Chunks`), with
//! the same counters and pending tail, and from the firmware's C reader (`cpe_cmd.c`, through
//! `cpe-firmware`) fed byte by byte. Every command decoded re-encodes to a line that decodes
//! to it again.
#![no_main]

use cpe_firmware::{status, CmdReader, CmdVerdict};
use cpe_fuzz::{downlink_reference, Chunks};
use cpe_protocol::downlink::{
    self, Command, CommandDecoder, CommandError, Verdict, MAX_WHEEL_SPEED_MRAD_S,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let input = Chunks::new(data);
    let want = downlink_reference::decode(input.stream);

    let mut d = CommandDecoder::new();
    let mut got = Vec::new();
    for (chunk, pull_one) in input.iter() {
        d.extend(chunk);
        if pull_one {
            got.extend(d.next_verdict());
        } else {
            got.extend(std::iter::from_fn(|| d.next_verdict()));
        }
    }
    got.extend(std::iter::from_fn(|| d.next_verdict()));
    if let Some(i) =
        (0..got.len().max(want.verdicts.len())).find(|&i| got.get(i) != want.verdicts.get(i))
    {
        panic!(
            "verdict {i} differs: decoder {:?}, reference {:?} ({} vs {} verdicts)",
            got.get(i),
            want.verdicts.get(i),
            got.len(),
            want.verdicts.len()
        );
    }
    assert_eq!(d.pending(), &want.pending[..], "pending tail differs");
    let st = d.stats;
    let count = |f: &dyn Fn(&Verdict) -> bool| want.verdicts.iter().filter(|v| f(v)).count() as u64;
    assert_eq!(
        st.wheels,
        count(&|v| matches!(v, Verdict::Command(Command::Wheels(_))))
    );
    assert_eq!(
        st.stops,
        count(&|v| matches!(v, Verdict::Command(Command::Stop)))
    );
    assert_eq!(st.blank_lines, count(&|v| matches!(v, Verdict::Blank)));
    for kind in CommandError::ALL {
        let n = count(&|v| matches!(v, Verdict::Refused(e) if e.index() == kind.index()));
        assert_eq!(
            st.refused_by_kind[kind.index()],
            n,
            "refused as {}",
            kind.name()
        );
    }

    // The C reader, byte by byte, with the wire's range as its limit.
    let mut r = CmdReader::new();
    let c: Vec<CmdVerdict> = input
        .stream
        .iter()
        .filter_map(|&b| r.feed(b, MAX_WHEEL_SPEED_MRAD_S))
        .collect();
    assert_eq!(
        c.len(),
        want.verdicts.len(),
        "the C reader gives as many verdicts"
    );
    for (i, (cv, v)) in c.iter().zip(&want.verdicts).enumerate() {
        let (name, field) = match v {
            Verdict::Command(Command::Wheels(w)) => {
                assert_eq!(cv.wheels, *w, "C verdict {i}: the values");
                ("wheels", None)
            }
            Verdict::Command(Command::Stop) => ("stop", None),
            Verdict::Blank => ("blank", None),
            Verdict::Refused(e) => (e.name(), e.field().map(|f| f.index() as u8)),
        };
        assert_eq!(cv.name(), name, "C verdict {i}");
        if let Some(f) = field {
            assert_eq!(cv.field, f, "C verdict {i}: the field");
        }
        assert_eq!(cv.is_refusal(), matches!(v, Verdict::Refused(_)));
        assert_ne!(cv.status, status::NONE);
    }

    // Round trip: what decodes re-encodes canonically and decodes to itself.
    for v in &got {
        if let Verdict::Command(cmd) = v {
            let line = downlink::EncodedCommand::new(cmd).expect("a decoded command is in range");
            let bytes = line.as_bytes();
            assert_eq!(downlink::parse_line(&bytes[..bytes.len() - 1]), *v);
        }
    }
});
