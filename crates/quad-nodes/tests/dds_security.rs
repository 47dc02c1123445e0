//! DDS Security (SROS2) for the nodes (issue 15), over DDS: every test's name
//! contains `security`, so `cargo test --release -p quad-nodes security` runs
//! them (with `--features security` for the secured flights; without it, a node
//! asked for security under Enforce must refuse to start, and does).
//!
//! The keystores come from `scripts/sros2-keystore.sh` (the system's openssl),
//! one per test, in a temporary directory.
//!
//! The secured flights run with the keystore tool's `--protection discovery`
//! governance (authentication, access control, encrypted discovery; data in the
//! clear): with rustdds 0.15.1's built-in plugins, protected user data does not
//! get through between the nodes (docs/security.md has what was seen). The same
//! flight under the full governance is `#[ignore]`d; `cargo test --release -p
//! quad-nodes --features security security -- --ignored` runs it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

mod common;

use common::*;

/// A fresh keystore with the five standard enclaves, under a directory of its
/// own (removed when the test passes).
struct Keystore(PathBuf);

impl Keystore {
    fn create(test: &str) -> Self {
        Self::create_with(test, "full")
    }

    /// As [`Self::create`] with the tool's `--protection` (`full`, `discovery`).
    fn create_with(test: &str, protection: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("quad-security-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let status = Command::new("bash")
            .arg(repo_root().join("scripts/sros2-keystore.sh"))
            .args(["create", &dir.display().to_string(), "--protection", protection])
            .stdout(std::process::Stdio::null())
            .status()
            .expect("bash");
        assert!(
            status.success(),
            "scripts/sros2-keystore.sh create failed (is openssl installed?)"
        );
        Self(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    /// The environment of a node that uses it under `strategy`.
    fn env(&self, strategy: &'static str) -> Vec<(&'static str, String)> {
        vec![
            ("ROS_SECURITY_ENABLE", "true".to_owned()),
            ("ROS_SECURITY_STRATEGY", strategy.to_owned()),
            ("ROS_SECURITY_KEYSTORE", self.0.display().to_string()),
        ]
    }
}

impl Drop for Keystore {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn spawn_secured(nodes: &mut Nodes, binary: &str, enclave: &str, env: &[(&'static str, String)], args: &[&str]) {
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let mut all = vec!["--ros-args", "--enclave", enclave];
    all.extend_from_slice(args);
    nodes.spawn_with_env(binary, &all, &env);
}

#[test]
fn security_enforce_with_a_missing_enclave_file_refuses_to_start_naming_it() {
    let keystore = Keystore::create("missing");
    std::fs::remove_file(keystore.path().join("enclaves/plant/permissions.p7s")).expect("remove");
    let mut nodes = Nodes::new();
    spawn_secured(&mut nodes, PLANT, "/plant", &keystore.env("Enforce"), &[]);
    let (status, _, stderr) = nodes.wait_for_exit(PLANT, Duration::from_secs(20));
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("permissions.p7s") && stderr.contains("Enforce"),
        "{stderr}"
    );
    // An enclave that does not exist at all.
    spawn_secured(&mut nodes, CONTROLLER, "/nobody", &keystore.env("Enforce"), &[]);
    let (status, _, stderr) = nodes.wait_for_exit(CONTROLLER, Duration::from_secs(20));
    assert!(!status.success() && stderr.contains("enclave /nobody"), "{stderr}");
    // Enforce without a keystore.
    nodes.spawn_with_env(
        REFERENCE,
        &[],
        &[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "Enforce")],
    );
    let (status, _, stderr) = nodes.wait_for_exit(REFERENCE, Duration::from_secs(20));
    assert!(
        !status.success() && stderr.contains("ROS_SECURITY_KEYSTORE is not set"),
        "{stderr}"
    );
}

#[test]
fn security_permissive_without_an_enclave_flies_unsecured_and_says_so() {
    let mut nodes = Nodes::new();
    let permissive = [
        ("ROS_SECURITY_ENABLE", "true"),
        ("ROS_SECURITY_KEYSTORE", "/nonexistent/keystore"),
    ];
    nodes.spawn_with_env(REFERENCE, &[], &permissive);
    nodes.spawn_with_env(CONTROLLER, &[], &permissive);
    nodes.spawn_with_env(PLANT, &["--ros-args", "-p", "duration_s:=0.5"], &permissive);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    assert!(stdout.contains("plant: 500 of 500 steps"), "{stdout}{stderr}");
    assert!(
        stderr.contains("warning: DDS Security: enclave / has no identity_ca.cert.pem"),
        "{stderr}"
    );
}

/// Without the `security` feature, a valid enclave under Enforce is refused:
/// never an open participant in its place.
#[cfg(not(feature = "security"))]
#[test]
fn security_enforce_in_a_build_without_security_refuses_to_start() {
    let keystore = Keystore::create("nofeature");
    let mut nodes = Nodes::new();
    spawn_secured(&mut nodes, PLANT, "/plant", &keystore.env("Enforce"), &[]);
    let (status, _, stderr) = nodes.wait_for_exit(PLANT, Duration::from_secs(20));
    assert!(!status.success(), "{stderr}");
    assert!(stderr.contains("this build has no DDS Security"), "{stderr}");
}

/// The trio, each node in its own enclave, flies the paper's first 3 s in
/// lock-step with the figures of the unsecured in-process flight: every
/// participant authenticated by the keystore's CA and its topics granted by
/// its signed permissions, discovery encrypted.
#[cfg(feature = "security")]
#[test]
fn security_the_secured_trio_flies_lockstep_with_the_unsecured_figures() {
    secured_trio_flies_the_paper_figures(&Keystore::create_with("trio", "discovery"));
}

/// As above with data encrypted and RTPS messages signed (the full governance).
#[cfg(feature = "security")]
#[test]
#[ignore = "rustdds 0.15.1: protected user data between the nodes fails to decode (MAC check) for some writers, the command writer among them (docs/security.md)"]
fn security_the_trio_flies_with_encrypted_data_and_signed_messages() {
    secured_trio_flies_the_paper_figures(&Keystore::create_with("trio-full", "full"));
}

#[cfg(feature = "security")]
fn secured_trio_flies_the_paper_figures(keystore: &Keystore) {
    use quad_control::ControllerKind;
    let env = keystore.env("Enforce");
    let mut nodes = Nodes::new();
    spawn_secured(&mut nodes, REFERENCE, "/reference", &env, &[]);
    spawn_secured(
        &mut nodes,
        CONTROLLER,
        "/controller",
        &env,
        &["-p", "controller_type:=integral_backstepping"],
    );
    spawn_secured(&mut nodes, PLANT, "/plant", &env, &["-p", "duration_s:=3.0"]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(180));
    assert!(stdout.contains("plant: 3000 of 3000 steps"), "{stdout}{stderr}");
    let scenario = quad_sim::load_scenario(&repo_root().join("config/scenarios/paper.yaml")).expect("paper.yaml");
    let short = quad_sim::Scenario {
        duration_s: 3.0,
        ..scenario
    };
    let in_process = quad_sim::simulate(
        &short,
        ControllerKind::IntegralBackstepping,
        quad_sim::RecordOptions { record_every: 0 },
    )
    .expect("valid");
    let figures = tracking_figures(&stdout);
    let mut compared = 0;
    for (name, expected) in [
        ("rmse_m", in_process.metrics.rmse_m),
        ("max_tilt_rad", in_process.metrics.max_tilt_rad),
        ("steady_state_error_m", in_process.metrics.steady_state_error_m),
    ] {
        // A figure with no value (too short a flight) is null in the plant's JSON.
        match figures[name].as_f64() {
            Some(got) => {
                assert!(
                    (got - expected).abs() <= 1e-9,
                    "{name}: secured {got} vs in-process {expected}"
                );
                compared += 1;
            }
            None => assert!(!expected.is_finite(), "{name}: null, in-process {expected}\n{figures}"),
        }
    }
    assert!(compared >= 2, "too few figures to compare: {figures}");
}

/// An unsecured controller (a plain participant) cannot fly a secured plant:
/// the lock-step plant takes no step on its commands; the enrolled controller
/// then flies it.
#[cfg(feature = "security")]
#[test]
fn security_an_unsecured_controller_is_neither_heard_nor_obeyed() {
    let keystore = Keystore::create_with("rogue", "discovery");
    let env = keystore.env("Enforce");
    let mut nodes = Nodes::new();
    spawn_secured(&mut nodes, REFERENCE, "/reference", &env, &[]);
    spawn_secured(&mut nodes, PLANT, "/plant", &env, &["-p", "duration_s:=0.5"]);
    nodes.spawn(CONTROLLER, &["--ros-args", "-r", "__node:=rogue"]);
    std::thread::sleep(Duration::from_secs(8));
    let waiting = nodes
        .children
        .iter_mut()
        .find(|(b, _)| b == PLANT)
        .is_some_and(|(_, c)| c.try_wait().ok().flatten().is_none());
    assert!(
        waiting,
        "the secured lock-step plant stepped on an unsecured controller's commands"
    );
    spawn_secured(&mut nodes, CONTROLLER, "/controller", &env, &[]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    assert!(stdout.contains("plant: 500 of 500 steps"), "{stdout}{stderr}");
}
