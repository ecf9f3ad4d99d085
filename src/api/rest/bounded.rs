//! JSON arrays decoded with their limit enforced while decoding: the
//! element past the limit stops the decoder, so a request's memory is
//! bounded by the limit, not by how many tiny elements fit in the body.
//! A [`Bounded`] array is a volume (samples, points, segments): past its
//! limit the request is too large (413, split it). A [`Capped`] array is a
//! shape (a point's coordinates, a segment's terrain choices): past its
//! limit the value is wrong (400 naming the field). Every other decoding
//! failure names the field it happened in, too.

use std::cell::Cell;
use std::marker::PhantomData;

use serde::Deserialize;
use serde::de::{DeserializeOwned, Deserializer, SeqAccess, Visitor};

use crate::domain::FieldError;
use crate::service::ServiceError;

thread_local! {
    /// The limit a [`Bounded`] array hit in the decode running on this
    /// thread; decoding is synchronous, so [`decode_json`] reads it back.
    static EXCEEDED: Cell<Option<usize>> = const { Cell::new(None) };
}

/// At most `MAX` elements of `T`: more is a request too large.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounded<T, const MAX: usize>(pub Vec<T>);

/// At most `MAX` elements of `T`: more is an invalid value.
#[derive(Debug, Clone, PartialEq)]
pub struct Capped<T, const MAX: usize>(pub Vec<T>);

/// Decodes an array of at most `MAX`; past it, a volume marks the decode
/// as too large.
struct LimitedVisitor<T, const MAX: usize, const VOLUME: bool>(PhantomData<T>);

impl<'de, T: Deserialize<'de>, const MAX: usize, const VOLUME: bool> Visitor<'de>
    for LimitedVisitor<T, MAX, VOLUME>
{
    type Value = Vec<T>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "an array of at most {MAX} elements")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        // The hint comes from the client: it sizes nothing past the limit.
        let mut items = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX).min(4096));
        while let Some(item) = seq.next_element()? {
            if items.len() == MAX {
                if VOLUME {
                    EXCEEDED.set(Some(MAX));
                    return Err(serde::de::Error::custom(format!(
                        "more than {MAX} elements: split the request"
                    )));
                }
                return Err(serde::de::Error::custom(format!(
                    "more than {MAX} elements (at most {MAX})"
                )));
            }
            items.push(item);
        }
        Ok(items)
    }
}

impl<'de, T: Deserialize<'de>, const MAX: usize> Deserialize<'de> for Bounded<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer
            .deserialize_seq(LimitedVisitor::<T, MAX, true>(PhantomData))
            .map(Self)
    }
}

impl<'de, T: Deserialize<'de>, const MAX: usize> Deserialize<'de> for Capped<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer
            .deserialize_seq(LimitedVisitor::<T, MAX, false>(PhantomData))
            .map(Self)
    }
}

/// Decodes a JSON body: a [`Bounded`] array past its limit is `TooLarge`
/// (413); any other failure is 400, prefixed by `what`, naming the field
/// it happened in (`segments[2].terrain`) when it is not the body itself.
pub fn decode_json<T: DeserializeOwned>(bytes: &[u8], what: &str) -> Result<T, ServiceError> {
    // Every body is an object; serde would also take a struct as an array
    // of its fields in order, which no client means.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(ServiceError::Invalid(format!(
            "{what}: expected a JSON object"
        )));
    }
    EXCEEDED.set(None);
    let mut decoder = serde_json::Deserializer::from_slice(bytes);
    let decoded = serde_path_to_error::deserialize(&mut decoder).map_err(|e| {
        let field = e.path().to_string();
        let e = e.into_inner();
        match EXCEEDED.take() {
            Some(max) => ServiceError::TooLarge(format!("{what}: {e} (at most {max})")),
            None if field == "." => ServiceError::Invalid(format!("{what}: {e}")),
            None => ServiceError::Field(FieldError::new(field, format!("{what}: {e}"))),
        }
    })?;
    decoder
        .end()
        .map_err(|e| ServiceError::Invalid(format!("{what}: {e}")))?;
    Ok(decoded)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Debug)]
    struct Body {
        x: Bounded<Bounded<f64, 2>, 3>,
    }

    #[test]
    fn within_the_limit_an_array_decodes_and_past_it_the_decoder_stops_with_too_large() {
        let body: Body = decode_json(br#"{"x": [[1], [2, 3], []]}"#, "body").unwrap();
        assert_eq!(body.x.0.len(), 3);
        assert_eq!(body.x.0[1].0, vec![2.0, 3.0]);
        // The fourth point is the first past the limit: the error is at its
        // column, not at the end of the body.
        let e = decode_json::<Body>(br#"{"x": [[1], [2], [3], [4], "not even read"]}"#, "body")
            .unwrap_err();
        match e {
            ServiceError::TooLarge(m) => {
                assert!(
                    m.contains("more than 3 elements") && m.contains("column 27"),
                    "{m}"
                )
            }
            other => panic!("{other:?}"),
        }
        let e = decode_json::<Body>(br#"{"x": [[1, 2, 3]]}"#, "body").unwrap_err();
        assert!(matches!(e, ServiceError::TooLarge(m) if m.contains("at most 2")));
        // Other failures stay 400, name their field, and a past overflow
        // does not leak into them.
        let e = decode_json::<Body>(br#"{"x": [["a"]]}"#, "body").unwrap_err();
        assert!(
            matches!(&e, ServiceError::Field(f) if f.field == "x[0][0]"),
            "{e:?}"
        );
        let e = decode_json::<Body>(br#"{"x": []} trailing"#, "body").unwrap_err();
        assert!(matches!(e, ServiceError::Invalid(_)), "{e:?}");
    }

    #[derive(Deserialize, Debug)]
    struct Shaped {
        #[allow(dead_code)]
        rows: Bounded<Row, 4>,
    }

    #[derive(Deserialize, Debug)]
    struct Row {
        #[allow(dead_code)]
        choices: Capped<u8, 2>,
    }

    #[test]
    fn a_capped_array_past_its_limit_is_an_invalid_field_not_too_large() {
        let e = decode_json::<Shaped>(
            br#"{"rows": [{"choices": [1]}, {"choices": [1, 2, 3]}]}"#,
            "body",
        )
        .unwrap_err();
        match e {
            ServiceError::Field(f) => {
                assert_eq!(f.field, "rows[1].choices");
                assert!(f.reason.contains("at most 2"), "{}", f.reason);
            }
            other => panic!("{other:?}"),
        }
    }
}
