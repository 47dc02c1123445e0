//! What the DDS tests share: the node binaries, a domain of their own, and a
//! guard that stops every process it started, also when a test fails.
// Each test file uses a part of this.
#![allow(dead_code)]

pub mod rtps;

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use ros2_edge::domains::DomainClaim;

pub const PLANT: &str = env!("CARGO_BIN_EXE_plant");
pub const CONTROLLER: &str = env!("CARGO_BIN_EXE_controller");
pub const REFERENCE: &str = env!("CARGO_BIN_EXE_reference");
pub const RECORDER: &str = env!("CARGO_BIN_EXE_recorder");

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A domain id of 10..=99 that no other test on this host uses, claimed with a
/// lock file ([`ros2_edge::domains`]) until this test process exits. Prefer
/// [`Nodes::new`] (or a [`DomainClaim`] of one's own), which releases it when
/// the test ends.
pub fn fresh_domain_id() -> u16 {
    static HELD: std::sync::Mutex<Vec<DomainClaim>> = std::sync::Mutex::new(Vec::new());
    let claim = DomainClaim::claim().expect("a free ROS_DOMAIN_ID");
    let domain_id = claim.domain_id();
    HELD.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .push(claim);
    domain_id
}

/// Child processes that are killed when this guard drops. Their stdout and
/// stderr are read all along (a node that logs more than a pipe holds, as with
/// `QUAD_DDS_LOG=info`, would otherwise block on a write), and when a test
/// fails the end of each one's stderr is printed. Its domain stays claimed
/// until every child has been stopped.
pub struct Nodes {
    pub children: Vec<(String, Child)>,
    pub domain_id: u16,
    /// The readers of each child's stdout and stderr, by process id.
    outputs: HashMap<u32, (JoinHandle<String>, JoinHandle<String>)>,
    /// Dropped after the children are stopped (fields drop after `drop`).
    claim: Option<DomainClaim>,
}

/// Reads `pipe` to its end on a thread of its own.
fn drain(pipe: Option<impl Read + Send + 'static>) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(mut pipe) = pipe {
            let mut bytes = Vec::new();
            let _ = pipe.read_to_end(&mut bytes);
            text = String::from_utf8_lossy(&bytes).into_owned();
        }
        text
    })
}

/// The last `max_bytes` (or so, on a character boundary) of `text`.
fn tail(text: &str, max_bytes: usize) -> &str {
    let mut start = text.len().saturating_sub(max_bytes);
    while !text.is_char_boundary(start) {
        start += 1;
    }
    &text[start..]
}

/// How much of a node's stderr a failure shows.
const FAILURE_TAIL_BYTES: usize = 6000;

impl Nodes {
    /// Nodes on a domain of 10..=99 claimed for them on this host, until they drop.
    pub fn new() -> Self {
        let claim = DomainClaim::claim().expect("a free ROS_DOMAIN_ID");
        let mut nodes = Self::on_domain(claim.domain_id());
        nodes.claim = Some(claim);
        nodes
    }

    /// Nodes on `domain_id`, not claimed (the caller sees to it that nobody
    /// else flies there).
    pub fn on_domain(domain_id: u16) -> Self {
        Self {
            children: Vec::new(),
            domain_id,
            outputs: HashMap::new(),
            claim: None,
        }
    }

    /// The process id of the `index`-th child started from `binary`.
    pub fn pid(&self, binary: &str, index: usize) -> u32 {
        self.children
            .iter()
            .filter(|(b, _)| b == binary)
            .nth(index)
            .map(|(_, c)| c.id())
            .expect("started")
    }

    /// Sends `signal` (a `kill -s` name) to the `index`-th child started from `binary`.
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
        let mut child = Command::new(binary)
            .args(args)
            .current_dir(repo_root())
            .env("ROS_DOMAIN_ID", self.domain_id.to_string())
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {binary}: {e}"));
        let readers = (drain(child.stdout.take()), drain(child.stderr.take()));
        self.outputs.insert(child.id(), readers);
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
    /// status, stdout and stderr; panics after `timeout`, with the end of its
    /// stderr.
    pub fn wait_for_exit(&mut self, binary: &str, timeout: Duration) -> (std::process::ExitStatus, String, String) {
        let index = self.children.iter().position(|(b, _)| b == binary).expect("started");
        let (_, mut child) = self.children.remove(index);
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = child.try_wait().expect("wait") {
                let (out, err) = self.output_of(child.id());
                return (status, out, err);
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                let (out, err) = self.output_of(child.id());
                panic!(
                    "{binary} did not finish within {timeout:?}; the end of its stdout:\n{}\nthe end of its stderr:\n{}",
                    tail(&out, FAILURE_TAIL_BYTES),
                    tail(&err, FAILURE_TAIL_BYTES)
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The whole stdout and stderr of the exited child `pid`.
    fn output_of(&mut self, pid: u32) -> (String, String) {
        match self.outputs.remove(&pid) {
            Some((out, err)) => (out.join().unwrap_or_default(), err.join().unwrap_or_default()),
            None => (String::new(), String::new()),
        }
    }
}

impl Drop for Nodes {
    fn drop(&mut self) {
        let failing = std::thread::panicking();
        for (binary, mut child) in std::mem::take(&mut self.children) {
            let _ = child.kill();
            let _ = child.wait();
            let (_, err) = self.output_of(child.id());
            if failing {
                eprintln!(
                    "--- the end of the stderr of {binary} (pid {}), stopped by the failing test:\n{}",
                    child.id(),
                    tail(&err, FAILURE_TAIL_BYTES)
                );
            }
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
