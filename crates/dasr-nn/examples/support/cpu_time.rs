//! CPU time of this process's threads, for the timing examples (Linux
//! `/proc/self/task/*/schedstat`): wall time alone misleads on a shared machine.

/// Nanoseconds of CPU time used so far by all threads of this process.
pub fn cpu_ns() -> u64 {
    let mut total = 0;
    for e in std::fs::read_dir("/proc/self/task").unwrap() {
        if let Ok(s) = std::fs::read_to_string(e.unwrap().path().join("schedstat")) {
            total += s.split_whitespace().next().unwrap().parse::<u64>().unwrap();
        }
    }
    total
}
