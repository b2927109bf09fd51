//! The wire decoder against the reference decoder (`cpe_fuzz::reference`, written from
//! docs/interface.md §1): the same bytes, cut into arbitrary chunks (`cpe_fuzz::Chunks`), must
//! give the same frames in the same order, the same counters and the same pending tail. Both
//! ways of feeding the decoder are checked: `extend` then `next_frame` (the bridge), and
//! `next_frames_from` straight from each chunk in batches of 1–7 frames (`cpe-estimator
//! offline`).
#![no_main]

use cpe_fuzz::{reference, Chunks};
use cpe_protocol::wire::{Frame, LineDecoder, LineError};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let input = Chunks::new(data);
    let want = reference::decode(input.stream);

    let mut d = LineDecoder::new();
    let mut got = Vec::new();
    for (chunk, pull_one) in input.iter() {
        d.extend(chunk);
        if pull_one {
            got.extend(d.next_frame());
        } else {
            got.extend(std::iter::from_fn(|| d.next_frame()));
        }
    }
    got.extend(std::iter::from_fn(|| d.next_frame()));
    check("extend + next_frame", &d, &got, &want);

    let mut d = LineDecoder::new();
    let mut got = Vec::new();
    for (chunk, _) in input.iter() {
        let max = 1 + chunk.len() % 7;
        let mut rest = chunk;
        while d.next_frames_from(&mut rest, &mut got, max) == max {}
        assert!(rest.is_empty(), "next_frames_from: a short batch left input behind");
    }
    assert_eq!(d.next_frame(), None, "next_frames_from left a complete line buffered");
    check("next_frames_from", &d, &got, &want);
});

/// `got` and the decoder `d` (fed one way, `how`) against the reference's result.
fn check(how: &str, d: &LineDecoder, got: &[Frame], want: &reference::Decoded) {
    if let Some(i) =
        (0..got.len().max(want.frames.len())).find(|&i| got.get(i) != want.frames.get(i))
    {
        panic!(
            "{how}: frame {i} differs: decoder {:?}, reference {:?} ({} vs {} frames)",
            got.get(i),
            want.frames.get(i),
            got.len(),
            want.frames.len()
        );
    }
    let st = d.stats;
    assert_eq!(
        (st.samples, st.text_lines, st.blank_lines, st.bad_lines),
        (
            want.samples,
            want.text_lines,
            want.blank_lines,
            want.bad_lines
        ),
        "{how}: counters differ from the reference"
    );
    let mut by_kind = st.bad_by_kind;
    for (i, kind) in LineError::ALL.into_iter().enumerate() {
        assert_eq!(
            *by_kind.slot(kind),
            want.bad_by_kind[i],
            "{how}: bad lines of kind {kind:?}"
        );
    }
    assert_eq!(d.pending(), &want.pending[..], "{how}: pending tail differs");
}
