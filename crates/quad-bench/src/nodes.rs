//! Which node binaries a benchmark flies, started through `quad_launch`, and
//! what `/proc` says of a running node.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail};
use quad_launch::Launcher;

/// Which node binaries a flight starts, and how: plain, or each node in its
/// own enclave of an SROS2 keystore.
#[derive(Debug, Clone)]
pub struct NodeSet {
    /// Where the node binaries (and this one) are.
    pub bin_dir: PathBuf,
    /// DDS Security under Enforce, the enclave named after the node.
    keystore: Option<PathBuf>,
}

impl NodeSet {
    /// The default binaries, beside this one.
    pub fn plain() -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        let bin_dir = exe.parent().ok_or_else(|| anyhow!("no parent of {}", exe.display()))?;
        Ok(Self {
            bin_dir: bin_dir.to_owned(),
            keystore: None,
        })
    }

    /// The same binaries, secured at run time with `keystore` (each node in the
    /// enclave of its name, under Enforce): checked here, so that a wrong path
    /// is said before any flight.
    pub fn secured(&self, keystore: &Path) -> anyhow::Result<Self> {
        for name in ["plant", "controller", "reference"] {
            let enclave = keystore.join("enclaves").join(name);
            if !enclave.is_dir() {
                bail!(
                    "no enclave /{name} in the keystore {} (no folder {}): create it with scripts/sros2-keystore.sh create",
                    keystore.display(),
                    enclave.display()
                );
            }
        }
        Ok(Self {
            bin_dir: self.bin_dir.clone(),
            keystore: Some(keystore.to_owned()),
        })
    }

    /// A launcher of these binaries on `domain` (the caller's, not claimed:
    /// `--domain-base` chooses it).
    pub fn launcher(&self, domain: u16) -> anyhow::Result<Launcher> {
        Ok(Launcher::on_domain(&self.bin_dir, domain)?)
    }

    /// Starts the node `name` with `args` through `launcher`, secured when this
    /// set is (its enclave is named after it); its process id.
    pub fn spawn(&self, launcher: &mut Launcher, name: &str, args: &[&str]) -> anyhow::Result<u32> {
        let pid = match &self.keystore {
            Some(keystore) => {
                let keystore = keystore.to_string_lossy();
                let enclave = format!("/{name}");
                launcher.spawn_with_env(
                    name,
                    args,
                    &[
                        ("ROS_SECURITY_ENABLE", "true"),
                        ("ROS_SECURITY_STRATEGY", "Enforce"),
                        ("ROS_SECURITY_KEYSTORE", &keystore),
                        ("ROS_SECURITY_ENCLAVE_OVERRIDE", &enclave),
                    ],
                )?
            }
            // The launcher passes on nothing of DDS Security from this shell.
            None => launcher.spawn(name, args)?,
        };
        Ok(pid)
    }
}

/// CPU seconds (user + system) and resident memory (kB) of a process.
pub fn proc_usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = stat.rsplit(')').next()?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are at 11 and 12 after the command name.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some((ticks / 100.0, rss))
}
