//! The [`Store`] on sled: one tree per record kind, samples keyed by owner
//! then a big-endian id so iteration is arrival order, batches applied
//! atomically, and the schema version checked and migrated at open.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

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
const COUNTS: &str = "sample_counts";
const DOMAIN_SAMPLES: &str = "domain_samples";
const MISSION_SAMPLES: &str = "mission_samples";
const SCHEMA_KEY: &[u8] = b"schema_version";

/// sled-backed store.
pub struct SledStore {
    db: sled::Db,
}

fn backend(e: sled::Error) -> StoreError {
    StoreError::Backend(e.to_string())
}

fn owner_prefix(owner: &str) -> Vec<u8> {
    let mut k = owner.as_bytes().to_vec();
    k.push(0);
    k
}

fn model_key(owner: &str, index: Index) -> String {
    format!("{owner}\0{}", index.name())
}

fn count_key(tree: &str, owner: &str) -> Vec<u8> {
    let mut k = tree.as_bytes().to_vec();
    k.push(0);
    k.extend_from_slice(owner.as_bytes());
    k
}

fn read_count(value: Option<&[u8]>) -> u64 {
    value
        .and_then(|v| <[u8; 8]>::try_from(v).ok())
        .map_or(0, u64::from_be_bytes)
}

fn transaction_error(e: sled::transaction::TransactionError<StoreError>) -> StoreError {
    match e {
        sled::transaction::TransactionError::Abort(e) => e,
        sled::transaction::TransactionError::Storage(e) => backend(e),
    }
}

/// The arrival id at the end of a sample key (owner, 0, big-endian id).
fn key_id(key: &[u8]) -> u64 {
    key.len()
        .checked_sub(8)
        .and_then(|at| <[u8; 8]>::try_from(&key[at..]).ok())
        .map_or(0, u64::from_be_bytes)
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
        let store = Self { db };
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
            if step.recount_samples {
                self.recount_samples()?;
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

    fn sample_entries(
        &self,
        owner: &str,
        samples: &[Sample],
    ) -> StoreResult<Vec<(Vec<u8>, Vec<u8>)>> {
        samples
            .iter()
            .map(|s| {
                let mut key = owner_prefix(owner);
                key.extend_from_slice(&self.db.generate_id().map_err(backend)?.to_be_bytes());
                Ok((key, encode(s)?))
            })
            .collect()
    }

    fn append(&self, tree: &'static str, owner: &str, samples: &[Sample]) -> StoreResult<usize> {
        use sled::Transactional;
        let stored = self.tree(tree)?;
        let counts = self.tree(COUNTS)?;
        let entries = self.sample_entries(owner, samples)?;
        let key = count_key(tree, owner);
        // Samples and their count change in one transaction: the count is
        // what every later ingest and retrain trusts instead of a scan.
        (&stored, &counts)
            .transaction(|(s, c)| {
                for (k, v) in &entries {
                    s.insert(k.as_slice(), v.as_slice())?;
                }
                let total = read_count(c.get(&key)?.as_deref()) + entries.len() as u64;
                c.insert(key.as_slice(), &total.to_be_bytes())?;
                Ok(total as usize)
            })
            .map_err(transaction_error)
    }

    fn count_owned(&self, tree: &'static str, owner: &str) -> StoreResult<usize> {
        let counts = self.tree(COUNTS)?;
        let value = counts.get(count_key(tree, owner)).map_err(backend)?;
        Ok(read_count(value.as_deref()) as usize)
    }

    /// Computes every owner's count from the samples (migration step 3).
    fn recount_samples(&self) -> StoreResult<()> {
        let counts = self.tree(COUNTS)?;
        for tree in [DOMAIN_SAMPLES, MISSION_SAMPLES] {
            let mut per_owner: std::collections::BTreeMap<Vec<u8>, u64> = Default::default();
            for kv in self.tree(tree)?.iter() {
                let (key, _) = kv.map_err(backend)?;
                let owner_len = key.len().saturating_sub(8 + 1);
                *per_owner.entry(key[..owner_len].to_vec()).or_default() += 1;
            }
            for (owner, n) in per_owner {
                let owner = String::from_utf8_lossy(&owner).into_owned();
                counts
                    .insert(count_key(tree, &owner), &n.to_be_bytes())
                    .map_err(backend)?;
            }
        }
        Ok(())
    }

    fn owned(&self, tree: &'static str, owner: &str) -> StoreResult<Vec<Sample>> {
        self.tree(tree)?
            .scan_prefix(owner_prefix(owner))
            .map(|kv| kv.map_err(backend).and_then(|(_, v)| decode(tree, &v)))
            .collect()
    }
}

impl Store for SledStore {
    fn put_domain(&self, domain: &DomainRecord) -> StoreResult<()> {
        self.put("domains", &domain.name, domain)
    }

    fn domain(&self, name: &str) -> StoreResult<Option<DomainRecord>> {
        self.get("domains", name)
    }

    fn domains(&self) -> StoreResult<Vec<DomainRecord>> {
        self.all("domains")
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
        samples.apply_batch(batch).map_err(backend)?;
        self.tree(COUNTS)?
            .remove(count_key(DOMAIN_SAMPLES, name))
            .map_err(backend)?;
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
        use sled::Transactional;
        use sled::transaction::ConflictableTransactionError;
        let domains = self.tree("domains")?;
        let stored = self.tree("domain_samples")?;
        let counts = self.tree(COUNTS)?;
        let count = count_key(DOMAIN_SAMPLES, name);
        let entries = self.sample_entries(name, samples)?;
        let fresh = DomainRecord {
            name: name.to_string(),
            description: String::new(),
            anchors: vec![],
            provenance: None,
            data_version,
        };
        // One transaction over both trees: a reader (or a crash) never sees
        // the new samples under the old data version, which would leave a
        // stale reference GPR looking current.
        (&domains, &stored, &counts)
            .transaction(|(d, s, c)| {
                let mut record = match d.get(name.as_bytes())? {
                    Some(v) => decode::<DomainRecord>("domains", &v)
                        .map_err(ConflictableTransactionError::Abort)?,
                    None => fresh.clone(),
                };
                record.data_version = data_version;
                d.insert(
                    name.as_bytes(),
                    encode(&record).map_err(ConflictableTransactionError::Abort)?,
                )?;
                for (key, value) in &entries {
                    s.insert(key.as_slice(), value.as_slice())?;
                }
                let total = read_count(c.get(&count)?.as_deref()) + entries.len() as u64;
                c.insert(count.as_slice(), &total.to_be_bytes())?;
                Ok(total as usize)
            })
            .map_err(transaction_error)
    }

    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>> {
        self.owned("domain_samples", name)
    }

    fn domain_samples_from(&self, name: &str, start: usize) -> StoreResult<Vec<Sample>> {
        self.tree(DOMAIN_SAMPLES)?
            .scan_prefix(owner_prefix(name))
            .skip(start)
            .map(|kv| {
                kv.map_err(backend)
                    .and_then(|(_, v)| decode(DOMAIN_SAMPLES, &v))
            })
            .collect()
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
        self.append("mission_samples", id, samples)
    }

    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>> {
        self.owned("mission_samples", id)
    }

    fn mission_sample_count(&self, id: &str) -> StoreResult<usize> {
        self.count_owned(MISSION_SAMPLES, id)
    }

    fn recent_mission_samples(&self, id: &str, n: usize) -> StoreResult<Vec<Sample>> {
        let mut recent: Vec<Sample> = self
            .tree(MISSION_SAMPLES)?
            .scan_prefix(owner_prefix(id))
            .rev()
            .take(n)
            .map(|kv| {
                kv.map_err(backend)
                    .and_then(|(_, v)| decode(MISSION_SAMPLES, &v))
            })
            .collect::<StoreResult<_>>()?;
        recent.reverse();
        Ok(recent)
    }

    fn mission_samples_page(
        &self,
        id: &str,
        cursor: Option<u64>,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        let prefix = owner_prefix(id);
        let mut start = prefix.clone();
        if let Some(c) = cursor {
            // The first key after the cursor's.
            start.extend_from_slice(&c.saturating_add(1).to_be_bytes());
        }
        let mut end = prefix;
        end.extend_from_slice(&u64::MAX.to_be_bytes());
        self.tree(MISSION_SAMPLES)?
            .range(start..=end)
            .take(limit)
            .map(|kv| {
                let (k, v) = kv.map_err(backend)?;
                Ok((key_id(&k), decode(MISSION_SAMPLES, &v)?))
            })
            .collect()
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
