//! Scratch directories for the tests' stores and files: unique per call
//! and removed when dropped (a failing test's too, as it unwinds), so test
//! runs leave nothing in the system's temporary directory. Left behind,
//! a few thousand runs' stores filled this machine's disk once.

use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A path under the temporary directory that nothing else uses; it does
/// not exist until the test makes it. Dropping it removes the directory
/// and the log [`Server::start`](crate::server::Server::start) writes
/// beside it.
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    /// A new unique path named after `tag`.
    pub fn new(tag: &str) -> Self {
        static CALLS: AtomicUsize = AtomicUsize::new(0);
        let n = CALLS.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("travd-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        Self(dir)
    }

    /// The log file beside the directory.
    pub fn log(&self) -> PathBuf {
        let mut log = self.0.as_os_str().to_owned();
        log.push(".log");
        PathBuf::from(log)
    }
}

impl Deref for ScratchDir {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
        let _ = std::fs::remove_file(self.log());
    }
}
