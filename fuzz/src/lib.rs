//! Helpers shared by the fuzz targets: reference decoders of the wire (uplink and downlink)
//! written from the spec, the input splitter of the `wire` and `command` targets and the checks
//! on published estimates.

pub mod downlink_reference;
pub mod reference;

use cpe_protocol::msg::{ContactMsg, PoseMsg, TorqueMsg};

/// How the `wire` target cuts its input into the chunks it feeds the decoder.
///
/// `data[0] % 32` is the number of cut bytes `n`; `data[1..=n]` are the cuts and the rest is
/// the byte stream. Cut `c`: a chunk of `c & 0x7f` bytes (0: an empty `extend`), then pull at
/// most one frame if the high bit is set (the buffer then grows and gets compacted), else every
/// complete frame. The cuts repeat until the stream is used up; no cut at all is one chunk.
pub struct Chunks<'a> {
    /// The cut bytes.
    pub cuts: &'a [u8],
    /// The byte stream.
    pub stream: &'a [u8],
}

impl<'a> Chunks<'a> {
    /// Split a fuzz input.
    pub fn new(data: &'a [u8]) -> Self {
        let Some((&first, rest)) = data.split_first() else {
            return Self {
                cuts: &[],
                stream: &[],
            };
        };
        let n = usize::from(first % 32).min(rest.len());
        let (cuts, stream) = rest.split_at(n);
        Self { cuts, stream }
    }

    /// The chunks in order: (bytes, pull at most one frame after them).
    pub fn iter(&self) -> impl Iterator<Item = (&'a [u8], bool)> + '_ {
        let all_empty = self.cuts.iter().all(|c| c & 0x7f == 0);
        let mut pos = 0usize;
        let mut k = 0usize;
        std::iter::from_fn(move || {
            if pos >= self.stream.len() && k > 0 {
                return None;
            }
            if self.cuts.is_empty() || all_empty {
                k += 1;
                pos = self.stream.len();
                return Some((self.stream, false));
            }
            let c = self.cuts[k % self.cuts.len()];
            k += 1;
            let len = usize::from(c & 0x7f).min(self.stream.len() - pos);
            let chunk = &self.stream[pos..pos + len];
            pos += len;
            Some((chunk, c & 0x80 != 0))
        })
    }
}

/// Every number of a published estimate is finite or `None`, and the contact fields keep their
/// documented shape (docs/interface.md §2). Panics with the offending field.
pub fn check_published(torque: &TorqueMsg, pose: &PoseMsg, contact: &ContactMsg) {
    let finite = |name: &str, v: f64| assert!(v.is_finite(), "{name} = {v} is not finite");
    let finite_opt = |name: &str, v: Option<f64>| {
        if let Some(v) = v {
            finite(name, v);
        }
    };
    finite("torque.t_s", torque.t_s);
    for (side, w) in [("left", &torque.left), ("right", &torque.right)] {
        finite(&format!("torque.{side}.command_nm"), w.command_nm);
        finite(&format!("torque.{side}.disturbance_nm"), w.disturbance_nm);
        finite(&format!("torque.{side}.reaction_nm"), w.reaction_nm);
    }
    finite("pose.t_s", pose.t_s);
    finite("pose.x_m", pose.x_m);
    finite("pose.y_m", pose.y_m);
    finite("pose.heading_rad", pose.heading_rad);
    finite("pose.v_m_s", pose.v_m_s);
    finite("pose.omega_rad_s", pose.omega_rad_s);
    finite("contact.t_s", contact.t_s);
    finite("contact.force_n", contact.force_n);
    finite_opt("contact.from_left_m", contact.from_left_m);
    finite_opt("contact.from_right_m", contact.from_right_m);
    finite_opt("contact.std_m", contact.std_m);
    finite_opt("contact.object_depth_m", contact.object_depth_m);
    finite_opt("contact.object_depth_std_m", contact.object_depth_std_m);
    finite_opt("contact.force_magnitude_n", contact.force_magnitude_n);
    if let Some(s) = contact.std_m {
        assert!(s >= 0.0, "std_m {s} < 0");
    }
    if !contact.in_contact {
        assert_eq!(
            (contact.from_left_m, contact.from_right_m, contact.std_m),
            (None, None, None),
            "the position fields must be null out of contact"
        );
    }
    assert_eq!(
        contact.from_left_m.is_some(),
        contact.from_right_m.is_some(),
        "from_left_m and from_right_m come together"
    );
}
