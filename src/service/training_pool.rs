//! The threads training runs on, apart from the ones queries use: a fixed
//! number of OS threads, each at a lower scheduling priority (a higher
//! nice value), each given an equal share of the training core budget for
//! the engine's inner parallelism. A query's thread (tokio's blocking pool)
//! is never one of them, and when both want a core the kernel's scheduler
//! favours the query; training still progresses on what is left. A first
//! model (nothing answers without it) runs on a thread of its own at the
//! default priority instead, so saturating query load cannot starve it.

use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex, mpsc};

use tokio::sync::oneshot;

use travd_engine::base::parallel::cores;

/// How training shares the machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrainingPolicy {
    /// Jobs running at once (one thread each).
    pub jobs: usize,
    /// The nice value of the training threads (0 = the same as queries,
    /// 19 = lowest).
    pub nice: i32,
}

/// The default nice value of the training threads: a CFS weight of 110
/// against a query thread's 1024. Lower priority still (19, weight 15)
/// gave a better query p99 in `cargo bench --bench load` (20 ms against
/// 28 at 64 REST clients) but starved training under saturating load: in
/// the soak test a model took more than its minute to train.
pub const DEFAULT_TRAINING_NICE: i32 = 10;

/// The default number of concurrent jobs: the machine's cores.
pub fn default_jobs() -> usize {
    cores()
}

impl Default for TrainingPolicy {
    fn default() -> Self {
        Self {
            jobs: default_jobs(),
            nice: DEFAULT_TRAINING_NICE,
        }
    }
}

impl TrainingPolicy {
    /// Threads each job's engine calls may use: the cores shared evenly
    /// between the jobs, so the pool never runs more threads than cores.
    pub fn threads_per_job(&self) -> usize {
        (cores() / self.jobs.max(1)).max(1)
    }
}

type Task = Box<dyn FnOnce() + Send>;

/// A job's end: its value, or the panic that stopped it.
pub type Finished<R> = Result<R, String>;

/// The training threads. Dropping the pool lets them finish what they run
/// and exit.
pub struct TrainingPool {
    background: Mutex<mpsc::Sender<Task>>,
    first: Mutex<mpsc::Sender<Task>>,
}

/// Which threads a job runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Urgency {
    /// A retrain while the previous version answers: the lowered threads.
    Background,
    /// A model nothing can answer without yet (a mission index's first):
    /// one thread at the queries' priority, so saturating query load
    /// cannot starve it.
    First,
}

/// Starts `count` threads named `name-k` serving `rx`, each at `nice` (if
/// given) with `budget` engine threads.
fn spawn_workers(
    name: &str,
    count: usize,
    nice: Option<i32>,
    budget: usize,
    rx: mpsc::Receiver<Task>,
) -> std::io::Result<()> {
    let rx = Arc::new(Mutex::new(rx));
    for k in 0..count {
        let rx = rx.clone();
        std::thread::Builder::new()
            .name(format!("{name}-{k}"))
            .spawn(move || {
                if let Some(nice) = nice {
                    lower_priority(nice);
                }
                travd_engine::base::parallel::set_thread_budget(budget);
                loop {
                    // The lock is held only while waiting for the next task.
                    let next = match rx.lock() {
                        Ok(rx) => rx.recv(),
                        Err(_) => return,
                    };
                    match next {
                        Ok(task) => task(),
                        Err(_) => return,
                    }
                }
            })?;
    }
    Ok(())
}

impl TrainingPool {
    /// Starts `policy.jobs` background threads at `policy.nice` and one
    /// thread for first models at the default priority.
    pub fn start(policy: TrainingPolicy) -> std::io::Result<Arc<Self>> {
        let budget = policy.threads_per_job();
        let (background, rx) = mpsc::channel::<Task>();
        spawn_workers(
            "travd-train",
            policy.jobs.max(1),
            Some(policy.nice),
            budget,
            rx,
        )?;
        let (first, rx) = mpsc::channel::<Task>();
        spawn_workers("travd-train-first", 1, None, budget, rx)?;
        Ok(Arc::new(Self {
            background: Mutex::new(background),
            first: Mutex::new(first),
        }))
    }

    /// Runs `f` on a training thread of its urgency; a panic in it is
    /// returned, not propagated. `None` when the pool has stopped.
    pub async fn run<R: Send + 'static>(
        &self,
        urgency: Urgency,
        f: impl FnOnce() -> R + Send + 'static,
    ) -> Option<Finished<R>> {
        let (done, result) = oneshot::channel();
        let task: Task = Box::new(move || {
            let outcome = std::panic::catch_unwind(AssertUnwindSafe(f)).map_err(|e| {
                e.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| e.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a training job panicked".into())
            });
            let _ = done.send(outcome);
        });
        let queue = match urgency {
            Urgency::Background => &self.background,
            Urgency::First => &self.first,
        };
        queue.lock().ok()?.send(task).ok()?;
        result.await.ok()
    }
}

/// Sets the calling thread's nice value (Linux: nice is per thread).
fn lower_priority(nice: i32) {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: setpriority and gettid have no memory effects; the id is
        // this thread's own.
        let rc =
            unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, nice) };
        if rc != 0 {
            tracing::warn!(
                nice,
                error = %std::io::Error::last_os_error(),
                "training threads keep the default priority"
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = nice;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_os = "linux")]
    fn nice_of_this_thread() -> i32 {
        // SAFETY: as above; getpriority reads this thread's nice value.
        unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) }
    }

    #[tokio::test]
    async fn jobs_run_on_lowered_threads_with_their_share_and_panics_come_back() {
        let pool = TrainingPool::start(TrainingPolicy { jobs: 2, nice: 7 }).expect("starts");
        let (name, budget) = pool
            .run(Urgency::Background, || {
                (
                    std::thread::current().name().map(str::to_string),
                    travd_engine::base::parallel::default_threads(),
                )
            })
            .await
            .expect("runs")
            .expect("no panic");
        assert!(name.is_some_and(|n| n.starts_with("travd-train-") && !n.contains("first")));
        assert_eq!(budget, (cores() / 2).max(1));
        #[cfg(target_os = "linux")]
        {
            let nice = pool
                .run(Urgency::Background, nice_of_this_thread)
                .await
                .expect("runs");
            assert_eq!(nice, Ok(7));
            let first = pool
                .run(Urgency::First, nice_of_this_thread)
                .await
                .expect("runs");
            assert_eq!(
                first,
                Ok(nice_of_this_thread()),
                "a first model trains at the default priority"
            );
        }
        let panicked = pool
            .run(Urgency::Background, || panic!("boom"))
            .await
            .expect("runs");
        assert_eq!(panicked, Err::<(), _>("boom".to_string()));
        // The thread that panicked is still there for the next job.
        assert_eq!(pool.run(Urgency::Background, || 2 + 2).await, Some(Ok(4)));
    }
}
