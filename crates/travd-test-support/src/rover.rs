//! A rover that posts keyed batches to a mission back to back, as fast as
//! the service acknowledges them, while a test does something meanwhile.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use serde_json::Value;

/// A running rover.
pub struct Rover {
    acknowledged: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    task: tokio::task::JoinHandle<usize>,
}

impl Rover {
    /// Posts `batch(b)` under the key `rover/{b}` to `mission` on `base`,
    /// for b = `first`, `first + 1`, ..., each after the last one's
    /// acknowledgement (a refusal panics the rover, and [`Rover::stop`]).
    pub fn start(
        client: reqwest::Client,
        base: String,
        mission: String,
        first: usize,
        batch: fn(usize) -> Value,
    ) -> Self {
        let acknowledged = Arc::new(AtomicUsize::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (counted, stopping) = (acknowledged.clone(), stop.clone());
        let task = tokio::spawn(async move {
            let mut b = first;
            while !stopping.load(Ordering::Relaxed) {
                let r: Value = client
                    .post(format!("{base}/v1/missions/{mission}/samples"))
                    .header("Idempotency-Key", format!("rover/{b}"))
                    .json(&batch(b))
                    .send()
                    .await
                    .expect("the service answers")
                    .error_for_status()
                    .expect("the batch is taken")
                    .json()
                    .await
                    .expect("an acknowledgement");
                let total = r["total"].as_u64().expect("a total") as usize;
                counted.fetch_max(total, Ordering::SeqCst);
                b += 1;
            }
            b
        });
        Self {
            acknowledged,
            stop,
            task,
        }
    }

    /// The mission's total in the latest acknowledgement.
    pub fn acknowledged(&self) -> usize {
        self.acknowledged.load(Ordering::SeqCst)
    }

    /// Waits until acknowledgements reach `total` samples.
    pub async fn until_acknowledged(&self, total: usize) {
        while self.acknowledged() < total {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Stops after the batch in flight: the number the next batch would
    /// have had, and the total last acknowledged.
    pub async fn stop(self) -> (usize, usize) {
        self.stop.store(true, Ordering::Relaxed);
        let next = self.task.await.expect("the rover ran");
        (next, self.acknowledged.load(Ordering::SeqCst))
    }
}
