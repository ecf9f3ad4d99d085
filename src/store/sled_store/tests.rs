//! The sled store's own tests: blocks, reopen, locks, migration.

use super::*;
use crate::store::Store;

fn sample(domain: &str, pitch: f64) -> Sample {
    Sample {
        slip: Some(pitch / 30.0),
        power_w: Some(20.0 + pitch),
        rover: Some("r1".into()),
        ..Sample::at(domain, pitch)
    }
}

/// An empty directory for one test's store, removed when dropped.
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("travd-store-{tag}-"))
        .tempdir()
        .expect("creates a temporary directory")
}

#[test]
fn pages_recent_samples_and_positions_cross_block_boundaries() {
    let dir = temp_dir("blocks");
    let store = SledStore::open(dir.path()).unwrap();
    let pitch = |i: usize| i as f64 / 100.0;
    // Three batches: 700 (two blocks), 5, 900 (two blocks).
    let mut all = 0;
    for n in [700, 5, 900] {
        let batch: Vec<Sample> = (all..all + n).map(|i| sample("m", pitch(i))).collect();
        all += n;
        assert_eq!(
            store
                .append_mission_samples("m", &batch, None)
                .unwrap()
                .total,
            all
        );
    }
    store
        .append_mission_samples("m2", &[sample("m2", 1.0)], None)
        .unwrap();
    assert_eq!(store.mission_sample_count("m").unwrap(), 1605);
    let recent = store.recent_mission_samples("m", 600).unwrap();
    let want: Vec<f64> = (1005..1605).map(pitch).collect();
    assert_eq!(recent.iter().map(|s| s.pitch_deg).collect::<Vec<_>>(), want);
    assert_eq!(store.recent_mission_samples("m", 5000).unwrap().len(), 1605);
    // Paging from the start to the end, 333 at a time, sees each once.
    let (mut seen, mut cursor) = (Vec::new(), None);
    loop {
        let page = store.mission_samples_page("m", cursor, 333).unwrap();
        if page.is_empty() {
            break;
        }
        cursor = page.last().map(|(c, _)| *c);
        seen.extend(page.into_iter().map(|(c, s)| (c, s.pitch_deg)));
    }
    let want: Vec<(u64, f64)> = (0..1605).map(|i| (i as u64, pitch(i))).collect();
    assert_eq!(seen, want);
    let from: Vec<f64> = store
        .append_domain_samples(
            "d",
            &(0..1200).map(|i| sample("d", pitch(i))).collect::<Vec<_>>(),
            4,
            None,
        )
        .and_then(|_| store.domain_samples_from("d", 1100))
        .unwrap()
        .iter()
        .map(|s| s.pitch_deg)
        .collect();
    assert_eq!(from, (1100..1200).map(pitch).collect::<Vec<_>>());
    assert!(store.delete_domain("d").unwrap());
    assert_eq!(store.domain_sample_count("d").unwrap(), 0);
}

/// A one-sample exact reference GPR of `domain`.
fn reference(domain: &str) -> crate::domain::ReferenceFit {
    crate::domain::ReferenceFit {
        domain: crate::domain::DomainName::parse("domain", domain).unwrap(),
        index: Index::Slip,
        data_version: 1,
        fitted_at: 0.0,
        model: crate::engine::export::GpExport {
            hyperparameters: crate::engine::kernel::Kernel::from_log_params(
                crate::engine::KernelKind::SquaredExponential,
                1,
                &[0.0, 1.0],
            ),
            noise_variance: 0.1,
            normalization: crate::engine::data::Normalization {
                mean: 0.0,
                std: 1.0,
            },
            log_marginal_likelihood: -1.0,
            data: crate::engine::export::GpDataExport::Data(crate::engine::export::DataExport {
                x: vec![vec![1.0]],
                y: vec![0.5],
                anchor: vec![],
            }),
        },
        samples_seen: 1,
        fitted_on: 1,
        anchors: vec![],
    }
}

#[test]
fn samples_keep_arrival_order_per_owner_and_survive_reopen() {
    let dir = temp_dir("order");
    {
        let store = SledStore::open(dir.path()).unwrap();
        assert_eq!(store.schema_version().unwrap(), current_version());
        let a: Vec<Sample> = (0..5).map(|i| sample("a", i as f64)).collect();
        assert_eq!(
            store.append_domain_samples("a", &a, 1, None).unwrap().total,
            5
        );
        assert_eq!(
            store
                .append_domain_samples("ab", &[sample("ab", 9.0)], 2, None)
                .unwrap()
                .total,
            1
        );
        assert_eq!(
            store
                .append_domain_samples("a", &[sample("a", 7.0)], 3, None)
                .unwrap()
                .total,
            6
        );
        store.flush().unwrap();
    }
    let store = SledStore::open(dir.path()).unwrap();
    let pitches: Vec<f64> = store
        .domain_samples("a")
        .unwrap()
        .iter()
        .map(|s| s.pitch_deg)
        .collect();
    assert_eq!(pitches, vec![0.0, 1.0, 2.0, 3.0, 4.0, 7.0]);
    assert_eq!(store.domain_samples("ab").unwrap().len(), 1);
    assert_eq!(store.domain_sample_count("a").unwrap(), 6);
    let record = store.domain("a").unwrap().unwrap();
    assert_eq!(
        (record.data_version, record.description.as_str()),
        (3, ""),
        "appending made the record and moved its data version"
    );
    store
        .put_domain(&SourceDomain {
            name: crate::domain::DomainName::parse("name", "a").unwrap(),
            description: "d".into(),
            anchors: vec![],
            provenance: None,
            data_version: 1,
        })
        .unwrap();
    store.put_reference(&reference("a")).unwrap();
    store.put_reference(&reference("ab")).unwrap();
    assert_eq!(
        store.reference("a", Index::Slip).unwrap(),
        Some(reference("a"))
    );
    assert_eq!(store.reference("a", Index::Power).unwrap(), None);
    assert!(store.delete_domain("a").unwrap());
    assert_eq!(store.reference("a", Index::Slip).unwrap(), None);
    assert!(store.reference("ab", Index::Slip).unwrap().is_some());
    assert!(store.domain_samples("a").unwrap().is_empty());
    assert_eq!(
        store.domain_samples("ab").unwrap().len(),
        1,
        "a prefix of another domain is untouched"
    );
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
fn newer_store_is_refused_and_v0_is_migrated() {
    let dir = temp_dir("version");
    {
        let store = SledStore::open(dir.path()).unwrap();
        store.force_schema_version(current_version() + 1).unwrap();
    }
    assert!(
        matches!(SledStore::open(dir.path()), Err(StoreError::TooNew { found, .. }) if found == current_version() + 1)
    );
    let dir0 = temp_dir("v0");
    {
        let store = SledStore::open(dir0.path()).unwrap();
        store.force_schema_version(0).unwrap();
    }
    assert_eq!(
        SledStore::open(dir0.path())
            .unwrap()
            .schema_version()
            .unwrap(),
        current_version()
    );
}

#[test]
fn a_value_that_would_not_read_back_is_refused_and_nothing_written() {
    let dir = temp_dir("unwritable");
    let store = SledStore::open(dir.path()).unwrap();
    // JSON has no NaN: serde writes null, which does not read back as f64.
    let bad = crate::domain::ReferenceFit {
        fitted_at: f64::NAN,
        ..reference("a")
    };
    match store.put_reference(&bad) {
        Err(StoreError::Unwritable { tree, key, .. }) => {
            assert_eq!((tree, key.as_str()), ("domain_models", "a\0slip"));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(store.reference("a", Index::Slip).unwrap(), None);
    assert!(store.quarantined_records().is_empty());
}

#[test]
fn a_keyed_batch_is_stored_once_survives_reopen_and_its_key_dies_with_its_domain() {
    use crate::domain::{Batch, BatchKey, Owner, Receipt};
    let dir = temp_dir("receipts");
    let keyed = |pitch: f64| {
        let s = Sample {
            slip: Some(0.1),
            ..Sample::at("", pitch)
        };
        let batch = Batch::parse(Owner::Mission("m"), vec![s]).unwrap();
        let key = BatchKey::parse("k", "rover-1/7").unwrap().unwrap();
        (Receipt::of(key, &batch), batch)
    };
    let (receipt, batch) = keyed(5.0);
    {
        let store = SledStore::open(dir.path()).unwrap();
        let first = store
            .append_mission_samples("m", batch.samples(), Some(&receipt))
            .unwrap();
        assert_eq!((first.total, first.replayed), (1, false));
        store
            .append_mission_samples("m", batch.samples(), None)
            .unwrap();
        store.flush().unwrap();
    }
    let store = SledStore::open(dir.path()).unwrap();
    let again = store
        .append_mission_samples("m", batch.samples(), Some(&receipt))
        .unwrap();
    assert_eq!(
        (again.total, again.replayed),
        (1, true),
        "the first answer, again"
    );
    assert_eq!(store.mission_sample_count("m").unwrap(), 2);
    let (other, other_batch) = keyed(6.0);
    let e = store
        .append_mission_samples("m", other_batch.samples(), Some(&other))
        .unwrap_err();
    assert!(matches!(e, StoreError::KeyReused(_)), "{e}");
    assert_eq!(
        store.mission_sample_count("m").unwrap(),
        2,
        "nothing stored"
    );
    // A domain's receipts go with it: the key is free for the next one.
    store
        .append_domain_samples("d", batch.samples(), 1, Some(&receipt))
        .unwrap();
    assert!(store.delete_domain("d").unwrap());
    let fresh = store
        .append_domain_samples("d", other_batch.samples(), 2, Some(&other))
        .unwrap();
    assert_eq!((fresh.total, fresh.replayed), (1, false));
}

#[test]
fn only_the_most_recent_receipts_are_kept_so_keys_stop_growing_with_keyed_batches() {
    use crate::domain::{Batch, BatchKey, Owner, RECEIPTS_KEPT, Receipt};
    let dir = temp_dir("receipts-kept");
    let store = SledStore::open(dir.path()).unwrap();
    let keyed = |n: u64| {
        let s = Sample {
            slip: Some(0.1),
            ..Sample::at("", n as f64 / 1000.0)
        };
        let batch = Batch::parse(Owner::Domain("d"), vec![s]).unwrap();
        let key = BatchKey::parse("k", &format!("rover-1/{n}"))
            .unwrap()
            .unwrap();
        (Receipt::of(key, &batch), batch)
    };
    let extra = 3;
    for n in 0..RECEIPTS_KEPT + extra {
        let (receipt, batch) = keyed(n);
        let appended = store
            .append_domain_samples("d", batch.samples(), n + 1, Some(&receipt))
            .unwrap();
        assert_eq!((appended.total as u64, appended.replayed), (n + 1, false));
    }
    let tree = store.tree(DOMAIN_SAMPLES).unwrap();
    let count = |prefix: Vec<u8>| tree.scan_prefix(prefix).count() as u64;
    use crate::store::blocks::{receipt_order_prefix, receipt_prefix};
    assert_eq!(count(receipt_prefix("d")), RECEIPTS_KEPT);
    assert_eq!(count(receipt_order_prefix("d")), RECEIPTS_KEPT);
    let total = RECEIPTS_KEPT + extra;
    // The oldest still kept is recognised with the answer it had.
    let (receipt, batch) = keyed(extra);
    let again = store
        .append_domain_samples("d", batch.samples(), total + 1, Some(&receipt))
        .unwrap();
    assert_eq!((again.total as u64, again.replayed), (extra + 1, true));
    // The last one forgotten is stored as new.
    let (receipt, batch) = keyed(extra - 1);
    let anew = store
        .append_domain_samples("d", batch.samples(), total + 1, Some(&receipt))
        .unwrap();
    assert_eq!((anew.total as u64, anew.replayed), (total + 1, false));
    assert_eq!(count(receipt_prefix("d")), RECEIPTS_KEPT);
    // A deleted domain leaves none of its receipt keys behind.
    assert!(store.delete_domain("d").unwrap());
    assert_eq!(count(b"d".to_vec()), 0);
}

#[test]
fn small_batches_fill_the_last_block_so_keys_grow_with_samples_not_batches() {
    let dir = temp_dir("coalesce");
    let store = SledStore::open(dir.path()).unwrap();
    let pitch = |i: usize| i as f64 / 1000.0;
    // 300 batches of 5: 1,500 samples, which fit in three blocks of 512.
    for b in 0..300 {
        let batch: Vec<Sample> = (b * 5..b * 5 + 5).map(|i| sample("m", pitch(i))).collect();
        assert_eq!(
            store
                .append_mission_samples("m", &batch, None)
                .unwrap()
                .total,
            b * 5 + 5
        );
    }
    let blocks = store
        .tree(MISSION_SAMPLES)
        .unwrap()
        .scan_prefix(crate::store::blocks::owner_prefix("m"))
        .count();
    assert_eq!(blocks, 3);
    // Order, positions and paging are those of one sample per arrival.
    let all: Vec<f64> = store
        .mission_samples("m")
        .unwrap()
        .iter()
        .map(|s| s.pitch_deg)
        .collect();
    assert_eq!(all, (0..1500).map(pitch).collect::<Vec<_>>());
    let page = store.mission_samples_page("m", Some(1022), 3).unwrap();
    let got: Vec<(u64, f64)> = page.into_iter().map(|(c, s)| (c, s.pitch_deg)).collect();
    assert_eq!(
        got,
        vec![
            (1023, pitch(1023)),
            (1024, pitch(1024)),
            (1025, pitch(1025))
        ]
    );
    let recent = store.recent_mission_samples("m", 4).unwrap();
    assert_eq!(
        recent.iter().map(|s| s.pitch_deg).collect::<Vec<_>>(),
        (1496..1500).map(pitch).collect::<Vec<_>>()
    );
}

#[test]
fn mission_numbers_count_from_one_and_go_on_past_older_missions() {
    let fresh_dir = temp_dir("numbers-fresh");
    let fresh = SledStore::open(fresh_dir.path()).unwrap();
    // Ids taken for other things do not move the mission count.
    fresh.next_id().unwrap();
    let numbers: Vec<u64> = (0..3)
        .map(|_| fresh.next_mission_number().unwrap())
        .collect();
    assert_eq!(numbers, [1, 2, 3]);

    // A store whose missions took numbers from the shared id sequence.
    let dir = temp_dir("numbers-older");
    let older = SledStore::open(dir.path()).unwrap();
    let mission = crate::domain::Mission {
        id: crate::domain::MissionId::from_sequence(1578),
        name: crate::domain::MissionName::parse("name", "old").unwrap(),
        sources: vec![],
        indices: [(Index::Slip, Default::default())].into(),
        features: vec![crate::samples::Feature::PitchDeg],
        seed: 0,
    };
    older.put_mission(&mission).unwrap();
    assert_eq!(older.next_mission_number().unwrap(), 1579);
    drop(older);
    let reopened = SledStore::open(dir.path()).unwrap();
    assert_eq!(
        reopened.next_mission_number().unwrap(),
        1580,
        "kept across a reopen"
    );

    // Concurrent callers never get the same number.
    let shared = std::sync::Arc::new(fresh);
    let handles: Vec<_> = (0..4)
        .map(|_| {
            let store = shared.clone();
            std::thread::spawn(move || {
                (0..50)
                    .map(|_| store.next_mission_number().unwrap())
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    let mut all: Vec<u64> = handles
        .into_iter()
        .flat_map(|h| h.join().unwrap())
        .collect();
    all.sort_unstable();
    assert_eq!(all, (4..204).collect::<Vec<u64>>());
}
