//! Where the store is: the embedded sled store in a directory (the
//! default), or a PostgreSQL database shared by several replicas. Parsed
//! once from the settings; the URL's password never reaches a log line.

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::postgres_store::{self, PostgresStore};
use super::sled_store::SledStore;
use super::{Store, StoreError, StoreResult};

/// How long a store call waits for the database (a connection from the
/// pool, a connection attempt) before it fails as unreachable: short
/// enough that a request answers 503 within a second when the database
/// is gone.
pub const DEFAULT_STORE_TIMEOUT: Duration = Duration::from_millis(500);

/// How long a starting service waits for a store it cannot reach.
pub const DEFAULT_STORE_START_WAIT: Duration = Duration::from_secs(60);

/// The first wait between two attempts to open an unreachable store.
const FIRST_RETRY: Duration = Duration::from_millis(250);

/// The longest wait between two attempts.
const LAST_RETRY: Duration = Duration::from_secs(5);

/// Where the store is.
#[derive(Clone, PartialEq, Eq)]
pub enum StoreLocation {
    /// sled in this directory: one process.
    Embedded(PathBuf),
    /// A PostgreSQL database.
    Postgres {
        /// The URL as given (with any password).
        url: String,
        /// The URL without its password, for logs.
        shown: String,
    },
}

impl StoreLocation {
    /// The location the settings name: `store`, when set, must be a
    /// `postgres://` or `postgresql://` URL; unset, the embedded store in
    /// `data_dir`.
    pub fn parse(store: Option<&str>, data_dir: PathBuf) -> Result<Self, String> {
        let Some(url) = store.map(str::trim).filter(|s| !s.is_empty()) else {
            return Ok(Self::Embedded(data_dir));
        };
        if !postgres_store::is_postgres_url(url) {
            return Err(format!(
                "store must be a postgres:// or postgresql:// URL (unset, the embedded store \
                 lives in data_dir); got one starting {:?}",
                url.split("://").next().unwrap_or(url)
            ));
        }
        let config: r2d2_postgres::postgres::Config = url
            .parse()
            .map_err(|e| format!("store: the PostgreSQL URL does not parse: {e}"))?;
        Ok(Self::Postgres {
            url: url.to_string(),
            shown: postgres_store::describe(&config),
        })
    }

    /// Opens the store here: sled with a page cache of `cache_bytes`, or a
    /// pool of [`postgres_store::DEFAULT_POOL_SIZE`] connections whose
    /// calls wait at most `timeout` for the database. Blocks: call it off
    /// the async runtime.
    pub fn open(&self, cache_bytes: u64, timeout: Duration) -> StoreResult<Arc<dyn Store>> {
        Ok(match self {
            Self::Embedded(dir) => Arc::new(SledStore::open_with_cache(dir, cache_bytes)?),
            Self::Postgres { url, .. } => Arc::new(PostgresStore::open(
                url,
                postgres_store::DEFAULT_POOL_SIZE,
                timeout,
            )?),
        })
    }

    /// [`StoreLocation::open`], retried while the store cannot be reached
    /// (a database still starting, say) with a wait that doubles from
    /// [`FIRST_RETRY`] up to [`LAST_RETRY`], for at most `deadline`; each
    /// retry is logged. Any other failure (a wrong password, a schema from
    /// a newer travd) returns at once. Blocks.
    pub fn open_when_reachable(
        &self,
        cache_bytes: u64,
        timeout: Duration,
        deadline: Duration,
    ) -> StoreResult<Arc<dyn Store>> {
        let started = Instant::now();
        let mut wait = FIRST_RETRY;
        loop {
            match self.open(cache_bytes, timeout) {
                Err(StoreError::Unavailable(why)) if started.elapsed() + wait <= deadline => {
                    tracing::warn!(
                        store = %self,
                        reason = %why,
                        retry_in_s = wait.as_secs_f64(),
                        waited_s = started.elapsed().as_secs_f64(),
                        deadline_s = deadline.as_secs_f64(),
                        "the store cannot be reached yet; retrying"
                    );
                    std::thread::sleep(wait);
                    wait = (wait * 2).min(LAST_RETRY);
                }
                Err(StoreError::Unavailable(why)) => {
                    return Err(StoreError::Unavailable(format!(
                        "{why} (gave up after {:.1} s; store_start_wait_s sets how long to wait)",
                        started.elapsed().as_secs_f64()
                    )));
                }
                opened => return opened,
            }
        }
    }
}

impl fmt::Display for StoreLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Embedded(dir) => write!(f, "sled:{}", dir.display()),
            Self::Postgres { shown, .. } => f.write_str(shown),
        }
    }
}

/// As [`fmt::Display`]: a settings dump must not show the password.
impl fmt::Debug for StoreLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unset_is_the_embedded_store_and_a_url_is_shown_without_its_password() {
        let dir = PathBuf::from("/srv/travd");
        assert_eq!(
            StoreLocation::parse(None, dir.clone()),
            Ok(StoreLocation::Embedded(dir.clone()))
        );
        assert_eq!(
            StoreLocation::parse(Some("  "), dir.clone()),
            Ok(StoreLocation::Embedded(dir.clone()))
        );
        let db = StoreLocation::parse(
            Some("postgresql://rover:hunter2@db.example:6543/library"),
            dir.clone(),
        )
        .unwrap();
        assert_eq!(db.to_string(), "postgres://rover@db.example:6543/library");
        assert!(!format!("{db:?}").contains("hunter2"));
        let e = StoreLocation::parse(Some("mysql://x@y/z"), dir.clone()).unwrap_err();
        assert!(e.contains("postgres://") && e.contains("\"mysql\""), "{e}");
        let e = StoreLocation::parse(Some("postgres://x@y:notaport/z"), dir).unwrap_err();
        assert!(e.contains("does not parse"), "{e}");
    }
}
