//! Serde helpers for f64 values that may be infinite: finite values as JSON numbers, +inf as
//! the string `"inf"`. NaN (and -inf, which no csm quantity can take) is a serialization error.

use serde::{Deserialize, Deserializer, Serializer, de};

pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else if *v == f64::INFINITY {
        s.serialize_str("inf")
    } else {
        Err(serde::ser::Error::custom(format!(
            "refusing to write {v} into JSON"
        )))
    }
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Num(f64),
        Str(String),
    }
    match Repr::deserialize(d)? {
        Repr::Num(v) => Ok(v),
        Repr::Str(s) if s == "inf" => Ok(f64::INFINITY),
        Repr::Str(s) => Err(de::Error::custom(format!(
            "expected a number or \"inf\", got {s:?}"
        ))),
    }
}

#[cfg(test)]
mod tests {
    #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
    struct W {
        #[serde(with = "super")]
        v: f64,
    }

    #[test]
    fn infinity_round_trips_as_a_string_and_nan_is_refused() {
        assert_eq!(
            serde_json::to_string(&W { v: f64::INFINITY }).unwrap(),
            r#"{"v":"inf"}"#
        );
        assert_eq!(
            serde_json::from_str::<W>(r#"{"v":"inf"}"#).unwrap(),
            W { v: f64::INFINITY }
        );
        assert_eq!(
            serde_json::from_str::<W>(r#"{"v":2.5}"#).unwrap(),
            W { v: 2.5 }
        );
        assert!(serde_json::to_string(&W { v: f64::NAN }).is_err());
        assert!(serde_json::from_str::<W>(r#"{"v":"nan"}"#).is_err());
    }
}
