//! [`Store`] on [`SledStore`]: each record kind in its tree, decoded into
//! its domain type (undecodable records quarantined), samples in blocks.

use super::super::codec::model_key;
use super::super::map_records::{MAPS, MapRecord};
use super::super::records::{DomainRecord, MissionModelRecord, MissionRecord, ReferenceRecord};
use sled::Transactional;
use sled::transaction::{ConflictableTransactionError, TransactionError};

use super::super::{Appended, JobClaim, Quarantined, Store, StoreError, StoreResult};
use super::{DOMAIN_SAMPLES, META, MISSION_SAMPLES, SledStore, backend};
use crate::domain::terrain_map::TerrainMap;
use crate::domain::{Mission, MissionModel, Receipt, ReferenceFit, SourceDomain};
use crate::samples::{Index, Sample};
use crate::store::blocks::read_u64;

/// The tree of mission models, keyed `mission\0index`.
const MISSION_MODELS: &str = "mission_models";

/// The meta key holding the last mission number handed out.
const MISSION_NUMBER: &[u8] = b"mission_number";

impl Store for SledStore {
    fn put_domain(&self, domain: &SourceDomain) -> StoreResult<()> {
        self.put::<DomainRecord>("domains", domain.name.as_str(), domain)
    }

    fn domain(&self, name: &str) -> StoreResult<Option<SourceDomain>> {
        self.get::<DomainRecord>("domains", name)?
            .map(|d| self.with_sample_version(d))
            .transpose()
    }

    fn domains(&self) -> StoreResult<Vec<SourceDomain>> {
        self.all::<DomainRecord>("domains")?
            .into_iter()
            .map(|d| self.with_sample_version(d))
            .collect()
    }

    fn delete_domain(&self, name: &str) -> StoreResult<bool> {
        // Not one batch across its trees: a snapshot waits for all of it.
        let _one_at_a_time = self.one_writer();
        let existed = self
            .tree("domains")?
            .remove(name.as_bytes())
            .map_err(backend)?
            .is_some();
        for tree in [DOMAIN_SAMPLES, "domain_models"] {
            let mut batch = sled::Batch::default();
            for key in self.keys_of(tree, name)? {
                batch.remove(key);
            }
            self.tree(tree)?.apply_batch(batch).map_err(backend)?;
        }
        Ok(existed)
    }

    fn put_map(&self, map: &TerrainMap) -> StoreResult<()> {
        self.put::<MapRecord>(MAPS, map.name.as_str(), map)
    }

    fn map(&self, name: &str) -> StoreResult<Option<TerrainMap>> {
        self.get::<MapRecord>(MAPS, name)
    }

    fn map_names(&self) -> StoreResult<Vec<String>> {
        self.tree(MAPS)?
            .iter()
            .keys()
            .map(|k| {
                k.map(|k| String::from_utf8_lossy(&k).into_owned())
                    .map_err(backend)
            })
            .collect()
    }

    fn delete_map(&self, name: &str) -> StoreResult<bool> {
        let _one_at_a_time = self.one_writer();
        let existed = self
            .tree(MAPS)?
            .remove(name.as_bytes())
            .map_err(backend)?
            .is_some();
        self.quarantine.release(MAPS, name);
        Ok(existed)
    }

    fn append_domain_samples(
        &self,
        name: &str,
        samples: &[Sample],
        data_version: u64,
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        if self.domain(name)?.is_none() {
            self.put_domain(&SourceDomain {
                name: crate::domain::DomainName::parse("name", name)
                    .map_err(|e| super::super::StoreError::Backend(e.to_string()))?,
                description: String::new(),
                anchors: vec![],
                provenance: None,
                data_version,
            })?;
        }
        // The samples and the data version go in one batch: a reader (or a
        // crash) never sees the new samples under the old data version,
        // which would leave a stale reference GPR looking current.
        self.append(DOMAIN_SAMPLES, name, samples, Some(data_version), receipt)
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

    fn put_mission(&self, mission: &Mission) -> StoreResult<()> {
        self.put::<MissionRecord>("missions", mission.id.as_str(), mission)
    }

    fn mission(&self, id: &str) -> StoreResult<Option<Mission>> {
        self.get::<MissionRecord>("missions", id)
    }

    fn missions(&self) -> StoreResult<Vec<Mission>> {
        self.all::<MissionRecord>("missions")
    }

    fn update_mission(&self, mission: &Mission) -> StoreResult<()> {
        let _one_at_a_time = self.one_writer();
        if !self.has_mission(mission.id.as_str())? {
            return Err(StoreError::NoMission(mission.id.to_string()));
        }
        self.put_mission(mission)
    }

    fn delete_mission(&self, id: &str) -> StoreResult<bool> {
        let _one_at_a_time = self.one_writer();
        if !self.has_mission(id)? {
            return Ok(false);
        }
        let sample_keys = self.keys_of(MISSION_SAMPLES, id)?;
        let model_keys = self.keys_of(MISSION_MODELS, id)?;
        let trees = (
            &self.tree("missions")?,
            &self.tree(MISSION_SAMPLES)?,
            &self.tree(MISSION_MODELS)?,
        );
        // One transaction over the three trees: a crash leaves the mission
        // whole or gone, never its samples without their record.
        trees
            .transaction(|(missions, samples, models)| {
                missions.remove(id.as_bytes())?;
                for key in &sample_keys {
                    samples.remove(key)?;
                }
                for key in &model_keys {
                    models.remove(key)?;
                }
                Ok::<(), ConflictableTransactionError<()>>(())
            })
            .map_err(|e: TransactionError<()>| StoreError::Backend(format!("{e:?}")))?;
        self.quarantine.release_mission(id);
        Ok(true)
    }

    fn append_mission_samples(
        &self,
        id: &str,
        samples: &[Sample],
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        self.noting(self.append(MISSION_SAMPLES, id, samples, None, receipt))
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

    fn put_reference(&self, reference: &ReferenceFit) -> StoreResult<()> {
        self.put::<ReferenceRecord>(
            "domain_models",
            &model_key(reference.domain.as_str(), reference.index),
            reference,
        )
    }

    fn reference(&self, domain: &str, index: Index) -> StoreResult<Option<ReferenceFit>> {
        self.get::<ReferenceRecord>("domain_models", &model_key(domain, index))
    }

    // One process: no one else claims a job, so a claim is never stale.
    fn put_mission_model(
        &self,
        model: &MissionModel,
        _claim: Option<&JobClaim>,
    ) -> StoreResult<()> {
        let _one_at_a_time = self.one_writer();
        if !self.has_mission(model.mission.as_str())? {
            return Err(StoreError::NoMission(model.mission.to_string()));
        }
        self.put::<MissionModelRecord>(
            MISSION_MODELS,
            &model_key(model.mission.as_str(), model.index),
            model,
        )
    }

    fn mission_models(&self) -> StoreResult<Vec<MissionModel>> {
        self.all::<MissionModelRecord>("mission_models")
    }

    fn mission_model(&self, mission: &str, index: Index) -> StoreResult<Option<MissionModel>> {
        self.get::<MissionModelRecord>("mission_models", &model_key(mission, index))
    }

    fn next_id(&self) -> StoreResult<u64> {
        self.db()?.generate_id().map_err(backend)
    }

    fn next_mission_number(&self) -> StoreResult<u64> {
        let meta = self.tree(META)?;
        loop {
            let old = meta.get(MISSION_NUMBER).map_err(backend)?;
            let last = match &old {
                Some(v) => read_u64(Some(v)),
                // Missions made before this counter took numbers from the
                // shared id sequence: go on past the highest.
                None => self
                    .missions()?
                    .iter()
                    .filter_map(|m| m.id.as_str().strip_prefix('m')?.parse::<u64>().ok())
                    .max()
                    .unwrap_or(0),
            };
            let next = (last + 1).to_be_bytes();
            let swapped = meta
                .compare_and_swap(MISSION_NUMBER, old, Some(&next[..]))
                .map_err(backend)?;
            if swapped.is_ok() {
                return Ok(last + 1);
            }
        }
    }

    fn size_on_disk(&self) -> StoreResult<u64> {
        self.db()?.size_on_disk().map_err(backend)
    }

    fn snapshot(
        &self,
        out: &mut dyn std::io::Write,
    ) -> StoreResult<Vec<crate::store::backup::TreeCount>> {
        SledStore::snapshot(self, out)
    }

    fn quarantined(&self) -> Vec<Quarantined> {
        self.quarantined_records()
    }

    fn flush(&self) -> StoreResult<()> {
        self.noting(
            self.commit
                .durable(|| self.db()?.flush().map(|_| ()).map_err(backend)),
        )
    }

    fn reachable(&self) -> StoreResult<()> {
        self.recover_space()
    }
}
