//! Claiming a `ROS_DOMAIN_ID` on this host for as long as it is in use, so
//! that two test runs at once (two worktrees, `cargo test` beside the Python
//! harness or `dds_bench`) never fly on one domain and hear each other.
//!
//! A domain is claimed with an exclusive `flock` on a lock file
//! `domain-<id>.lock` in `$TMPDIR/quad-harness-domains`, the directory and
//! format of the Python harness's `DomainAllocator` (tests/harness/conftest.py):
//! on release the file gets the release time (Unix seconds), and a domain
//! released less than [`QUARANTINE`] ago is taken only when every other one is
//! held or as fresh (a killed node's participant may still be in another's
//! discovery for its lease). The Rust tests take their domains from
//! [`RUST_TEST_DOMAINS`], the harness from 150..=232: distinct ranges, and a
//! domain in both would still be claimed by one of them at a time. The kernel
//! releases a claim of a process that dies.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::ops::RangeInclusive;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The domains of the Rust DDS tests. Their RTPS ports (7400 + 250 · id …)
/// stay below Linux's ephemeral port range (32768 on), so no kernel-chosen
/// source port can take one of them.
pub const RUST_TEST_DOMAINS: RangeInclusive<u16> = 10..=99;

/// How long a released domain is passed over while another is free.
pub const QUARANTINE: Duration = Duration::from_secs(60);

/// The directory of the lock files (shared with the Python harness).
pub fn lock_dir() -> PathBuf {
    std::env::temp_dir().join("quad-harness-domains")
}

/// A domain id held by this process until the claim is dropped.
#[derive(Debug)]
pub struct DomainClaim {
    domain_id: u16,
    file: File,
}

impl DomainClaim {
    /// Claims a domain of [`RUST_TEST_DOMAINS`] that nobody on this host holds.
    pub fn claim() -> std::io::Result<Self> {
        Self::claim_in(RUST_TEST_DOMAINS)
    }

    /// Claims a domain of `range` that nobody on this host holds, preferring
    /// one not released in the last [`QUARANTINE`]. The search starts at a
    /// place spread by process id and moves on with each claim.
    pub fn claim_in(range: RangeInclusive<u16>) -> std::io::Result<Self> {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let dir = lock_dir();
        std::fs::create_dir_all(&dir)?;
        let (first, span) = (
            u32::from(*range.start()),
            u32::from(*range.end()) + 1 - u32::from(*range.start()),
        );
        let base = std::process::id().wrapping_mul(7);
        for quarantine in [QUARANTINE, Duration::ZERO] {
            for _ in 0..span {
                let offset = base.wrapping_add(NEXT.fetch_add(1, Ordering::Relaxed)) % span;
                let domain_id = u16::try_from(first + offset).expect("in a u16 range");
                let mut file = OpenOptions::new()
                    .read(true)
                    .append(true)
                    .create(true)
                    .open(dir.join(format!("domain-{domain_id}.lock")))?;
                match file.try_lock() {
                    Ok(()) => {}
                    Err(TryLockError::WouldBlock) => continue,
                    Err(TryLockError::Error(e)) => return Err(e),
                }
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let released_at_s: f64 = text.trim().parse().unwrap_or(0.0);
                if now_s() - released_at_s < quarantine.as_secs_f64() {
                    continue; // dropping `file` releases the lock
                }
                return Ok(Self { domain_id, file });
            }
        }
        Err(std::io::Error::other(format!(
            "no free ROS_DOMAIN_ID in {range:?} (lock files in {})",
            dir.display()
        )))
    }

    /// The claimed domain id.
    pub fn domain_id(&self) -> u16 {
        self.domain_id
    }
}

impl Drop for DomainClaim {
    /// Writes the release time, for the quarantine, and unlocks.
    fn drop(&mut self) {
        let _ = self.file.set_len(0);
        let _ = self.file.seek(SeekFrom::Start(0));
        let _ = writeln!(self.file, "{:.3}", now_s());
        let _ = self.file.flush();
        let _ = self.file.unlock();
    }
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claimed_domain_is_not_handed_out_again_until_released() {
        let a = DomainClaim::claim().expect("a domain");
        let b = DomainClaim::claim().expect("another domain");
        assert_ne!(a.domain_id(), b.domain_id());
        assert!(RUST_TEST_DOMAINS.contains(&a.domain_id()));
        // Another open file description of a's lock file (as another process
        // would have) cannot take it while `a` holds it.
        let path = lock_dir().join(format!("domain-{}.lock", a.domain_id()));
        let other = OpenOptions::new()
            .read(true)
            .append(true)
            .open(&path)
            .expect("lock file");
        assert!(matches!(other.try_lock(), Err(TryLockError::WouldBlock)));
        drop(a);
        assert!(other.try_lock().is_ok(), "released");
        let mut text = String::new();
        let mut reader = File::open(&path).expect("lock file");
        reader.read_to_string(&mut text).expect("readable");
        let released_at_s: f64 = text.trim().parse().expect("the release time");
        assert!((now_s() - released_at_s).abs() < 60.0, "{text}");
    }
}
