//! The conformance cases on samples, records, schema and counters.

use std::sync::Arc;

use super::{Backend, mission, sample};
use crate::domain::{DomainName, Mission, MissionName, ReferenceFit, SourceDomain};
use crate::samples::{Index, Sample};
use crate::store::{Store, StoreError};

/// Samples cross the 512-sample blocks: pages, the most recent samples and
/// positions are those of one sample per arrival.
pub(crate) fn pages_recent_samples_and_positions_cross_block_boundaries<B: Backend>() {
    let place = B::fresh("blocks");
    let store = place.open().unwrap();
    store.put_mission(&mission(1, "blocks")).unwrap();
    store.put_mission(&mission(2, "other")).unwrap();
    let pitch = |i: usize| i as f64 / 100.0;
    // Three batches: 700 (two blocks), 5, 900 (two blocks).
    let mut all = 0;
    for n in [700, 5, 900] {
        let batch: Vec<Sample> = (all..all + n).map(|i| sample("m1", pitch(i))).collect();
        all += n;
        let appended = store.append_mission_samples("m1", &batch, None).unwrap();
        assert_eq!(appended.total, all);
    }
    store
        .append_mission_samples("m2", &[sample("m2", 1.0)], None)
        .unwrap();
    assert_eq!(store.mission_sample_count("m1").unwrap(), 1605);
    let recent = store.recent_mission_samples("m1", 600).unwrap();
    let want: Vec<f64> = (1005..1605).map(pitch).collect();
    assert_eq!(recent.iter().map(|s| s.pitch_deg).collect::<Vec<_>>(), want);
    assert_eq!(
        store.recent_mission_samples("m1", 5000).unwrap().len(),
        1605
    );
    // Paging from the start to the end, 333 at a time, sees each once.
    let (mut seen, mut cursor) = (Vec::new(), None);
    loop {
        let page = store.mission_samples_page("m1", cursor, 333).unwrap();
        if page.is_empty() {
            break;
        }
        cursor = page.last().map(|(c, _)| *c);
        seen.extend(page.into_iter().map(|(c, s)| (c, s.pitch_deg)));
    }
    let want: Vec<(u64, f64)> = (0..1605).map(|i| (i as u64, pitch(i))).collect();
    assert_eq!(seen, want);
    let page = store.mission_samples_page("m1", Some(1022), 3).unwrap();
    let got: Vec<u64> = page.into_iter().map(|(c, _)| c).collect();
    assert_eq!(got, vec![1023, 1024, 1025]);
    let domain: Vec<Sample> = (0..1200).map(|i| sample("d", pitch(i))).collect();
    store.append_domain_samples("d", &domain, 4, None).unwrap();
    let from: Vec<f64> = store
        .domain_samples_from("d", 1100)
        .unwrap()
        .iter()
        .map(|s| s.pitch_deg)
        .collect();
    assert_eq!(from, (1100..1200).map(pitch).collect::<Vec<_>>());
    assert!(store.delete_domain("d").unwrap());
    assert_eq!(store.domain_sample_count("d").unwrap(), 0);
}

/// A one-sample exact reference GPR of `domain`.
pub(crate) fn reference(domain: &str) -> ReferenceFit {
    use travd_engine::export::{DataExport, GpDataExport, GpExport};
    ReferenceFit {
        domain: DomainName::parse("domain", domain).unwrap(),
        index: Index::Slip,
        data_version: 1,
        fitted_at: 0.0,
        model: GpExport {
            hyperparameters: travd_engine::kernels::kernel::Kernel::from_log_params(
                travd_engine::kernels::kernel::KernelKind::SquaredExponential,
                1,
                &[0.0, 1.0],
            ),
            noise_variance: 0.1,
            normalization: travd_engine::base::data::Normalization {
                mean: 0.0,
                std: 1.0,
            },
            log_marginal_likelihood: -1.0,
            noise_growth: Some(travd_engine::gp::noise_growth::NoiseGrowth::from_rates(
                vec![0.05],
            )),
            data: GpDataExport::Data(DataExport {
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

/// Arrival order per owner (one owner's name a prefix of another's), data
/// versions moved by appends, references deleted with their domain, all
/// kept across a reopen.
pub(crate) fn samples_keep_arrival_order_per_owner_and_survive_reopen<B: Backend>() {
    let place = B::fresh("order");
    {
        let store = place.open().unwrap();
        assert_eq!(B::schema_version(&store), B::current_version());
        let a: Vec<Sample> = (0..5).map(|i| sample("a", i as f64)).collect();
        assert_eq!(
            store.append_domain_samples("a", &a, 1, None).unwrap().total,
            5
        );
        let ab = store.append_domain_samples("ab", &[sample("ab", 9.0)], 2, None);
        assert_eq!(ab.unwrap().total, 1);
        let a2 = store.append_domain_samples("a", &[sample("a", 7.0)], 3, None);
        assert_eq!(a2.unwrap().total, 6);
        store.flush().unwrap();
    }
    let store = place.open().unwrap();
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
    let named: Vec<String> = store
        .domains()
        .unwrap()
        .iter()
        .map(|d| format!("{}@{}", d.name, d.data_version))
        .collect();
    assert_eq!(named, ["a@3", "ab@2"]);
    store
        .put_domain(&SourceDomain {
            name: DomainName::parse("name", "a").unwrap(),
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
    assert!(!store.delete_domain("a").unwrap(), "deleted once");
    assert_eq!(store.reference("a", Index::Slip).unwrap(), None);
    assert!(store.reference("ab", Index::Slip).unwrap().is_some());
    assert!(store.domain_samples("a").unwrap().is_empty());
    assert_eq!(
        store.domain_samples("ab").unwrap().len(),
        1,
        "a prefix of another domain is untouched"
    );
}

/// A store written by a newer travd is refused, never opened; one at
/// version 0 is migrated to the current version.
pub(crate) fn newer_store_is_refused_and_v0_is_migrated<B: Backend>() {
    let place = B::fresh("version");
    {
        let store = place.open().unwrap();
        B::force_schema_version(&store, B::current_version() + 1);
    }
    let newer = B::current_version() + 1;
    assert!(
        matches!(place.open(), Err(StoreError::TooNew { found, .. }) if found == newer),
        "a newer schema is refused"
    );
    let place0 = B::fresh("v0");
    {
        let store = place0.open().unwrap();
        B::force_schema_version(&store, 0);
    }
    let store = place0.open().unwrap();
    assert_eq!(B::schema_version(&store), B::current_version());
}

/// A value that would not read back is refused and nothing is written.
pub(crate) fn a_value_that_would_not_read_back_is_refused_and_nothing_written<B: Backend>() {
    let place = B::fresh("unwritable");
    let store = place.open().unwrap();
    // JSON has no NaN: serde writes null, which does not read back as f64.
    let bad = ReferenceFit {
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
    assert!(store.quarantined().is_empty());
}

/// A record that does not decode is skipped by listings, reported as
/// corrupt when asked for, held in quarantine, and released when rewritten.
pub(crate) fn an_undecodable_record_is_quarantined_and_released_when_rewritten<B: Backend>() {
    let place = B::fresh("quarantine");
    let store = place.open().unwrap();
    store.put_mission(&mission(1, "whole")).unwrap();
    B::put_raw(&store, "missions", "m2", b"{\"id\": \"m2\", \"na");
    let listed: Vec<String> = store
        .missions()
        .unwrap()
        .iter()
        .map(|m| m.id.to_string())
        .collect();
    assert_eq!(listed, ["m1"]);
    assert!(matches!(
        store.mission("m2"),
        Err(StoreError::Corrupt {
            tree: "missions",
            ..
        })
    ));
    let held = store.quarantined();
    assert_eq!(held.len(), 1);
    assert_eq!((held[0].tree, held[0].key.as_str()), ("missions", "m2"));
    store.put_mission(&mission(2, "mended")).unwrap();
    assert!(store.quarantined().is_empty());
    assert_eq!(store.missions().unwrap().len(), 2);
}

/// Appends from several threads (for a server backend: several
/// connections) to one owner: each gets a distinct total, and every sample
/// is stored once.
pub(crate) fn concurrent_appends_to_one_owner_get_distinct_totals_and_lose_nothing<B: Backend>() {
    let place = B::fresh("concurrent");
    let store = Arc::new(place.open().unwrap());
    store.put_mission(&mission(1, "concurrent")).unwrap();
    let (threads, batches, size) = (4, 25, 3);
    let handles: Vec<_> = (0..threads)
        .map(|t| {
            let store = store.clone();
            std::thread::spawn(move || {
                (0..batches)
                    .map(|b| {
                        let pitch = f64::from(t * 1000 + b);
                        let batch = vec![sample("m1", pitch); size];
                        store
                            .append_mission_samples("m1", &batch, None)
                            .unwrap()
                            .total
                    })
                    .collect::<Vec<usize>>()
            })
        })
        .collect();
    let mut totals: Vec<usize> = handles
        .into_iter()
        .flat_map(|h| h.join().unwrap())
        .collect();
    totals.sort_unstable();
    let n = (threads * batches) as usize;
    assert_eq!(totals, (1..=n).map(|i| i * size).collect::<Vec<_>>());
    let stored = store.mission_samples("m1").unwrap();
    assert_eq!(stored.len(), n * size);
    // Each batch's samples lie together, in the order its thread sent them.
    for t in 0..threads {
        let mine: Vec<f64> = stored
            .iter()
            .map(|s| s.pitch_deg)
            .filter(|p| (*p / 1000.0).floor() == f64::from(t))
            .collect();
        let want: Vec<f64> = (0..batches)
            .flat_map(|b| std::iter::repeat_n(f64::from(t * 1000 + b), size))
            .collect();
        assert_eq!(mine, want);
    }
}

/// Mission numbers count from 1, go on past missions numbered before the
/// counter, survive a reopen and are never shared by concurrent callers.
pub(crate) fn mission_numbers_count_from_one_and_go_on_past_older_missions<B: Backend>() {
    let fresh_place = B::fresh("numbers-fresh");
    let fresh = fresh_place.open().unwrap();
    // Ids taken for other things do not move the mission count.
    fresh.next_id().unwrap();
    let numbers: Vec<u64> = (0..3)
        .map(|_| fresh.next_mission_number().unwrap())
        .collect();
    assert_eq!(numbers, [1, 2, 3]);

    // A store whose missions took numbers from the shared id sequence.
    let place = B::fresh("numbers-older");
    let older = place.open().unwrap();
    older.put_mission(&mission(1578, "old")).unwrap();
    assert_eq!(older.next_mission_number().unwrap(), 1579);
    drop(older);
    let reopened = place.open().unwrap();
    assert_eq!(
        reopened.next_mission_number().unwrap(),
        1580,
        "kept across a reopen"
    );

    let all = sorted_from_threads(Arc::new(fresh), 4, 50, |s| s.next_mission_number().unwrap());
    assert_eq!(all, (4..204).collect::<Vec<u64>>());
}

/// What `threads` threads get from `calls` calls each of `call` on one
/// store at once, sorted.
fn sorted_from_threads<S: Send + Sync + 'static>(
    store: Arc<S>,
    threads: usize,
    calls: usize,
    call: fn(&S) -> u64,
) -> Vec<u64> {
    let handles: Vec<_> = (0..threads)
        .map(|_| {
            let store = store.clone();
            std::thread::spawn(move || (0..calls).map(|_| call(&store)).collect::<Vec<_>>())
        })
        .collect();
    let mut all: Vec<u64> = handles
        .into_iter()
        .flat_map(|h| h.join().unwrap())
        .collect();
    all.sort_unstable();
    all
}

/// Ids increase call by call, and concurrent callers never share one.
pub(crate) fn ids_are_unique_and_increasing<B: Backend>() {
    let place = B::fresh("ids");
    let store = Arc::new(place.open().unwrap());
    let first: Vec<u64> = (0..5).map(|_| store.next_id().unwrap()).collect();
    assert!(first.windows(2).all(|w| w[0] < w[1]), "{first:?}");
    let mut all = sorted_from_threads(store, 3, 40, |s| s.next_id().unwrap());
    all.dedup();
    assert_eq!(all.len(), 120);
    assert!(all[0] > first[4], "later ids follow earlier ones");
}

/// A mission model of `mission` at `version` with an empty mixture: the
/// store keeps it as bytes and never rebuilds it.
pub(crate) fn model_record(mission: &Mission, version: u64) -> crate::domain::MissionModel {
    use travd_engine::export::{ModelExport, SearchExport};
    crate::domain::MissionModel {
        mission: mission.id.clone(),
        index: Index::Slip,
        version,
        trained_on: 3,
        source_versions: [("d".to_string(), 1)].into(),
        export: ModelExport {
            index: "slip".into(),
            kernel: travd_engine::kernels::kernel::KernelKind::SquaredExponential,
            features: vec!["pitch_deg".into()],
            method: "marginal_open".into(),
            sigma_t: 0.1,
            lambda_threshold: 0.8,
            objective: -1.0,
            seed: 0,
            search: SearchExport {
                lambda_candidates: 1,
                sigma_grid: vec![0.1],
                folds: 2,
                full_search_samples: 3,
            },
            components: vec![],
            dissimilar_weight: 0.0,
            grown_noise_weight: 0.0,
            n_target: 3,
            training_data: None,
        },
        history: vec![],
    }
}

/// Deleting a mission removes its record, samples, count, receipts and
/// models at once, and nothing of a mission whose id extends its id
/// (`m1`, `m10`); from then on its appends, model writes and updates are
/// refused, and a second deletion finds nothing.
pub(crate) fn a_deleted_mission_leaves_nothing_and_takes_no_more_writes<B: Backend>() {
    use crate::domain::{Batch, BatchKey, Owner, Receipt};
    let place = B::fresh("delete_mission");
    let store = place.open().unwrap();
    let (gone, kept) = (mission(1, "gone"), mission(10, "kept"));
    let keyed = |owner: &str, pitch: f64| {
        let batch = Batch::parse(Owner::Mission(owner), vec![sample(owner, pitch)]).unwrap();
        let key = BatchKey::parse("k", "rover/1").unwrap().unwrap();
        (Receipt::of(key, batch.samples()), batch)
    };
    for m in [&gone, &kept] {
        store.put_mission(m).unwrap();
        let id = m.id.as_str();
        let batch: Vec<Sample> = (0..600).map(|i| sample(id, f64::from(i) / 30.0)).collect();
        store.append_mission_samples(id, &batch, None).unwrap();
        let (receipt, one) = keyed(id, 1.0);
        store
            .append_mission_samples(id, one.samples(), Some(&receipt))
            .unwrap();
        store.put_mission_model(&model_record(m, 1), None).unwrap();
    }
    assert!(store.delete_mission("m1").unwrap());
    store.flush().unwrap();
    drop(store);
    let store = place.open().unwrap();
    assert_eq!(store.mission("m1").unwrap(), None);
    assert_eq!(store.mission_sample_count("m1").unwrap(), 0);
    assert!(store.mission_samples("m1").unwrap().is_empty());
    assert!(
        store
            .mission_samples_page("m1", None, 10)
            .unwrap()
            .is_empty()
    );
    assert_eq!(store.mission_model("m1", Index::Slip).unwrap(), None);
    assert_eq!(store.newest_model_version("m1", Index::Slip).unwrap(), None);
    let ids: Vec<String> = store
        .missions()
        .unwrap()
        .iter()
        .map(|m| m.id.to_string())
        .collect();
    assert_eq!(ids, ["m10"]);
    let models: Vec<String> = store
        .mission_models()
        .unwrap()
        .iter()
        .map(|m| m.mission.to_string())
        .collect();
    assert_eq!(models, ["m10"]);
    // The neighbour is whole, its retried batch still answered from its
    // receipt.
    assert_eq!(store.mission_sample_count("m10").unwrap(), 601);
    let (receipt, one) = keyed("m10", 1.0);
    let again = store
        .append_mission_samples("m10", one.samples(), Some(&receipt))
        .unwrap();
    assert_eq!((again.total, again.replayed), (601, true));
    // Writes for the deleted mission are refused, nothing stored.
    let (receipt, one) = keyed("m1", 1.0);
    for refused in [
        store
            .append_mission_samples("m1", one.samples(), Some(&receipt))
            .map(|_| ()),
        store.put_mission_model(&model_record(&gone, 2), None),
        store.update_mission(&gone),
    ] {
        assert!(
            matches!(&refused, Err(StoreError::NoMission(id)) if id == "m1"),
            "{refused:?}"
        );
    }
    assert_eq!(store.mission_sample_count("m1").unwrap(), 0);
    assert_eq!(store.mission("m1").unwrap(), None);
    assert!(!store.delete_mission("m1").unwrap());
    // An update replaces the record of a mission that is there.
    let renamed = Mission {
        name: MissionName::parse("name", "renamed").unwrap(),
        ..kept.clone()
    };
    store.update_mission(&renamed).unwrap();
    assert_eq!(store.mission("m10").unwrap(), Some(renamed));
}
