//! The engine's worker threads: a per-thread budget, so nested parallel
//! work shares the cores instead of multiplying them.

thread_local! {
    /// This thread's share of the cores, when it has been given one.
    static THREAD_BUDGET: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

/// The cores this process may use, read once: the standard library reads
/// the cgroup's quota from files on every call, which a query path cannot
/// afford.
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Worker threads to use by default: this thread's budget if it has one
/// ([`set_thread_budget`]), else the machine's cores, at most four.
pub fn default_threads() -> usize {
    THREAD_BUDGET
        .with(|b| b.get())
        .unwrap_or_else(|| cores().min(4))
}

/// Bounds the threads this thread's engine calls use (at least one): a
/// training thread gets its share of the training budget, so jobs running
/// side by side never start more threads than the budget.
pub fn set_thread_budget(threads: usize) {
    THREAD_BUDGET.with(|b| b.set(Some(threads.max(1))));
}

/// Runs `f` over `items` on up to `threads` scoped threads, keeping order.
/// Each thread takes the next item when it is free, so items of unequal
/// cost (sources of different sizes, restarts that converge at different
/// speeds) keep every thread busy until the queue is empty.
pub fn parallel_map<T: Send, R: Send>(
    items: Vec<T>,
    threads: usize,
    f: impl Fn(T) -> R + Sync,
) -> Vec<R> {
    let n = items.len();
    let threads = threads.min(n);
    if threads <= 1 {
        return items.into_iter().map(f).collect();
    }
    let queue = std::sync::Mutex::new(items.into_iter().enumerate());
    let next = || {
        queue
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .next()
    };
    let (f, next) = (&f, &next);
    // Nested calls share this call's budget instead of multiplying it.
    let child_budget = (default_threads() / threads).max(1);
    // Workers stop when their caller's work is cancelled.
    let cancel = super::cancel::current();
    let cancel = &cancel;
    let mut out: Vec<(usize, R)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(move || {
                    set_thread_budget(child_budget);
                    let work = || {
                        let mut done = Vec::new();
                        while let Some((i, t)) = next() {
                            done.push((i, f(t)));
                        }
                        done
                    };
                    match cancel {
                        Some(cancel) => cancel.run(work),
                        None => work(),
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}
