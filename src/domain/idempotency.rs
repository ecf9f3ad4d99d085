//! Idempotent ingest: a client names a batch (REST `Idempotency-Key`, gRPC
//! `batch_id`), so a retry after a lost reply is acknowledged again instead
//! of being stored twice.

use sha2::{Digest, Sha256};

use super::field::FieldError;
use crate::samples::Sample;

/// Receipts an owner (mission or domain) keeps: a retry is recognised while
/// its batch is among the owner's most recent this many keyed batches
/// (about 7 minutes at 10 batches a second); an older key is forgotten, and
/// a batch under it is stored as new. Each kept receipt costs the store
/// memory, so the number must be bounded.
pub const RECEIPTS_KEPT: u64 = 4096;

/// Longest batch key.
pub const MAX_BATCH_KEY_LEN: usize = 128;

/// A client's name for one batch: 1-128 visible ASCII characters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BatchKey(String);

impl utoipa::PartialSchema for BatchKey {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::Type::String)
            .pattern(Some(format!("^[!-~]{{0,{MAX_BATCH_KEY_LEN}}}$")))
            .description(Some(
                "1-128 visible ASCII characters (no spaces); empty: no key",
            ))
            .into()
    }
}

impl utoipa::ToSchema for BatchKey {}

impl BatchKey {
    /// Parses `value` of `field`; an empty value means no key.
    pub fn parse(field: &str, value: &str) -> Result<Option<Self>, FieldError> {
        if value.is_empty() {
            return Ok(None);
        }
        if value.len() > MAX_BATCH_KEY_LEN {
            return Err(FieldError::new(
                field,
                format!("{} characters; at most {MAX_BATCH_KEY_LEN}", value.len()),
            ));
        }
        if !value.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(FieldError::new(
                field,
                "only visible ASCII characters (no spaces or controls)",
            ));
        }
        Ok(Some(Self(value.to_string())))
    }

    /// The key as given.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// What the store keeps of a keyed batch, in the same write as its
/// samples: the key, and a digest that tells a retry from a different
/// batch sent under the same key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Receipt {
    /// The client's key.
    pub key: BatchKey,
    /// SHA-256 of the batch's samples in their stored (normalised) form.
    pub digest: [u8; 32],
}

impl Receipt {
    /// The receipt of a batch of `samples` (in their stored, normalised
    /// form) sent under `key`.
    pub fn of(key: BatchKey, samples: &[Sample]) -> Self {
        let mut hasher = Sha256::new();
        for sample in samples {
            // Sample serialises infallibly (plain fields); the separator
            // keeps two batches from hashing alike by regrouping.
            hasher.update(serde_json::to_vec(sample).unwrap_or_default());
            hasher.update(b"\n");
        }
        Self {
            key,
            digest: hasher.finalize().into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Batch;
    use crate::domain::Owner;

    fn batch(slip: f64) -> Batch {
        let s = Sample {
            slip: Some(slip),
            ..Sample::at("", 5.0)
        };
        Batch::parse(Owner::Mission("m1"), vec![s]).unwrap()
    }

    #[test]
    fn a_key_is_visible_ascii_of_bounded_length_and_empty_means_none() {
        assert_eq!(BatchKey::parse("k", "").unwrap(), None);
        assert_eq!(
            BatchKey::parse("k", "rover-7/batch:42")
                .unwrap()
                .unwrap()
                .as_str(),
            "rover-7/batch:42"
        );
        assert!(BatchKey::parse("k", "a b").is_err());
        assert!(BatchKey::parse("k", "é").is_err());
        assert!(BatchKey::parse("k", &"x".repeat(129)).is_err());
    }

    #[test]
    fn the_digest_tells_a_retry_from_a_different_batch() {
        let key = || BatchKey::parse("k", "b1").unwrap().unwrap();
        let first = Receipt::of(key(), batch(0.1).samples());
        assert_eq!(first, Receipt::of(key(), batch(0.1).samples()));
        assert_ne!(
            first.digest,
            Receipt::of(key(), batch(0.2).samples()).digest
        );
    }
}
