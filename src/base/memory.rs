//! Memory figures: what the machine has, and sizes as people read them.

/// Memory the program may use: what the system reports as available, or 8 GiB if it
/// cannot tell.
pub fn available_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(8 << 30, |kib| kib.saturating_mul(1024))
}

/// A request for more memory than the machine has.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "{what} {} {} of memory{purpose}, but only {} is available{hint}",
    if *.estimate { "may need" } else { "needs" },
    human_bytes(*.need),
    human_bytes(*.have)
)]
pub struct MemoryShortage {
    /// What needs it, e.g. "a 40000 x 40000 image".
    pub what: String,
    /// Bytes it needs.
    pub need: u128,
    /// Bytes available.
    pub have: u128,
    /// Whether `need` is an upper bound rather than the exact figure.
    pub estimate: bool,
    /// What for, e.g. " to render" (or nothing).
    pub purpose: &'static str,
    /// What to do about it, e.g. "; use fewer texels or rays" (or nothing).
    pub hint: &'static str,
}

impl MemoryShortage {
    /// Refuses `need` bytes for `what` when they are more than the available memory
    /// (`self` gives everything but the figures, which this fills in).
    pub fn check(self, what: impl FnOnce() -> String, need: u128) -> Result<(), MemoryShortage> {
        let have = available_memory() as u128;
        if need > have {
            return Err(MemoryShortage { what: what(), need, have, ..self });
        }
        Ok(())
    }

    /// A shortage of an exact figure, described with `purpose` and `hint`.
    pub fn exact(purpose: &'static str, hint: &'static str) -> MemoryShortage {
        MemoryShortage { what: String::new(), need: 0, have: 0, estimate: false, purpose, hint }
    }

    /// A shortage of an upper bound, described with `purpose` and `hint`.
    pub fn estimated(purpose: &'static str, hint: &'static str) -> MemoryShortage {
        MemoryShortage { estimate: true, ..MemoryShortage::exact(purpose, hint) }
    }
}

/// `1536` -> `1.5 KiB`.
pub fn human_bytes(n: u128) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 { format!("{n} bytes") } else { format!("{v:.1} {}", units[u]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_as_people_write_them() {
        assert_eq!(human_bytes(0), "0 bytes");
        assert_eq!(human_bytes(1023), "1023 bytes");
        assert_eq!(human_bytes(1536), "1.5 KiB");
        assert_eq!(human_bytes(3 << 30), "3.0 GiB");
    }
}
