//! The [`Store`](super::Store) on PostgreSQL, for more than one machine:
//! several travd replicas on one database. The rows hold the same records
//! as the sled trees (`migrations/postgres/`); every write is one committed
//! transaction, so a batch is durable before its acknowledgement and all or
//! nothing, and one owner's appends are serialised by a row lock whichever
//! replica makes them.
//!
//! The client is the synchronous `postgres` crate behind an `r2d2` pool:
//! the store's interface is synchronous and called from blocking threads
//! (the transports' blocking pool, the training threads), where a blocking
//! client needs no runtime handle and no `block_on` per call.

mod off_runtime;
mod password;
mod replicas;
mod schema;
mod store_impl;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use r2d2_postgres::PostgresConnectionManager;
use r2d2_postgres::postgres::error::SqlState;
use r2d2_postgres::postgres::{self, NoTls};

use super::quarantine::Quarantine;
use super::{Appended, EventSink, JobClaim, Quarantined, Store, StoreError, StoreResult};
use crate::domain::terrain_map::TerrainMap;
use crate::domain::{Mission, MissionModel, Receipt, ReferenceFit, SourceDomain};
use crate::samples::{Index, Sample};

/// Connections a store keeps at most: the training jobs, the queries'
/// blocking threads and the readiness checks share them.
pub const DEFAULT_POOL_SIZE: u32 = 16;

/// How much longer than the store timeout a statement may wait for the
/// network (`tcp_user_timeout`) before its connection is given up: a
/// connection cut without a reset fails in seconds, not in the kernel's
/// quarter of an hour, while a lost packet or two is still retransmitted.
const NETWORK_TIMEOUT_FACTOR: u32 = 10;

/// Whether `store` names a PostgreSQL database (`postgres://` or
/// `postgresql://`).
pub fn is_postgres_url(store: &str) -> bool {
    store.starts_with("postgres://") || store.starts_with("postgresql://")
}

/// The database a URL names, without its password: what logs and errors
/// may show.
pub fn describe(config: &postgres::Config) -> String {
    let hosts: Vec<String> = config
        .get_hosts()
        .iter()
        .map(|h| match h {
            postgres::config::Host::Tcp(name) => name.clone(),
            postgres::config::Host::Unix(path) => path.display().to_string(),
        })
        .collect();
    let port = config.get_ports().first().copied().unwrap_or(5432);
    format!(
        "postgres://{}@{}:{port}/{}",
        config.get_user().unwrap_or(""),
        hosts.join(","),
        config.get_dbname().unwrap_or("")
    )
}

pub use password::{PASSFILE_VARIABLE, PASSWORD_VARIABLE};

pub(super) fn backend(e: postgres::Error) -> StoreError {
    let why = format!("PostgreSQL: {}", reason(&e));
    if e.code() == Some(&SqlState::DISK_FULL) {
        StoreError::Full(why)
    } else if unreachable(&e) {
        StoreError::Unavailable(why)
    } else {
        StoreError::Backend(why)
    }
}

/// Whether `e` says the database cannot be reached now, so that the same
/// call may succeed later: the connection failed or closed, or the server
/// is starting, stopping or out of connections. A refused statement, a
/// wrong password or a missing database are not.
fn unreachable(e: &postgres::Error) -> bool {
    if let Some(code) = e.code() {
        let code = code.code();
        // Class 08: connection exception; 57P01-57P03: the server shuts
        // down or is starting up; 53300: too many connections.
        return code.starts_with("08") || matches!(code, "57P01" | "57P02" | "57P03" | "53300");
    }
    if e.is_closed() {
        return true;
    }
    let mut source = std::error::Error::source(e);
    while let Some(cause) = source {
        if cause.is::<std::io::Error>() {
            return true;
        }
        source = cause.source();
    }
    // The client's own kinds for a connection attempt that failed or timed out.
    let text = e.to_string();
    text.starts_with("error connecting") || text.starts_with("timeout")
}

/// What went wrong, in the database's own words where it gave some
/// (`FATAL: database "x" does not exist`): the client error's own text is
/// only "db error", with the server's message in its source. The URL and
/// its password are never part of it.
pub(super) fn reason(e: &postgres::Error) -> String {
    if let Some(db) = e.as_db_error() {
        return db.to_string();
    }
    let mut text = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(cause) = source {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        source = cause.source();
    }
    text
}

/// The pool's last failed connection attempt, in the database's own words:
/// the pool's own error when its wait runs out says only "db error".
#[derive(Debug, Clone, Default)]
struct LastConnectError(Arc<std::sync::Mutex<Option<String>>>);

impl r2d2_postgres::r2d2::HandleError<postgres::Error> for LastConnectError {
    fn handle_error(&self, error: postgres::Error) {
        *self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(reason(&error));
    }
}

impl LastConnectError {
    /// The reason of the last failed attempt since the last connection
    /// that was had, if any.
    fn reason(&self) -> Option<String> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// A connection was had: what failed before is over.
    fn clear(&self) {
        let mut last = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if last.is_some() {
            *last = None;
        }
    }
}

type Pool = r2d2_postgres::r2d2::Pool<PostgresConnectionManager<NoTls>>;
type Connection = r2d2_postgres::r2d2::PooledConnection<PostgresConnectionManager<NoTls>>;

/// PostgreSQL-backed store. Its calls may come from anywhere, an async
/// task included: each runs where the blocking client may block
/// ([`off_runtime`]).
pub struct PostgresStore {
    db: Arc<Database>,
}

/// The database behind a [`PostgresStore`]: its calls block.
struct Database {
    /// Taken when the store closes: its clients must close off the async
    /// runtime (a client's drop blocks on its connection).
    pool: Option<Pool>,
    /// Where it is, without the password.
    name: String,
    /// Records that did not decode.
    quarantine: Quarantine,
    /// The connection settings, for the event listener's own connection.
    config: postgres::Config,
    /// Why the pool's last connection attempt failed.
    last_error: LastConnectError,
    /// This process among the replicas: the holder of its job claims and
    /// the sender of its events.
    replica: String,
    /// Set when the store closes: the lease keeper and the listener stop.
    stop: Arc<AtomicBool>,
}

impl Drop for Database {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(pool) = self.pool.take() {
            off_runtime::run(move || drop(pool));
        }
    }
}

/// A name for this process among the replicas: host, process id and start
/// time, so a restarted replica is a new holder.
fn replica_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "host".into());
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros());
    format!("{host}/{}/{started}", std::process::id())
}

impl PostgresStore {
    /// Connects to the database at `url` with a pool of at most
    /// `pool_size` connections and brings its schema to this binary's
    /// version under an advisory lock (replicas starting together migrate
    /// once); refuses a schema from a newer travd. A call waits at most
    /// `timeout` for a connection (and a connection attempt as long)
    /// before it fails with [`StoreError::Unavailable`].
    fn open_blocking(url: &str, pool_size: u32, timeout: Duration) -> StoreResult<Self> {
        let config: postgres::Config = url
            .parse()
            .map_err(|e| StoreError::Backend(format!("the store URL does not parse: {e}")))?;
        let mut config = password::with_environment_password(config);
        config
            .connect_timeout(timeout)
            .tcp_user_timeout(timeout * NETWORK_TIMEOUT_FACTOR);
        let name = describe(&config);
        // One direct connection first: a database that cannot be reached
        // is reported at once with the reason, not after the pool's wait.
        config.connect(NoTls).map_err(|e| match backend(e) {
            StoreError::Unavailable(why) => {
                StoreError::Unavailable(format!("could not connect to {name}: {why}"))
            }
            other => StoreError::Backend(format!("could not connect to {name}: {other}")),
        })?;
        let manager = PostgresConnectionManager::new(config.clone(), NoTls);
        let last_error = LastConnectError::default();
        let pool = r2d2_postgres::r2d2::Pool::builder()
            .max_size(pool_size.max(1))
            .min_idle(Some(1))
            .connection_timeout(timeout)
            .error_handler(Box::new(last_error.clone()))
            .build(manager)
            .map_err(|e| {
                let why = last_error.reason().unwrap_or_else(|| e.to_string());
                StoreError::Unavailable(format!("could not connect to {name}: {why}"))
            })?;
        let db = Arc::new(Database {
            pool: Some(pool),
            name,
            quarantine: Quarantine::default(),
            config,
            last_error,
            replica: replica_name(),
            stop: Arc::new(AtomicBool::new(false)),
        });
        schema::migrate(&mut *db.connection()?)?;
        db.keep_leases()
            .map_err(|e| StoreError::Backend(e.to_string()))?;
        Ok(Self { db })
    }

    /// [`PostgresStore::open_blocking`] from anywhere.
    pub fn open(url: &str, pool_size: u32, timeout: Duration) -> StoreResult<Self> {
        off_runtime::run(|| Self::open_blocking(url, pool_size, timeout))
    }

    /// The schema version in the database (0 before the first migration).
    pub fn schema_version(&self) -> StoreResult<u32> {
        off_runtime::run(|| schema::version(&mut *self.db.connection()?))
    }

    /// Writes a raw schema version: for tests that make stores of other
    /// versions.
    #[doc(hidden)]
    pub fn force_schema_version(&self, version: u32) -> StoreResult<()> {
        off_runtime::run(|| schema::force_version(&mut *self.db.connection()?, version))
    }

    /// Every quarantined record.
    pub fn quarantined_records(&self) -> Vec<Quarantined> {
        self.db.quarantine.records()
    }

    /// Writes raw bytes as a record, bypassing every check: the test hook
    /// that makes an undecodable record.
    #[doc(hidden)]
    pub fn put_raw_for_tests(
        &self,
        tree: &'static str,
        key: &str,
        bytes: &[u8],
    ) -> StoreResult<()> {
        let (table, key_column) = match tree {
            "domains" => ("domains", "name"),
            "missions" => ("missions", "id"),
            other => return Err(StoreError::Backend(format!("no raw writes to {other}"))),
        };
        let sql = format!(
            "INSERT INTO {table} ({key_column}, record) VALUES ($1, $2) \
             ON CONFLICT ({key_column}) DO UPDATE SET record = EXCLUDED.record"
        );
        off_runtime::run(|| {
            self.db
                .connection()?
                .execute(sql.as_str(), &[&key, &bytes])
                .map_err(backend)?;
            Ok(())
        })
    }
}

/// Every call where the blocking client may block.
impl Store for PostgresStore {
    fn put_domain(&self, domain: &SourceDomain) -> StoreResult<()> {
        off_runtime::run(|| self.db.put_domain(domain))
    }

    fn domain(&self, name: &str) -> StoreResult<Option<SourceDomain>> {
        off_runtime::run(|| self.db.domain(name))
    }

    fn domains(&self) -> StoreResult<Vec<SourceDomain>> {
        off_runtime::run(|| self.db.domains())
    }

    fn delete_domain(&self, name: &str) -> StoreResult<bool> {
        off_runtime::run(|| self.db.delete_domain(name))
    }

    fn append_domain_samples(
        &self,
        name: &str,
        samples: &[Sample],
        data_version: u64,
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        off_runtime::run(|| {
            self.db
                .append_domain_samples(name, samples, data_version, receipt)
        })
    }

    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>> {
        off_runtime::run(|| self.db.domain_samples(name))
    }

    fn domain_samples_from(&self, name: &str, start: usize) -> StoreResult<Vec<Sample>> {
        off_runtime::run(|| self.db.domain_samples_from(name, start))
    }

    fn domain_sample_count(&self, name: &str) -> StoreResult<usize> {
        off_runtime::run(|| self.db.domain_sample_count(name))
    }

    fn put_map(&self, map: &TerrainMap) -> StoreResult<()> {
        off_runtime::run(|| self.db.put_map(map))
    }

    fn map(&self, name: &str) -> StoreResult<Option<TerrainMap>> {
        off_runtime::run(|| self.db.map(name))
    }

    fn map_names(&self) -> StoreResult<Vec<String>> {
        off_runtime::run(|| self.db.map_names())
    }

    fn delete_map(&self, name: &str) -> StoreResult<bool> {
        off_runtime::run(|| self.db.delete_map(name))
    }

    fn put_mission(&self, mission: &Mission) -> StoreResult<()> {
        off_runtime::run(|| self.db.put_mission(mission))
    }

    fn mission(&self, id: &str) -> StoreResult<Option<Mission>> {
        off_runtime::run(|| self.db.mission(id))
    }

    fn missions(&self) -> StoreResult<Vec<Mission>> {
        off_runtime::run(|| self.db.missions())
    }

    fn update_mission(&self, mission: &Mission) -> StoreResult<()> {
        off_runtime::run(|| self.db.update_mission(mission))
    }

    fn delete_mission(&self, id: &str) -> StoreResult<bool> {
        off_runtime::run(|| self.db.delete_mission(id))
    }

    fn append_mission_samples(
        &self,
        id: &str,
        samples: &[Sample],
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        off_runtime::run(|| self.db.append_mission_samples(id, samples, receipt))
    }

    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>> {
        off_runtime::run(|| self.db.mission_samples(id))
    }

    fn mission_sample_count(&self, id: &str) -> StoreResult<usize> {
        off_runtime::run(|| self.db.mission_sample_count(id))
    }

    fn recent_mission_samples(&self, id: &str, n: usize) -> StoreResult<Vec<Sample>> {
        off_runtime::run(|| self.db.recent_mission_samples(id, n))
    }

    fn mission_samples_page(
        &self,
        id: &str,
        cursor: Option<u64>,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        off_runtime::run(|| self.db.mission_samples_page(id, cursor, limit))
    }

    fn put_reference(&self, reference: &ReferenceFit) -> StoreResult<()> {
        off_runtime::run(|| self.db.put_reference(reference))
    }

    fn reference(&self, domain: &str, index: Index) -> StoreResult<Option<ReferenceFit>> {
        off_runtime::run(|| self.db.reference(domain, index))
    }

    fn put_mission_model(&self, model: &MissionModel, claim: Option<&JobClaim>) -> StoreResult<()> {
        off_runtime::run(|| self.db.put_mission_model(model, claim))
    }

    fn mission_models(&self) -> StoreResult<Vec<MissionModel>> {
        off_runtime::run(|| self.db.mission_models())
    }

    fn mission_model(&self, mission: &str, index: Index) -> StoreResult<Option<MissionModel>> {
        off_runtime::run(|| self.db.mission_model(mission, index))
    }

    fn next_id(&self) -> StoreResult<u64> {
        off_runtime::run(|| self.db.next_id())
    }

    fn next_mission_number(&self) -> StoreResult<u64> {
        off_runtime::run(|| self.db.next_mission_number())
    }

    fn size_on_disk(&self) -> StoreResult<u64> {
        off_runtime::run(|| self.db.size_on_disk())
    }

    fn quarantined(&self) -> Vec<Quarantined> {
        self.db.quarantined()
    }

    fn shared(&self) -> bool {
        true
    }

    fn reachable(&self) -> StoreResult<()> {
        off_runtime::run(|| {
            self.db
                .connection()?
                .simple_query("SELECT 1")
                .map(|_| ())
                .map_err(backend)
        })
    }

    fn request_job(&self, job: &str) -> StoreResult<()> {
        off_runtime::run(|| self.db.request(job))
    }

    fn claim_job(&self, job: &str) -> StoreResult<Option<JobClaim>> {
        off_runtime::run(|| self.db.claim(job))
    }

    fn release_job(&self, job: &str) -> StoreResult<()> {
        off_runtime::run(|| self.db.release(job))
    }

    fn orphaned_jobs(&self) -> StoreResult<Vec<String>> {
        off_runtime::run(|| self.db.orphaned())
    }

    fn newest_model_version(&self, mission: &str, index: Index) -> StoreResult<Option<u64>> {
        off_runtime::run(|| match self.db.newest_version(mission, index)? {
            Some(version) => Ok(Some(version)),
            // A model written before schema 2 kept no version row.
            None => Ok(self.db.mission_model(mission, index)?.map(|m| m.version)),
        })
    }

    fn listen(&self, sink: EventSink) -> StoreResult<()> {
        self.db
            .listen_on(sink)
            .map_err(|e| StoreError::Backend(e.to_string()))
    }

    fn flush(&self) -> StoreResult<()> {
        off_runtime::run(|| self.db.flush())
    }
}

impl Database {
    fn connection(&self) -> StoreResult<Connection> {
        let pool = self
            .pool
            .as_ref()
            .ok_or_else(|| StoreError::Backend(format!("the store on {} is closed", self.name)))?;
        // The pool's only error is its wait running out: the database did
        // not give a connection within the store timeout.
        let connection = pool.get().map_err(|e| {
            let why = self.last_error.reason().unwrap_or_else(|| e.to_string());
            StoreError::Unavailable(format!(
                "no connection to {} within the store timeout: {why}",
                self.name
            ))
        })?;
        self.last_error.clear();
        Ok(connection)
    }
}

#[cfg(test)]
mod tests;
