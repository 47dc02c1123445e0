//! What the DDS tests share: the node binaries, started by a
//! [`quad_launch::Launcher`] on a domain of their own and stopped when the test
//! ends, also on failure; and readers of what the nodes say.
// Each test file uses a part of this.
#![allow(dead_code)]

pub mod rtps;

use std::path::{Path, PathBuf};

// Each test file uses a part of these.
#[allow(unused_imports)]
pub use quad_launch::{Finished, LaunchError, Launcher};
#[allow(unused_imports)]
pub use quad_node_core::report::FlightReport;
pub use ros2_edge::domains::DomainClaim;

pub const PLANT: &str = "plant";
pub const CONTROLLER: &str = "controller";
pub const REFERENCE: &str = "reference";
pub const RECORDER: &str = "recorder";

/// What a test over DDS returns: its nodes' failures come back as errors (with
/// the end of the node's output), its checks are assertions.
pub type Outcome = Result<(), LaunchError>;

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The directory of the node binaries cargo built for these tests.
pub fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_plant"))
        .parent()
        .expect("the binaries' directory")
        .to_owned()
}

/// The path of the node binary `name` (`PLANT`, ...).
pub fn binary(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A launcher of the node binaries, started in the repository (their default
/// scenario file is relative to it), on a domain of 10..=99 claimed on this
/// host until it drops.
pub fn launcher() -> Result<Launcher, LaunchError> {
    Ok(Launcher::new(bin_dir())?.current_dir(repo_root()))
}

/// A domain id of 10..=99 that no other test on this host uses, claimed with a
/// lock file ([`ros2_edge::domains`]) until this test process exits. Prefer
/// [`launcher`] (or a [`DomainClaim`] of one's own), which releases it when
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

/// Starts the reference node and a controller flying integral backstepping:
/// what a test that is about the plant flies it with.
pub fn spawn_reference_and_controller(nodes: &mut Launcher) -> Outcome {
    nodes.spawn(REFERENCE, &[])?;
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", "controller_type:=integral_backstepping"],
    )?;
    Ok(())
}

/// Starts a real-time plant flying `duration_s` for a test that is not about
/// command freshness: it flies commands up to 0.5 s old (the defaults, 20 ms
/// for `max_command_age_s` and 50 ms for `command_timeout_s`, turn a loaded
/// machine's delays into failsafe steps that such a test must not count).
pub fn spawn_realtime_plant_with_relaxed_freshness(nodes: &mut Launcher, duration_s: f64) -> Result<u32, LaunchError> {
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
    )
}

/// The plant's tracking figures in its flight report, as JSON (metrics.json's
/// layout: a figure with no value is null), to compare by name.
pub fn figures(report: &FlightReport) -> serde_json::Value {
    serde_json::to_value(report.summary.metrics).expect("figures are JSON")
}

/// Panics unless the plant's flight report says that it flew every one of
/// the `steps` steps it planned, uninterrupted; `logs` are shown when not.
pub fn assert_flew_all(report: &FlightReport, steps: usize, logs: &str) {
    let summary = &report.summary;
    assert!(
        summary.steps == steps && summary.planned_steps == steps && !report.interrupted,
        "flew {} of {} steps{} (expected all {steps}):\n{logs}",
        summary.steps,
        summary.planned_steps,
        if report.interrupted { ", interrupted" } else { "" }
    );
}

/// The number after `label` in a node's report on its stdout (`label 12,` or
/// `label 12`): the controller's and the reference node's counters.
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

/// The tracking figures of the in-process flight of `scenario` with `kind`
/// (nothing recorded), as the plant writes its own: JSON, a figure with no
/// value null.
pub fn in_process_figures(scenario: &quad_sim::Scenario, kind: quad_control::ControllerKind) -> serde_json::Value {
    let flown = quad_sim::simulate(scenario, kind, quad_sim::RecordOptions { record_every: 0 }).expect("valid");
    serde_json::to_value(flown.metrics).expect("figures are JSON")
}

/// Panics unless each figure of `names` is the same in the plant's tracking
/// figures (`over_dds`) as in the in-process flight's (`in_process`): numbers
/// within 1e-9, anything else (null, a flag, a count) equal; `logs` are shown
/// with a difference. Returns how many of them were numbers.
pub fn assert_figures_match(
    over_dds: &serde_json::Value,
    in_process: &serde_json::Value,
    names: &[&str],
    logs: &str,
) -> usize {
    let mut numbers = 0;
    for name in names {
        let (dds, ours) = (&over_dds[name], &in_process[name]);
        assert!(in_process.get(name).is_some(), "no figure {name} in {in_process}");
        match (dds.as_f64(), ours.as_f64()) {
            (Some(a), Some(b)) if !(dds.is_u64() && ours.is_u64()) => {
                assert!((a - b).abs() <= 1e-9, "{name}: over DDS {a}, in-process {b}\n{logs}");
                numbers += 1;
            }
            _ => assert_eq!(dds, ours, "{name}: over DDS, in-process\n{logs}"),
        }
    }
    numbers
}
