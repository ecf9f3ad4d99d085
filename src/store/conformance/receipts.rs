//! The conformance cases on idempotency receipts.

use super::Backend;
use crate::domain::{Batch, BatchKey, Owner, RECEIPTS_KEPT, Receipt};
use crate::samples::Sample;
use crate::store::{Store, StoreError};

/// A one-sample batch of `owner` at `pitch` under batch key `key`.
fn keyed(owner: Owner<'_>, key: &str, pitch: f64) -> (Receipt, Batch) {
    let s = Sample {
        slip: Some(0.1),
        ..Sample::at("", pitch)
    };
    let batch = Batch::parse(owner, vec![s]).unwrap();
    let key = BatchKey::parse("k", key).unwrap().unwrap();
    (Receipt::of(key, batch.samples()), batch)
}

/// A keyed batch is stored once (its retry answered as the first time,
/// after a reopen too), a different batch under its key refused with
/// nothing stored, and a domain's keys deleted with it.
pub(crate) fn a_keyed_batch_is_stored_once_survives_reopen_and_its_key_dies_with_its_domain<
    B: Backend,
>() {
    let place = B::fresh("receipts");
    let (receipt, batch) = keyed(Owner::Mission("m1"), "rover-1/7", 5.0);
    {
        let store = place.open().unwrap();
        store.put_mission(&super::mission(1, "receipts")).unwrap();
        let first = store
            .append_mission_samples("m1", batch.samples(), Some(&receipt))
            .unwrap();
        assert_eq!((first.total, first.replayed), (1, false));
        store
            .append_mission_samples("m1", batch.samples(), None)
            .unwrap();
        store.flush().unwrap();
    }
    let store = place.open().unwrap();
    let again = store
        .append_mission_samples("m1", batch.samples(), Some(&receipt))
        .unwrap();
    assert_eq!(
        (again.total, again.replayed),
        (1, true),
        "the first answer, again"
    );
    assert_eq!(store.mission_sample_count("m1").unwrap(), 2);
    let (other, other_batch) = keyed(Owner::Mission("m1"), "rover-1/7", 6.0);
    let e = store
        .append_mission_samples("m1", other_batch.samples(), Some(&other))
        .unwrap_err();
    assert!(matches!(e, StoreError::KeyReused(_)), "{e}");
    assert_eq!(
        store.mission_sample_count("m1").unwrap(),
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

/// Only the owner's most recent [`RECEIPTS_KEPT`] receipts are held: the
/// oldest still held is recognised, the last one forgotten is stored anew,
/// and a deleted domain holds none.
pub(crate) fn only_the_most_recent_receipts_are_kept<B: Backend>() {
    let place = B::fresh("receipts-kept");
    let store = place.open().unwrap();
    let nth = |n: u64| {
        keyed(
            Owner::Domain("d"),
            &format!("rover-1/{n}"),
            n as f64 / 1000.0,
        )
    };
    let extra = 3;
    for n in 0..RECEIPTS_KEPT + extra {
        let (receipt, batch) = nth(n);
        let appended = store
            .append_domain_samples("d", batch.samples(), n + 1, Some(&receipt))
            .unwrap();
        assert_eq!((appended.total as u64, appended.replayed), (n + 1, false));
    }
    assert_eq!(B::receipts_held(&store, "d"), RECEIPTS_KEPT);
    let total = RECEIPTS_KEPT + extra;
    let (receipt, batch) = nth(extra);
    let again = store
        .append_domain_samples("d", batch.samples(), total + 1, Some(&receipt))
        .unwrap();
    assert_eq!((again.total as u64, again.replayed), (extra + 1, true));
    let (receipt, batch) = nth(extra - 1);
    let anew = store
        .append_domain_samples("d", batch.samples(), total + 1, Some(&receipt))
        .unwrap();
    assert_eq!((anew.total as u64, anew.replayed), (total + 1, false));
    assert_eq!(B::receipts_held(&store, "d"), RECEIPTS_KEPT);
    assert!(store.delete_domain("d").unwrap());
    assert_eq!(B::receipts_held(&store, "d"), 0);
}
