//! JSON arrays decoded with their limit enforced while decoding: the
//! element past the limit stops the decoder, so a request's memory is
//! bounded by the limit, not by how many tiny elements fit in the body.

use std::cell::Cell;
use std::marker::PhantomData;

use serde::Deserialize;
use serde::de::{DeserializeOwned, Deserializer, SeqAccess, Visitor};

use crate::service::ServiceError;

thread_local! {
    /// The limit a [`Bounded`] array hit in the decode running on this
    /// thread; decoding is synchronous, so [`decode_json`] reads it back.
    static EXCEEDED: Cell<Option<usize>> = const { Cell::new(None) };
}

/// At most `MAX` elements of `T`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounded<T, const MAX: usize>(pub Vec<T>);

struct BoundedVisitor<T, const MAX: usize>(PhantomData<T>);

impl<'de, T: Deserialize<'de>, const MAX: usize> Visitor<'de> for BoundedVisitor<T, MAX> {
    type Value = Bounded<T, MAX>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "an array of at most {MAX} elements")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        // The hint comes from the client: it sizes nothing past the limit.
        let mut items = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX).min(4096));
        while let Some(item) = seq.next_element()? {
            if items.len() == MAX {
                EXCEEDED.set(Some(MAX));
                return Err(serde::de::Error::custom(format!(
                    "more than {MAX} elements: split the request"
                )));
            }
            items.push(item);
        }
        Ok(Bounded(items))
    }
}

impl<'de, T: Deserialize<'de>, const MAX: usize> Deserialize<'de> for Bounded<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_seq(BoundedVisitor(PhantomData))
    }
}

/// Decodes a JSON body: a [`Bounded`] array past its limit is `TooLarge`
/// (413), any other failure `Invalid` (400) prefixed by `what`.
pub fn decode_json<T: DeserializeOwned>(bytes: &[u8], what: &str) -> Result<T, ServiceError> {
    // Every body is an object; serde would also take a struct as an array
    // of its fields in order, which no client means.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(ServiceError::Invalid(format!(
            "{what}: expected a JSON object"
        )));
    }
    EXCEEDED.set(None);
    serde_json::from_slice(bytes).map_err(|e| match EXCEEDED.take() {
        Some(max) => ServiceError::TooLarge(format!("{what}: {e} (at most {max})")),
        None => ServiceError::Invalid(format!("{what}: {e}")),
    })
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
        // Other failures stay 400, and a past overflow does not leak into them.
        let e = decode_json::<Body>(br#"{"x": [["a"]]}"#, "body").unwrap_err();
        assert!(matches!(e, ServiceError::Invalid(_)), "{e:?}");
    }
}
