//! The [`Store`] on sled: one tree per record kind, samples keyed by owner
//! then a big-endian id so iteration is arrival order, batches applied
//! atomically, and the schema version checked and migrated at open.

use std::path::Path;

use super::blocks::{
    BLOCK, block_first, block_key, blocks_of, count_key, is_block_key, read_u64, receipt_count_key,
    receipt_key, receipt_order_key, receipt_prefix, version_key,
};
use super::codec::{self, decode, encode};
use super::migrations::{current_version, steps};
use super::quarantine::Quarantine;
use super::records::Record;
use super::{Appended, Quarantined, StoreError, StoreResult};
use crate::domain::{RECEIPTS_KEPT, Receipt, SourceDomain};
use crate::samples::Sample;

/// sled's page cache by default: 64 MiB (sled's own default is 1 GiB, more
/// than a rover-side deployment has to spare; see the memory table of docs/large-sources.md).
pub const DEFAULT_CACHE_BYTES: u64 = 64 << 20;

const META: &str = "meta";
const DOMAIN_SAMPLES: &str = "domain_samples";
const MISSION_SAMPLES: &str = "mission_samples";
const SCHEMA_KEY: &[u8] = b"schema_version";

/// The answer to a retried batch whose receipt is `kept` (its digest,
/// then the total the client was told).
fn replayed(receipt: &Receipt, kept: &[u8]) -> StoreResult<Appended> {
    let total = kept
        .get(32..40)
        .and_then(|t| <[u8; 8]>::try_from(t).ok())
        .map(u64::from_be_bytes);
    match total {
        Some(total) => codec::replayed(receipt, &kept[..32], total),
        None => Err(StoreError::Corrupt {
            tree: "receipts",
            reason: format!(
                "receipt of {:?} is {} bytes",
                receipt.key.as_str(),
                kept.len()
            ),
        }),
    }
}

/// sled-backed store.
pub struct SledStore {
    /// The open database: `None` only while it is opened again after its
    /// disk filled (sled takes no write after one failed to reach the disk
    /// until it is reopened; see `full_disk`).
    db: std::sync::RwLock<Option<sled::Db>>,
    /// Where it is, and its page cache, to reopen it.
    dir: std::path::PathBuf,
    cache_bytes: u64,
    append_lock: std::sync::Mutex<()>,
    /// Concurrent batches share one flush (each still durable before its
    /// acknowledgement).
    commit: crate::store::group_commit::GroupCommit,
    /// Records that did not decode.
    quarantine: Quarantine,
    /// Why the last write failed for lack of space, until writes land
    /// again.
    full: std::sync::Mutex<Option<String>>,
}

fn backend(e: sled::Error) -> StoreError {
    if let sled::Error::Io(io) = &e
        && io.kind() == std::io::ErrorKind::StorageFull
    {
        return StoreError::Full(e.to_string());
    }
    StoreError::Backend(e.to_string())
}

/// Opens sled in `dir`. sled releases its file lock only when its
/// background flusher has exited, a moment after the last handle drops: a
/// store closed and reopened in one process (a restart in place, the
/// tests, a reopen after a full disk) needs a few tries. Another holder of
/// the lock still fails within 2 s.
fn open_db(dir: &Path, cache_bytes: u64) -> StoreResult<sled::Db> {
    let mut attempt = 0;
    loop {
        match sled::Config::new()
            .path(dir)
            .cache_capacity(cache_bytes)
            .open()
        {
            Ok(db) => return Ok(db),
            Err(sled::Error::Io(io)) if io.to_string().contains("lock") => {
                attempt += 1;
                if attempt >= 40 {
                    return Err(StoreError::Locked(dir.display().to_string()));
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            Err(other) => return Err(backend(other)),
        }
    }
}

impl SledStore {
    /// Opens (creating if needed) the store in `dir` with the default page
    /// cache, migrating it to the current schema; refuses a store from a
    /// newer travd.
    pub fn open(dir: &Path) -> StoreResult<Self> {
        Self::open_with_cache(dir, DEFAULT_CACHE_BYTES)
    }

    /// [`SledStore::open`] with a page cache of at most `cache_bytes`.
    pub fn open_with_cache(dir: &Path, cache_bytes: u64) -> StoreResult<Self> {
        let store = Self {
            db: std::sync::RwLock::new(Some(open_db(dir, cache_bytes)?)),
            dir: dir.to_path_buf(),
            cache_bytes,
            append_lock: std::sync::Mutex::new(()),
            commit: Default::default(),
            quarantine: Default::default(),
            full: Default::default(),
        };
        store.migrate()?;
        Ok(store)
    }

    /// The open database (a handle: sled's are shared).
    fn db(&self) -> StoreResult<sled::Db> {
        self.db
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
            .ok_or_else(|| {
                StoreError::Unavailable(
                    "the store is being opened again after its disk filled".into(),
                )
            })
    }

    /// The schema version on disk (0 for a new store).
    pub fn schema_version(&self) -> StoreResult<u32> {
        let meta = self.db()?.open_tree(META).map_err(backend)?;
        Ok(match meta.get(SCHEMA_KEY).map_err(backend)? {
            Some(v) if v.len() == 4 => u32::from_be_bytes([v[0], v[1], v[2], v[3]]),
            Some(_) => {
                return Err(StoreError::Corrupt {
                    tree: META,
                    reason: "schema_version is not 4 bytes".into(),
                });
            }
            None => 0,
        })
    }

    fn migrate(&self) -> StoreResult<()> {
        let found = self.schema_version()?;
        let supported = current_version();
        if found > supported {
            return Err(StoreError::TooNew { found, supported });
        }
        let meta = self.db()?.open_tree(META).map_err(backend)?;
        for step in steps()?.into_iter().filter(|s| s.version > found) {
            for tree in &step.create_trees {
                self.db()?.open_tree(tree).map_err(backend)?;
            }
            if step.reblock_samples {
                self.reblock_samples()?;
            }
            // The version is written last: a crash mid-step re-runs the step,
            // and every step is idempotent (creating a tree that exists is a no-op).
            meta.insert(SCHEMA_KEY, &step.version.to_be_bytes())
                .map_err(backend)?;
        }
        self.db()?.flush().map_err(backend)?;
        Ok(())
    }

    /// Writes a raw schema version: for tests that make stores of other versions.
    pub fn force_schema_version(&self, version: u32) -> StoreResult<()> {
        let meta = self.db()?.open_tree(META).map_err(backend)?;
        meta.insert(SCHEMA_KEY, &version.to_be_bytes())
            .map_err(backend)?;
        self.db()?.flush().map_err(backend)?;
        Ok(())
    }

    fn tree(&self, name: &'static str) -> StoreResult<sled::Tree> {
        self.db()?.open_tree(name).map_err(backend)
    }

    /// Writes a domain value as its record (refused if it would not read
    /// back).
    fn put<R: Record>(&self, tree: &'static str, key: &str, value: &R::Domain) -> StoreResult<()> {
        let bytes = codec::record_bytes::<R>(tree, key, value)?;
        self.tree(tree)?
            .insert(key.as_bytes(), bytes)
            .map_err(backend)?;
        self.quarantine.release(tree, key);
        Ok(())
    }

    /// One record as its domain value; a record that does not decode is
    /// quarantined and reported as corrupt.
    fn get<R: Record>(&self, tree: &'static str, key: &str) -> StoreResult<Option<R::Domain>> {
        let Some(bytes) = self.tree(tree)?.get(key.as_bytes()).map_err(backend)? else {
            return Ok(None);
        };
        codec::parse_record::<R>(&self.quarantine, tree, key, &bytes).map(Some)
    }

    /// Every record of a tree that decodes; the others are quarantined.
    fn all<R: Record>(&self, tree: &'static str) -> StoreResult<Vec<R::Domain>> {
        let rows = self
            .tree(tree)?
            .iter()
            .map(|kv| {
                let (key, bytes) = kv.map_err(backend)?;
                Ok((String::from_utf8_lossy(&key).into_owned(), bytes.to_vec()))
            })
            .collect::<StoreResult<Vec<_>>>()?;
        codec::parse_all::<R>(&self.quarantine, tree, rows)
    }

    /// Every quarantined record.
    pub fn quarantined_records(&self) -> Vec<Quarantined> {
        self.quarantine.records()
    }

    /// Writes raw bytes under a record key, bypassing every check: the
    /// test hook that makes an undecodable record (a store from a buggy
    /// build, a disk that flipped a bit) to show quarantine at work.
    #[doc(hidden)]
    pub fn put_raw_for_tests(
        &self,
        tree: &'static str,
        key: &str,
        bytes: &[u8],
    ) -> StoreResult<()> {
        self.tree(tree)?
            .insert(key.as_bytes(), bytes)
            .map_err(backend)?;
        self.db()?.flush().map_err(backend)?;
        Ok(())
    }

    /// Appends samples in blocks with their new count in one atomic batch;
    /// `version`, when given, is written in the same batch (a domain's data
    /// version).
    fn append(
        &self,
        tree: &'static str,
        owner: &str,
        samples: &[Sample],
        version: Option<u64>,
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        let stored = self.tree(tree)?;
        // Read-modify-write of the count: appends are serialised.
        let _one_at_a_time = self.one_writer();
        if tree == MISSION_SAMPLES && !self.has_mission(owner)? {
            return Err(StoreError::NoMission(owner.to_string()));
        }
        if let Some(receipt) = receipt
            && let Some(kept) = stored
                .get(receipt_key(owner, receipt.key.as_str()))
                .map_err(backend)?
        {
            return replayed(receipt, &kept);
        }
        let key = count_key(owner);
        let before = read_u64(stored.get(&key).map_err(backend)?.as_deref());
        let total = before + samples.len() as u64;
        let mut batch = sled::Batch::default();
        // Small batches fill the last block before starting a new one:
        // sled holds memory per key, so keys must grow with the samples,
        // not with the number of batches.
        let mut rest = samples;
        if let Some((first, mut last)) = self.partial_last_block(tree, owner, before)? {
            let (fill, tail) = rest.split_at((BLOCK - last.len()).min(rest.len()));
            last.extend_from_slice(fill);
            batch.insert(block_key(owner, first), encode(&last)?);
            rest = tail;
        }
        let start = total - rest.len() as u64;
        for (first, block) in blocks_of(start, rest) {
            batch.insert(block_key(owner, first), encode(&block)?);
        }
        batch.insert(key, &total.to_be_bytes());
        if let Some(v) = version {
            batch.insert(version_key(owner), &v.to_be_bytes());
        }
        if let Some(receipt) = receipt {
            self.keep_receipt(&stored, &mut batch, owner, receipt, total)?;
        }
        stored.apply_batch(batch).map_err(backend)?;
        Ok(Appended {
            total: total as usize,
            replayed: false,
        })
    }

    /// The lock every write that reads before it writes holds (appends, a
    /// mission's model, update or deletion): one such write at a time.
    fn one_writer(&self) -> std::sync::MutexGuard<'_, ()> {
        self.append_lock
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Whether a mission's record is there (decodable or not).
    fn has_mission(&self, id: &str) -> StoreResult<bool> {
        self.tree("missions")?
            .contains_key(id.as_bytes())
            .map_err(backend)
    }

    /// Every key of `owner` in `tree` (samples, count, version, receipts
    /// and their order in a samples tree; its models in a models tree).
    fn keys_of(&self, tree: &'static str, owner: &str) -> StoreResult<Vec<sled::IVec>> {
        let tree = self.tree(tree)?;
        let mut keys = Vec::new();
        for prefix in super::blocks::every_key_prefix(owner) {
            for kv in tree.scan_prefix(prefix) {
                keys.push(kv.map_err(backend)?.0);
            }
        }
        Ok(keys)
    }

    /// Adds `receipt` (its digest, then the total the client was told) to
    /// `batch` with its place in the owner's order, and forgets the receipt
    /// that falls out of the most recent [`RECEIPTS_KEPT`].
    fn keep_receipt(
        &self,
        stored: &sled::Tree,
        batch: &mut sled::Batch,
        owner: &str,
        receipt: &Receipt,
        total: u64,
    ) -> StoreResult<()> {
        let mut kept = receipt.digest.to_vec();
        kept.extend_from_slice(&total.to_be_bytes());
        batch.insert(receipt_key(owner, receipt.key.as_str()), kept);
        let count = receipt_count_key(owner);
        let n = read_u64(stored.get(&count).map_err(backend)?.as_deref());
        batch.insert(receipt_order_key(owner, n), receipt.key.as_str().as_bytes());
        batch.insert(count, &(n + 1).to_be_bytes());
        if let Some(oldest) = n.checked_sub(RECEIPTS_KEPT) {
            let order = receipt_order_key(owner, oldest);
            if let Some(key) = stored.get(&order).map_err(backend)? {
                let mut forgotten = receipt_prefix(owner);
                forgotten.extend_from_slice(&key);
                batch.remove(forgotten);
            }
            batch.remove(order);
        }
        Ok(())
    }

    /// The owner's last block if it ends at `before` with room left: its
    /// first index and samples.
    fn partial_last_block(
        &self,
        tree: &'static str,
        owner: &str,
        before: u64,
    ) -> StoreResult<Option<(u64, Vec<Sample>)>> {
        let last = self
            .tree(tree)?
            .range(block_key(owner, 0)..block_key(owner, before))
            .next_back()
            .transpose()
            .map_err(backend)?;
        let Some((key, value)) = last else {
            return Ok(None);
        };
        let first = block_first(&key);
        let samples: Vec<Sample> = decode(tree, &value)?;
        let ends_here = first + samples.len() as u64 == before;
        Ok((ends_here && samples.len() < BLOCK).then_some((first, samples)))
    }

    /// Decoded blocks of an owner from `from` (a key) on, each with the
    /// arrival index of its first sample.
    fn blocks(
        &self,
        tree: &'static str,
        owner: &str,
        from: u64,
    ) -> StoreResult<impl DoubleEndedIterator<Item = StoreResult<(u64, Vec<Sample>)>>> {
        let start = self.block_containing(tree, owner, from)?;
        let end = block_key(owner, u64::MAX);
        Ok(self
            .tree(tree)?
            .range(block_key(owner, start)..=end)
            .map(move |kv| {
                let (k, v) = kv.map_err(backend)?;
                Ok((block_first(&k), decode(tree, &v)?))
            }))
    }

    /// The first index of the block holding sample `index` (or `index`
    /// itself when no block starts at or before it).
    fn block_containing(&self, tree: &'static str, owner: &str, index: u64) -> StoreResult<u64> {
        let at_or_before = self
            .tree(tree)?
            .range(block_key(owner, 0)..=block_key(owner, index))
            .next_back()
            .transpose()
            .map_err(backend)?;
        Ok(at_or_before.map_or(index, |(k, _)| block_first(&k)))
    }

    /// Samples of an owner from arrival index `from` on, at most `limit`,
    /// each with its index.
    fn samples_from(
        &self,
        tree: &'static str,
        owner: &str,
        from: u64,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        let mut out = Vec::new();
        for block in self.blocks(tree, owner, from)? {
            let (first, samples) = block?;
            for (i, s) in samples.into_iter().enumerate() {
                let index = first + i as u64;
                if index >= from {
                    if out.len() == limit {
                        return Ok(out);
                    }
                    out.push((index, s));
                }
            }
        }
        Ok(out)
    }

    fn count_owned(&self, tree: &'static str, owner: &str) -> StoreResult<usize> {
        let value = self.tree(tree)?.get(count_key(owner)).map_err(backend)?;
        Ok(read_u64(value.as_deref()) as usize)
    }

    /// A domain record with the data version its samples' last batch set,
    /// when that is the newer one.
    fn with_sample_version(&self, mut record: SourceDomain) -> StoreResult<SourceDomain> {
        let stored = self.tree(DOMAIN_SAMPLES)?;
        if let Some(v) = stored
            .get(version_key(record.name.as_str()))
            .map_err(backend)?
        {
            record.data_version = record.data_version.max(read_u64(Some(&v)));
        }
        Ok(record)
    }

    /// Migration step 3: rewrites each owner's one-sample-per-key entries
    /// (schema 2) as blocks with a count, one atomic batch per owner, so a
    /// crash mid-step leaves every owner in one format or the other and the
    /// step can run again.
    fn reblock_samples(&self) -> StoreResult<()> {
        for tree in [DOMAIN_SAMPLES, MISSION_SAMPLES] {
            let t = self.tree(tree)?;
            let mut per_owner: std::collections::BTreeMap<Vec<u8>, Vec<(sled::IVec, Sample)>> =
                Default::default();
            for kv in t.iter() {
                let (key, value) = kv.map_err(backend)?;
                // A schema-2 entry is one sample: a JSON object, not a block.
                if is_block_key(&key) && value.first() == Some(&b'{') {
                    let owner = key[..key.len() - 9].to_vec();
                    per_owner
                        .entry(owner)
                        .or_default()
                        .push((key, decode(tree, &value)?));
                }
            }
            for (owner, entries) in per_owner {
                let owner = String::from_utf8_lossy(&owner).into_owned();
                let mut batch = sled::Batch::default();
                let samples: Vec<Sample> = entries.iter().map(|(_, s)| s.clone()).collect();
                for (key, _) in &entries {
                    batch.remove(key.clone());
                }
                for (first, block) in blocks_of(0, &samples) {
                    batch.insert(block_key(&owner, first), encode(&block)?);
                }
                batch.insert(count_key(&owner), &(samples.len() as u64).to_be_bytes());
                t.apply_batch(batch).map_err(backend)?;
            }
        }
        Ok(())
    }

    fn owned(&self, tree: &'static str, owner: &str) -> StoreResult<Vec<Sample>> {
        let mut out = Vec::new();
        for block in self.blocks(tree, owner, 0)? {
            out.extend(block?.1);
        }
        Ok(out)
    }
}

mod backup;
mod full_disk;
mod store_impl;
#[cfg(test)]
mod tests;
