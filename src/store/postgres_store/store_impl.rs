//! [`Store`] on the [`Database`] behind a `PostgresStore`: one
//! transaction per call; record rows
//! decoded into their domain types (undecodable ones quarantined under the
//! sled tree's name), samples in blocks.

use r2d2_postgres::postgres::types::ToSql;
use r2d2_postgres::postgres::{Row, Transaction};

use super::super::codec::{self, decode, encode, model_key};
use super::super::map_records::{MAPS, MapRecord};
use super::super::records::{
    DomainRecord, MissionModelRecord, MissionRecord, Record, ReferenceRecord,
};
use super::super::{Appended, JobClaim, Quarantined, Store, StoreError, StoreEvent, StoreResult};
use super::{Database, backend};
use crate::domain::terrain_map::TerrainMap;
use crate::domain::{Mission, MissionModel, RECEIPTS_KEPT, Receipt, ReferenceFit, SourceDomain};
use crate::samples::{Index, Sample};
use crate::store::blocks::blocks_of;

/// Sample owners, as the `kind` column names them.
const DOMAIN: &str = "domain";
const MISSION: &str = "mission";

/// The domain's data version as its last sample batch set it, when newer.
const DOMAIN_WITH_VERSION: &str = "SELECT d.name, d.record, o.data_version FROM domains d \
     LEFT JOIN sample_owners o ON o.kind = 'domain' AND o.owner = d.name";

impl Database {
    fn parse<R: Record>(
        &self,
        tree: &'static str,
        key: &str,
        bytes: &[u8],
    ) -> StoreResult<R::Domain> {
        codec::parse_record::<R>(&self.quarantine, tree, key, bytes)
    }

    /// A domain row (name, record, data version of its samples) as its value.
    fn domain_of(&self, row: &Row) -> StoreResult<SourceDomain> {
        let name: String = row.get(0);
        let bytes: Vec<u8> = row.get(1);
        let version: Option<i64> = row.get(2);
        let mut domain = self.parse::<DomainRecord>("domains", &name, &bytes)?;
        if let Some(v) = version {
            domain.data_version = domain.data_version.max(v as u64);
        }
        Ok(domain)
    }

    /// Appends `samples` to an owner in one transaction: the owner's row
    /// locked (one owner's batches serialised across replicas), a kept
    /// receipt answered as before, the blocks, count, data version and
    /// receipt written together.
    fn append(
        &self,
        kind: &str,
        owner: &str,
        samples: &[Sample],
        version: Option<u64>,
        receipt: Option<&Receipt>,
        bare_domain: Option<&[u8]>,
    ) -> StoreResult<Appended> {
        let mut client = self.connection()?;
        let mut tx = client.transaction().map_err(backend)?;
        if kind == MISSION {
            lock_mission(&mut tx, owner)?;
        }
        if let Some(record) = bare_domain {
            tx.execute(
                "INSERT INTO domains (name, record) VALUES ($1, $2) ON CONFLICT (name) DO NOTHING",
                &[&owner, &record],
            )
            .map_err(backend)?;
        }
        tx.execute(
            "INSERT INTO sample_owners (kind, owner) VALUES ($1, $2) ON CONFLICT DO NOTHING",
            &[&kind, &owner],
        )
        .map_err(backend)?;
        let row = tx
            .query_one(
                "SELECT total, receipts_ever FROM sample_owners \
                 WHERE kind = $1 AND owner = $2 FOR UPDATE",
                &[&kind, &owner],
            )
            .map_err(backend)?;
        let (before, ever): (i64, i64) = (row.get(0), row.get(1));
        if let Some(receipt) = receipt
            && let Some(kept) = tx
                .query_opt(
                    "SELECT digest, total FROM receipts WHERE kind = $1 AND owner = $2 AND key = $3",
                    &[&kind, &owner, &receipt.key.as_str()],
                )
                .map_err(backend)?
        {
            let digest: Vec<u8> = kept.get(0);
            let total: i64 = kept.get(1);
            return codec::replayed(receipt, &digest, total as u64);
        }
        let total = before + samples.len() as i64;
        insert_blocks(&mut tx, kind, owner, before, samples)?;
        let ever_after = ever + i64::from(receipt.is_some());
        tx.execute(
            "UPDATE sample_owners SET total = $3, receipts_ever = $4, \
             data_version = COALESCE($5, data_version) WHERE kind = $1 AND owner = $2",
            &[
                &kind,
                &owner,
                &total,
                &ever_after,
                &version.map(|v| v as i64),
            ],
        )
        .map_err(backend)?;
        if let Some(receipt) = receipt {
            keep_receipt(&mut tx, kind, owner, receipt, total, ever)?;
        }
        if kind == MISSION {
            let stored = StoreEvent::Samples {
                mission: owner.to_string(),
                total: total as usize,
            };
            self.notify(&mut tx, &stored)?;
        }
        tx.commit().map_err(backend)?;
        Ok(Appended {
            total: total as usize,
            replayed: false,
        })
    }

    /// An owner's samples from arrival index `from` on, at most `limit`,
    /// each with its index.
    fn samples_from(
        &self,
        kind: &str,
        owner: &str,
        from: u64,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        // Every block holds at least one sample: `limit + 1` blocks cover
        // `limit` samples from any starting point inside the first.
        let blocks = i64::try_from(limit.saturating_add(1)).unwrap_or(i64::MAX);
        let rows = self
            .connection()?
            .query(
                "SELECT first, samples FROM sample_blocks \
                 WHERE kind = $1 AND owner = $2 AND first + n > $3 ORDER BY first LIMIT $4",
                &[&kind, &owner, &(from as i64), &blocks],
            )
            .map_err(backend)?;
        let mut out = Vec::new();
        for row in rows {
            let first: i64 = row.get(0);
            let bytes: Vec<u8> = row.get(1);
            let block: Vec<Sample> = decode(tree_of(kind), &bytes)?;
            for (i, s) in block.into_iter().enumerate() {
                let index = first as u64 + i as u64;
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

    fn count(&self, kind: &str, owner: &str) -> StoreResult<usize> {
        let row = self
            .connection()?
            .query_opt(
                "SELECT total FROM sample_owners WHERE kind = $1 AND owner = $2",
                &[&kind, &owner],
            )
            .map_err(backend)?;
        Ok(row.map_or(0, |r| r.get::<_, i64>(0) as usize))
    }

    /// One record row of `table` by key.
    fn record(&self, sql: &str, params: &[&(dyn ToSql + Sync)]) -> StoreResult<Option<Vec<u8>>> {
        let row = self.connection()?.query_opt(sql, params).map_err(backend)?;
        Ok(row.map(|r| r.get(0)))
    }

    /// Every (key, record) row a query gives.
    fn records(&self, sql: &str) -> StoreResult<Vec<(String, Vec<u8>)>> {
        let rows = self.connection()?.query(sql, &[]).map_err(backend)?;
        Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
    }

    fn upsert(&self, sql: &str, params: &[&(dyn ToSql + Sync)]) -> StoreResult<()> {
        self.connection()?.execute(sql, params).map_err(backend)?;
        Ok(())
    }
}

/// The quarantine and error name of a kind's samples.
/// Holds a mission's row until `tx` ends, so that a deletion waits for
/// the write and the write sees a deletion that committed before it;
/// [`StoreError::NoMission`] if there is no such mission.
fn lock_mission(tx: &mut Transaction<'_>, id: &str) -> StoreResult<()> {
    let found = tx
        .query_opt("SELECT 1 FROM missions WHERE id = $1 FOR KEY SHARE", &[&id])
        .map_err(backend)?;
    match found {
        Some(_) => Ok(()),
        None => Err(StoreError::NoMission(id.to_string())),
    }
}

fn tree_of(kind: &str) -> &'static str {
    if kind == DOMAIN {
        "domain_samples"
    } else {
        "mission_samples"
    }
}

/// Writes `samples` as blocks of an owner that held `before`.
fn insert_blocks(
    tx: &mut Transaction<'_>,
    kind: &str,
    owner: &str,
    before: i64,
    samples: &[Sample],
) -> StoreResult<()> {
    let insert = tx
        .prepare(
            "INSERT INTO sample_blocks (kind, owner, first, n, samples) VALUES ($1, $2, $3, $4, $5)",
        )
        .map_err(backend)?;
    for (first, block) in blocks_of(before as u64, samples) {
        let bytes = encode(&block)?;
        let n = block.len() as i32;
        tx.execute(&insert, &[&kind, &owner, &(first as i64), &n, &bytes])
            .map_err(backend)?;
    }
    Ok(())
}

/// Keeps `receipt` as the owner's receipt number `n` (0-based), and forgets
/// those that fall out of the most recent [`RECEIPTS_KEPT`].
fn keep_receipt(
    tx: &mut Transaction<'_>,
    kind: &str,
    owner: &str,
    receipt: &Receipt,
    total: i64,
    n: i64,
) -> StoreResult<()> {
    tx.execute(
        "INSERT INTO receipts (kind, owner, key, digest, total, n) VALUES ($1, $2, $3, $4, $5, $6)",
        &[
            &kind,
            &owner,
            &receipt.key.as_str(),
            &&receipt.digest[..],
            &total,
            &n,
        ],
    )
    .map_err(backend)?;
    let oldest_kept = n + 1 - RECEIPTS_KEPT as i64;
    tx.execute(
        "DELETE FROM receipts WHERE kind = $1 AND owner = $2 AND n < $3",
        &[&kind, &owner, &oldest_kept],
    )
    .map_err(backend)?;
    Ok(())
}

impl Store for Database {
    fn put_domain(&self, domain: &SourceDomain) -> StoreResult<()> {
        let key = domain.name.as_str();
        let bytes = codec::record_bytes::<DomainRecord>("domains", key, domain)?;
        self.upsert(
            "INSERT INTO domains (name, record) VALUES ($1, $2) \
             ON CONFLICT (name) DO UPDATE SET record = EXCLUDED.record",
            &[&key, &bytes],
        )?;
        self.quarantine.release("domains", key);
        Ok(())
    }

    fn domain(&self, name: &str) -> StoreResult<Option<SourceDomain>> {
        let sql = format!("{DOMAIN_WITH_VERSION} WHERE d.name = $1");
        let row = self
            .connection()?
            .query_opt(sql.as_str(), &[&name])
            .map_err(backend)?;
        row.map(|r| self.domain_of(&r)).transpose()
    }

    fn domains(&self) -> StoreResult<Vec<SourceDomain>> {
        let sql = format!("{DOMAIN_WITH_VERSION} ORDER BY d.name");
        let rows = self
            .connection()?
            .query(sql.as_str(), &[])
            .map_err(backend)?;
        let mut out = Vec::new();
        for row in &rows {
            match self.domain_of(row) {
                Ok(d) => out.push(d),
                Err(StoreError::Corrupt { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    }

    fn delete_domain(&self, name: &str) -> StoreResult<bool> {
        let mut client = self.connection()?;
        let mut tx = client.transaction().map_err(backend)?;
        let existed = tx
            .execute("DELETE FROM domains WHERE name = $1", &[&name])
            .map_err(backend)?
            > 0;
        for sql in [
            "DELETE FROM sample_blocks WHERE kind = 'domain' AND owner = $1",
            "DELETE FROM receipts WHERE kind = 'domain' AND owner = $1",
            "DELETE FROM sample_owners WHERE kind = 'domain' AND owner = $1",
            "DELETE FROM domain_models WHERE domain = $1",
        ] {
            tx.execute(sql, &[&name]).map_err(backend)?;
        }
        tx.commit().map_err(backend)?;
        Ok(existed)
    }

    fn put_map(&self, map: &TerrainMap) -> StoreResult<()> {
        let key = map.name.as_str();
        let bytes = codec::record_bytes::<MapRecord>(MAPS, key, map)?;
        self.upsert(
            "INSERT INTO maps (name, record) VALUES ($1, $2) \
             ON CONFLICT (name) DO UPDATE SET record = EXCLUDED.record",
            &[&key, &bytes],
        )?;
        self.quarantine.release(MAPS, key);
        Ok(())
    }

    fn map(&self, name: &str) -> StoreResult<Option<TerrainMap>> {
        let row = self
            .connection()?
            .query_opt("SELECT record FROM maps WHERE name = $1", &[&name])
            .map_err(backend)?;
        row.map(|r| codec::parse_record::<MapRecord>(&self.quarantine, MAPS, name, r.get(0)))
            .transpose()
    }

    fn map_names(&self) -> StoreResult<Vec<String>> {
        let rows = self
            .connection()?
            .query("SELECT name FROM maps ORDER BY name", &[])
            .map_err(backend)?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }

    fn delete_map(&self, name: &str) -> StoreResult<bool> {
        let deleted = self
            .connection()?
            .execute("DELETE FROM maps WHERE name = $1", &[&name])
            .map_err(backend)?;
        self.quarantine.release(MAPS, name);
        Ok(deleted > 0)
    }

    fn append_domain_samples(
        &self,
        name: &str,
        samples: &[Sample],
        data_version: u64,
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        let bare = SourceDomain {
            name: crate::domain::DomainName::parse("name", name)
                .map_err(|e| StoreError::Backend(e.to_string()))?,
            description: String::new(),
            anchors: vec![],
            provenance: None,
            data_version,
        };
        let record = codec::record_bytes::<DomainRecord>("domains", name, &bare)?;
        self.append(
            DOMAIN,
            name,
            samples,
            Some(data_version),
            receipt,
            Some(&record),
        )
    }

    fn domain_samples(&self, name: &str) -> StoreResult<Vec<Sample>> {
        self.domain_samples_from(name, 0)
    }

    fn domain_samples_from(&self, name: &str, start: usize) -> StoreResult<Vec<Sample>> {
        Ok(self
            .samples_from(DOMAIN, name, start as u64, usize::MAX)?
            .into_iter()
            .map(|(_, s)| s)
            .collect())
    }

    fn domain_sample_count(&self, name: &str) -> StoreResult<usize> {
        self.count(DOMAIN, name)
    }

    fn put_mission(&self, mission: &Mission) -> StoreResult<()> {
        let key = mission.id.as_str();
        let bytes = codec::record_bytes::<MissionRecord>("missions", key, mission)?;
        self.upsert(
            "INSERT INTO missions (id, record) VALUES ($1, $2) \
             ON CONFLICT (id) DO UPDATE SET record = EXCLUDED.record",
            &[&key, &bytes],
        )?;
        self.quarantine.release("missions", key);
        Ok(())
    }

    fn mission(&self, id: &str) -> StoreResult<Option<Mission>> {
        self.record("SELECT record FROM missions WHERE id = $1", &[&id])?
            .map(|bytes| self.parse::<MissionRecord>("missions", id, &bytes))
            .transpose()
    }

    fn missions(&self) -> StoreResult<Vec<Mission>> {
        let rows = self.records("SELECT id, record FROM missions ORDER BY id")?;
        codec::parse_all::<MissionRecord>(&self.quarantine, "missions", rows)
    }

    fn update_mission(&self, mission: &Mission) -> StoreResult<()> {
        let key = mission.id.as_str();
        let bytes = codec::record_bytes::<MissionRecord>("missions", key, mission)?;
        let mut client = self.connection()?;
        let mut tx = client.transaction().map_err(backend)?;
        let updated = tx
            .execute(
                "UPDATE missions SET record = $2 WHERE id = $1",
                &[&key, &bytes],
            )
            .map_err(backend)?;
        if updated == 0 {
            return Err(StoreError::NoMission(key.to_string()));
        }
        let changed = StoreEvent::Mission {
            mission: key.to_string(),
        };
        self.notify(&mut tx, &changed)?;
        tx.commit().map_err(backend)?;
        self.quarantine.release("missions", key);
        Ok(())
    }

    fn delete_mission(&self, id: &str) -> StoreResult<bool> {
        let mut client = self.connection()?;
        let mut tx = client.transaction().map_err(backend)?;
        let existed = tx
            .execute("DELETE FROM missions WHERE id = $1", &[&id])
            .map_err(backend)?
            > 0;
        if !existed {
            return Ok(false);
        }
        for sql in [
            "DELETE FROM sample_blocks WHERE kind = 'mission' AND owner = $1",
            "DELETE FROM receipts WHERE kind = 'mission' AND owner = $1",
            "DELETE FROM sample_owners WHERE kind = 'mission' AND owner = $1",
            "DELETE FROM mission_models WHERE mission = $1",
            "DELETE FROM model_versions WHERE mission = $1",
            // Job keys are `mission/<id>/<index>`; ids hold no LIKE wildcards.
            "DELETE FROM training_jobs WHERE job LIKE 'mission/' || $1 || '/%'",
        ] {
            tx.execute(sql, &[&id]).map_err(backend)?;
        }
        let deleted = StoreEvent::Mission {
            mission: id.to_string(),
        };
        self.notify(&mut tx, &deleted)?;
        tx.commit().map_err(backend)?;
        self.quarantine.release_mission(id);
        Ok(true)
    }

    fn append_mission_samples(
        &self,
        id: &str,
        samples: &[Sample],
        receipt: Option<&Receipt>,
    ) -> StoreResult<Appended> {
        self.append(MISSION, id, samples, None, receipt, None)
    }

    fn mission_samples(&self, id: &str) -> StoreResult<Vec<Sample>> {
        Ok(self
            .samples_from(MISSION, id, 0, usize::MAX)?
            .into_iter()
            .map(|(_, s)| s)
            .collect())
    }

    fn mission_sample_count(&self, id: &str) -> StoreResult<usize> {
        self.count(MISSION, id)
    }

    fn recent_mission_samples(&self, id: &str, n: usize) -> StoreResult<Vec<Sample>> {
        let total = self.count(MISSION, id)?;
        let from = total.saturating_sub(n) as u64;
        Ok(self
            .samples_from(MISSION, id, from, n)?
            .into_iter()
            .map(|(_, s)| s)
            .collect())
    }

    fn mission_samples_page(
        &self,
        id: &str,
        cursor: Option<u64>,
        limit: usize,
    ) -> StoreResult<Vec<(u64, Sample)>> {
        let from = cursor.map_or(0, |c| c.saturating_add(1));
        self.samples_from(MISSION, id, from, limit)
    }

    fn put_reference(&self, reference: &ReferenceFit) -> StoreResult<()> {
        let key = model_key(reference.domain.as_str(), reference.index);
        let bytes = codec::record_bytes::<ReferenceRecord>("domain_models", &key, reference)?;
        self.upsert(
            "INSERT INTO domain_models (domain, index, record) VALUES ($1, $2, $3) \
             ON CONFLICT (domain, index) DO UPDATE SET record = EXCLUDED.record",
            &[&reference.domain.as_str(), &reference.index.name(), &bytes],
        )?;
        self.quarantine.release("domain_models", &key);
        Ok(())
    }

    fn reference(&self, domain: &str, index: Index) -> StoreResult<Option<ReferenceFit>> {
        self.record(
            "SELECT record FROM domain_models WHERE domain = $1 AND index = $2",
            &[&domain, &index.name()],
        )?
        .map(|bytes| {
            self.parse::<ReferenceRecord>("domain_models", &model_key(domain, index), &bytes)
        })
        .transpose()
    }

    fn put_mission_model(&self, model: &MissionModel, claim: Option<&JobClaim>) -> StoreResult<()> {
        let mission = model.mission.as_str();
        let key = model_key(mission, model.index);
        let bytes = codec::record_bytes::<MissionModelRecord>("mission_models", &key, model)?;
        let mut client = self.connection()?;
        let mut tx = client.transaction().map_err(backend)?;
        lock_mission(&mut tx, mission)?;
        if let Some(claim) = claim {
            self.hold_claim(&mut tx, claim)?;
        }
        // The version, the model and the event commit together: a version
        // is written once, and every replica hears of it once it is there.
        if !self.claim_version(&mut tx, mission, model.index, model.version)? {
            return Err(StoreError::VersionTaken {
                mission: mission.to_string(),
                index: model.index.name(),
                version: model.version,
            });
        }
        tx.execute(
            "INSERT INTO mission_models (mission, index, record) VALUES ($1, $2, $3) \
             ON CONFLICT (mission, index) DO UPDATE SET record = EXCLUDED.record",
            &[&mission, &model.index.name(), &bytes],
        )
        .map_err(backend)?;
        let written = StoreEvent::Model {
            mission: mission.to_string(),
            index: model.index,
        };
        self.notify(&mut tx, &written)?;
        tx.commit().map_err(backend)?;
        self.quarantine.release("mission_models", &key);
        Ok(())
    }

    fn mission_model(&self, mission: &str, index: Index) -> StoreResult<Option<MissionModel>> {
        self.record(
            "SELECT record FROM mission_models WHERE mission = $1 AND index = $2",
            &[&mission, &index.name()],
        )?
        .map(|bytes| {
            let key = model_key(mission, index);
            self.parse::<MissionModelRecord>("mission_models", &key, &bytes)
        })
        .transpose()
    }

    fn mission_models(&self) -> StoreResult<Vec<MissionModel>> {
        let rows = self
            .connection()?
            .query(
                "SELECT mission, index, record FROM mission_models ORDER BY mission, index",
                &[],
            )
            .map_err(backend)?;
        let rows = rows.iter().map(|r| {
            let key = format!("{}\0{}", r.get::<_, &str>(0), r.get::<_, &str>(1));
            (key, r.get(2))
        });
        codec::parse_all::<MissionModelRecord>(&self.quarantine, "mission_models", rows)
    }

    fn next_id(&self) -> StoreResult<u64> {
        let row = self
            .connection()?
            .query_one("SELECT nextval('ids')", &[])
            .map_err(backend)?;
        Ok(row.get::<_, i64>(0) as u64)
    }

    fn next_mission_number(&self) -> StoreResult<u64> {
        // One statement, so concurrent callers on any replica never share a
        // number; the first call starts past missions numbered before the
        // counter existed.
        let row = self
            .connection()?
            .query_one(
                "INSERT INTO counters (name, value) VALUES ('mission_number', \
                   (SELECT COALESCE(max(substring(id FROM 2)::bigint), 0) + 1 FROM missions \
                    WHERE id ~ '^m[0-9]{1,18}$')) \
                 ON CONFLICT (name) DO UPDATE SET value = counters.value + 1 RETURNING value",
                &[],
            )
            .map_err(backend)?;
        Ok(row.get::<_, i64>(0) as u64)
    }

    fn size_on_disk(&self) -> StoreResult<u64> {
        let row = self
            .connection()?
            .query_one(
                "SELECT COALESCE(sum(pg_total_relation_size(c.oid)), 0)::bigint FROM pg_class c \
                 JOIN pg_namespace s ON s.oid = c.relnamespace \
                 WHERE s.nspname = current_schema() AND c.relkind = 'r'",
                &[],
            )
            .map_err(backend)?;
        Ok(row.get::<_, i64>(0).max(0) as u64)
    }

    fn quarantined(&self) -> Vec<Quarantined> {
        self.quarantine.records()
    }

    fn flush(&self) -> StoreResult<()> {
        // Every write above is a committed transaction, durable when its
        // call returns (synchronous_commit, PostgreSQL's default).
        Ok(())
    }
}
