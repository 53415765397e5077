//! What the timing examples share: the CPU model they print above their tables (a number is
//! compared only with numbers measured on the same CPU), and their percentiles.

/// The first "model name" of `/proc/cpuinfo`, or "unknown CPU" where there is none.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The `p`-quantile (0 to 1) of `sorted` by the nearest rank (the `⌈p n⌉`-th value); 0 when
/// empty.
pub fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}
