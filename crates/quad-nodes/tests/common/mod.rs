//! What the DDS tests share: the node binaries, a domain of their own, and a
//! guard that stops every process it started, also when a test fails.
// Each test file uses a part of this.
#![allow(dead_code)]

pub mod rtps;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

pub const PLANT: &str = env!("CARGO_BIN_EXE_plant");
pub const CONTROLLER: &str = env!("CARGO_BIN_EXE_controller");
pub const REFERENCE: &str = env!("CARGO_BIN_EXE_reference");
pub const RECORDER: &str = env!("CARGO_BIN_EXE_recorder");

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A domain id no other test of this run uses: 10..=99, spread by process id so
/// two test runs on one machine are unlikely to meet.
pub fn fresh_domain_id() -> u16 {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let base = (std::process::id() % 9) as u16 * 10;
    10 + (base + NEXT.fetch_add(1, Ordering::SeqCst)) % 90
}

/// Child processes that are killed when this guard drops.
pub struct Nodes {
    pub children: Vec<(String, Child)>,
    pub domain_id: u16,
}

impl Nodes {
    pub fn new() -> Self {
        Self {
            children: Vec::new(),
            domain_id: fresh_domain_id(),
        }
    }

    /// Nodes on `domain_id` instead of a fresh one from 10..=99.
    pub fn on_domain(domain_id: u16) -> Self {
        Self {
            children: Vec::new(),
            domain_id,
        }
    }

    /// Sends `signal` (a `kill -s` name) to the `index`-th child started from `binary`.
    /// The process id of the `index`-th child started from `binary`.
    pub fn pid(&self, binary: &str, index: usize) -> u32 {
        self.children
            .iter()
            .filter(|(b, _)| b == binary)
            .nth(index)
            .map(|(_, c)| c.id())
            .expect("started")
    }

    pub fn signal(&self, binary: &str, index: usize, signal: &str) {
        let (_, child) = self
            .children
            .iter()
            .filter(|(b, _)| b == binary)
            .nth(index)
            .expect("started");
        let status = Command::new("kill")
            .args(["-s", signal, &child.id().to_string()])
            .status()
            .expect("kill");
        assert!(status.success(), "kill -s {signal} {}", child.id());
    }

    pub fn spawn(&mut self, binary: &str, args: &[&str]) {
        self.spawn_with_env(binary, args, &[]);
    }

    /// [`Nodes::spawn`] with more environment variables.
    pub fn spawn_with_env(&mut self, binary: &str, args: &[&str], env: &[(&str, &str)]) {
        let child = Command::new(binary)
            .args(args)
            .current_dir(repo_root())
            .env("ROS_DOMAIN_ID", self.domain_id.to_string())
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {binary}: {e}"));
        self.children.push((binary.to_owned(), child));
    }

    /// Waits for the child started from `binary` to exit successfully, returning
    /// its stdout and stderr; panics when it fails, or after `timeout`.
    pub fn wait_for(&mut self, binary: &str, timeout: Duration) -> (String, String) {
        let (status, out, err) = self.wait_for_exit(binary, timeout);
        assert!(status.success(), "{binary} failed ({status}):\n{out}\n{err}");
        (out, err)
    }

    /// Waits for the child started from `binary` to exit, returning its exit
    /// status, stdout and stderr; panics after `timeout`.
    pub fn wait_for_exit(&mut self, binary: &str, timeout: Duration) -> (std::process::ExitStatus, String, String) {
        let index = self.children.iter().position(|(b, _)| b == binary).expect("started");
        let (_, mut child) = self.children.remove(index);
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = child.try_wait().expect("wait") {
                let mut out = String::new();
                let mut err = String::new();
                if let Some(mut s) = child.stdout.take() {
                    let _ = s.read_to_string(&mut out);
                }
                if let Some(mut s) = child.stderr.take() {
                    let _ = s.read_to_string(&mut err);
                }
                return (status, out, err);
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{binary} did not finish within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Nodes {
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

pub fn tracking_figures(stdout: &str) -> serde_json::Value {
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("plant: tracking figures: "))
        .unwrap_or_else(|| panic!("no tracking figures in:\n{stdout}"));
    serde_json::from_str(line).expect("figures are JSON")
}

/// The number after `label` in the plant's report (`label 12,` or `label 12`).
pub fn count_after(stdout: &str, label: &str) -> u64 {
    stdout
        .lines()
        .find_map(|l| l.split(label).nth(1))
        .and_then(|rest| rest.split(',').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no `{label}` in {stdout}"))
}
