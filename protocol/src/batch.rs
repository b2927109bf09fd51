//! Batches: consecutive estimates of one stream in one payload, as columns, for the lab link.
//!
//! `cpe/<robot>/batch/{torque,pose,contact}` carry what `cpe/<robot>/{torque,pose,contact}`
//! carry, sample for sample, in one message per `--batch-ms` (docs/interface.md, "Batches").
//! A batch is an object of equal-length arrays, one per field of the per-sample message, with
//! the same names (`torque`'s wheels nest as in [`TorqueMsg`]): row `i` is every array's `i`-th
//! element. `t_s` and `seq` keep their full width; the other numbers are `f32` (a 24-bit
//! mantissa: 15 nm at 0.2 m, 4 µN at 50 N, far below any estimate's standard error), which
//! is most of what makes a batch small. [`TorqueBatch::rows`] and the others give the
//! per-sample messages back, with those numbers rounded to `f32`.

use serde::{Deserialize, Serialize};

use crate::msg::{ContactMsg, PoseMsg, TorqueMsg, WheelTorque};

/// A batch whose columns do not have the same length.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("batch column {column} has {got} values, the batch has {len} rows")]
pub struct RaggedBatch {
    /// The column that does not match.
    pub column: &'static str,
    /// Its length.
    pub got: usize,
    /// The length of `t_s` (or the first column).
    pub len: usize,
}

/// The value stored in a column of [`f32`]s, and back.
trait Narrow: Sized {
    type Stored;
    fn narrow(self) -> Self::Stored;
    fn widen(stored: Self::Stored) -> Self;
}
impl Narrow for f64 {
    type Stored = f32;
    fn narrow(self) -> f32 {
        self as f32
    }
    fn widen(stored: f32) -> f64 {
        f64::from(stored)
    }
}
impl Narrow for Option<f64> {
    type Stored = Option<f32>;
    fn narrow(self) -> Option<f32> {
        self.map(|v| v as f32)
    }
    fn widen(stored: Option<f32>) -> Option<f64> {
        stored.map(f64::from)
    }
}

/// Declares a column struct for a row type: `exact` fields are stored as they are, `narrow`
/// fields as the `f32` type given, `nested` fields as another column struct.
macro_rules! columns {
    (
        $(#[$meta:meta])*
        $name:ident for $row:ident {
            exact { $($e:ident : $et:ty),* $(,)? }
            narrow { $($n:ident : $nt:ty),* $(,)? }
            nested { $($s:ident : $st:ty),* $(,)? }
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
        pub struct $name {
            $(#[allow(missing_docs)] pub $e: Vec<$et>,)*
            $(#[allow(missing_docs)] pub $n: Vec<$nt>,)*
            $(#[allow(missing_docs)] pub $s: $st,)*
        }

        impl $name {
            /// Append one sample.
            pub fn push(&mut self, row: &$row) {
                $(self.$e.push(row.$e);)*
                $(self.$n.push(Narrow::narrow(row.$n));)*
                $(self.$s.push(&row.$s);)*
            }

            /// Rows held (the length of the first column).
            pub fn len(&self) -> usize {
                let lens: &[usize] = &[$(self.$e.len(),)* $(self.$n.len(),)* $(self.$s.len(),)*];
                lens.first().copied().unwrap_or(0)
            }

            /// Whether it holds no row.
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }

            /// Empty every column, keeping their capacity.
            pub fn clear(&mut self) {
                $(self.$e.clear();)*
                $(self.$n.clear();)*
                $(self.$s.clear();)*
            }

            /// An error if a column's length is not [`Self::len`].
            pub fn check(&self) -> Result<(), RaggedBatch> {
                let len = self.len();
                $(if self.$e.len() != len {
                    return Err(RaggedBatch { column: stringify!($e), got: self.$e.len(), len });
                })*
                $(if self.$n.len() != len {
                    return Err(RaggedBatch { column: stringify!($n), got: self.$n.len(), len });
                })*
                $(self.$s.check().map_err(|e| RaggedBatch { len, ..e })?;
                  if self.$s.len() != len {
                    return Err(RaggedBatch { column: stringify!($s), got: self.$s.len(), len });
                })*
                Ok(())
            }

            /// Row `i` (no bounds check beyond the columns' own: call [`Self::check`] first).
            fn row(&self, i: usize) -> $row {
                #[allow(clippy::needless_update)]
                {
                    $row {
                        $($e: self.$e[i],)*
                        $($n: Narrow::widen(self.$n[i]),)*
                        $($s: self.$s.row(i),)*
                        ..Default::default()
                    }
                }
            }

            /// The samples it holds, in order.
            pub fn rows(&self) -> Result<Vec<$row>, RaggedBatch> {
                self.check()?;
                Ok((0..self.len()).map(|i| self.row(i)).collect())
            }
        }
    };
}

columns! {
    /// One wheel's columns in a [`TorqueBatch`].
    WheelColumns for WheelTorque {
        exact {}
        narrow { command_nm: f32, disturbance_nm: f32, reaction_nm: f32 }
        nested {}
    }
}

columns! {
    /// `cpe/<robot>/batch/torque`: consecutive [`TorqueMsg`]s.
    TorqueBatch for TorqueMsg {
        exact { t_s: f64, seq: u64 }
        narrow {}
        nested { left: WheelColumns, right: WheelColumns }
    }
}

columns! {
    /// `cpe/<robot>/batch/pose`: consecutive [`PoseMsg`]s.
    PoseBatch for PoseMsg {
        exact { t_s: f64, seq: u64 }
        narrow { x_m: f32, y_m: f32, heading_rad: f32, v_m_s: f32, omega_rad_s: f32 }
        nested {}
    }
}

columns! {
    /// `cpe/<robot>/batch/contact`: consecutive [`ContactMsg`]s.
    ContactBatch for ContactMsg {
        exact { t_s: f64, seq: u64, in_contact: bool }
        narrow {
            force_n: f32,
            force_magnitude_n: Option<f32>,
            from_left_m: Option<f32>,
            from_right_m: Option<f32>,
            std_m: Option<f32>,
            object_depth_m: Option<f32>,
            object_depth_std_m: Option<f32>,
        }
        nested {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::Codec;

    fn contact(i: u64) -> ContactMsg {
        ContactMsg {
            t_s: 1000.0 + i as f64 * 1e-3,
            seq: 5_000_000 + i,
            in_contact: !i.is_multiple_of(3),
            force_n: 12.5 + i as f64 * 0.01,
            force_magnitude_n: (!i.is_multiple_of(3)).then_some(12.6),
            from_left_m: (!i.is_multiple_of(3)).then_some(0.187_654_321),
            from_right_m: (!i.is_multiple_of(3)).then_some(0.187_345_679),
            std_m: (!i.is_multiple_of(3)).then_some(0.004),
            object_depth_m: None,
            object_depth_std_m: None,
        }
    }

    #[test]
    fn a_batch_gives_back_its_samples_with_times_and_seqs_exact() {
        let rows: Vec<ContactMsg> = (0..50).map(contact).collect();
        let mut b = ContactBatch::default();
        rows.iter().for_each(|r| b.push(r));
        for codec in Codec::ALL {
            let bytes = codec.encode(&b).expect("encode");
            let back: ContactBatch = codec.decode(&bytes).expect("decode");
            let got = back.rows().expect("rows");
            assert_eq!(got.len(), rows.len());
            for (g, r) in got.iter().zip(&rows) {
                assert_eq!((g.t_s, g.seq, g.in_contact), (r.t_s, r.seq, r.in_contact));
                assert_eq!(g.from_left_m.is_some(), r.from_left_m.is_some());
                let (a, e) = (g.from_left_m.unwrap_or(0.0), r.from_left_m.unwrap_or(0.0));
                assert!((a - e).abs() <= e.abs() * 1e-7, "{a} vs {e}");
                assert!((g.force_n - r.force_n).abs() <= r.force_n.abs() * 1e-7);
            }
        }
    }

    #[test]
    fn torque_nests_its_wheels_as_the_per_sample_message_does() {
        let t = TorqueMsg {
            t_s: 2.0,
            seq: 7,
            left: WheelTorque {
                command_nm: 0.5,
                disturbance_nm: 0.25,
                reaction_nm: 0.125,
            },
            right: WheelTorque {
                command_nm: -0.5,
                disturbance_nm: -0.25,
                reaction_nm: -0.125,
            },
        };
        let mut b = TorqueBatch::default();
        b.push(&t);
        b.push(&t);
        let v: serde_json::Value =
            serde_json::from_slice(&Codec::Json.encode(&b).expect("json")).expect("value");
        assert_eq!(v["left"]["reaction_nm"], serde_json::json!([0.125, 0.125]));
        assert_eq!(v["seq"], serde_json::json!([7, 7]));
        assert_eq!(b.rows().expect("rows"), vec![t, t]);
    }

    #[test]
    fn a_ragged_batch_is_refused_with_its_column_named() {
        let mut b = PoseBatch::default();
        b.push(&PoseMsg::default());
        b.y_m.push(1.0);
        let err = b.rows().expect_err("ragged");
        assert_eq!(err.column, "y_m");
        let mut t = TorqueBatch::default();
        t.push(&TorqueMsg::default());
        t.right.reaction_nm.clear();
        assert_eq!(t.rows().expect_err("ragged").column, "reaction_nm");
    }

    #[test]
    fn a_batch_in_cbor_costs_a_fraction_of_its_samples_in_json() {
        let rows: Vec<ContactMsg> = (0..50).map(contact).collect();
        let mut b = ContactBatch::default();
        rows.iter().for_each(|r| b.push(r));
        let batch = Codec::Cbor.encode(&b).expect("cbor").len();
        let json: usize = rows
            .iter()
            .map(|r| Codec::Json.encode(r).expect("json").len())
            .sum();
        // Measured, not a target: printed for the record, and a batch must at least be smaller.
        eprintln!("50 contacts: {batch} B as a CBOR batch, {json} B as JSON samples");
        assert!(batch * 3 < json, "{batch} vs {json}");
    }
}
