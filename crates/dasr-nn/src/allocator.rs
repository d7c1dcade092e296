//! Allocator tuning for training loops.
//!
//! Every op allocates its output and every backward op its gradient; with glibc's default
//! settings large blocks are mmap'd and returned to the kernel on free, so each step pays
//! for fresh zeroed pages (about 2 µs per 4 KiB page here). Keeping freed memory in the
//! heap removes those page faults, and memory stays flat because each step frees what the
//! previous one allocated.

/// Tells glibc malloc to serve large blocks from the heap and not to trim it. Affects the
/// whole process; call once at start-up of a training or benchmark binary. Returns whether
/// the settings were applied (only on Linux with glibc).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_MAX: i32 = -4;
        // SAFETY: mallopt only changes glibc's allocator parameters; these two are
        // documented and valid at any time.
        unsafe { mallopt(M_MMAP_MAX, 0) == 1 && mallopt(M_TRIM_THRESHOLD, i32::MAX) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
