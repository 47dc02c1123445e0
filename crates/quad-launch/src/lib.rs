//! Starts the node binaries (plant, controller, reference, recorder, or any
//! other program of a binary directory) for the DDS tests and `dds_bench`, and
//! stops them.
//!
//! A [`Launcher`] flies on one `ROS_DOMAIN_ID`: one claimed for it on this
//! host ([`Launcher::new`], through [`ros2_edge::domains::DomainClaim`], held
//! until every node it started has stopped), or one the caller chose
//! ([`Launcher::on_domain`]). Each node runs in a process group of its own,
//! with its stdout and stderr in files of the launcher's log directory, so a
//! node that logs more than a pipe holds never blocks, and what a node has said
//! so far can be read at any time. Waits poll a condition with a deadline and
//! end early when the node they wait on has exited. When the launcher drops
//! (the test ended, passed or failed), every node still running gets SIGINT
//! (and SIGCONT, should it be stopped), and SIGKILL after [`STOP_GRACE`].
//! After a failure (a panic, or an error this crate returned) the end of each
//! node's stderr is printed and the log directory is kept.
//!
//! Nodes are named by their binary's file name (`"plant"`); the `index`-th of
//! a name is counted among the ones started from it that have not been waited
//! for yet ([`Launcher::wait_for_exit`] takes a node out of the count).
//!
//! A plant is given `-p report_file:=<log directory>/<n>-plant.report.json`:
//! what it flew is read from that file ([`Finished::report`],
//! [`quad_node_core::report::FlightReport`]), never parsed from its stdout.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use ros2_edge::domains::DomainClaim;

/// The plant's flight report, as [`Finished::report`] gives it: re-exported so
/// that a user of this crate needs no dependency of its own on quad-node-core.
pub mod report {
    pub use quad_node_core::plant::{FlightSummary, LatencyFigures};
    pub use quad_node_core::report::{Delivery, FlightReport};
}

use report::FlightReport;

/// How long a node stopped by the launcher (on drop, or [`Launcher::stop`])
/// has to end on SIGINT before it is killed. The nodes end within a second
/// on it; a plant waits up to 2 s for its readers' acknowledgments first.
pub const STOP_GRACE: Duration = Duration::from_secs(5);

/// The name of the plant's binary: the node given a `report_file`.
pub const PLANT: &str = "plant";

/// How much of a node's output an error or a failure shows.
const TAIL_BYTES: usize = 6000;

/// How often a wait looks at its condition.
const POLL: Duration = Duration::from_millis(20);

/// What can go wrong starting, watching or stopping nodes. Its `Debug` is its
/// message (with the end of the node's output), so that a test returning it
/// shows that.
#[derive(thiserror::Error)]
pub enum LaunchError {
    /// No `ROS_DOMAIN_ID` could be claimed.
    #[error("no free ROS_DOMAIN_ID: {0}")]
    Domain(#[source] std::io::Error),
    /// The log directory or a log file could not be made or read.
    #[error("{what} {}: {source}", path.display())]
    Io {
        /// What was done.
        what: &'static str,
        /// To which file or directory.
        path: PathBuf,
        /// Why it failed.
        #[source]
        source: std::io::Error,
    },
    /// The program did not start.
    #[error("cannot start {}: {source}", program.display())]
    Spawn {
        /// The program's path.
        program: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// No running node of that name and index.
    #[error("no {name} number {index} is running (started and not waited for: {running})")]
    NotRunning {
        /// The binary's name.
        name: String,
        /// Its index among the running ones of that name.
        index: usize,
        /// The running nodes, by name.
        running: String,
    },
    /// `kill` did not send the signal.
    #[error("kill -s {signal} -{pgid} failed")]
    Signal {
        /// The signal's `kill -s` name.
        signal: String,
        /// The node's process group.
        pgid: u32,
    },
    /// A node ended, or a wait on it ran out, without what was waited for.
    #[error("{0}")]
    Node(Box<NodeFailure>),
}

/// What a node did instead of what was waited for, with the end of its output.
#[derive(Debug)]
pub struct NodeFailure {
    /// The binary's name.
    pub name: String,
    /// What happened (`did not finish within 60s`, `ended with exit status: 1`, ...).
    pub why: String,
    /// The node's stdout file.
    pub stdout: PathBuf,
    /// The end of it.
    pub stdout_tail: String,
    /// The node's stderr file.
    pub stderr: PathBuf,
    /// The end of it.
    pub stderr_tail: String,
}

impl std::fmt::Display for NodeFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}; the end of its stdout ({}):\n{}\nthe end of its stderr ({}):\n{}",
            self.name,
            self.why,
            self.stdout.display(),
            self.stdout_tail,
            self.stderr.display(),
            self.stderr_tail
        )
    }
}

impl std::fmt::Debug for LaunchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

/// A node that has exited, with all it wrote.
#[derive(Debug)]
pub struct Finished {
    /// The binary's name.
    pub name: String,
    /// How it ended.
    pub status: ExitStatus,
    /// Its whole stdout.
    pub stdout: String,
    /// Its whole stderr.
    pub stderr: String,
    /// Where a plant was told to write its flight report (None for the other nodes).
    pub report_file: Option<PathBuf>,
    /// The file of its stdout.
    pub stdout_file: PathBuf,
    /// The file of its stderr.
    pub stderr_file: PathBuf,
}

impl Finished {
    /// The plant's flight report; an error, with the end of its output, when
    /// it wrote none or one that cannot be read.
    pub fn report(&self) -> Result<FlightReport, LaunchError> {
        let Some(path) = &self.report_file else {
            return Err(self.failure(format!("is not a plant: it writes no flight report ({})", self.status)));
        };
        FlightReport::read(path)
            .map_err(|e| self.failure(format!("ended with {} and no readable flight report: {e}", self.status)))
    }

    fn failure(&self, why: String) -> LaunchError {
        LaunchError::Node(Box::new(NodeFailure {
            name: self.name.clone(),
            why,
            stdout: self.stdout_file.clone(),
            stdout_tail: tail(&self.stdout, TAIL_BYTES).to_owned(),
            stderr: self.stderr_file.clone(),
            stderr_tail: tail(&self.stderr, TAIL_BYTES).to_owned(),
        }))
    }
}

/// One node started by a [`Launcher`].
struct Node {
    name: String,
    child: Child,
    stdout: PathBuf,
    stderr: PathBuf,
    /// A plant's `report_file`.
    report: Option<PathBuf>,
}

impl Node {
    /// Whether it still runs (not yet reaped).
    fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Sends `signal` to its process group, while the node is not reaped
    /// (after that its group id may be another's).
    fn signal_group(&mut self, signal: &str) -> Result<(), LaunchError> {
        if !self.running() {
            return Ok(());
        }
        let pgid = self.child.id();
        let sent = Command::new("kill")
            .args(["-s", signal, "--", &format!("-{pgid}")])
            .stderr(Stdio::null())
            .status();
        // A group that ended in the meantime is no failure.
        match sent {
            Ok(status) if status.success() || !self.running() => Ok(()),
            _ => Err(LaunchError::Signal {
                signal: signal.to_owned(),
                pgid,
            }),
        }
    }

    /// What it wrote, once it has exited with `status`.
    fn finished(self, status: ExitStatus) -> Finished {
        Finished {
            status,
            stdout: read_lossy(&self.stdout),
            stderr: read_lossy(&self.stderr),
            report_file: self.report,
            name: self.name,
            stdout_file: self.stdout,
            stderr_file: self.stderr,
        }
    }

    fn error(&self, why: String) -> LaunchError {
        LaunchError::Node(Box::new(NodeFailure {
            name: self.name.clone(),
            why,
            stdout: self.stdout.clone(),
            stdout_tail: tail(&read_lossy(&self.stdout), TAIL_BYTES).to_owned(),
            stderr: self.stderr.clone(),
            stderr_tail: tail(&read_lossy(&self.stderr), TAIL_BYTES).to_owned(),
        }))
    }
}

/// Starts node binaries on one domain; stops them all when dropped.
pub struct Launcher {
    bin_dir: PathBuf,
    domain_id: u16,
    log_dir: PathBuf,
    current_dir: Option<PathBuf>,
    nodes: Vec<Node>,
    /// Nodes started so far, for unique log file names.
    started: usize,
    /// An error was returned: keep the logs and show the tails on drop.
    failed: bool,
    /// Dropped after the nodes are stopped (fields drop after `drop`).
    claim: Option<DomainClaim>,
}

impl Launcher {
    /// A launcher of the programs in `bin_dir` on a domain of
    /// [`ros2_edge::domains::RUST_TEST_DOMAINS`] claimed for it on this host
    /// until it drops.
    pub fn new(bin_dir: impl Into<PathBuf>) -> Result<Self, LaunchError> {
        let claim = DomainClaim::claim().map_err(LaunchError::Domain)?;
        let mut launcher = Self::on_domain(bin_dir, claim.domain_id())?;
        launcher.claim = Some(claim);
        Ok(launcher)
    }

    /// A launcher on `domain_id`, not claimed (the caller sees to it that
    /// nobody else flies there).
    pub fn on_domain(bin_dir: impl Into<PathBuf>, domain_id: u16) -> Result<Self, LaunchError> {
        static LAUNCHERS: AtomicU32 = AtomicU32::new(0);
        let log_dir = std::env::temp_dir().join(format!(
            "quad-launch-{}-{domain_id}-{}",
            std::process::id(),
            LAUNCHERS.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&log_dir);
        std::fs::create_dir_all(&log_dir).map_err(|source| LaunchError::Io {
            what: "create",
            path: log_dir.clone(),
            source,
        })?;
        Ok(Self {
            bin_dir: bin_dir.into(),
            domain_id,
            log_dir,
            current_dir: None,
            nodes: Vec::new(),
            started: 0,
            failed: false,
            claim: None,
        })
    }

    /// The nodes start in `dir` (their relative paths, such as the default
    /// scenario file, are read from there); by default in this process's.
    #[must_use]
    pub fn current_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.current_dir = Some(dir.into());
        self
    }

    /// The domain the nodes fly on.
    pub fn domain_id(&self) -> u16 {
        self.domain_id
    }

    /// Where the nodes' output files are (`<n>-<name>.out.log`, `.err.log`).
    pub fn log_dir(&self) -> &Path {
        &self.log_dir
    }

    /// Where the program `name` is.
    pub fn program(&self, name: &str) -> PathBuf {
        self.bin_dir.join(name)
    }

    /// Starts `name` with `args`; its process id.
    pub fn spawn(&mut self, name: &str, args: &[&str]) -> Result<u32, LaunchError> {
        self.spawn_with_env(name, args, &[])
    }

    /// [`Launcher::spawn`] with more environment variables. Nothing of DDS
    /// Security is inherited from this process's environment (a shell's
    /// `ROS_SECURITY_ENABLE` must not turn it on by surprise): only `env`
    /// turns it on.
    pub fn spawn_with_env(&mut self, name: &str, args: &[&str], env: &[(&str, &str)]) -> Result<u32, LaunchError> {
        self.started += 1;
        let out_path = self.log_dir.join(format!("{}-{name}.out.log", self.started));
        let err_path = self.log_dir.join(format!("{}-{name}.err.log", self.started));
        let create = |path: &Path| {
            File::create(path).map_err(|source| LaunchError::Io {
                what: "create",
                path: path.to_owned(),
                source,
            })
        };
        let (stdout, stderr) = (create(&out_path)?, create(&err_path)?);
        let program = self.program(name);
        let mut command = Command::new(&program);
        let report = (name == PLANT).then(|| self.log_dir.join(format!("{}-{name}.report.json", self.started)));
        command.args(args);
        if let Some(path) = &report {
            if !args.contains(&"--ros-args") {
                command.arg("--ros-args");
            }
            command.arg("-p").arg(format!("report_file:={}", path.display()));
        }
        command
            .env("ROS_DOMAIN_ID", self.domain_id.to_string())
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr);
        for (key, _) in std::env::vars_os() {
            if key.to_string_lossy().starts_with("ROS_SECURITY_") {
                command.env_remove(key);
            }
        }
        command.envs(env.iter().copied());
        if let Some(dir) = &self.current_dir {
            command.current_dir(dir);
        }
        // A group of its own: a signal to the node reaches whatever it starts.
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let child = command.spawn().map_err(|source| {
            self.failed = true;
            LaunchError::Spawn { program, source }
        })?;
        let pid = child.id();
        self.nodes.push(Node {
            name: name.to_owned(),
            child,
            stdout: out_path,
            stderr: err_path,
            report,
        });
        Ok(pid)
    }

    /// The position in `nodes` of the `index`-th started from `name`.
    fn position(&mut self, name: &str, index: usize) -> Result<usize, LaunchError> {
        let found = self
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.name == name)
            .nth(index)
            .map(|(i, _)| i);
        found.ok_or_else(|| {
            self.failed = true;
            LaunchError::NotRunning {
                name: name.to_owned(),
                index,
                running: self
                    .nodes
                    .iter()
                    .map(|n| n.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            }
        })
    }

    fn node(&mut self, name: &str, index: usize) -> Result<&mut Node, LaunchError> {
        let i = self.position(name, index)?;
        Ok(&mut self.nodes[i])
    }

    /// Records a failure (for the tails on drop) and hands it on.
    fn fail<T>(&mut self, error: LaunchError) -> Result<T, LaunchError> {
        self.failed = true;
        Err(error)
    }

    /// The process id of the `index`-th node started from `name`.
    pub fn pid(&mut self, name: &str, index: usize) -> Result<u32, LaunchError> {
        Ok(self.node(name, index)?.child.id())
    }

    /// Whether the `index`-th node started from `name` still runs.
    pub fn is_running(&mut self, name: &str, index: usize) -> Result<bool, LaunchError> {
        Ok(self.node(name, index)?.running())
    }

    /// Sends `signal` (a `kill -s` name: `INT`, `TERM`, `STOP`, `CONT`,
    /// `KILL`) to the process group of the `index`-th node started from `name`.
    pub fn signal(&mut self, name: &str, index: usize, signal: &str) -> Result<(), LaunchError> {
        let sent = self.node(name, index)?.signal_group(signal);
        sent.or_else(|e| self.fail(e))
    }

    /// Whether the `index`-th node started from `name`, a plant, has written
    /// its flight report (at the end of its flight, before it keeps its
    /// writers for `linger_s` or exits).
    pub fn has_report(&mut self, name: &str, index: usize) -> Result<bool, LaunchError> {
        Ok(self.node(name, index)?.report.as_deref().is_some_and(Path::is_file))
    }

    /// What the `index`-th node started from `name` has written to stdout so far.
    pub fn stdout_so_far(&mut self, name: &str, index: usize) -> Result<String, LaunchError> {
        Ok(read_lossy(&self.node(name, index)?.stdout))
    }

    /// What the `index`-th node started from `name` has written to stderr so far.
    pub fn stderr_so_far(&mut self, name: &str, index: usize) -> Result<String, LaunchError> {
        Ok(read_lossy(&self.node(name, index)?.stderr))
    }

    /// Waits until the stderr of the `index`-th node started from `name`
    /// contains `needle`, and returns it; an error after `timeout`, or as soon
    /// as the node has exited without saying it.
    pub fn wait_for_stderr(
        &mut self,
        name: &str,
        index: usize,
        needle: &str,
        timeout: Duration,
    ) -> Result<String, LaunchError> {
        let deadline = Instant::now() + timeout;
        loop {
            let node = self.node(name, index)?;
            // Whether it ran before the look, so that all it said before its
            // exit is in the look.
            let running = node.running();
            let said = read_lossy(&node.stderr);
            if said.contains(needle) {
                return Ok(said);
            }
            if !running || Instant::now() > deadline {
                let why = if running {
                    "did not say"
                } else {
                    "exited without saying"
                };
                let error = node.error(format!("{why} `{needle}` (waited up to {timeout:?})"));
                return self.fail(error);
            }
            std::thread::sleep(POLL);
        }
    }

    /// Waits for the first running node started from `name` to exit, with
    /// any status; an error (the node killed) after `timeout`.
    pub fn wait_for_exit(&mut self, name: &str, timeout: Duration) -> Result<Finished, LaunchError> {
        let i = self.position(name, 0)?;
        let deadline = Instant::now() + timeout;
        loop {
            let node = &mut self.nodes[i];
            match node.child.try_wait() {
                Ok(Some(status)) => return Ok(self.nodes.remove(i).finished(status)),
                Ok(None) if Instant::now() <= deadline => std::thread::sleep(POLL),
                outcome => {
                    let why = match outcome {
                        Err(e) => format!("could not be waited for: {e}"),
                        _ => format!("did not finish within {timeout:?}"),
                    };
                    let _ = node.child.kill();
                    let _ = node.child.wait();
                    let error = self.nodes.remove(i).error(why);
                    return self.fail(error);
                }
            }
        }
    }

    /// As [`Launcher::wait_for_exit`], and an error unless the node succeeded.
    pub fn wait_for(&mut self, name: &str, timeout: Duration) -> Result<Finished, LaunchError> {
        let finished = self.wait_for_exit(name, timeout)?;
        if finished.status.success() {
            return Ok(finished);
        }
        let error = finished.failure(format!("ended with {}", finished.status));
        self.fail(error)
    }

    /// Asks the first running node started from `name` to end (SIGTERM, as a
    /// service manager does) and waits for it to exit successfully, for up to
    /// `timeout`.
    pub fn end(&mut self, name: &str, timeout: Duration) -> Result<Finished, LaunchError> {
        self.signal(name, 0, "TERM")?;
        self.wait_for(name, timeout)
    }

    /// Stops the `index`-th node started from `name` (SIGCONT, SIGINT, and
    /// SIGKILL after `grace`) and returns what it wrote.
    pub fn stop(&mut self, name: &str, index: usize, grace: Duration) -> Result<Finished, LaunchError> {
        let i = self.position(name, index)?;
        let mut node = self.nodes.remove(i);
        stop_all(std::slice::from_mut(&mut node), grace);
        let status = node.child.wait().map_err(|source| LaunchError::Io {
            what: "wait for",
            path: node.stdout.clone(),
            source,
        })?;
        Ok(node.finished(status))
    }
}

/// SIGCONT and SIGINT to every node of `nodes` at once, then SIGKILL to those
/// still running after `grace`; reaps them all.
fn stop_all(nodes: &mut [Node], grace: Duration) {
    for node in nodes.iter_mut() {
        // A stopped group cannot take its SIGINT.
        let _ = node.signal_group("CONT");
        let _ = node.signal_group("INT");
    }
    let deadline = Instant::now() + grace;
    while nodes.iter_mut().any(Node::running) && Instant::now() < deadline {
        std::thread::sleep(POLL);
    }
    for node in nodes.iter_mut() {
        if node.running() {
            let _ = node.signal_group("KILL");
        }
        let _ = node.child.wait();
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        stop_all(&mut self.nodes, STOP_GRACE);
        let failing = self.failed || std::thread::panicking();
        if !failing {
            let _ = std::fs::remove_dir_all(&self.log_dir);
            return;
        }
        for node in &self.nodes {
            eprintln!(
                "--- the end of the stderr of {} (pid {}), stopped as the launcher ended:\n{}",
                node.name,
                node.child.id(),
                tail(&read_lossy(&node.stderr), TAIL_BYTES)
            );
        }
        eprintln!("--- every node's output is kept in {}", self.log_dir.display());
    }
}

/// The file at `path` as text (empty when it cannot be read).
fn read_lossy(path: &Path) -> String {
    std::fs::read(path)
        .map(|bytes| String::from_utf8_lossy(&bytes).into_owned())
        .unwrap_or_default()
}

/// The last `max_bytes` (or so, on a character boundary) of `text`.
pub fn tail(text: &str, max_bytes: usize) -> &str {
    let mut start = text.len().saturating_sub(max_bytes);
    while !text.is_char_boundary(start) {
        start += 1;
    }
    &text[start..]
}
