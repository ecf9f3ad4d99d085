//! The sled store's tests: the conformance suite every backend passes,
//! then what is sled's own (its lock, its blocks).

use super::*;
use crate::store::Store;
use crate::store::blocks::{receipt_order_prefix, receipt_prefix};
use crate::store::conformance::{Backend, conformance_tests, sample};

/// A sled store's place: a temporary directory.
struct SledPlace(tempfile::TempDir);

impl Backend for SledPlace {
    type Store = SledStore;
    fn fresh(tag: &str) -> Self {
        Self(temp_dir(tag))
    }
    fn open(&self) -> StoreResult<SledStore> {
        SledStore::open(self.0.path())
    }
    fn schema_version(store: &SledStore) -> u32 {
        store.schema_version().unwrap()
    }
    fn current_version() -> u32 {
        current_version()
    }
    fn force_schema_version(store: &SledStore, version: u32) {
        store.force_schema_version(version).unwrap();
    }
    fn put_raw(store: &SledStore, tree: &'static str, key: &str, bytes: &[u8]) {
        store.put_raw_for_tests(tree, key, bytes).unwrap();
    }
    fn receipts_held(store: &SledStore, owner: &str) -> u64 {
        let tree = store.tree(DOMAIN_SAMPLES).unwrap();
        let count = |prefix: Vec<u8>| tree.scan_prefix(prefix).count() as u64;
        let held = count(receipt_prefix(owner));
        assert_eq!(
            count(receipt_order_prefix(owner)),
            held,
            "one order key a receipt"
        );
        held
    }
}

conformance_tests!(SledPlace);

/// An empty directory for one test's store, removed when dropped.
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("travd-store-{tag}-"))
        .tempdir()
        .expect("creates a temporary directory")
}

#[test]
fn a_store_in_use_is_refused_with_a_clear_error() {
    let dir = temp_dir("locked");
    let _held = SledStore::open(dir.path()).unwrap();
    assert!(matches!(
        SledStore::open(dir.path()),
        Err(StoreError::Locked(_))
    ));
}

#[test]
fn small_batches_fill_the_last_block_so_keys_grow_with_samples_not_batches() {
    let dir = temp_dir("coalesce");
    let store = SledStore::open(dir.path()).unwrap();
    store
        .put_mission(&crate::store::conformance::mission(1, "coalesce"))
        .unwrap();
    let pitch = |i: usize| i as f64 / 1000.0;
    // 300 batches of 5: 1,500 samples, which fit in three blocks of 512.
    for b in 0..300 {
        let batch: Vec<Sample> = (b * 5..b * 5 + 5).map(|i| sample("m1", pitch(i))).collect();
        assert_eq!(
            store
                .append_mission_samples("m1", &batch, None)
                .unwrap()
                .total,
            b * 5 + 5
        );
    }
    let blocks = store
        .tree(MISSION_SAMPLES)
        .unwrap()
        .scan_prefix(crate::store::blocks::owner_prefix("m1"))
        .count();
    assert_eq!(blocks, 3);
    // Order, positions and paging are those of one sample per arrival.
    let all: Vec<f64> = store
        .mission_samples("m1")
        .unwrap()
        .iter()
        .map(|s| s.pitch_deg)
        .collect();
    assert_eq!(all, (0..1500).map(pitch).collect::<Vec<_>>());
    let page = store.mission_samples_page("m1", Some(1022), 3).unwrap();
    let got: Vec<(u64, f64)> = page.into_iter().map(|(c, s)| (c, s.pitch_deg)).collect();
    assert_eq!(
        got,
        vec![
            (1023, pitch(1023)),
            (1024, pitch(1024)),
            (1025, pitch(1025))
        ]
    );
    let recent = store.recent_mission_samples("m1", 4).unwrap();
    assert_eq!(
        recent.iter().map(|s| s.pitch_deg).collect::<Vec<_>>(),
        (1496..1500).map(pitch).collect::<Vec<_>>()
    );
}
