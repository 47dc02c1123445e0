//! Ctrl-C and SIGTERM while a node starts up.
//!
//! A node started in the background by a script (`node &` in a shell without
//! job control) inherits SIGINT ignored until it installs a handler of its
//! own. The nodes used to install theirs only when their loop first waited for
//! a signal, after the DDS participant and the topics were up: a Ctrl-C sent
//! in that time was lost, and a recorder stopped that way never stopped (seen
//! by hand on 2026-12-21). Now each listens first thing.

mod common;

use std::fs::File;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{binary, repo_root, DomainClaim, CONTROLLER, PLANT, RECORDER, REFERENCE};

/// Whether process `pid` runs `binary` (it has exec'd) and has a handler of
/// its own for `signal` (its `SigCgt` mask in /proc). The process starts as the
/// `sh` that ignores SIGINT and execs the node, and the shell itself catches
/// SIGINT for a moment while it sets up its trap: a SIGINT sent then went to
/// the shell, which either died of it or swallowed it and exec'd a node that
/// never got one (both seen, about 1 run in 10 under load).
fn catches(pid: u32, binary: &str, signal: u32) -> bool {
    let exe = std::fs::read_link(format!("/proc/{pid}/exe"));
    let expected = std::fs::canonicalize(binary);
    if !matches!((exe, expected), (Ok(exe), Ok(expected)) if exe == expected) {
        return false;
    }
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
        return false;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .and_then(|mask| u64::from_str_radix(mask.trim(), 16).ok())
        .is_some_and(|mask| mask & (1 << (signal - 1)) != 0)
}

const SIGINT: u32 = 2;

/// Whether process `pid` is stopped (`State:` T in /proc). A SIGSTOP takes
/// effect when the kernel next schedules it: waits for that, a little.
fn stopped(pid: u32) -> bool {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let state = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let stopped = state
            .lines()
            .find_map(|l| l.strip_prefix("State:"))
            .is_some_and(|s| s.trim_start().starts_with('T'));
        if stopped || Instant::now() > deadline {
            return stopped;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// Sends `signal` (a `kill -s` name) to process `pid`.
fn kill(signal: &str, pid: u32) {
    let sent = Command::new("kill")
        .args(["-s", signal, &pid.to_string()])
        .status()
        .expect("kill");
    assert!(sent.success(), "kill -s {signal} {pid}");
}

/// Starts the node binary `name` with SIGINT ignored (as `&` in a script gives it), sends
/// SIGINT as soon as the node has a handler for it, and returns the exit
/// status, what the node had written to stderr by then, and all it wrote.
///
/// "By then" exactly: the node is looked at while it is stopped (SIGSTOP), so
/// that what it has written and whether it has its handler are one moment's
/// (a test thread descheduled between the two looks once let the recorder
/// announce its topics in between); the SIGINT is sent while it is still
/// stopped, and SIGCONT lets it take it.
fn interrupted_at_start_up(name: &str, args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let binary = binary(name).display().to_string();
    let binary = binary.as_str();
    let domain = DomainClaim::claim().expect("a free ROS_DOMAIN_ID");
    let dir = std::env::temp_dir().join(format!("signals-{}-{}", std::process::id(), domain.domain_id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let stderr_path = dir.join("stderr");
    let stderr = File::create(&stderr_path).expect("stderr file");
    // `trap '' INT` ignores SIGINT and `exec` keeps it ignored for the node.
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("trap '' INT; exec \"$0\" \"$@\"")
        .arg(binary)
        .args(args)
        .current_dir(repo_root())
        .env("ROS_DOMAIN_ID", domain.domain_id().to_string())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("start the node");
    let pid = child.id();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if Instant::now() > deadline || child.try_wait().expect("wait").is_some() {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{binary} never caught SIGINT");
        }
        kill("STOP", pid);
        if stopped(pid) && catches(pid, binary, SIGINT) {
            break;
        }
        kill("CONT", pid);
        std::thread::sleep(Duration::from_millis(1));
    }
    let said_before = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    kill("INT", pid);
    kill("CONT", pid);
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let said = std::fs::read_to_string(&stderr_path).unwrap_or_default();
            panic!("{binary} did not stop within 20 s of a SIGINT sent while it started up:\n{said}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let said = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    (status, said_before, said)
}

#[test]
fn a_recorder_interrupted_while_it_starts_up_stops_and_writes_its_file() {
    let dir = std::env::temp_dir().join(format!("signals-recorder-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("flight.mcap");
    let output = format!("output:={}", file.display());
    let (status, said_before, said) = interrupted_at_start_up(RECORDER, &["--ros-args", "-p", &output]);
    assert!(status.success(), "{status}\n{said}");
    // The handler came before the participant and its topics, which the
    // recorder announces once they are up.
    assert!(!said_before.contains("recording "), "{said_before}");
    assert!(
        file.exists(),
        "the file is under its name once the recorder stops:\n{said}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_flight_node_interrupted_while_it_starts_up_stops() {
    for binary in [PLANT, CONTROLLER, REFERENCE] {
        let (status, _, said) = interrupted_at_start_up(binary, &[]);
        assert!(status.success(), "{binary}: {status}\n{said}");
    }
}
