//! The keys of the store's records that more than one part of it builds.

use crate::samples::Index;

/// The key of an owner's per-index record (a reference GPR, a mission
/// model): `owner\0index`, the form quarantine reports name.
pub(super) fn model_key(owner: &str, index: Index) -> String {
    format!("{owner}\0{}", index.name())
}
