//! The CPU model, for the examples that print it above their tables (a number is compared only
//! with numbers measured on the same CPU).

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
