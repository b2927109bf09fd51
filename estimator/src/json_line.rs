//! The offline output line, encoded straight into a byte buffer: the same bytes as
//! `serde_json::to_writer` of a [`LatestMsg`] without `robot` (docs/interface.md §2 fields, in
//! declaration order, compact), about twice as fast.
//!
//! serde_json spends most of an offline run escaping the constant key strings and calling its
//! writer per token; here every run of keys and punctuation between two values is one constant
//! copy, and the numbers go through the same formatters serde_json uses (`zmij` for finite
//! `f64`, `itoa` for `u64`; a non-finite `f64` is `null`, as serde_json writes it). The structs
//! are destructured without `..`, so a field added to a payload does not compile here until it
//! is encoded too; the tests compare the bytes with serde_json's.
//!
//! [`LatestMsg`]: cpe_protocol::msg::LatestMsg

use cpe_protocol::msg::{ContactMsg, PoseMsg, TorqueMsg, WheelTorque};

/// Number formatters, reused from line to line.
#[derive(Default)]
pub struct LineEncoder {
    float: zmij::Buffer,
    int: itoa::Buffer,
}

impl LineEncoder {
    /// A new encoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append `{"torque":…,"pose":…,"contact":…}` and a `\n` to `out`: byte for byte what
    /// serde_json writes for `LatestMsg { robot: None, torque, pose, contact }`, then the
    /// line end.
    pub fn push_line(
        &mut self,
        out: &mut Vec<u8>,
        torque: &TorqueMsg,
        pose: &PoseMsg,
        contact: &ContactMsg,
    ) {
        let TorqueMsg {
            t_s,
            seq,
            left,
            right,
        } = torque;
        out.extend_from_slice(br#"{"torque":{"t_s":"#);
        self.f64(out, *t_s);
        out.extend_from_slice(br#","seq":"#);
        self.u64(out, *seq);
        out.extend_from_slice(br#","left":"#);
        self.wheel(out, left);
        out.extend_from_slice(br#","right":"#);
        self.wheel(out, right);

        let PoseMsg {
            t_s,
            seq,
            x_m,
            y_m,
            heading_rad,
            v_m_s,
            omega_rad_s,
        } = pose;
        out.extend_from_slice(br#"},"pose":{"t_s":"#);
        self.f64(out, *t_s);
        out.extend_from_slice(br#","seq":"#);
        self.u64(out, *seq);
        out.extend_from_slice(br#","x_m":"#);
        self.f64(out, *x_m);
        out.extend_from_slice(br#","y_m":"#);
        self.f64(out, *y_m);
        out.extend_from_slice(br#","heading_rad":"#);
        self.f64(out, *heading_rad);
        out.extend_from_slice(br#","v_m_s":"#);
        self.f64(out, *v_m_s);
        out.extend_from_slice(br#","omega_rad_s":"#);
        self.f64(out, *omega_rad_s);

        let ContactMsg {
            t_s,
            seq,
            in_contact,
            force_n,
            force_magnitude_n,
            from_left_m,
            from_right_m,
            std_m,
            object_depth_m,
            object_depth_std_m,
        } = contact;
        out.extend_from_slice(br#"},"contact":{"t_s":"#);
        self.f64(out, *t_s);
        out.extend_from_slice(br#","seq":"#);
        self.u64(out, *seq);
        out.extend_from_slice(if *in_contact {
            br#","in_contact":true,"force_n":"#
        } else {
            br#","in_contact":false,"force_n":"#
        });
        self.f64(out, *force_n);
        out.extend_from_slice(br#","force_magnitude_n":"#);
        self.opt(out, *force_magnitude_n);
        out.extend_from_slice(br#","from_left_m":"#);
        self.opt(out, *from_left_m);
        out.extend_from_slice(br#","from_right_m":"#);
        self.opt(out, *from_right_m);
        out.extend_from_slice(br#","std_m":"#);
        self.opt(out, *std_m);
        out.extend_from_slice(br#","object_depth_m":"#);
        self.opt(out, *object_depth_m);
        out.extend_from_slice(br#","object_depth_std_m":"#);
        self.opt(out, *object_depth_std_m);
        out.extend_from_slice(b"}}\n");
    }

    fn wheel(&mut self, out: &mut Vec<u8>, w: &WheelTorque) {
        let WheelTorque {
            command_nm,
            disturbance_nm,
            reaction_nm,
        } = w;
        out.extend_from_slice(br#"{"command_nm":"#);
        self.f64(out, *command_nm);
        out.extend_from_slice(br#","disturbance_nm":"#);
        self.f64(out, *disturbance_nm);
        out.extend_from_slice(br#","reaction_nm":"#);
        self.f64(out, *reaction_nm);
        out.push(b'}');
    }

    /// serde_json's `f64`: the shortest round-trip form (`zmij`), `null` if not finite.
    #[inline]
    fn f64(&mut self, out: &mut Vec<u8>, v: f64) {
        if v.is_finite() {
            out.extend_from_slice(self.float.format_finite(v).as_bytes());
        } else {
            out.extend_from_slice(b"null");
        }
    }

    #[inline]
    fn opt(&mut self, out: &mut Vec<u8>, v: Option<f64>) {
        match v {
            Some(v) => self.f64(out, v),
            None => out.extend_from_slice(b"null"),
        }
    }

    #[inline]
    fn u64(&mut self, out: &mut Vec<u8>, v: u64) {
        out.extend_from_slice(self.int.format(v).as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::msg::LatestMsg;

    fn serde_line(t: &TorqueMsg, p: &PoseMsg, c: &ContactMsg) -> Vec<u8> {
        let mut v = serde_json::to_vec(&LatestMsg {
            robot: None,
            torque: *t,
            pose: *p,
            contact: *c,
        })
        .expect("serde_json");
        v.push(b'\n');
        v
    }

    /// A small deterministic generator (xorshift), so that the test needs no dependency.
    struct Gen(u64);
    impl Gen {
        fn u64(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        /// Every kind of f64 the estimator could produce and some it should not: zeros of both
        /// signs, NaN, infinities, subnormals, huge and tiny values, ordinary ones, raw bits.
        fn f64(&mut self) -> f64 {
            const SPECIAL: [f64; 12] = [
                0.0,
                -0.0,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::MIN_POSITIVE,
                5e-324,
                f64::MAX,
                f64::MIN,
                1e16,
                1e-7,
                0.1,
            ];
            match self.u64() % 4 {
                0 => SPECIAL[(self.u64() % SPECIAL.len() as u64) as usize],
                1 => f64::from_bits(self.u64()),
                2 => (self.u64() % 2_000_001) as f64 / 1e6 - 1.0,
                _ => (self.u64() as i64) as f64 * 1e-9,
            }
        }
        fn opt(&mut self) -> Option<f64> {
            (!self.u64().is_multiple_of(3)).then(|| self.f64())
        }
        fn wheel(&mut self) -> WheelTorque {
            WheelTorque {
                command_nm: self.f64(),
                disturbance_nm: self.f64(),
                reaction_nm: self.f64(),
            }
        }
    }

    #[test]
    fn the_bytes_are_serde_jsons() {
        let mut g = Gen(0x9E37_79B9_7F4A_7C15);
        let mut enc = LineEncoder::new();
        let mut out = Vec::new();
        for k in 0..20_000 {
            let seq = match k % 3 {
                0 => k,
                1 => u64::MAX - k,
                _ => g.u64(),
            };
            let t = TorqueMsg {
                t_s: g.f64(),
                seq,
                left: g.wheel(),
                right: g.wheel(),
            };
            let p = PoseMsg {
                t_s: g.f64(),
                seq: g.u64() >> (k % 64),
                x_m: g.f64(),
                y_m: g.f64(),
                heading_rad: g.f64(),
                v_m_s: g.f64(),
                omega_rad_s: g.f64(),
            };
            let c = ContactMsg {
                t_s: g.f64(),
                seq: g.u64(),
                in_contact: g.u64().is_multiple_of(2),
                force_n: g.f64(),
                force_magnitude_n: g.opt(),
                from_left_m: g.opt(),
                from_right_m: g.opt(),
                std_m: g.opt(),
                object_depth_m: g.opt(),
                object_depth_std_m: g.opt(),
            };
            out.clear();
            enc.push_line(&mut out, &t, &p, &c);
            assert_eq!(
                String::from_utf8_lossy(&out),
                String::from_utf8_lossy(&serde_line(&t, &p, &c)),
                "line {k}"
            );
        }
    }

    #[test]
    fn the_default_line_is_the_documented_object() {
        let mut out = Vec::new();
        LineEncoder::new().push_line(
            &mut out,
            &TorqueMsg::default(),
            &PoseMsg::default(),
            &ContactMsg::default(),
        );
        assert_eq!(
            std::str::from_utf8(&out).expect("utf8"),
            concat!(
                r#"{"torque":{"t_s":0.0,"seq":0,"#,
                r#""left":{"command_nm":0.0,"disturbance_nm":0.0,"reaction_nm":0.0},"#,
                r#""right":{"command_nm":0.0,"disturbance_nm":0.0,"reaction_nm":0.0}},"#,
                r#""pose":{"t_s":0.0,"seq":0,"x_m":0.0,"y_m":0.0,"heading_rad":0.0,"#,
                r#""v_m_s":0.0,"omega_rad_s":0.0},"#,
                r#""contact":{"t_s":0.0,"seq":0,"in_contact":false,"force_n":0.0,"#,
                r#""force_magnitude_n":null,"from_left_m":null,"from_right_m":null,"#,
                r#""std_m":null,"object_depth_m":null,"object_depth_std_m":null}}"#,
                "\n"
            )
        );
    }
}
