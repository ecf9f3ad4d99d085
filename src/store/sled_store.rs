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

const META: &str = "meta";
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
    /// Opens (creating if needed) the store in `dir`, migrating it to the
    /// current schema; refuses a store from a newer travd.
    pub fn open(dir: &Path) -> StoreResult<Self> {
        // sled releases its file lock only when its background flusher has
        // exited, a moment after the last handle drops: a store closed and
        // reopened in one process (a restart in place, the tests) needs a few
        // tries. Another holder of the lock still fails within 2 s.
        let mut attempt = 0;
        let db = loop {
            match sled::open(dir) {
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
        let t = self.tree(tree)?;
        let mut batch = sled::Batch::default();
        for (key, value) in self.sample_entries(owner, samples)? {
            batch.insert(key, value);
        }
        t.apply_batch(batch).map_err(backend)?;
        self.count_owned(tree, owner)
    }

    fn count_owned(&self, tree: &'static str, owner: &str) -> StoreResult<usize> {
        Ok(self.tree(tree)?.scan_prefix(owner_prefix(owner)).count())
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
        use sled::transaction::{ConflictableTransactionError, TransactionError};
        let domains = self.tree("domains")?;
        let stored = self.tree("domain_samples")?;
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
        (&domains, &stored)
            .transaction(|(d, s)| {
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
                Ok(())
            })
            .map_err(|e| match e {
                TransactionError::Abort(e) => e,
                TransactionError::Storage(e) => backend(e),
            })?;
        self.count_owned("domain_samples", name)
    }

    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>> {
        self.owned("domain_samples", name)
    }

    fn domain_sample_count(&self, name: &str) -> StoreResult<usize> {
        self.count_owned("domain_samples", name)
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
                data: crate::engine::export::DataExport {
                    x: vec![vec![1.0]],
                    y: vec![0.5],
                    anchor: vec![],
                },
            },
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
