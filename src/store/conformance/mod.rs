//! One test suite, every backend: what the service relies on from a
//! [`Store`], written once against [`Backend`] and instantiated for sled
//! (run by `cargo test`) and PostgreSQL (run by `tests/postgres/run.sh`,
//! which starts a throw-away cluster) by [`conformance_tests!`].

mod cases;
mod maps;
mod receipts;

pub(crate) use cases::*;
pub(crate) use maps::*;
pub(crate) use receipts::*;

use crate::samples::Sample;
use crate::store::{Store, StoreResult};

/// A place for one test's store, and the backend's own hooks.
pub(crate) trait Backend: Sized {
    /// The store.
    type Store: Store + 'static;
    /// A new, empty place named after the test.
    fn fresh(tag: &str) -> Self;
    /// Opens (again) the store at this place.
    fn open(&self) -> StoreResult<Self::Store>;
    /// The schema version the store records.
    fn schema_version(store: &Self::Store) -> u32;
    /// The newest schema the binary knows.
    fn current_version() -> u32;
    /// Writes a raw schema version.
    fn force_schema_version(store: &Self::Store, version: u32);
    /// Writes raw bytes as a record of `tree` (domains, missions).
    fn put_raw(store: &Self::Store, tree: &'static str, key: &str, bytes: &[u8]);
    /// How many receipts of domain `owner` the store holds.
    fn receipts_held(store: &Self::Store, owner: &str) -> u64;
}

/// A mission record numbered `id` (`m<id>`), modelling slip on pitch.
pub(crate) fn mission(id: u64, name: &str) -> crate::domain::Mission {
    crate::domain::Mission {
        id: crate::domain::MissionId::from_sequence(id),
        name: crate::domain::MissionName::parse("name", name).unwrap(),
        sources: vec![],
        default_sources: false,
        indices: [(crate::samples::Index::Slip, Default::default())].into(),
        features: vec![crate::samples::Feature::PitchDeg],
        seed: 0,
    }
}

/// A sample with slip and power that tells its pitch.
pub(crate) fn sample(domain: &str, pitch: f64) -> Sample {
    Sample {
        slip: Some(pitch / 30.0),
        power_w: Some(20.0 + pitch),
        rover: Some("r1".into()),
        ..Sample::at(domain, pitch)
    }
}

/// One `#[test]` per conformance case for `$backend`, each given the
/// attributes after it (`ignore` for a backend that needs a server).
macro_rules! conformance_tests {
    ($backend:ty $(, #[$attr:meta])*) => {
        conformance_tests!(@each $backend [$(#[$attr])*]
            pages_recent_samples_and_positions_cross_block_boundaries
            samples_keep_arrival_order_per_owner_and_survive_reopen
            newer_store_is_refused_and_v0_is_migrated
            a_value_that_would_not_read_back_is_refused_and_nothing_written
            an_undecodable_record_is_quarantined_and_released_when_rewritten
            concurrent_appends_to_one_owner_get_distinct_totals_and_lose_nothing
            a_keyed_batch_is_stored_once_survives_reopen_and_its_key_dies_with_its_domain
            only_the_most_recent_receipts_are_kept
            mission_numbers_count_from_one_and_go_on_past_older_missions
            ids_are_unique_and_increasing
            a_deleted_mission_leaves_nothing_and_takes_no_more_writes
            maps_read_back_exactly_are_replaced_listed_and_deleted
        );
    };
    (@each $backend:ty [$($attrs:tt)*] $case:ident $($rest:ident)*) => {
        #[test]
        $($attrs)*
        fn $case() {
            $crate::store::conformance::$case::<$backend>();
        }
        conformance_tests!(@each $backend [$($attrs)*] $($rest)*);
    };
    (@each $backend:ty [$($attrs:tt)*]) => {};
}
pub(crate) use conformance_tests;
