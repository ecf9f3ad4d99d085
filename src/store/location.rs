//! Where the store is: the embedded sled store in a directory (the
//! default), or a PostgreSQL database shared by several replicas. Parsed
//! once from the settings; the URL's password never reaches a log line.

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

use super::postgres_store::{self, PostgresStore};
use super::sled_store::SledStore;
use super::{Store, StoreResult};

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
    /// pool of [`postgres_store::DEFAULT_POOL_SIZE`] connections. Blocks:
    /// call it off the async runtime.
    pub fn open(&self, cache_bytes: u64) -> StoreResult<Arc<dyn Store>> {
        Ok(match self {
            Self::Embedded(dir) => Arc::new(SledStore::open_with_cache(dir, cache_bytes)?),
            Self::Postgres { url, .. } => {
                Arc::new(PostgresStore::open(url, postgres_store::DEFAULT_POOL_SIZE)?)
            }
        })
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
