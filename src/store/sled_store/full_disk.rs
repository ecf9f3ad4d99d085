//! A full disk under the embedded store. A write that fails for lack of
//! space is refused (nothing is acknowledged that was not durable) and
//! marks the store full; sled then takes no write until it is opened again.
//! The readiness probe ([`SledStore::recover_space`], every half second)
//! looks at the free space, and once there is room reopens the store and
//! sees a write reach the disk before it calls the store ready again.

use std::os::unix::ffi::OsStrExt;
use std::path::Path;

use super::{META, SledStore, backend, open_db};
use crate::store::{StoreError, StoreResult};

/// Free space under which the store is still full: sled writes its log a
/// segment at a time, and a segment is of this order.
const ROOM_NEEDED: u64 = 4 << 20;

/// The key the recovery's test write goes to.
const SPACE_PROBE_KEY: &[u8] = b"space_probe";

impl SledStore {
    /// `result` of a write, taken in: one that ran out of space marks the
    /// store full. Only [`SledStore::recover_space`] clears the mark: a
    /// write may still land in space sled already holds while the disk is
    /// full, and the mark should not flicker with each.
    pub(super) fn noting<T>(&self, result: StoreResult<T>) -> StoreResult<T> {
        if let Err(StoreError::Full(why)) = &result {
            let mut full = self
                .full
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if full.is_none() {
                tracing::error!(
                    dir = %self.dir.display(),
                    reason = %why,
                    "the store's disk is full: writes are refused until space is freed"
                );
            }
            *full = Some(why.clone());
        }
        result
    }

    /// Ok while the store takes writes. While its disk is full: still full
    /// ([`StoreError::Full`]) until there is room, then the store is opened
    /// again and a test write must reach the disk before it is ready.
    pub(super) fn recover_space(&self) -> StoreResult<()> {
        let Some(why) = self
            .full
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
        else {
            return Ok(());
        };
        if free_bytes(&self.dir).is_some_and(|free| free < ROOM_NEEDED) {
            return Err(StoreError::Full(why));
        }
        // No write starts meanwhile; reads answer 503 for the moment the
        // old handle takes to let go of the directory.
        let _writes_wait = self.one_writer();
        let old = self
            .db
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        drop(old);
        let db = open_db(&self.dir, self.cache_bytes)?;
        *self
            .db
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(db.clone());
        let landed = db
            .open_tree(META)
            .and_then(|meta| {
                meta.insert(SPACE_PROBE_KEY, &crate::service::now_unix().to_be_bytes())
            })
            .and_then(|_| db.flush())
            .map(drop)
            .map_err(backend);
        match landed {
            Ok(()) => {
                *self
                    .full
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner) = None;
                tracing::info!(dir = %self.dir.display(), "the store takes writes again");
                Ok(())
            }
            Err(e) => self.noting(Err(e)),
        }
    }
}

/// Bytes free for this process on the file system of `dir`, if it can be
/// told.
fn free_bytes(dir: &Path) -> Option<u64> {
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: all zeros is a valid statvfs, filled in by the call.
    let mut stat: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `path` is NUL-terminated and `stat` a valid place to write.
    if unsafe { libc::statvfs(path.as_ptr(), &mut stat) } != 0 {
        return None;
    }
    Some(stat.f_bavail as u64 * stat.f_frsize as u64)
}
