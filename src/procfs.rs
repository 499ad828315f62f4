//! What Linux's `/proc` says about memory and CPU time, read in one place. Every function
//! returns `None` where `/proc` is missing or unreadable (other systems), and callers then
//! skip the check or the figure that needed it.

/// Bytes the system can still give this process (`MemAvailable` of `/proc/meminfo`), if known.
pub fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    mem_available(&info)
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// CPU time counters: (seconds the whole machine was busy, seconds this process ran, summed
/// over its threads).
pub fn cpu_counters() -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let busy = machine_busy_seconds(&stat)?;
    // Own CPU time in ns, summed over our threads (`/proc/self/task/*/schedstat`).
    let mut own_ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        if let Ok(st) = std::fs::read_to_string(task.path().join("schedstat")) {
            own_ns += st
                .split_whitespace()
                .next()
                .and_then(|x| x.parse::<u64>().ok())
                .unwrap_or(0);
        }
    }
    Some((busy, own_ns as f64 * 1e-9))
}

/// Busy seconds of the `cpu` line of a `/proc/stat` text: user, nice, system, irq, softirq
/// and steal (not idle or iowait), in USER_HZ ticks of 1/100 s (100 on Linux).
fn machine_busy_seconds(stat: &str) -> Option<f64> {
    let line = stat.lines().next()?;
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    if v.len() < 8 {
        return None;
    }
    // user nice system idle iowait irq softirq steal
    Some((v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) / 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_and_stat_lines_are_read() {
        let meminfo = "MemTotal:       16000000 kB\nMemFree:  100 kB\nMemAvailable:    2048 kB\n";
        assert_eq!(mem_available(meminfo), Some(2048 * 1024));
        assert_eq!(mem_available("MemTotal: 5 kB\n"), None);
        let stat = "cpu  100 20 30 4000 50 6 7 8 0 0\ncpu0 1 2 3 4 5 6 7 8\n";
        assert_eq!(
            machine_busy_seconds(stat),
            Some((100.0 + 20.0 + 30.0 + 6.0 + 7.0 + 8.0) / 100.0)
        );
        assert_eq!(machine_busy_seconds("cpu 1 2 3\n"), None);
    }
}
