//! Record bytes shared by every backend: JSON of the records in
//! [`super::records`], checked on the way in (a value that would not read
//! back is refused) and parsed on the way out (a record that does not
//! decode is quarantined).

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::quarantine::Quarantine;
use super::records::Record;
use super::{Appended, StoreError, StoreResult};
use crate::domain::Receipt;

pub(super) use super::keys::model_key;

/// JSON bytes of a value.
pub(super) fn encode<T: Serialize>(value: &T) -> StoreResult<Vec<u8>> {
    serde_json::to_vec(value).map_err(|e| StoreError::Backend(e.to_string()))
}

/// A value from JSON bytes of `tree`.
pub(super) fn decode<T: DeserializeOwned>(tree: &'static str, bytes: &[u8]) -> StoreResult<T> {
    serde_json::from_slice(bytes).map_err(|e| StoreError::Corrupt {
        tree,
        reason: e.to_string(),
    })
}

/// The bytes of a domain value's record, after checking that they read back
/// into the same kind of value: what would not decode is refused here,
/// never found corrupt at the next start.
pub(super) fn record_bytes<R: Record>(
    tree: &'static str,
    key: &str,
    value: &R::Domain,
) -> StoreResult<Vec<u8>> {
    let bytes = encode(&R::of(value))?;
    decode::<R>(tree, &bytes)
        .and_then(|r| {
            r.parse()
                .map_err(|reason| StoreError::Corrupt { tree, reason })
        })
        .map_err(|e| StoreError::Unwritable {
            tree,
            key: key.to_string(),
            reason: e.to_string(),
        })?;
    Ok(bytes)
}

/// A record's domain value; a record that does not decode is held in
/// `quarantine` and reported as corrupt.
pub(super) fn parse_record<R: Record>(
    quarantine: &Quarantine,
    tree: &'static str,
    key: &str,
    bytes: &[u8],
) -> StoreResult<R::Domain> {
    let parsed = decode::<R>(tree, bytes).and_then(|r| {
        r.parse()
            .map_err(|reason| StoreError::Corrupt { tree, reason })
    });
    if let Err(StoreError::Corrupt { reason, .. }) = &parsed {
        quarantine.hold(tree, key, reason);
    }
    parsed
}

/// Every record of a listing that decodes; the others are quarantined.
pub(super) fn parse_all<R: Record>(
    quarantine: &Quarantine,
    tree: &'static str,
    rows: impl IntoIterator<Item = (String, Vec<u8>)>,
) -> StoreResult<Vec<R::Domain>> {
    let mut out = Vec::new();
    for (key, bytes) in rows {
        match parse_record::<R>(quarantine, tree, &key, &bytes) {
            Ok(value) => out.push(value),
            Err(StoreError::Corrupt { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

/// The answer to a retried batch whose kept receipt has `digest` and told
/// the client `total`: that acknowledgement again, or a refusal if the key
/// named other samples.
pub(super) fn replayed(receipt: &Receipt, digest: &[u8], total: u64) -> StoreResult<Appended> {
    if digest == receipt.digest {
        Ok(Appended {
            total: total as usize,
            replayed: true,
        })
    } else {
        Err(StoreError::KeyReused(receipt.key.as_str().to_string()))
    }
}
