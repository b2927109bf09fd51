//! Payload encodings: JSON (the default) and CBOR (RFC 8949), chosen per publisher.
//!
//! Every payload type of [`crate::msg`], [`crate::batch`] and the others is a serde struct, and
//! either encoding carries the same fields under the same names: CBOR maps with text keys, so a
//! stock decoder (Python's `cbor2.loads`, any RFC 8949 library) gives the same object as
//! `json.loads` gives for the JSON. A publisher says which one it used in the Zenoh sample's
//! encoding ([`Codec::mime`]); a subscriber decodes by it ([`Codec::from_mime`]), so one
//! subscriber reads publishers of either kind. CBOR writes each float in the shortest width
//! that holds it exactly, so values come back bit-for-bit.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// The Zenoh encoding of a JSON payload.
pub const MIME_JSON: &str = "application/json";
/// The Zenoh encoding of a CBOR payload.
pub const MIME_CBOR: &str = "application/cbor";

/// A payload encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Codec {
    /// JSON text (`application/json`), the default.
    #[default]
    Json,
    /// CBOR (`application/cbor`).
    Cbor,
}

/// Why a payload could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Bad JSON, or JSON of the wrong shape.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// Bad CBOR, or CBOR of the wrong shape.
    #[error("CBOR: {0}")]
    Cbor(String),
}

/// `--encoding` names a codec that does not exist.
#[derive(Debug, thiserror::Error)]
#[error("unknown encoding {0:?}: expected json or cbor")]
pub struct UnknownCodec(String);

impl Codec {
    /// Every codec, default first.
    pub const ALL: [Codec; 2] = [Codec::Json, Codec::Cbor];

    /// Its name on the command line (`json`, `cbor`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Cbor => "cbor",
        }
    }

    /// Its Zenoh encoding (MIME type).
    pub fn mime(self) -> &'static str {
        match self {
            Self::Json => MIME_JSON,
            Self::Cbor => MIME_CBOR,
        }
    }

    /// The codec of a sample whose Zenoh encoding is `mime`: CBOR for `application/cbor` (with
    /// or without a `;schema` suffix), JSON for anything else (a publisher that set no
    /// encoding, or `text/json`, is read as JSON, as before encodings were offered).
    pub fn from_mime(mime: &str) -> Self {
        let base = mime.split(';').next().unwrap_or("");
        if base == MIME_CBOR {
            Self::Cbor
        } else {
            Self::Json
        }
    }

    /// Encode `value`.
    pub fn encode<T: Serialize + ?Sized>(self, value: &T) -> Result<Vec<u8>, CodecError> {
        let mut out = Vec::new();
        self.encode_into(value, &mut out)?;
        Ok(out)
    }

    /// Encode `value`, appending to `out`.
    pub fn encode_into<T: Serialize + ?Sized>(
        self,
        value: &T,
        out: &mut Vec<u8>,
    ) -> Result<(), CodecError> {
        match self {
            Self::Json => serde_json::to_writer(out, value).map_err(CodecError::Json),
            Self::Cbor => {
                ciborium::into_writer(value, out).map_err(|e| CodecError::Cbor(e.to_string()))
            }
        }
    }

    /// Decode `bytes` as a `T`.
    pub fn decode<T: DeserializeOwned>(self, bytes: &[u8]) -> Result<T, CodecError> {
        match self {
            Self::Json => serde_json::from_slice(bytes).map_err(CodecError::Json),
            Self::Cbor => ciborium::from_reader(bytes).map_err(|e| CodecError::Cbor(e.to_string())),
        }
    }
}

impl std::fmt::Display for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Codec {
    type Err = UnknownCodec;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| UnknownCodec(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{ContactMsg, PoseMsg};

    #[test]
    fn both_codecs_give_back_what_was_encoded_bit_for_bit() {
        let c = ContactMsg {
            t_s: 12.345_678_901_234,
            seq: 1 << 40,
            in_contact: true,
            force_n: -0.1,
            force_magnitude_n: Some(3.0),
            from_left_m: Some(0.187_5),
            from_right_m: Some(std::f64::consts::PI),
            std_m: None,
            object_depth_m: Some(1e-300),
            object_depth_std_m: None,
        };
        for codec in Codec::ALL {
            let bytes = codec.encode(&c).expect("encode");
            let back: ContactMsg = codec.decode(&bytes).expect("decode");
            assert_eq!(back, c, "{codec}");
        }
    }

    #[test]
    fn cbor_is_smaller_than_json_and_carries_the_field_names() {
        let p = PoseMsg {
            t_s: 1.234,
            seq: 1234,
            x_m: 0.123_456_789,
            y_m: -2.5,
            heading_rad: 0.75,
            v_m_s: 0.2,
            omega_rad_s: 0.0,
        };
        let json = Codec::Json.encode(&p).expect("json");
        let cbor = Codec::Cbor.encode(&p).expect("cbor");
        assert!(cbor.len() < json.len(), "{} vs {}", cbor.len(), json.len());
        // A map with text keys: a generic decoder sees the same names as in the JSON.
        let generic: ciborium::Value = ciborium::from_reader(&cbor[..]).expect("generic");
        let keys: Vec<String> = generic
            .as_map()
            .expect("a map")
            .iter()
            .filter_map(|(k, _)| k.as_text().map(str::to_owned))
            .collect();
        assert_eq!(
            keys,
            [
                "t_s",
                "seq",
                "x_m",
                "y_m",
                "heading_rad",
                "v_m_s",
                "omega_rad_s"
            ]
        );
    }

    #[test]
    fn the_encoding_of_a_sample_picks_the_codec() {
        assert_eq!(Codec::from_mime("application/cbor"), Codec::Cbor);
        assert_eq!(Codec::from_mime("application/cbor;contact"), Codec::Cbor);
        assert_eq!(Codec::from_mime("application/json"), Codec::Json);
        assert_eq!(Codec::from_mime("zenoh/bytes"), Codec::Json);
        assert_eq!("cbor".parse::<Codec>().expect("cbor"), Codec::Cbor);
        let err = "xml".parse::<Codec>().expect_err("xml");
        assert!(err.to_string().contains("json or cbor"), "{err}");
    }

    #[test]
    fn garbage_is_an_error_in_both_codecs() {
        for codec in Codec::ALL {
            assert!(
                codec.decode::<PoseMsg>(b"\xff\x00garbage").is_err(),
                "{codec}"
            );
        }
    }
}
