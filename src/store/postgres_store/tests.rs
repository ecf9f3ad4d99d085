//! The PostgreSQL store's tests: the conformance suite every backend
//! passes, then what several replicas on one database rely on. They need a
//! server: `tests/postgres/run.sh` starts a throw-away cluster and runs
//! them with `TRAVD_TEST_POSTGRES` naming it.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::*;
use crate::store::conformance::{Backend, conformance_tests, model_record, sample};
use crate::store::location::DEFAULT_STORE_TIMEOUT;
use crate::store::{Store, StoreError};

/// The variable naming the test server (a database a test may create
/// schemas in).
const SERVER: &str = "TRAVD_TEST_POSTGRES";

/// A PostgreSQL store's place: a schema of its own on the test server.
struct PostgresPlace {
    url: String,
}

/// A schema name unique to this test in this process and across processes.
fn schema_name(tag: &str) -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let tag: String = tag
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!(
        "t_{tag}_{}_{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    )
}

impl Backend for PostgresPlace {
    type Store = PostgresStore;
    fn fresh(tag: &str) -> Self {
        let server = std::env::var(SERVER)
            .unwrap_or_else(|_| panic!("{SERVER} names no server: tests/postgres/run.sh sets it"));
        let schema = schema_name(tag);
        let mut admin =
            postgres::Client::connect(&server, NoTls).expect("connects to the test server");
        admin
            .batch_execute(&format!("CREATE SCHEMA {schema}"))
            .expect("creates the test's schema");
        let sep = if server.contains('?') { '&' } else { '?' };
        Self {
            url: format!("{server}{sep}options=-csearch_path%3D{schema}"),
        }
    }
    fn open(&self) -> StoreResult<PostgresStore> {
        PostgresStore::open(&self.url, 4, DEFAULT_STORE_TIMEOUT)
    }
    fn schema_version(store: &PostgresStore) -> u32 {
        store.schema_version().unwrap()
    }
    fn current_version() -> u32 {
        schema::current_version()
    }
    fn force_schema_version(store: &PostgresStore, version: u32) {
        store.force_schema_version(version).unwrap();
    }
    fn put_raw(store: &PostgresStore, tree: &'static str, key: &str, bytes: &[u8]) {
        store.put_raw_for_tests(tree, key, bytes).unwrap();
    }
    fn receipts_held(store: &PostgresStore, owner: &str) -> u64 {
        let row = store
            .db
            .connection()
            .unwrap()
            .query_one(
                "SELECT count(*) FROM receipts WHERE kind = 'domain' AND owner = $1",
                &[&owner],
            )
            .unwrap();
        row.get::<_, i64>(0) as u64
    }
}

conformance_tests!(PostgresPlace, #[ignore = "needs PostgreSQL: tests/postgres/run.sh"]);

/// A database that refuses the connection says why, in its own words, and
/// the error names the database without its password.
#[test]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
fn a_refused_connection_keeps_the_databases_reason() {
    let server = std::env::var(SERVER).expect("tests/postgres/run.sh sets it");
    let config: postgres::Config = server.parse().expect("the test URL parses");
    let host = match config.get_hosts().first() {
        Some(postgres::config::Host::Tcp(h)) => h.clone(),
        _ => "127.0.0.1".into(),
    };
    let port = config.get_ports().first().copied().unwrap_or(5432);
    let user = config.get_user().unwrap_or("postgres").to_string();
    let url = format!("postgres://{user}:not-shown@{host}:{port}/no_such_database");
    let error = PostgresStore::open(&url, 1, DEFAULT_STORE_TIMEOUT)
        .err()
        .expect("refused");
    // A missing database is not waited for: starting fails at once.
    assert!(matches!(error, StoreError::Backend(_)), "{error:?}");
    let error = error.to_string();
    assert!(
        error.contains("database \"no_such_database\" does not exist"),
        "{error}"
    );
    assert!(!error.contains("not-shown"), "{error}");
}

/// Two stores on one database (two replicas): each sees the other's
/// writes at once, and their concurrent appends to one owner interleave
/// whole, with distinct totals.
#[test]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
fn two_replicas_share_one_database() {
    let place = PostgresPlace::fresh("replicas");
    let a = Arc::new(place.open().unwrap());
    let b = Arc::new(place.open().unwrap());
    a.put_mission(&crate::store::conformance::mission(1, "shared"))
        .unwrap();
    a.append_domain_samples("d", &[sample("d", 1.0)], 1, None)
        .unwrap();
    assert_eq!(b.domain_sample_count("d").unwrap(), 1);
    assert_eq!(b.domain("d").unwrap().map(|d| d.data_version), Some(1));
    let appenders: Vec<_> = [a.clone(), b.clone()]
        .into_iter()
        .enumerate()
        .map(|(r, store)| {
            std::thread::spawn(move || {
                (0..40)
                    .map(|i| {
                        let batch = vec![sample("m1", (r * 100 + i) as f64); 2];
                        store
                            .append_mission_samples("m1", &batch, None)
                            .unwrap()
                            .total
                    })
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    let mut totals: Vec<usize> = appenders
        .into_iter()
        .flat_map(|h| h.join().unwrap())
        .collect();
    totals.sort_unstable();
    assert_eq!(totals, (1..=80).map(|i| i * 2).collect::<Vec<_>>());
    let stored = a.mission_samples("m1").unwrap();
    assert!(
        stored
            .chunks(2)
            .all(|pair| pair[0].pitch_deg == pair[1].pitch_deg),
        "each batch lies whole"
    );
    let numbers: Vec<u64> = (0..6)
        .map(|i| {
            if i % 2 == 0 { &a } else { &b }
                .next_mission_number()
                .unwrap()
        })
        .collect();
    // Past m1, the mission the appends went to.
    assert_eq!(numbers, [2, 3, 4, 5, 6, 7]);
}

/// A replica whose lease ran out while it trained (cut off from the
/// database, say) cannot publish once another has claimed the job: its
/// claim's epoch is stale, whatever version it writes, and its release
/// leaves the new holder's claim alone.
#[test]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
fn a_write_under_a_claim_taken_over_is_fenced_off() {
    let place = PostgresPlace::fresh("fencing");
    let (a, b) = (place.open().unwrap(), place.open().unwrap());
    let mission = crate::store::conformance::mission(1, "fenced");
    a.put_mission(&mission).unwrap();
    let job = "mission/m1/slip";
    a.request_job(job).unwrap();
    let stale = a.claim_job(job).unwrap().expect("a claims the free job");
    assert_eq!(stale.epoch, 1);
    assert_eq!(b.claim_job(job).unwrap(), None, "a's lease is live");
    a.put_mission_model(&model_record(&mission, 1), Some(&stale))
        .expect("a write under the current claim");
    // A's lease runs out (as when its renewals cannot reach the database).
    let mut admin = postgres::Client::connect(&place.url, NoTls).unwrap();
    admin
        .execute(
            "UPDATE training_jobs SET lease_until = now() - interval '1 second' WHERE job = $1",
            &[&job],
        )
        .unwrap();
    let current = b.claim_job(job).unwrap().expect("b takes the lapsed job");
    assert_eq!(current.epoch, 2);
    b.put_mission_model(&model_record(&mission, 2), Some(&current))
        .unwrap();
    // A's late writes: the next version, and one no one has written.
    for version in [2, 3] {
        let refused = a
            .put_mission_model(&model_record(&mission, version), Some(&stale))
            .unwrap_err();
        assert!(
            matches!(&refused, StoreError::Fenced { job: j, epoch: 1 } if j == job),
            "{refused:?}"
        );
    }
    assert_eq!(a.newest_model_version("m1", Index::Slip).unwrap(), Some(2));
    assert_eq!(
        a.mission_model("m1", Index::Slip)
            .unwrap()
            .map(|m| m.version),
        Some(2),
        "b's model is the current one"
    );
    a.release_job(job).unwrap();
    let holder: Option<String> = admin
        .query_one("SELECT holder FROM training_jobs WHERE job = $1", &[&job])
        .unwrap()
        .get(0);
    assert!(holder.is_some(), "a's release leaves b's claim");
    b.put_mission_model(&model_record(&mission, 3), Some(&current))
        .expect("b still holds the job");
}

/// A job run to the end of what was asked of it is not claimed again (a
/// second queueing of it would retrain on the same samples), until it is
/// asked for once more.
#[test]
#[ignore = "needs PostgreSQL: tests/postgres/run.sh"]
fn a_job_with_nothing_asked_since_its_run_is_not_claimed() {
    let place = PostgresPlace::fresh("claims");
    let store = place.open().unwrap();
    let mission = crate::store::conformance::mission(1, "claimed");
    store.put_mission(&mission).unwrap();
    let job = "mission/m1/slip";
    store.request_job(job).unwrap();
    store.request_job(job).unwrap();
    let first = store.claim_job(job).unwrap().expect("two asks pending");
    store.release_job(job).unwrap();
    assert_eq!(store.claim_job(job).unwrap(), None, "both asks were run");
    store.request_job(job).unwrap();
    let again = store.claim_job(job).unwrap().expect("asked once more");
    assert_eq!(again.epoch, first.epoch + 1);
}

/// A database that cannot be reached is named in the error, without the
/// password.
#[test]
fn an_unreachable_database_is_named_without_its_password() {
    // Port 1 on loopback refuses at once.
    let e = PostgresStore::open(
        "postgres://rover:secret@127.0.0.1:1/library",
        1,
        DEFAULT_STORE_TIMEOUT,
    )
    .err()
    .expect("nothing listens on port 1");
    assert!(matches!(e, StoreError::Unavailable(_)), "{e:?}");
    let message = e.to_string();
    assert!(
        message.contains("postgres://rover@127.0.0.1:1/library"),
        "{message}"
    );
    assert!(!message.contains("secret"), "{message}");
}

/// Starting retries a database it cannot reach until its deadline, then
/// says how long it waited; the waits double from a quarter second.
#[test]
fn starting_waits_for_an_unreachable_database_up_to_its_deadline() {
    let location = crate::store::location::StoreLocation::parse(
        Some("postgres://rover@127.0.0.1:1/library"),
        std::path::PathBuf::from("unused"),
    )
    .unwrap();
    let started = std::time::Instant::now();
    let e = location
        .open_when_reachable(0, DEFAULT_STORE_TIMEOUT, std::time::Duration::from_secs(1))
        .err()
        .expect("nothing listens on port 1");
    let waited = started.elapsed();
    assert!(matches!(e, StoreError::Unavailable(_)), "{e:?}");
    assert!(e.to_string().contains("gave up after"), "{e}");
    // Waits of 0.25 s and 0.5 s fit in the deadline, the next (1 s) does not.
    assert!(
        waited >= std::time::Duration::from_millis(750),
        "{waited:?}"
    );
    assert!(waited < std::time::Duration::from_secs(5), "{waited:?}");
}
