//! Memory limits for the allocations whose size the user sets (the DP's
//! cost-to-go, the stage table): their size is estimated before anything is
//! allocated, and a request above the limit is refused with the estimate
//! instead of ending in the allocator's abort.
//!
//! The default limit is [`DEFAULT_SHARE`] of the smaller of the machine's
//! physical memory (`MemTotal` in `/proc/meminfo`) and the process's
//! address-space limit (`ulimit -v`, from `/proc/self/limits`); where neither
//! can be read, [`FALLBACK_LIMIT_BYTES`].

use std::fmt;

/// Share of the machine's memory (or of the address-space limit) a single
/// request may use by default: the rest is left to the stage table, the
/// thread stacks, the allocator's arenas and the other programs.
pub const DEFAULT_SHARE: f64 = 0.5;

/// The limit where the machine's memory cannot be read \[bytes\] (4 GiB).
pub const FALLBACK_LIMIT_BYTES: u64 = 4 << 30;

/// Where a memory limit comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitSource {
    /// [`DEFAULT_SHARE`] of the physical memory.
    PhysicalMemory,
    /// [`DEFAULT_SHARE`] of the address-space limit.
    AddressSpace,
    /// [`FALLBACK_LIMIT_BYTES`]: the machine's memory could not be read.
    Fallback,
    /// Set by the caller (`--max-memory`, `max_memory_bytes`).
    Explicit,
}

impl fmt::Display for LimitSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let share = DEFAULT_SHARE * 100.0;
        match self {
            Self::PhysicalMemory => write!(f, "{share:.0} % of the machine's memory"),
            Self::AddressSpace => write!(f, "{share:.0} % of the address-space limit"),
            Self::Fallback => write!(f, "the default when the machine's memory is unknown"),
            Self::Explicit => write!(f, "as set"),
        }
    }
}

/// A memory limit \[bytes\] and where it comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryLimit {
    /// Bytes one request may allocate.
    pub bytes: u64,
    /// Its origin, for the error message.
    pub source: LimitSource,
}

impl MemoryLimit {
    /// `bytes`, set by the caller.
    pub fn explicit(bytes: u64) -> Self {
        Self {
            bytes,
            source: LimitSource::Explicit,
        }
    }

    /// `explicit` where given, else [`Self::machine`].
    pub fn or_machine(explicit: Option<u64>) -> Self {
        explicit.map_or_else(Self::machine, Self::explicit)
    }

    /// The default: [`DEFAULT_SHARE`] of the smaller of the physical memory
    /// and the address-space limit.
    pub fn machine() -> Self {
        let physical = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| physical_memory_bytes(&t));
        let address = std::fs::read_to_string("/proc/self/limits")
            .ok()
            .and_then(|t| address_space_limit_bytes(&t));
        Self::from_machine(physical, address)
    }

    /// [`Self::machine`] from the two figures (`None` where unknown or unlimited).
    pub fn from_machine(physical: Option<u64>, address_space: Option<u64>) -> Self {
        let share = |b: u64| (b as f64 * DEFAULT_SHARE) as u64;
        match (physical, address_space) {
            (Some(p), Some(a)) if a < p => Self {
                bytes: share(a),
                source: LimitSource::AddressSpace,
            },
            (Some(p), _) => Self {
                bytes: share(p),
                source: LimitSource::PhysicalMemory,
            },
            (None, Some(a)) => Self {
                bytes: share(a),
                source: LimitSource::AddressSpace,
            },
            (None, None) => Self {
                bytes: FALLBACK_LIMIT_BYTES,
                source: LimitSource::Fallback,
            },
        }
    }

    /// Refuses `estimate_bytes` above the limit; `what` names the request.
    pub fn check(
        &self,
        what: impl FnOnce() -> String,
        estimate_bytes: u64,
    ) -> Result<(), MemoryError> {
        if estimate_bytes <= self.bytes {
            Ok(())
        } else {
            Err(MemoryError {
                what: what(),
                estimate_bytes,
                limit: *self,
            })
        }
    }
}

/// A request whose estimated memory is above the limit.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{what} needs about {} of memory, above the limit of {} ({}); reduce the grid or raise the limit (--max-memory)",
    format_bytes(*.estimate_bytes),
    format_bytes(.limit.bytes),
    .limit.source
)]
pub struct MemoryError {
    /// The request, e.g. "DP on 1800 steps × 1000000 SOC points".
    pub what: String,
    /// Its estimated size \[bytes\].
    pub estimate_bytes: u64,
    /// The limit it exceeds.
    pub limit: MemoryLimit,
}

/// `MemTotal` of `/proc/meminfo` \[bytes\].
fn physical_memory_bytes(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") => value.checked_mul(1024),
        None => Some(value),
        Some(_) => None,
    }
}

/// The soft "Max address space" of `/proc/self/limits` \[bytes\]; `None`
/// when unlimited.
fn address_space_limit_bytes(limits: &str) -> Option<u64> {
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft = line["Max address space".len()..]
        .split_whitespace()
        .next()?;
    soft.parse().ok()
}

/// A size for people: "14.4 GB", "512 MB", "800 kB", "12 bytes" (powers of 1000).
pub fn format_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.0} kB", b / 1e3)
    } else {
        format!("{bytes} bytes")
    }
}

/// A size the CLI could not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("expected a size such as 3G, 512M or 1000000 (bytes; units K, M, G, T), found {text:?}")]
pub struct SizeError {
    /// The text given.
    pub text: String,
}

/// Parses a size: bytes, or a number with a unit K, M, G, T (powers of 1024;
/// `KB`, `KiB`, … alike), e.g. `3G`, `512M`, `2.5GiB`.
pub fn parse_bytes(text: &str) -> Result<u64, SizeError> {
    let fail = || SizeError {
        text: text.to_string(),
    };
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number.parse().map_err(|_| fail())?;
    let scale: u64 = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1,
        "K" | "KB" | "KIB" => 1 << 10,
        "M" | "MB" | "MIB" => 1 << 20,
        "G" | "GB" | "GIB" => 1 << 30,
        "T" | "TB" | "TIB" => 1 << 40,
        _ => return Err(fail()),
    };
    let bytes = value * scale as f64;
    if bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64 {
        Ok(bytes as u64)
    } else {
        Err(fail())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_machine_figures() {
        let meminfo = "MemTotal:       24580000 kB\nMemFree:        1000 kB\n";
        assert_eq!(physical_memory_bytes(meminfo), Some(24_580_000 * 1024));
        let limited = "Limit                     Soft Limit           Hard Limit           Units\n\
                       Max address space         3072000000           unlimited            bytes\n";
        assert_eq!(address_space_limit_bytes(limited), Some(3_072_000_000));
        let unlimited =
            "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_limit_bytes(unlimited), None);
    }

    #[test]
    fn the_smaller_figure_sets_the_default() {
        let l = MemoryLimit::from_machine(Some(24 << 30), Some(3 << 30));
        assert_eq!(l.source, LimitSource::AddressSpace);
        assert_eq!(l.bytes, 3 << 29);
        let l = MemoryLimit::from_machine(Some(24 << 30), None);
        assert_eq!((l.bytes, l.source), (12 << 30, LimitSource::PhysicalMemory));
        let l = MemoryLimit::from_machine(None, None);
        assert_eq!(
            (l.bytes, l.source),
            (FALLBACK_LIMIT_BYTES, LimitSource::Fallback)
        );
    }

    #[test]
    fn refuses_above_the_limit_with_the_estimate() {
        let limit = MemoryLimit::explicit(1_000_000);
        assert!(limit.check(|| "x".into(), 1_000_000).is_ok());
        let e = limit
            .check(|| "DP on 3 steps".into(), 14_400_000_000)
            .unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("DP on 3 steps") && text.contains("14.4 GB"),
            "{text}"
        );
        assert!(text.contains("1 MB"), "{text}");
    }

    #[test]
    fn parses_sizes() {
        assert_eq!(parse_bytes("3G"), Ok(3 << 30));
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("2.5GiB"), Ok(5 << 29));
        assert_eq!(parse_bytes("1000"), Ok(1000));
        assert!(parse_bytes("3X").is_err());
        assert!(parse_bytes("-1G").is_err());
        assert!(parse_bytes("0").is_err());
    }
}
