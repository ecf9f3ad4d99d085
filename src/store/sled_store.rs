//! The [`Store`] on sled: one tree per record kind, samples keyed by owner
//! then a big-endian id so iteration is arrival order, batches applied
//! atomically, and the schema version checked and migrated at open.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::blocks::{
    block_first, block_key, blocks_of, count_key, is_block_key, owner_prefix, read_u64, version_key,
};
use super::migrations::{current_version, steps};
use super::{
    DomainRecord, MissionModelRecord, MissionRecord, ReferenceRecord, Store, StoreError,
    StoreResult,
};
use crate::samples::{Index, Sample};

/// sled's page cache by default: 64 MiB (sled's own default is 1 GiB, more
/// than a rover-side deployment has to spare; see the README's memory table).
pub const DEFAULT_CACHE_BYTES: u64 = 64 << 20;

const META: &str = "meta";
const DOMAIN_SAMPLES: &str = "domain_samples";
const MISSION_SAMPLES: &str = "mission_samples";
const SCHEMA_KEY: &[u8] = b"schema_version";

/// sled-backed store.
pub struct SledStore {
    db: sled::Db,
    append_lock: std::sync::Mutex<()>,
}

fn backend(e: sled::Error) -> StoreError {
    StoreError::Backend(e.to_string())
}

fn model_key(owner: &str, index: Index) -> String {
    format!("{owner}\0{}", index.name())
}

fn encode<T: Serialize>(value: &T) -> StoreResult<Vec<u8>> {
    serde_json::to_vec(value).map_err(|e| StoreError::Backend(e.to_string()))
}

fn decode<T: DeserializeOwned>(tree: &'static str, bytes: &[u8]) -> StoreResult<T> {
    serde_json::from_slice(bytes).map_err(|e| StoreError::Corrupt {
        tree,
        reason: e.to_string(),
    })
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
        // sled releases its file lock only when its background flusher has
        // exited, a moment after the last handle drops: a store closed and
        // reopened in one process (a restart in place, the tests) needs a few
        // tries. Another holder of the lock still fails within 2 s.
        let mut attempt = 0;
        let db = loop {
            match sled::Config::new()
                .path(dir)
                .cache_capacity(cache_bytes)
                .open()
            {
                Ok(db) => break db,
                Err(sled::Error::Io(io)) if io.to_string().contains("lock") => {
                    attempt += 1;
                    if attempt >= 40 {
                        return Err(StoreError::Locked(dir.display().to_string()));
                    }
                    std::thread::sleep(std::time::Duration::from_millis(50));
                }
                Err(other) => return Err(backend(other)),
            }
        };
        let store = Self {
            db,
            append_lock: std::sync::Mutex::new(()),
        };
        store.migrate()?;
        Ok(store)
    }

    /// The schema version on disk (0 for a new store).
    pub fn schema_version(&self) -> StoreResult<u32> {
        let meta = self.db.open_tree(META).map_err(backend)?;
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
        let meta = self.db.open_tree(META).map_err(backend)?;
        for step in steps()?.into_iter().filter(|s| s.version > found) {
            for tree in &step.create_trees {
                self.db.open_tree(tree).map_err(backend)?;
            }
            if step.reblock_samples {
                self.reblock_samples()?;
            }
            // The version is written last: a crash mid-step re-runs the step,
            // and every step is idempotent (creating a tree that exists is a no-op).
            meta.insert(SCHEMA_KEY, &step.version.to_be_bytes())
                .map_err(backend)?;
        }
        self.db.flush().map_err(backend)?;
        Ok(())
    }

    /// Writes a raw schema version: for tests that make stores of other versions.
    pub fn force_schema_version(&self, version: u32) -> StoreResult<()> {
        let meta = self.db.open_tree(META).map_err(backend)?;
        meta.insert(SCHEMA_KEY, &version.to_be_bytes())
            .map_err(backend)?;
        self.db.flush().map_err(backend)?;
        Ok(())
    }

    fn tree(&self, name: &'static str) -> StoreResult<sled::Tree> {
        self.db.open_tree(name).map_err(backend)
    }

    fn put<T: Serialize>(&self, tree: &'static str, key: &str, value: &T) -> StoreResult<()> {
        self.tree(tree)?
            .insert(key.as_bytes(), encode(value)?)
            .map_err(backend)?;
        Ok(())
    }

    fn get<T: DeserializeOwned>(&self, tree: &'static str, key: &str) -> StoreResult<Option<T>> {
        self.tree(tree)?
            .get(key.as_bytes())
            .map_err(backend)?
            .map(|v| decode(tree, &v))
            .transpose()
    }

    fn all<T: DeserializeOwned>(&self, tree: &'static str) -> StoreResult<Vec<T>> {
        self.tree(tree)?
            .iter()
            .map(|kv| kv.map_err(backend).and_then(|(_, v)| decode(tree, &v)))
            .collect()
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
    ) -> StoreResult<usize> {
        let stored = self.tree(tree)?;
        // Read-modify-write of the count: appends are serialised.
        let _one_at_a_time = self
            .append_lock
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let key = count_key(owner);
        let before = read_u64(stored.get(&key).map_err(backend)?.as_deref());
        let total = before + samples.len() as u64;
        let mut batch = sled::Batch::default();
        for (first, block) in blocks_of(before, samples) {
            batch.insert(block_key(owner, first), encode(&block)?);
        }
        batch.insert(key, &total.to_be_bytes());
        if let Some(v) = version {
            batch.insert(version_key(owner), &v.to_be_bytes());
        }
        stored.apply_batch(batch).map_err(backend)?;
        Ok(total as usize)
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
    fn with_sample_version(&self, mut record: DomainRecord) -> StoreResult<DomainRecord> {
        let stored = self.tree(DOMAIN_SAMPLES)?;
        if let Some(v) = stored.get(version_key(&record.name)).map_err(backend)? {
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

impl Store for SledStore {
    fn put_domain(&self, domain: &DomainRecord) -> StoreResult<()> {
        self.put("domains", &domain.name, domain)
    }

    fn domain(&self, name: &str) -> StoreResult<Option<DomainRecord>> {
        self.get::<DomainRecord>("domains", name)?
            .map(|d| self.with_sample_version(d))
            .transpose()
    }

    fn domains(&self) -> StoreResult<Vec<DomainRecord>> {
        self.all::<DomainRecord>("domains")?
            .into_iter()
            .map(|d| self.with_sample_version(d))
            .collect()
    }

    fn delete_domain(&self, name: &str) -> StoreResult<bool> {
        let existed = self
            .tree("domains")?
            .remove(name.as_bytes())
            .map_err(backend)?
            .is_some();
        let samples = self.tree("domain_samples")?;
        let mut batch = sled::Batch::default();
        for kv in samples.scan_prefix(owner_prefix(name)) {
            batch.remove(kv.map_err(backend)?.0);
        }
        batch.remove(count_key(name));
        batch.remove(version_key(name));
        samples.apply_batch(batch).map_err(backend)?;
        let models = self.tree("domain_models")?;
        let mut batch = sled::Batch::default();
        for kv in models.scan_prefix(owner_prefix(name)) {
            batch.remove(kv.map_err(backend)?.0);
        }
        models.apply_batch(batch).map_err(backend)?;
        Ok(existed)
    }

    fn append_domain_samples(
        &self,
        name: &str,
        samples: &[Sample],
        data_version: u64,
    ) -> StoreResult<usize> {
        if self.domain(name)?.is_none() {
            self.put_domain(&DomainRecord {
                name: name.to_string(),
                description: String::new(),
                anchors: vec![],
                provenance: None,
                data_version,
            })?;
        }
        // The samples and the data version go in one batch: a reader (or a
        // crash) never sees the new samples under the old data version,
        // which would leave a stale reference GPR looking current.
        self.append(DOMAIN_SAMPLES, name, samples, Some(data_version))
    }

    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>> {
        self.owned("domain_samples", name)
    }

    fn domain_samples_from(&self, name: &str, start: usize) -> StoreResult<Vec<Sample>> {
        Ok(self
            .samples_from(DOMAIN_SAMPLES, name, start as u64, usize::MAX)?
            .into_iter()
            .map(|(_, s)| s)
            .collect())
    }

    fn domain_sample_count(&self, name: &str) -> StoreResult<usize> {
        self.count_owned(DOMAIN_SAMPLES, name)
    }

    fn put_mission(&self, mission: &MissionRecord) -> StoreResult<()> {
        self.put("missions", &mission.id, mission)
    }

    fn mission(&self, id: &str) -> StoreResult<Option<MissionRecord>> {
        self.get("missions", id)
    }

    fn missions(&self) -> StoreResult<Vec<MissionRecord>> {
        self.all("missions")
    }

    fn append_mission_samples(&self, id: &str, samples: &[Sample]) -> StoreResult<usize> {
        self.append(MISSION_SAMPLES, id, samples, None)
    }

    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>> {
        self.owned("mission_samples", id)
    }

    fn mission_sample_count(&self, id: &str) -> StoreResult<usize> {
        self.count_owned(MISSION_SAMPLES, id)
    }

    fn recent_mission_samples(&self, id: &str, n: usize) -> StoreResult<Vec<Sample>> {
        let mut recent: Vec<Sample> = Vec::with_capacity(n);
        for block in self.blocks(MISSION_SAMPLES, id, 0)?.rev() {
            let (_, samples) = block?;
            recent.extend(samples.into_iter().rev());
            if recent.len() >= n {
                break;
            }
        }
        recent.truncate(n);
        recent.reverse();
        Ok(recent)
    }

    fn mission_samples_page(
        &self,
        id: &str,
        cursor: Option<u64>,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        let from = cursor.map_or(0, |c| c.saturating_add(1));
        self.samples_from(MISSION_SAMPLES, id, from, limit)
    }

    fn put_reference(&self, reference: &ReferenceRecord) -> StoreResult<()> {
        self.put(
            "domain_models",
            &model_key(&reference.domain, reference.index),
            reference,
        )
    }

    fn reference(&self, domain: &str, index: Index) -> StoreResult<Option<ReferenceRecord>> {
        self.get("domain_models", &model_key(domain, index))
    }

    fn put_mission_model(&self, model: &MissionModelRecord) -> StoreResult<()> {
        self.put(
            "mission_models",
            &model_key(&model.mission, model.index),
            model,
        )
    }

    fn mission_models(&self) -> StoreResult<Vec<MissionModelRecord>> {
        self.all("mission_models")
    }

    fn next_id(&self) -> StoreResult<u64> {
        self.db.generate_id().map_err(backend)
    }

    fn size_on_disk(&self) -> StoreResult<u64> {
        self.db.size_on_disk().map_err(backend)
    }

    fn flush(&self) -> StoreResult<()> {
        self.db.flush().map(|_| ()).map_err(backend)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(domain: &str, pitch: f64) -> Sample {
        Sample {
            slip: Some(pitch / 30.0),
            power_w: Some(20.0 + pitch),
            rover: Some("r1".into()),
            ..Sample::at(domain, pitch)
        }
    }

    fn temp_dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("travd-store-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn pages_recent_samples_and_positions_cross_block_boundaries() {
        let dir = temp_dir("blocks");
        let store = SledStore::open(&dir).unwrap();
        let pitch = |i: usize| i as f64 / 100.0;
        // Three batches: 700 (two blocks), 5, 900 (two blocks).
        let mut all = 0;
        for n in [700, 5, 900] {
            let batch: Vec<Sample> = (all..all + n).map(|i| sample("m", pitch(i))).collect();
            all += n;
            assert_eq!(store.append_mission_samples("m", &batch).unwrap(), all);
        }
        store
            .append_mission_samples("m2", &[sample("m2", 1.0)])
            .unwrap();
        assert_eq!(store.mission_sample_count("m").unwrap(), 1605);
        let recent = store.recent_mission_samples("m", 600).unwrap();
        let want: Vec<f64> = (1005..1605).map(pitch).collect();
        assert_eq!(recent.iter().map(|s| s.pitch_deg).collect::<Vec<_>>(), want);
        assert_eq!(store.recent_mission_samples("m", 5000).unwrap().len(), 1605);
        // Paging from the start to the end, 333 at a time, sees each once.
        let (mut seen, mut cursor) = (Vec::new(), None);
        loop {
            let page = store.mission_samples_page("m", cursor, 333).unwrap();
            if page.is_empty() {
                break;
            }
            cursor = page.last().map(|(c, _)| *c);
            seen.extend(page.into_iter().map(|(c, s)| (c, s.pitch_deg)));
        }
        let want: Vec<(u64, f64)> = (0..1605).map(|i| (i as u64, pitch(i))).collect();
        assert_eq!(seen, want);
        let from: Vec<f64> = store
            .append_domain_samples(
                "d",
                &(0..1200).map(|i| sample("d", pitch(i))).collect::<Vec<_>>(),
                4,
            )
            .and_then(|_| store.domain_samples_from("d", 1100))
            .unwrap()
            .iter()
            .map(|s| s.pitch_deg)
            .collect();
        assert_eq!(from, (1100..1200).map(pitch).collect::<Vec<_>>());
        assert!(store.delete_domain("d").unwrap());
        assert_eq!(store.domain_sample_count("d").unwrap(), 0);
    }

    #[test]
    fn samples_keep_arrival_order_per_owner_and_survive_reopen() {
        let dir = temp_dir("order");
        {
            let store = SledStore::open(&dir).unwrap();
            assert_eq!(store.schema_version().unwrap(), current_version());
            let a: Vec<Sample> = (0..5).map(|i| sample("a", i as f64)).collect();
            assert_eq!(store.append_domain_samples("a", &a, 1).unwrap(), 5);
            assert_eq!(
                store
                    .append_domain_samples("ab", &[sample("ab", 9.0)], 2)
                    .unwrap(),
                1
            );
            assert_eq!(
                store
                    .append_domain_samples("a", &[sample("a", 7.0)], 3)
                    .unwrap(),
                6
            );
            store.flush().unwrap();
        }
        let store = SledStore::open(&dir).unwrap();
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
        store
            .put_domain(&DomainRecord {
                name: "a".into(),
                description: "d".into(),
                anchors: vec![],
                provenance: None,
                data_version: 1,
            })
            .unwrap();
        let reference = |domain: &str| ReferenceRecord {
            domain: domain.into(),
            index: Index::Slip,
            data_version: 1,
            fitted_at: 0.0,
            model: crate::engine::export::GpExport {
                hyperparameters: crate::engine::kernel::Kernel::from_log_params(
                    crate::engine::KernelKind::SquaredExponential,
                    1,
                    &[0.0, 1.0],
                ),
                noise_variance: 0.1,
                normalization: crate::engine::data::Normalization {
                    mean: 0.0,
                    std: 1.0,
                },
                log_marginal_likelihood: -1.0,
                data: crate::engine::export::GpDataExport::Data(
                    crate::engine::export::DataExport {
                        x: vec![vec![1.0]],
                        y: vec![0.5],
                        anchor: vec![],
                    },
                ),
            },
            samples_seen: 1,
            fitted_on: 1,
            anchors: vec![],
        };
        store.put_reference(&reference("a")).unwrap();
        store.put_reference(&reference("ab")).unwrap();
        assert_eq!(
            store.reference("a", Index::Slip).unwrap(),
            Some(reference("a"))
        );
        assert_eq!(store.reference("a", Index::Power).unwrap(), None);
        assert!(store.delete_domain("a").unwrap());
        assert_eq!(store.reference("a", Index::Slip).unwrap(), None);
        assert!(store.reference("ab", Index::Slip).unwrap().is_some());
        assert!(store.domain_samples("a").unwrap().is_empty());
        assert_eq!(
            store.domain_samples("ab").unwrap().len(),
            1,
            "a prefix of another domain is untouched"
        );
    }

    #[test]
    fn a_store_in_use_is_refused_with_a_clear_error() {
        let dir = temp_dir("locked");
        let _held = SledStore::open(&dir).unwrap();
        assert!(matches!(SledStore::open(&dir), Err(StoreError::Locked(_))));
    }

    #[test]
    fn newer_store_is_refused_and_v0_is_migrated() {
        let dir = temp_dir("version");
        {
            let store = SledStore::open(&dir).unwrap();
            store.force_schema_version(current_version() + 1).unwrap();
        }
        assert!(
            matches!(SledStore::open(&dir), Err(StoreError::TooNew { found, .. }) if found == current_version() + 1)
        );
        let dir0 = temp_dir("v0");
        {
            let store = SledStore::open(&dir0).unwrap();
            store.force_schema_version(0).unwrap();
        }
        assert_eq!(
            SledStore::open(&dir0).unwrap().schema_version().unwrap(),
            current_version()
        );
    }
}
