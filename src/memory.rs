//! The allocator's part of resident memory in a long-running service.
//!
//! Training builds matrices of a few MB on blocking threads and frees them
//! a moment later. glibc gives each thread that allocates its own arena (up
//! to eight per core), serves blocks below a threshold that rises with
//! every large free from those arenas, and keeps freed pages inside them:
//! resident memory climbs with every new thread and stays at the sum of
//! their peaks. Fewer arenas, a fixed threshold (larger blocks are mapped
//! and unmapped on their own) and a trim each second hand those pages back
//! (docs/operations.md, "Limits": the soak's figures).

use std::time::Duration;

/// How often [`release_free_pages`] should run.
pub const TRIM_EVERY: Duration = Duration::from_secs(1);

/// Arenas when `MALLOC_ARENA_MAX` is not set: enough that the runtime's
/// workers rarely contend on one.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const ARENAS: libc::c_int = 4;

/// Blocks from this size up are mapped on their own when
/// `MALLOC_MMAP_THRESHOLD_` is not set; a matrix of 90 x 90 f64 is one.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MAP_FROM_BYTES: libc::c_int = 64 * 1024;

/// Caps glibc's malloc arenas and fixes its mapping threshold, each unless
/// the operator set it in the environment. Call before any thread starts.
pub fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    set_unless_in_environment(&[
        ("MALLOC_ARENA_MAX", libc::M_ARENA_MAX, ARENAS),
        (
            "MALLOC_MMAP_THRESHOLD_",
            libc::M_MMAP_THRESHOLD,
            MAP_FROM_BYTES,
        ),
    ]);
}

/// Sets each (environment variable, mallopt option, value) unless the
/// variable is set: the operator's setting wins.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set_unless_in_environment(settings: &[(&str, libc::c_int, libc::c_int)]) {
    for &(variable, option, value) in settings {
        if std::env::var_os(variable).is_none() {
            // SAFETY: mallopt only sets a tunable; callers run before any
            // other thread allocates.
            unsafe {
                libc::mallopt(option, value);
            }
        }
    }
}

/// Blocks from this size up are mapped on their own in a command that
/// runs once (glibc's largest threshold on 64 bits).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const BATCH_MAP_FROM_BYTES: libc::c_int = 32 * 1024 * 1024;

/// Free memory at the top of the heap kept for reuse in a command that
/// runs once.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const BATCH_KEEP_BYTES: libc::c_int = 128 * 1024 * 1024;

/// For a command that runs once and exits (`learn`, `eval`, `fit`): keeps
/// freed blocks for the next allocation instead of handing them back. A
/// reference fit allocates and frees a few matrices of n x n per
/// evaluation; under glibc's defaults each one of 128 KiB or more is
/// mapped, or trimmed from the heap's top when freed, and the page faults
/// of zeroing it again took a sixth of `travd learn`'s time. The process's
/// exit returns the memory. Each setting unless the environment set it.
pub fn tune_allocator_for_batch() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    set_unless_in_environment(&[
        (
            "MALLOC_MMAP_THRESHOLD_",
            libc::M_MMAP_THRESHOLD,
            BATCH_MAP_FROM_BYTES,
        ),
        (
            "MALLOC_TRIM_THRESHOLD_",
            libc::M_TRIM_THRESHOLD,
            BATCH_KEEP_BYTES,
        ),
    ]);
}

/// Returns the free pages inside the heap's arenas to the kernel.
pub fn release_free_pages() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim takes the arenas' locks itself.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Bytes the program holds from the allocator: blocks in use in every
/// arena plus blocks mapped on their own. Unlike resident memory this
/// leaves out freed pages an arena keeps, so a leak shows as a level that
/// only grows while resident memory also swings with fragmentation (the
/// soak test judges this figure at rest). `None` off glibc.
pub fn heap_in_use_bytes() -> Option<u64> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallinfo2 only reads the arenas' statistics, under their
        // locks.
        let info = unsafe { libc::mallinfo2() };
        Some((info.uordblks + info.hblkhd) as u64)
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    None
}
