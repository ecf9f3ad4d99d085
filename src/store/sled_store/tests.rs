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

/// A backup restores into a store that reads as the original, is migrated
/// from an older schema on the way, and is refused from a newer one or
/// into a directory that holds something.
#[test]
fn a_snapshot_restores_as_the_store_it_was_and_a_newer_schema_is_refused() {
    let original = temp_dir("snap-original");
    let store = SledStore::open(original.path()).unwrap();
    store
        .put_mission(&crate::store::conformance::mission(1, "kept"))
        .unwrap();
    let batch: Vec<Sample> = (0..700).map(|i| sample("m1", i as f64 / 100.0)).collect();
    store.append_mission_samples("m1", &batch, None).unwrap();
    let backups = temp_dir("snap-backups");
    let taken = |store: &SledStore, name: &str| {
        let dir = backups.path().join(name);
        let (reader, mut writer) = std::io::pipe().unwrap();
        let manifest = std::thread::scope(|s| {
            let taking = s.spawn(move || store.snapshot(&mut writer));
            let manifest = crate::store::backup::write_backup_dir(&dir, reader).unwrap();
            taking.join().unwrap().unwrap();
            manifest
        });
        (dir, manifest)
    };
    let (dir, manifest) = taken(&store, "current");
    assert_eq!(manifest.header.schema_version, current_version());
    let restored_dir = backups.path().join("restored");
    SledStore::restore(&dir, &restored_dir).unwrap();
    let restored = SledStore::open(&restored_dir).unwrap();
    assert_eq!(restored.mission_samples("m1").unwrap(), batch);
    assert_eq!(restored.mission_sample_count("m1").unwrap(), 700);
    assert_eq!(
        restored.mission("m1").unwrap().map(|m| m.name),
        store.mission("m1").unwrap().map(|m| m.name)
    );
    let again = SledStore::restore(&dir, &restored_dir).unwrap_err();
    assert!(again.to_string().contains("not empty"), "{again}");

    // An older schema is migrated by the restore's first open.
    store.force_schema_version(2).unwrap();
    let (older, manifest) = taken(&store, "older");
    assert_eq!(manifest.header.schema_version, 2);
    let migrated_dir = backups.path().join("migrated");
    SledStore::restore(&older, &migrated_dir).unwrap();
    assert_eq!(
        SledStore::open(&migrated_dir)
            .unwrap()
            .schema_version()
            .unwrap(),
        current_version()
    );
    // A newer one is refused, and leaves nothing behind.
    store.force_schema_version(current_version() + 1).unwrap();
    let (newer, _) = taken(&store, "newer");
    let refused_dir = backups.path().join("refused");
    let e = SledStore::restore(&newer, &refused_dir).unwrap_err();
    assert!(matches!(e, StoreError::TooNew { .. }), "{e:?}");
    assert!(!refused_dir.exists());
}
