//! The background trainer. Jobs are keyed by what they rebuild (a domain's
//! reference GPRs, one mission model); a key asked for again while queued is
//! queued once, and asked for while running runs once more afterwards, so a
//! burst of 1,000 samples is not 1,000 retrains. At most the pool's `jobs`
//! run at once, each on a training thread of its own (`training_pool`),
//! never on the threads queries use; shutdown starts no new job and waits
//! for the running ones, which are bounded by one fit each.

use std::collections::{BTreeSet, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;

use super::training_pool::{TrainingPolicy, TrainingPool, Urgency};
use super::{Service, ServiceError};
use crate::domain::{DomainName, MissionId};
use crate::samples::Index;
use crate::store::JobClaim;

/// What a background job rebuilds. Reference jobs order first, so sources
/// are refitted before the missions that use them.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Job {
    /// A domain's reference GPRs.
    Reference(DomainName),
    /// One mission model.
    Mission(MissionId, Index),
}

impl Job {
    fn kind(&self) -> &'static str {
        match self {
            Self::Reference(_) => "reference",
            Self::Mission(..) => "mission",
        }
    }

    /// The job as a shared store names it: `reference/<domain>` or
    /// `mission/<id>/<index>` (names hold no `/`).
    pub fn key(&self) -> String {
        match self {
            Self::Reference(name) => format!("reference/{name}"),
            Self::Mission(id, index) => format!("mission/{id}/{}", index.name()),
        }
    }

    /// The job a key names.
    pub fn from_key(key: &str) -> Option<Self> {
        let parts: Vec<&str> = key.split('/').collect();
        match parts.as_slice() {
            ["reference", name] => DomainName::parse("job", name).ok().map(Self::Reference),
            ["mission", id, index] => Some(Self::Mission(
                MissionId::parse("job", id).ok()?,
                Index::parse(index).ok()?,
            )),
            _ => None,
        }
    }
}

/// Where jobs go.
#[derive(Clone)]
pub struct TrainerHandle {
    tx: mpsc::UnboundedSender<Job>,
}

impl TrainerHandle {
    /// A handle and the receiver the trainer drains.
    pub fn channel() -> (Self, mpsc::UnboundedReceiver<Job>) {
        let (tx, rx) = mpsc::unbounded_channel();
        (Self { tx }, rx)
    }

    /// Asks for `job` (coalesced with the same job queued or running).
    pub fn submit(&self, job: Job) {
        // A closed channel means we are shutting down: nothing to do.
        let _ = self.tx.send(job);
    }
}

impl Service {
    /// Whether `job` makes a model that queries are waiting for: a mission
    /// index with no model yet.
    fn awaits_first_model(&self, job: &Job) -> bool {
        match job {
            Job::Reference(_) => false,
            Job::Mission(id, index) => self.models.get(id.as_str(), *index).model.is_none(),
        }
    }
}

fn execute(service: &Service, job: &Job, claim: &JobClaim) -> Result<(), ServiceError> {
    match job {
        Job::Reference(name) => service.refit_domain(name),
        Job::Mission(id, index) => service.retrain(id, *index, claim),
    }
}

/// Runs `job` if this process can claim it in the store (always, on a
/// store of one process): a job another live replica holds is left to it.
fn execute_claimed(service: &Service, job: &Job) -> Result<(), ServiceError> {
    let key = job.key();
    let Some(claim) = service.store().claim_job(&key)? else {
        tracing::debug!(?job, "another replica holds this job");
        return Ok(());
    };
    let result = execute(service, job, &claim);
    if let Err(e) = service.store().release_job(&key) {
        tracing::warn!(?job, error = %e, "could not release the job; its lease will run out");
    }
    result
}

type Outcome = (Duration, Result<(), ServiceError>);

/// A job's end as the trainer sees it: `None` if the pool stopped first.
type Ended = Option<Result<Outcome, String>>;

/// Runs jobs on `pool` (started with `policy`) until `shutdown` turns true
/// or every handle is dropped.
pub async fn run(
    service: Arc<Service>,
    mut rx: mpsc::UnboundedReceiver<Job>,
    mut shutdown: watch::Receiver<bool>,
    pool: Arc<TrainingPool>,
    policy: TrainingPolicy,
) {
    let limit = policy.jobs.max(1);
    let mut queued: BTreeSet<Job> = BTreeSet::new();
    let mut running: HashMap<tokio::task::Id, Job> = HashMap::new();
    let mut tasks: JoinSet<Ended> = JoinSet::new();
    loop {
        while running.len() < limit {
            let Some(job) = queued
                .iter()
                .find(|j| !running.values().any(|r| r == *j))
                .cloned()
            else {
                break;
            };
            queued.remove(&job);
            let svc = service.clone();
            let work = job.clone();
            let pool = pool.clone();
            let urgency = if service.awaits_first_model(&job) {
                Urgency::First
            } else {
                Urgency::Background
            };
            let handle = tasks.spawn(async move {
                pool.run(urgency, move || {
                    let started = Instant::now();
                    let result = execute_claimed(&svc, &work);
                    (started.elapsed(), result)
                })
                .await
            });
            running.insert(handle.id(), job);
        }
        metrics::gauge!("travd_training_jobs", "state" => "queued").set(queued.len() as f64);
        metrics::gauge!("travd_training_jobs", "state" => "running").set(running.len() as f64);
        tokio::select! {
            job = rx.recv() => match job {
                Some(job) => { queued.insert(job); }
                None => break,
            },
            Some(done) = tasks.join_next_with_id(), if !tasks.is_empty() => {
                finish(&mut running, done);
            }
            _ = shutdown.wait_for(|s| *s) => break,
        }
    }
    if !queued.is_empty() || !running.is_empty() {
        tracing::info!(
            queued = queued.len(),
            running = running.len(),
            "trainer stopping: waiting for running jobs, dropping queued ones"
        );
    }
    while let Some(done) = tasks.join_next_with_id().await {
        finish(&mut running, done);
    }
}

fn finish(
    running: &mut HashMap<tokio::task::Id, Job>,
    done: Result<(tokio::task::Id, Ended), tokio::task::JoinError>,
) {
    match done {
        Ok((id, ended)) => {
            let job = running.remove(&id);
            match ended {
                Some(Ok((took, result))) => {
                    if let Some(job) = job {
                        report(&job, took, &result);
                    }
                }
                Some(Err(panic)) => tracing::error!(?job, %panic, "training job panicked"),
                None => tracing::warn!(?job, "training pool stopped before the job ended"),
            }
        }
        Err(e) => {
            let job = running.remove(&e.id());
            tracing::error!(?job, error = %e, "training task failed");
        }
    }
}

fn report(job: &Job, took: Duration, result: &Result<(), ServiceError>) {
    metrics::histogram!("travd_training_seconds", "kind" => job.kind()).record(took.as_secs_f64());
    match result {
        Ok(()) => tracing::debug!(?job, seconds = took.as_secs_f64(), "job done"),
        Err(e) => {
            metrics::counter!("travd_training_failures_total", "kind" => job.kind()).increment(1);
            tracing::warn!(?job, error = %e, "job failed");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_key_names_the_job_and_nothing_else_parses() {
        let jobs = [
            Job::Reference(DomainName::parse("d", "rough_sand").unwrap()),
            Job::Mission(MissionId::from_sequence(12), Index::Power),
        ];
        assert_eq!(jobs[1].key(), "mission/m12/power");
        for job in jobs {
            assert_eq!(Job::from_key(&job.key()), Some(job));
        }
        for bad in [
            "",
            "reference",
            "mission/m1",
            "mission/m1/torque",
            "other/x",
        ] {
            assert_eq!(Job::from_key(bad), None, "{bad}");
        }
    }
}
