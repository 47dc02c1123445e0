//! What the DDS tests share: the node binaries, a domain of their own, and a
//! guard that stops every process it started, also when a test fails.
// Each test file uses a part of this.
#![allow(dead_code)]

pub mod rtps;

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, PoisonError};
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
/// `QUAD_DDS_LOG=info`, would otherwise block on a write), so a test can wait
/// on what a node has said so far ([`Nodes::stderr_so_far`]), and when a test
/// fails the end of each one's stderr is printed. Its domain stays claimed
/// until every child has been stopped.
pub struct Nodes {
    pub children: Vec<(String, Child)>,
    pub domain_id: u16,
    /// The readers of each child's stdout and stderr, by process id.
    outputs: HashMap<u32, (Drained, Drained)>,
    /// Dropped after the children are stopped (fields drop after `drop`).
    claim: Option<DomainClaim>,
}

/// A pipe read to its end on a thread of its own: what it has given so far,
/// and the thread.
struct Drained {
    so_far: Arc<Mutex<Vec<u8>>>,
    thread: JoinHandle<()>,
}

impl Drained {
    fn so_far(&self) -> String {
        String::from_utf8_lossy(&self.so_far.lock().unwrap_or_else(PoisonError::into_inner)).into_owned()
    }

    /// Everything, once the pipe has ended.
    fn join(self) -> String {
        let _ = self.thread.join();
        let bytes = std::mem::take(&mut *self.so_far.lock().unwrap_or_else(PoisonError::into_inner));
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

/// Reads `pipe` to its end on a thread of its own.
fn drain(pipe: Option<impl Read + Send + 'static>) -> Drained {
    let so_far = Arc::new(Mutex::new(Vec::new()));
    let filled = Arc::clone(&so_far);
    let thread = std::thread::spawn(move || {
        let Some(mut pipe) = pipe else { return };
        let mut buffer = [0_u8; 8192];
        loop {
            match pipe.read(&mut buffer) {
                Ok(0) => break,
                Ok(n) => filled
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .extend_from_slice(&buffer[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
    });
    Drained { so_far, thread }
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

    /// What the `index`-th running child started from `binary` has written to
    /// stderr so far.
    pub fn stderr_so_far_of(&self, binary: &str, index: usize) -> String {
        let pid = self.pid(binary, index);
        self.outputs.get(&pid).map(|(_, err)| err.so_far()).unwrap_or_default()
    }

    /// What the first running child started from `binary` has written to stdout so far.
    pub fn stdout_so_far(&self, binary: &str) -> String {
        let pid = self.pid(binary, 0);
        self.outputs.get(&pid).map(|(out, _)| out.so_far()).unwrap_or_default()
    }

    /// What the first running child started from `binary` has written to stderr so far.
    pub fn stderr_so_far(&self, binary: &str) -> String {
        self.stderr_so_far_of(binary, 0)
    }

    /// Waits until the stderr of the `index`-th running child started from
    /// `binary` contains `needle`, and returns it; panics after `timeout`, or
    /// when the child has exited without saying it, with what it said.
    pub fn wait_for_stderr(&mut self, binary: &str, index: usize, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let said = self.stderr_so_far_of(binary, index);
            if said.contains(needle) {
                return said;
            }
            let exited = self
                .children
                .iter_mut()
                .filter(|(b, _)| b == binary)
                .nth(index)
                .is_some_and(|(_, c)| c.try_wait().ok().flatten().is_some());
            if exited || Instant::now() > deadline {
                // Whatever came in before the exit.
                std::thread::sleep(Duration::from_millis(100));
                let said = self.stderr_so_far_of(binary, index);
                if said.contains(needle) {
                    return said;
                }
                let why = if exited { "exited" } else { "timed out" };
                panic!(
                    "{binary} ({why} after {timeout:?}) never said `{needle}`; the end of its stderr:\n{}",
                    tail(&said, FAILURE_TAIL_BYTES)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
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
            Some((out, err)) => (out.join(), err.join()),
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

/// Starts a real-time plant flying `duration_s` for a test that is not about
/// command freshness: it flies commands up to 0.5 s old (the defaults, 20 ms
/// for `max_command_age_s` and 50 ms for `command_timeout_s`, turn a loaded
/// machine's delays into failsafe steps that such a test must not count).
pub fn spawn_realtime_plant_with_relaxed_freshness(nodes: &mut Nodes, duration_s: f64) {
    let duration_arg = format!("duration_s:={duration_s}");
    nodes.spawn(
        PLANT,
        &[
            "--ros-args",
            "-p",
            "timing_mode:=realtime",
            "-p",
            &duration_arg,
            "-p",
            "max_command_age_s:=0.5",
            "-p",
            "command_timeout_s:=0.5",
        ],
    );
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

/// The simulated time in `line` after ` at t = ` (`... at t = 3.250 s ...`).
pub fn time_in(line: &str) -> Option<f64> {
    let rest = line.split(" at t = ").nth(1)?;
    rest.split(" s").next()?.trim().parse().ok()
}

/// The real-time plant's failsafe episodes, from its stderr, in order: when
/// each began (the hold from step 0, `holds the vehicle until commands`, then
/// `no valid command for ... at t = A s`) and when the commands were back
/// (`commands are back at t = B s`), in simulated s; `None` for one still open
/// when the flight ended.
pub fn failsafe_episodes(plant_stderr: &str) -> Vec<(f64, Option<f64>)> {
    let mut episodes: Vec<(f64, Option<f64>)> = Vec::new();
    for line in plant_stderr.lines() {
        if line.contains("holds the vehicle until commands") {
            episodes.push((0.0, None));
        } else if line.contains("no valid command for") {
            episodes.extend(time_in(line).map(|t| (t, None)));
        } else if line.contains("commands are back at t = ") {
            if let (Some(last), Some(t)) = (episodes.last_mut(), time_in(line)) {
                last.1.get_or_insert(t);
            }
        }
    }
    episodes
}

/// Panics unless the real-time plant whose stderr is `plant_stderr` ended its
/// flight on commands: every failsafe episode, the hold from step 0 included,
/// ended with the commands back.
pub fn assert_flight_ends_on_commands(plant_stderr: &str, logs: &str) {
    let episodes = failsafe_episodes(plant_stderr);
    assert!(
        !episodes.is_empty(),
        "no failsafe notice at all (not even the hold from step 0):\n{logs}"
    );
    assert!(
        episodes.iter().all(|(_, back)| back.is_some()),
        "the flight ended on the failsafe (episodes {episodes:?}):\n{logs}"
    );
}
