//! The embedded store's snapshot and restore (the format: `store::backup`).

use std::io::Write;
use std::path::Path;

use super::super::backup::{self, Item, Manifest, SnapshotHeader, SnapshotWriter, TreeCount};
use super::super::migrations::current_version;
use super::super::{StoreError, StoreResult};
use super::{SledStore, backend};

impl SledStore {
    /// Writes a snapshot of every tree to `out` while the store serves.
    /// The write lock is held while it reads, so appends, model writes and
    /// mission changes wait for it and the snapshot is one state: it holds
    /// every batch acknowledged before it began, and no batch in part.
    pub fn snapshot(&self, out: &mut dyn Write) -> StoreResult<Vec<TreeCount>> {
        let _writes_wait = self.one_writer();
        let header = SnapshotHeader {
            schema_version: self.schema_version()?,
            travd_version: env!("CARGO_PKG_VERSION").to_string(),
            taken_unix_s: crate::service::now_unix(),
        };
        let mut writer = SnapshotWriter::start(out, &header)?;
        let mut names = self.db()?.tree_names();
        names.sort();
        for name in names {
            let tree = self.db()?.open_tree(&name).map_err(backend)?;
            writer.tree(&name)?;
            for entry in tree.iter() {
                let (key, value) = entry.map_err(backend)?;
                writer.entry(&key, &value)?;
            }
        }
        writer.finish()
    }

    /// Makes a new store in `data_dir` (which must not exist, or be empty)
    /// from the backup directory `from`, checked against its manifest, and
    /// opens it once, which migrates it when the backup is of an older
    /// schema; a backup from a newer travd is refused. Built beside
    /// `data_dir` and moved into place at the end, so a restore that fails
    /// leaves no half store.
    pub fn restore(from: &Path, data_dir: &Path) -> StoreResult<Manifest> {
        let manifest = backup::checked_manifest(from)?;
        let supported = current_version();
        if manifest.header.schema_version > supported {
            return Err(StoreError::TooNew {
                found: manifest.header.schema_version,
                supported,
            });
        }
        if data_dir.exists()
            && std::fs::read_dir(data_dir)
                .map_err(|e| StoreError::Backend(format!("{}: {e}", data_dir.display())))?
                .next()
                .is_some()
        {
            return Err(StoreError::Backend(format!(
                "{} is not empty: a store is restored into a new directory",
                data_dir.display()
            )));
        }
        let mut building = data_dir.as_os_str().to_owned();
        building.push(".restoring");
        let building = std::path::PathBuf::from(building);
        let _ = std::fs::remove_dir_all(&building);
        let result = Self::import(from, &building).and_then(|()| {
            if data_dir.exists() {
                std::fs::remove_dir(data_dir)
                    .map_err(|e| StoreError::Backend(format!("{}: {e}", data_dir.display())))?;
            }
            std::fs::rename(&building, data_dir).map_err(|e| {
                StoreError::Backend(format!("moving the restored store into place: {e}"))
            })?;
            // Opened once: migrated to this binary's schema, and checked.
            Self::open(data_dir).map(drop)
        });
        if result.is_err() {
            let _ = std::fs::remove_dir_all(&building);
        }
        result.map(|()| manifest)
    }

    /// Writes the snapshot in `from` into a raw sled database at `to`.
    fn import(from: &Path, to: &Path) -> StoreResult<()> {
        let db = sled::Config::new().path(to).open().map_err(backend)?;
        let stream = std::fs::File::open(from.join(backup::STREAM_FILE))
            .map_err(|e| StoreError::Backend(format!("reading the backup: {e}")))?;
        let mut tree: Option<sled::Tree> = None;
        backup::read_snapshot(std::io::BufReader::new(stream), |item| {
            match item {
                Item::Tree(name) => tree = Some(db.open_tree(name).map_err(backend)?),
                Item::Entry(key, value) => {
                    let Some(tree) = &tree else {
                        return Err(StoreError::Backend("an entry before any tree".into()));
                    };
                    tree.insert(key, value).map_err(backend)?;
                }
            }
            Ok(())
        })?;
        db.flush().map_err(backend)?;
        Ok(())
    }
}
