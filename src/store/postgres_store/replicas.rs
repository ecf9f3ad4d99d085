//! What several replicas on one database share beyond the data: training
//! jobs claimed with leases, and events fanned out with LISTEN/NOTIFY.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use r2d2_postgres::postgres::fallible_iterator::FallibleIterator;
use r2d2_postgres::postgres::{self, NoTls, Transaction};

use super::{Database, backend};
use crate::samples::Index;
use crate::store::{EventSink, JobClaim, StoreError, StoreEvent, StoreResult};

/// How long a claim holds without renewal: a killed replica's job is taken
/// over this long after its last renewal.
pub const LEASE: Duration = Duration::from_secs(10);

/// How often a live replica renews its leases (a third of [`LEASE`], so two
/// renewals can fail before one runs out).
const RENEW_EVERY: Duration = Duration::from_millis(3_333);

/// The channel every replica listens on.
const CHANNEL: &str = "travd_events";

/// How long the listener waits for a notification before it checks
/// whether the store closed.
const LISTEN_POLL: Duration = Duration::from_millis(500);

/// Whether the job `$1` is for something that exists: a mission job
/// (`mission/<id>/<index>`) of a deleted mission is not asked for or
/// claimed again, so its deletion leaves no job row behind.
///
/// The key-share lock closes the race with a deletion in flight: without
/// it, under READ COMMITTED an insert could see the mission, then commit
/// its job row after the deletion's `DELETE FROM training_jobs`. With it,
/// the insert either holds the mission row first (the deletion waits and
/// then removes the new row) or waits for the deletion and finds no
/// mission.
const JOB_OWNER_EXISTS: &str = "($1 NOT LIKE 'mission/%' \
     OR EXISTS (SELECT 1 FROM missions WHERE id = split_part($1, '/', 2) FOR KEY SHARE))";

/// The lease as an interval in SQL (milliseconds).
fn lease_ms() -> f64 {
    LEASE.as_secs_f64() * 1000.0
}

impl Database {
    pub(super) fn request(&self, job: &str) -> StoreResult<()> {
        self.connection()?
            .execute(
                &format!(
                    "INSERT INTO training_jobs (job, requested) SELECT $1::text, 1 WHERE {JOB_OWNER_EXISTS} \
                     ON CONFLICT (job) DO UPDATE SET requested = training_jobs.requested + 1"
                ),
                &[&job],
            )
            .map_err(backend)?;
        Ok(())
    }

    pub(super) fn claim(&self, job: &str) -> StoreResult<Option<JobClaim>> {
        let mut client = self.connection()?;
        client
            .execute(
                &format!(
                    "INSERT INTO training_jobs (job, requested) SELECT $1::text, 1 \
                     WHERE {JOB_OWNER_EXISTS} ON CONFLICT DO NOTHING"
                ),
                &[&job],
            )
            .map_err(backend)?;
        // SKIP LOCKED: of two replicas claiming at once, one gets the row
        // and the other an empty answer, never a wait. Every claim moves
        // the epoch on, so a claim taken over is stale for good. A job
        // with nothing asked since its last run is not claimed: a second
        // queueing of it (the orphan sweep's while it ran, say) would
        // otherwise hold it and retrain on the same samples.
        let claimed = client
            .query_opt(
                "UPDATE training_jobs SET holder = $2, claimed = requested, epoch = epoch + 1, \
                   lease_until = now() + $3 * interval '1 millisecond' \
                 WHERE job = (SELECT job FROM training_jobs WHERE job = $1 \
                   AND requested > done \
                   AND (holder IS NULL OR holder = $2 OR lease_until < now()) \
                   FOR UPDATE SKIP LOCKED) \
                 RETURNING epoch",
                &[&job, &self.replica, &lease_ms()],
            )
            .map_err(backend)?;
        Ok(claimed.map(|row| JobClaim {
            job: job.to_string(),
            epoch: row.get::<_, i64>(0) as u64,
        }))
    }

    /// Holds `claim` still for the rest of `tx` (a claim by another
    /// replica waits for it), or refuses with [`StoreError::Fenced`] if
    /// the job has been claimed since: the fencing check of a write a
    /// claim's holder makes, however late it arrives.
    pub(super) fn hold_claim(&self, tx: &mut Transaction<'_>, claim: &JobClaim) -> StoreResult<()> {
        let current = tx
            .query_opt(
                "SELECT 1 FROM training_jobs WHERE job = $1 AND holder = $2 AND epoch = $3 FOR SHARE",
                &[&claim.job, &self.replica, &(claim.epoch as i64)],
            )
            .map_err(backend)?;
        match current {
            Some(_) => Ok(()),
            None => Err(StoreError::Fenced {
                job: claim.job.clone(),
                epoch: claim.epoch,
            }),
        }
    }

    pub(super) fn release(&self, job: &str) -> StoreResult<()> {
        self.connection()?
            .execute(
                "UPDATE training_jobs SET holder = NULL, lease_until = NULL, \
                   done = GREATEST(done, claimed) WHERE job = $1 AND holder = $2",
                &[&job, &self.replica],
            )
            .map_err(backend)?;
        Ok(())
    }

    pub(super) fn orphaned(&self) -> StoreResult<Vec<String>> {
        let rows = self
            .connection()?
            .query(
                "SELECT job FROM training_jobs WHERE requested > done \
                   AND (holder IS NULL OR lease_until < now()) ORDER BY job",
                &[],
            )
            .map_err(backend)?;
        Ok(rows.iter().map(|r| r.get(0)).collect())
    }

    /// Renews every lease this replica holds.
    fn renew(&self) -> StoreResult<u64> {
        self.connection()?
            .execute(
                "UPDATE training_jobs SET lease_until = now() + $2 * interval '1 millisecond' \
                 WHERE holder = $1",
                &[&self.replica, &lease_ms()],
            )
            .map_err(backend)
    }

    /// Records version `version` of a model as written by this replica, in
    /// `tx`; false if it was written before.
    pub(super) fn claim_version(
        &self,
        tx: &mut Transaction<'_>,
        mission: &str,
        index: Index,
        version: u64,
    ) -> StoreResult<bool> {
        let inserted = tx
            .execute(
                "INSERT INTO model_versions (mission, index, version, written_by) \
                 VALUES ($1, $2, $3, $4) ON CONFLICT DO NOTHING",
                &[&mission, &index.name(), &(version as i64), &self.replica],
            )
            .map_err(backend)?;
        Ok(inserted == 1)
    }

    /// The newest version of (mission, index) in `model_versions`.
    pub(super) fn newest_version(&self, mission: &str, index: Index) -> StoreResult<Option<u64>> {
        let row = self
            .connection()?
            .query_one(
                "SELECT max(version) FROM model_versions WHERE mission = $1 AND index = $2",
                &[&mission, &index.name()],
            )
            .map_err(backend)?;
        Ok(row.get::<_, Option<i64>>(0).map(|v| v as u64))
    }

    /// Tells every replica, when `tx` commits, of `event`.
    pub(super) fn notify(&self, tx: &mut Transaction<'_>, event: &StoreEvent) -> StoreResult<()> {
        let payload = encode_event(&self.replica, event);
        tx.execute("SELECT pg_notify($1, $2)", &[&CHANNEL, &payload])
            .map_err(backend)?;
        Ok(())
    }

    /// Starts the thread that renews this replica's leases until `stop`.
    pub(super) fn keep_leases(self: &Arc<Self>) -> std::io::Result<()> {
        let db = Arc::downgrade(self);
        let stop = self.stop.clone();
        std::thread::Builder::new()
            .name("travd-pg-leases".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(RENEW_EVERY);
                    let Some(db) = db.upgrade() else { return };
                    if let Err(e) = db.renew() {
                        tracing::warn!(error = %e, "could not renew the training leases");
                    }
                }
            })
            .map(|_| ())
    }

    /// Starts the thread that delivers other replicas' events to `sink`.
    pub(super) fn listen_on(&self, sink: EventSink) -> std::io::Result<()> {
        let config = self.config.clone();
        let me = self.replica.clone();
        let stop = self.stop.clone();
        std::thread::Builder::new()
            .name("travd-pg-listen".into())
            .spawn(move || listen(&config, &me, &sink, &stop))
            .map(|_| ())
    }
}

/// `replica TAB kind TAB mission TAB detail`.
fn encode_event(replica: &str, event: &StoreEvent) -> String {
    match event {
        StoreEvent::Samples { mission, total } => format!("{replica}\tsamples\t{mission}\t{total}"),
        StoreEvent::Model { mission, index } => {
            format!("{replica}\tmodel\t{mission}\t{}", index.name())
        }
        StoreEvent::Mission { mission } => format!("{replica}\tmission\t{mission}\t"),
        StoreEvent::Resync => format!("{replica}\tresync\t\t"),
    }
}

/// An event another replica sent (`None` for this replica's own, or a
/// payload this binary does not know).
fn decode_event(me: &str, payload: &str) -> Option<StoreEvent> {
    let mut parts = payload.splitn(4, '\t');
    let (from, kind, mission, detail) =
        (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    if from == me {
        return None;
    }
    match kind {
        "samples" => Some(StoreEvent::Samples {
            mission: mission.to_string(),
            total: detail.parse().ok()?,
        }),
        "model" => Some(StoreEvent::Model {
            mission: mission.to_string(),
            index: Index::parse(detail).ok()?,
        }),
        "mission" => Some(StoreEvent::Mission {
            mission: mission.to_string(),
        }),
        "resync" => Some(StoreEvent::Resync),
        _ => None,
    }
}

/// Listens until `stop`, reconnecting after a lost connection (and then
/// telling the sink to resync: notifications sent meanwhile are lost).
fn listen(config: &postgres::Config, me: &str, sink: &EventSink, stop: &AtomicBool) {
    let mut connected_before = false;
    while !stop.load(Ordering::Relaxed) {
        let mut client = match config.connect(NoTls) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "event listener: cannot connect; retrying");
                std::thread::sleep(Duration::from_secs(1));
                continue;
            }
        };
        if let Err(e) = client.batch_execute(&format!("LISTEN {CHANNEL}")) {
            tracing::warn!(error = %e, "event listener: LISTEN failed; retrying");
            std::thread::sleep(Duration::from_secs(1));
            continue;
        }
        if connected_before {
            sink(StoreEvent::Resync);
        }
        connected_before = true;
        while !stop.load(Ordering::Relaxed) {
            let next = client.notifications().timeout_iter(LISTEN_POLL).next();
            match next {
                Ok(Some(n)) => {
                    if let Some(event) = decode_event(me, n.payload()) {
                        sink(event);
                    }
                }
                Err(e) => {
                    tracing::warn!(
                        error = %super::reason(&e),
                        "event listener: connection lost; reconnecting"
                    );
                    break;
                }
                Ok(None) if client.is_closed() => break,
                Ok(None) => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_round_trip_and_a_replica_ignores_its_own() {
        let events = [
            StoreEvent::Samples {
                mission: "m7".into(),
                total: 1234,
            },
            StoreEvent::Model {
                mission: "m7".into(),
                index: Index::Power,
            },
            StoreEvent::Mission {
                mission: "m7".into(),
            },
            StoreEvent::Resync,
        ];
        for e in events {
            let payload = encode_event("a", &e);
            assert_eq!(decode_event("b", &payload), Some(e));
            assert_eq!(decode_event("a", &payload), None);
        }
        assert_eq!(decode_event("b", "a\tsomething_new\tm1\t"), None);
    }
}
