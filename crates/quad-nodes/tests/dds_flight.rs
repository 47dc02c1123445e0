//! The three nodes over real DDS (rustdds on loopback), each test on its own
//! `ROS_DOMAIN_ID`, every process stopped when the test ends, also on failure.
//!
//! These fly whole scenarios: run them in release (`cargo test --release -p
//! quad-nodes`); a debug build flies about 7 times slower.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

mod common;

use common::*;
use quad_control::ControllerKind;
use quad_sim::record::read_samples;
use quad_sim::{load_scenario, simulate, RecordOptions, Sample};

fn read_csv(path: &Path) -> Vec<Sample> {
    read_samples(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The largest difference (m) of any position coordinate between the plant's CSV
/// (`output_dir/<kind>.csv`, one row per step) and the in-process paper flight
/// of `kind`; panics when the row counts differ.
fn largest_difference_from_in_process(csv: &Path, kind: ControllerKind) -> f64 {
    let scenario = load_scenario(&repo_root().join("config/scenarios/paper.yaml")).expect("paper.yaml");
    let in_process = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
    let flown = read_csv(csv);
    assert_eq!(flown.len(), in_process.samples.len(), "one CSV row per step");
    flown
        .iter()
        .zip(&in_process.samples)
        .flat_map(|(row, sample)| (0..3).map(move |i| (row.position_m[i] - sample.position_m[i]).abs()))
        .fold(0.0_f64, f64::max)
}

/// The paper scenario flown over DDS in lock-step gives the in-process run's
/// trajectory: every position of every step within 1e-9 m, and the same
/// tracking figures within 1e-9. (Not bit for bit: the odometry carries the
/// velocity in the body frame, so it is rotated there and back.)
#[test]
fn lockstep_paper_flight_over_dds_matches_the_in_process_run() {
    let kind = ControllerKind::IntegralBackstepping;
    let out = std::env::temp_dir().join(format!("quad-nodes-dds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut nodes = Nodes::new();
    nodes.spawn(REFERENCE, &[]);
    // A long reference wait: on a loaded machine a late reference must be waited
    // for, never replaced by an older one, or the run is no longer deterministic.
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            &format!("controller_type:={kind}"),
            "-p",
            "reference_wait_s:=10.0",
        ],
    );
    let out_arg = format!("output_dir:={}", out.display());
    let report_file = out.join("flight-report.json");
    let report_arg = format!("report_file:={}", report_file.display());
    nodes.spawn(
        PLANT,
        &[
            "--ros-args",
            "-p",
            &out_arg,
            "-p",
            &format!("run_label:={kind}"),
            "-p",
            &report_arg,
        ],
    );
    let (stdout, plant_log) = nodes.wait_for(PLANT, Duration::from_secs(600));
    assert!(stdout.contains("steps without a received reference 0"), "{stdout}");
    let figures = tracking_figures(&stdout);
    // Whatever the nodes had to say (a failsafe, a late reference, a re-created
    // participant), so that a difference can be traced to its cause.
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    nodes.signal(REFERENCE, 0, "TERM");
    let (reference_out, reference_log) = nodes.wait_for(REFERENCE, Duration::from_secs(20));
    let logs = format!(
        "plant:\n{stdout}{plant_log}\ncontroller:\n{controller_log}\nreference:\n{reference_out}{reference_log}"
    );
    println!("{logs}");

    let scenario = load_scenario(&repo_root().join("config/scenarios/paper.yaml")).expect("paper.yaml");
    let in_process = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
    let m = in_process.metrics;
    for (name, ours) in [
        ("rmse_m", Some(m.rmse_m)),
        ("rmse_before_disturbance_m", m.rmse_before_disturbance_m),
        ("rmse_after_disturbance_m", m.rmse_after_disturbance_m),
        ("max_error_after_disturbance_m", m.max_error_after_disturbance_m),
        ("recovery_time_s", m.recovery_time_s),
        ("steady_state_error_m", Some(m.steady_state_error_m)),
        ("max_tilt_rad", Some(m.max_tilt_rad)),
    ] {
        let dds = figures[name].as_f64();
        match (dds, ours) {
            (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-9, "{name}: DDS {a} vs in-process {b}\n{logs}"),
            (a, b) => assert_eq!(a, b, "{name}\n{logs}"),
        }
    }
    assert_eq!(figures["steps"].as_u64(), Some(60_000));
    assert_eq!(figures["diverged"].as_bool(), Some(false));
    // The flight report says what stdout says, in both places it is written.
    let report_text = std::fs::read_to_string(&report_file).expect("the plant wrote report_file");
    let report: serde_json::Value = serde_json::from_str(&report_text).expect("the report is JSON");
    assert_eq!(report["metrics"], figures, "{report_text}");
    assert_eq!(std::fs::read_to_string(out.join("report.json")).ok(), Some(report_text));

    let flown = read_csv(&out.join(format!("{kind}.csv")));
    assert_eq!(flown.len(), in_process.samples.len(), "one CSV row per step");
    let mut worst: f64 = 0.0;
    for (row, sample) in flown.iter().zip(&in_process.samples) {
        for (flown_m, in_process_m) in row.position_m.iter().zip(sample.position_m) {
            worst = worst.max((flown_m - in_process_m).abs());
        }
    }
    println!("largest position difference DDS vs in-process over 60,000 steps: {worst:.3e} m");
    assert!(worst <= 1e-9, "positions differ by up to {worst} m");
    let _ = std::fs::remove_dir_all(&out);
}

/// `-r __ns:=/uav1` moves every topic of every node; a vehicle in another
/// namespace on the same domain does not interfere.
#[test]
fn a_namespace_moves_the_whole_vehicle() {
    let mut nodes = Nodes::new();
    let ns = ["--ros-args", "-r", "__ns:=/uav1"];
    nodes.spawn(REFERENCE, &ns);
    nodes.spawn(CONTROLLER, &ns);
    // A second, lone controller at the root namespace must not answer /uav1's plant.
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"]);
    nodes.spawn(PLANT, &["--ros-args", "-r", "__ns:=/uav1", "-p", "duration_s:=6.0"]);
    let (stdout, _) = nodes.wait_for(PLANT, Duration::from_secs(120));
    let figures = tracking_figures(&stdout);
    assert_eq!(figures["steps"].as_u64(), Some(6000));
    assert!(stdout.contains("rejected commands 0"), "{stdout}");
    let rmse = figures["rmse_m"].as_f64().expect("rmse after 5 s");
    assert!(rmse < 0.05, "rmse {rmse}");
}

/// In real time with no controller at all, the plant's failsafe holds the
/// vehicle where it is instead of letting it fall.
#[test]
fn realtime_plant_without_commands_holds_position_on_its_failsafe() {
    let mut nodes = Nodes::new();
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(
        PLANT,
        &[
            "--ros-args",
            "-p",
            "timing_mode:=realtime",
            "-p",
            "duration_s:=3.0",
            "-p",
            "command_timeout_s:=0.05",
        ],
    );
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(60));
    assert!(stderr.contains("holds the vehicle until commands"), "{stderr}");
    let failsafe_steps: usize = stdout
        .lines()
        .find_map(|l| l.split("failsafe steps ").nth(1))
        .and_then(|rest| rest.split(',').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no failsafe count in {stdout}"));
    assert_eq!(failsafe_steps, 3000, "every step flew on the failsafe");
    let figures = tracking_figures(&stdout);
    assert_eq!(figures["diverged"].as_bool(), Some(false));
    assert!(figures["max_tilt_rad"].as_f64().expect("tilt") < 0.05, "{figures}");
}

/// A controller that goes silent without a goodbye (SIGSTOP: its reader stays
/// matched until its participant's lease ends, 50 s, and never acknowledges
/// again) fills the plant's reliable odometry window after 8,192 steps. The
/// real-time plant must neither stall nor stop: it drops the refused odometry,
/// replaces its writer, and a second, live controller flies the rest.
///
/// Not a test of command freshness: the plant takes commands up to 0.5 s old
/// (`max_command_age_s`, `command_timeout_s`; 20 ms and 50 ms by default), so
/// that a loaded machine does not turn into failsafe steps, and the verdict is
/// the order of events, not a count of failsafe steps (which `dds_bench` measures).
#[test]
fn realtime_plant_keeps_flying_when_a_reader_goes_silent() {
    let mut nodes = Nodes::new();
    let domain_id = nodes.domain_id;
    nodes.spawn(REFERENCE, &[]);
    let controller_args = ["--ros-args", "-p", "controller_type:=integral_backstepping"];
    // The first controller's status goes to its own topic, so the probe knows
    // when it flies (a fixed wait once stopped a controller not matched yet).
    let probe = probe_status(domain_id, "first/status", 1.0);
    nodes.spawn(
        CONTROLLER,
        &[&controller_args[..], &["-r", "status:=first/status"]].concat(),
    );
    spawn_realtime_plant_with_relaxed_freshness(&mut nodes, 16.0);
    let seen = probe.recv_timeout(Duration::from_secs(60));
    nodes.signal(CONTROLLER, 0, "STOP");
    let stopped_at_s = match seen {
        Ok(status) => status.header.stamp.as_seconds(),
        other => panic!("the first controller never flew: {other:?}"),
    };
    // Its window fills 8.2 s after the stop: it must come early enough for the
    // replacement and the second controller's flight to fit in the 16 s.
    assert!(stopped_at_s < 6.0, "the first controller flew late ({stopped_at_s} s)");
    nodes.spawn(CONTROLLER, &controller_args);
    // 16 s of flight in real time, more on a loaded machine (the plant stretches
    // its periods: over 40 s beside two CPU hogs); the old plant gave up 18 s after
    // the silence.
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    assert!(stdout.contains("plant: 16000 of 16000 steps"), "{stdout}");
    let dropped = count_after(&stdout, "dropped odometry samples ");
    let replacements = count_after(&stdout, "odometry writer replacements ");
    assert!(
        replacements >= 1,
        "the silent reader filled the window:\n{stdout}\n{stderr}"
    );
    assert!(dropped >= 1, "{stdout}");
    assert!(stderr.contains("odometry: samples refused"), "{stderr}");
    assert!(stderr.contains("replaced the writer"), "{stderr}");
    // The live controller flew after the replacement: the flight ends on its
    // commands. (Without the replacement, every step from the full window,
    // about 11 s, to the end, 16 s, would be a failsafe step: the flight would
    // end on the failsafe. Commands fresh at the end answer odometry of its
    // last 0.5 s, which only the new writer can have sent.)
    let logs = format!("{stdout}\n{stderr}");
    assert_flight_ends_on_commands(&stderr, &logs);
    println!(
        "first controller stopped at {stopped_at_s:.3} s; failsafe steps {}; episodes {:?}",
        count_after(&stdout, "failsafe steps "),
        failsafe_episodes(&stderr)
    );
    assert_eq!(tracking_figures(&stdout)["diverged"].as_bool(), Some(false));
}

/// A best-effort reader (it never holds a reliable writer back) of the
/// controller status topic `topic` on `domain_id`, on its own thread; returns
/// once it is subscribed, with a receiver of the first status stamped at or
/// after `t_s`.
fn probe_status(
    domain_id: u16,
    topic: &'static str,
    t_s: f64,
) -> std::sync::mpsc::Receiver<quad_msgs::ControllerStatus> {
    probe_status_where(domain_id, topic, move |s| s.header.stamp.as_seconds() >= t_s)
}

/// The number of open file descriptors of process `pid`.
fn open_descriptors(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|entries| entries.count())
        .unwrap_or_else(|e| panic!("/proc/{pid}/fd: {e}"))
}

/// As [`probe_status`], for the first status that `wanted` accepts.
fn probe_status_where(
    domain_id: u16,
    topic: &'static str,
    wanted: impl Fn(&quad_msgs::ControllerStatus) -> bool + Send + 'static,
) -> std::sync::mpsc::Receiver<quad_msgs::ControllerStatus> {
    let (tx, rx) = std::sync::mpsc::channel();
    spawn_probe::<quad_msgs::ControllerStatus>(domain_id, "dds_flight_probe", topic, move |status| match status {
        Some(status) if wanted(&status) => {
            let _ = tx.send(status);
            false
        }
        _ => true,
    });
    rx
}

/// A best-effort reader (it never holds a reliable writer back) of `topic` on
/// `domain_id`, as node `node_name`, on its own thread; returns once it is
/// subscribed. `each` is called with every message, and with `None` after
/// 100 ms without one; the reader stops when it returns false.
fn spawn_probe<M>(
    domain_id: u16,
    node_name: &'static str,
    topic: &'static str,
    mut each: impl FnMut(Option<M>) -> bool + Send + 'static,
) where
    M: ros2_edge::RosMessage + serde::de::DeserializeOwned + Send + 'static,
{
    let (subscribed_tx, subscribed) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use futures::StreamExt;
        use ros2_edge::ros2_client::{Context, ContextOptions, NodeName, NodeOptions};
        let runtime = tokio::runtime::Runtime::new().expect("tokio runtime");
        runtime.block_on(async {
            let context = Context::with_options(ContextOptions::new().domain_id(domain_id)).expect("DDS participant");
            let mut node = context
                .new_node(NodeName::new("/", node_name).expect("name"), NodeOptions::new())
                .expect("node");
            let spinner = tokio::spawn(node.spinner().expect("spinner").spin());
            let names = ros2_edge::NodeSetup::from_args(node_name, ros2_edge::RosArgs::default()).expect("names");
            let qos = ros2_edge::qos::reliable().reliability_best_effort();
            let subscription = names.subscription::<M>(&mut node, topic, qos).expect("subscription");
            let _ = subscribed_tx.send(());
            let stream = subscription.async_stream();
            futures::pin_mut!(stream);
            loop {
                let message = match tokio::time::timeout(Duration::from_millis(100), stream.next()).await {
                    Ok(None) => break,
                    Ok(Some(received)) => received.ok().map(|(message, _)| message),
                    Err(_) => None,
                };
                if !each(message) {
                    break;
                }
            }
            node.stop_spinner();
            let _ = tokio::time::timeout(Duration::from_secs(1), spinner).await;
        });
    });
    assert_eq!(
        subscribed.recv_timeout(Duration::from_secs(30)),
        Ok(()),
        "the {node_name} reader of {topic} did not subscribe"
    );
}

/// Starts a lock-step plant flying the paper scenario that writes its CSV of
/// every step to `out` (`<kind>.csv`), without recording references.
fn spawn_recording_plant(nodes: &mut Nodes, out: &Path, kind: ControllerKind) {
    let out_arg = format!("output_dir:={}", out.display());
    let label_arg = format!("run_label:={kind}");
    nodes.spawn(
        PLANT,
        &[
            "--ros-args",
            "-p",
            &out_arg,
            "-p",
            &label_arg,
            "-p",
            "record_reference:=false",
        ],
    );
}

/// When the plant's time stands still, the controller's odometry stops for
/// longer than its timeout and it goes to its failsafe; when the odometry comes
/// back where it stopped, the law must carry on with its integrators, not
/// restart, and the flight stays the in-process one. (Seen on CI: a slow rclpy
/// reader of `odom` held a lock-step plant for > 0.5 s, twice, in the wind; the
/// restarted law took the swap test's flight 0.1 m off.) Here a second
/// controller, its outputs remapped out of the way, reads `odom` and then goes
/// silent (SIGSTOP: still matched, never acknowledging): the lock-step plant
/// fills its window, waits, and after 20 s replaces its writer and flies on,
/// dropping nothing.
#[test]
fn a_plant_that_waits_on_a_silent_reader_flies_on_and_the_law_carries_on() {
    let kind = ControllerKind::IntegralBackstepping;
    let out = std::env::temp_dir().join(format!("quad-nodes-silent-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut nodes = Nodes::new();
    let domain_id = nodes.domain_id;
    nodes.spawn(REFERENCE, &[]);
    let controller_type = format!("controller_type:={kind}");
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", &controller_type, "-p", "reference_wait_s:=10.0"],
    );
    let silent = [
        "--ros-args",
        "-r",
        "__node:=silent_reader",
        "-r",
        "command:=silent/command",
        "-r",
        "status:=silent/status",
    ];
    nodes.spawn(CONTROLLER, &silent);
    // In the wind (the gust starts at 25 s), where the integrators hold the
    // vehicle; the whole 60 s flight, so a probe that matches late still sees
    // the flight before its end.
    let silence_at_s = 27.0;
    let probe = probe_status(domain_id, "silent/status", silence_at_s);
    spawn_recording_plant(&mut nodes, &out, kind);
    // The silent reader answered an odometry of this time: it is matched.
    let seen = probe.recv_timeout(Duration::from_secs(300));
    nodes.signal(CONTROLLER, 1, "STOP");
    let silenced_at_s = match seen {
        Ok(status) => status.header.stamp.as_seconds(),
        other => panic!("the second controller never answered odometry from {silence_at_s} s: {other:?}"),
    };
    assert!(
        silenced_at_s < 55.0,
        "silenced at the end of the flight ({silenced_at_s} s)"
    );
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(300));
    assert!(stdout.contains("plant: 60000 of 60000 steps"), "{stdout}");
    assert!(stderr.contains("waiting"), "the plant never waited:\n{stderr}");
    assert!(
        count_after(&stdout, "odometry writer replacements ") >= 1,
        "the silent reader filled the window:\n{stdout}\n{stderr}"
    );
    assert_eq!(count_after(&stdout, "dropped odometry samples "), 0, "{stdout}");

    let worst = largest_difference_from_in_process(&out.join(format!("{kind}.csv")), kind);
    println!(
        "silent reader from {silenced_at_s:.3} s; largest position difference from the in-process flight: {worst:.3e} m"
    );
    assert!(worst <= 1e-9, "positions differ by up to {worst} m");
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    assert!(
        controller_log.contains("failsafe (level, hover thrust)"),
        "{controller_log}"
    );
    assert!(
        controller_log.contains("where it stopped: failsafe off, control law continues"),
        "{controller_log}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A controller stopped and continued (SIGSTOP, 1.5 s, SIGCONT: Ctrl-Z and `fg`,
/// a debugger attaching) often came back with its rustdds threads gone (rustdds
/// 0.15.1 ended them on an interrupted poll, until the patch's fix of
/// 2026-12-21), deaf for good: the lock-step flight then waited for ever. The controller sees it (`ros2_edge::health`),
/// re-creates its participant, and carries its law on: the flight ends, equal to
/// the in-process one. (When the threads survive the pause, the same holds.)
#[test]
fn a_controller_stopped_and_continued_flies_on() {
    let kind = ControllerKind::IntegralBackstepping;
    let out = std::env::temp_dir().join(format!("quad-nodes-sigstop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut nodes = Nodes::new();
    let domain_id = nodes.domain_id;
    nodes.spawn(REFERENCE, &[]);
    let controller_type = format!("controller_type:={kind}");
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", &controller_type, "-p", "reference_wait_s:=10.0"],
    );
    let pause_at_s = 27.0;
    let probe = probe_status(domain_id, "status", pause_at_s);
    spawn_recording_plant(&mut nodes, &out, kind);
    let seen = probe.recv_timeout(Duration::from_secs(300));
    nodes.signal(CONTROLLER, 0, "STOP");
    std::thread::sleep(Duration::from_millis(1500));
    nodes.signal(CONTROLLER, 0, "CONT");
    let paused_at_s = match seen {
        Ok(status) => status.header.stamp.as_seconds(),
        other => panic!("the controller never flew to {pause_at_s} s: {other:?}"),
    };
    assert!(paused_at_s < 55.0, "paused at the end of the flight ({paused_at_s} s)");
    let (stdout, _) = nodes.wait_for(PLANT, Duration::from_secs(120));
    assert!(stdout.contains("plant: 60000 of 60000 steps"), "{stdout}");
    let worst = largest_difference_from_in_process(&out.join(format!("{kind}.csv")), kind);
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    let repaired = controller_log.contains("re-creating the participant");
    println!(
        "paused near {paused_at_s:.3} s; participant re-created: {repaired}; largest position difference \
         from the in-process flight: {worst:.3e} m"
    );
    assert!(worst <= 1e-9, "positions differ by up to {worst} m:\n{controller_log}");
    if repaired {
        assert!(
            controller_log.contains("re-created the DDS participant (#1)"),
            "{controller_log}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// A plant stopped and continued (SIGSTOP 1.5 s mid-flight, SIGCONT) often
/// comes back without its rustdds event loop (see `ros2_edge::health`), and
/// then its lock-step flight waited for ever. Now it ends either way: the whole
/// flight when its threads survived (or only discovery was lost), or the report
/// of what was flown and exit code 1 with the reason.
#[test]
fn a_plant_stopped_and_continued_never_hangs() {
    let mut nodes = Nodes::new();
    let domain_id = nodes.domain_id;
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", "controller_type:=integral_backstepping"],
    );
    let pause_at_s = 20.0;
    let probe = probe_status(domain_id, "status", pause_at_s);
    nodes.spawn(PLANT, &["--ros-args", "-p", "record_reference:=false"]);
    let seen = probe.recv_timeout(Duration::from_secs(300));
    nodes.signal(PLANT, 0, "STOP");
    std::thread::sleep(Duration::from_millis(1500));
    nodes.signal(PLANT, 0, "CONT");
    assert!(seen.is_ok(), "the flight never reached {pause_at_s} s: {seen:?}");
    let (status, stdout, stderr) = nodes.wait_for_exit(PLANT, Duration::from_secs(120));
    let event_loop_lost = stderr.contains("event-loop thread has stopped");
    println!("plant exit {status}; event loop lost: {event_loop_lost}");
    if event_loop_lost {
        assert_eq!(status.code(), Some(1), "{stdout}\n{stderr}");
        assert!(stdout.contains("steps") && stdout.contains(", interrupted"), "{stdout}");
        assert!(
            stdout.contains("plant: tracking figures: "),
            "the report of what was flown:\n{stdout}"
        );
    } else {
        assert!(status.success(), "{stdout}\n{stderr}");
        assert!(stdout.contains("plant: 60000 of 60000 steps"), "{stdout}");
    }
}

/// A controller whose odometry has stopped for longer than `reconnect_after_s`
/// after having flown (here: the plant's flight ended) re-creates its DDS
/// participant, backs off while nothing comes, and the re-created participant
/// flies the next plant to the end. (What it is for, a network interface that
/// went and came back, needs network namespaces: `docker/run.sh --only
/// partition`.)
#[test]
fn controller_recreates_its_participant_when_odometry_stays_away() {
    let mut nodes = Nodes::new();
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            "controller_type:=integral_backstepping",
            "-p",
            "reconnect_after_s:=1.0",
        ],
    );
    let plant_args = ["--ros-args", "-p", "duration_s:=3.0", "-p", "record_reference:=false"];
    nodes.spawn(PLANT, &plant_args);
    let (first, _) = nodes.wait_for(PLANT, Duration::from_secs(60));
    assert!(first.contains("plant: 3000 of 3000 steps"), "{first}");
    // Stale from the end of the first flight: attempts after 1 s and 3 s. The
    // controller's descriptors after the first re-connection and after the
    // second: a leak per re-connection shows as growth. (A new participant is
    // made before the old one is closed, so for a moment there are both: the
    // fewest of a few looks.)
    let controller_pid = nodes.pid(CONTROLLER, 0);
    let fewest_descriptors = || {
        (0..5)
            .map(|_| {
                std::thread::sleep(Duration::from_millis(50));
                open_descriptors(controller_pid)
            })
            .min()
            .expect("looked")
    };
    nodes.wait_for_stderr(
        CONTROLLER,
        0,
        "re-created the DDS participant (#1; next attempt after 2 s)",
        Duration::from_secs(30),
    );
    let fds_connected = fewest_descriptors();
    nodes.wait_for_stderr(
        CONTROLLER,
        0,
        "re-created the DDS participant (#2; next attempt after 4 s)",
        Duration::from_secs(30),
    );
    let fds_reconnected = fewest_descriptors();
    assert!(
        fds_reconnected <= fds_connected + 8,
        "{fds_connected} descriptors after the first re-connection, {fds_reconnected} after the second"
    );
    // The next plant, now that the controller backs off by 4 s: its odometry
    // normally comes before the third attempt, but on a loaded machine it may
    // come after a later one.
    nodes.spawn(PLANT, &plant_args);
    let (second, _) = nodes.wait_for(PLANT, Duration::from_secs(60));
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    assert!(second.contains("plant: 3000 of 3000 steps"), "{second}");
    let attempts: u64 = controller_log
        .lines()
        .find_map(|l| l.split("odometry is back after ").nth(1))
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `odometry is back after N re-connection(s)` in:\n{controller_log}"));
    assert!(
        attempts >= 2,
        "back after {attempts} re-connection(s):\n{controller_log}"
    );
    let next = attempts + 1;
    for expected in [
        format!("odometry is back after {attempts} re-connection(s)"),
        // The plant keeps its writers 2 s after its flight: the first attempt
        // after it, with the delay reset by the odometry that came back.
        format!("re-created the DDS participant (#{next}; next attempt after 2 s)"),
    ] {
        assert!(
            controller_log.contains(&expected),
            "no `{expected}` in:\n{controller_log}"
        );
    }
}

/// Bad start-up configuration is refused with a message, before anything flies.
#[test]
fn bad_startup_parameters_are_refused_with_a_reason() {
    for (binary, args, expected) in [
        (
            CONTROLLER,
            vec!["--ros-args", "-p", "controller_type:=lqr"],
            "unknown controller `lqr`",
        ),
        (
            CONTROLLER,
            vec!["--ros-args", "-p", "gains.pid.position_kp:=[1.0, 2.0]"],
            "gains",
        ),
        (PLANT, vec!["--ros-args", "-p", "vehicle.mass_kg:=-1.0"], "mass_kg"),
        (PLANT, vec!["--ros-args", "-p", "timing_mode:=fast"], "timing_mode"),
        (PLANT, vec!["--ros-args", "-p", "duration_s:=abc"], "duration_s"),
        (
            REFERENCE,
            vec!["--ros-args", "-p", "scenario_file:=/nonexistent.yaml"],
            "/nonexistent.yaml",
        ),
        (REFERENCE, vec!["--frobnicate"], "unknown argument"),
    ] {
        let domain = DomainClaim::claim().expect("a free domain");
        let output = Command::new(binary)
            .args(&args)
            .current_dir(repo_root())
            .env("ROS_DOMAIN_ID", domain.domain_id().to_string())
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{binary} {args:?} should fail");
        assert!(stderr.contains(expected), "{binary} {args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{binary} {args:?} panicked: {stderr}");
    }
}

/// The controller's `status.lost_track` gives the verdict the plant's figures
/// give, over DDS: a lock-step PID flight of `fast_circle` (PID falls behind into
/// an orbit; in-process it loses track without diverging).
#[test]
fn the_controller_status_says_lost_track_as_the_plants_figures_do() {
    let scenario_path = repo_root().join("config/scenarios/fast_circle.yaml");
    let scenario = load_scenario(&scenario_path).expect("fast_circle.yaml");
    let in_process = simulate(&scenario, ControllerKind::Pid, RecordOptions { record_every: 0 }).expect("valid");
    assert!(
        in_process.metrics.lost_track && !in_process.metrics.diverged,
        "{:?}",
        in_process.metrics
    );

    let mut nodes = Nodes::new();
    let probe = probe_status_where(nodes.domain_id, "status", |s| s.lost_track);
    let scenario_arg = format!("scenario_file:={}", scenario_path.display());
    nodes.spawn(REFERENCE, &["--ros-args", "-p", &scenario_arg]);
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            &scenario_arg,
            "-p",
            "controller_type:=pid",
            "-p",
            "reference_wait_s:=10.0",
        ],
    );
    nodes.spawn(PLANT, &["--ros-args", "-p", &scenario_arg]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(300));
    let figures = tracking_figures(&stdout);
    assert_eq!(figures["lost_track"].as_bool(), Some(true), "{stdout}{stderr}");
    assert_eq!(figures["diverged"].as_bool(), Some(false), "{stdout}{stderr}");
    let status = probe
        .recv_timeout(Duration::from_secs(10))
        .expect("a status with lost_track set");
    let lost_at_s = status.header.stamp.as_seconds();
    // Not before the transient plus the time bound.
    let m = &scenario.metrics;
    assert!(
        lost_at_s >= m.transient_s + m.lost_track_time_s - 0.01,
        "lost at {lost_at_s} s"
    );
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    assert!(controller_log.contains("lost track at t = "), "{controller_log}");
}

/// Flies the scenario file `path` in lock-step over DDS for `duration_s` with
/// `kind`: the plant's RMSE and its output (and the controller's log).
///
/// Deterministic, so that the figures can be compared at 1e-9: the controller
/// answers each odometry with the reference of its own stamp and waits for it
/// as long as a loaded machine may take (`reference_mode:=stamped`,
/// `reference_wait_s:=10.0`; with the default 0.5 s of wall time it flew an
/// older reference when the reference node was descheduled), and the plant
/// and the controller must say that no step went without its reference.
fn fly_scenario_file_over_dds(path: &Path, kind: ControllerKind, duration_s: f64) -> (f64, String) {
    let mut nodes = Nodes::new();
    let scenario_arg = format!("scenario_file:={}", path.display());
    let controller_arg = format!("controller_type:={kind}");
    let duration_arg = format!("duration_s:={duration_s}");
    nodes.spawn(REFERENCE, &["--ros-args", "-p", &scenario_arg]);
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            &scenario_arg,
            "-p",
            &controller_arg,
            "-p",
            "reference_mode:=stamped",
            "-p",
            "reference_wait_s:=10.0",
        ],
    );
    nodes.spawn(PLANT, &["--ros-args", "-p", &scenario_arg, "-p", &duration_arg]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_log}");
    assert!(stdout.contains("steps without a received reference 0"), "{logs}");
    assert!(
        !controller_log.contains("no reference for t ="),
        "the controller flew without its step's reference:\n{logs}"
    );
    let rmse_m = tracking_figures(&stdout)["rmse_m"].as_f64().expect("rmse_m");
    (rmse_m, logs)
}

/// A scenario whose controllers believe another vehicle (`controller_model`,
/// config/scenarios/mass_mismatch.yaml: 20 % heavier than the laws think) flies
/// over DDS as quadsim flies it: the controller node's `vehicle` defaults to the
/// scenario's controller model. (Until 2026-12-20 it took the plant's vehicle,
/// so the mismatch was silently not flown over DDS.)
#[test]
fn a_scenario_with_a_controller_model_flies_over_dds_as_in_process() {
    let scenario_path = repo_root().join("config/scenarios/mass_mismatch.yaml");
    let mut scenario = load_scenario(&scenario_path).expect("mass_mismatch.yaml");
    scenario.duration_s = 8.0;
    assert!(
        scenario.controller_model.is_some(),
        "the scenario has a controller model"
    );
    let kind = ControllerKind::Backstepping;
    let in_process = simulate(&scenario, kind, RecordOptions { record_every: 0 }).expect("valid");
    let mut known = scenario.clone();
    known.controller_model = None;
    let without_mismatch = simulate(&known, kind, RecordOptions { record_every: 0 }).expect("valid");

    let (rmse_m, logs) = fly_scenario_file_over_dds(&scenario_path, kind, 8.0);
    let (expected, other) = (in_process.metrics.rmse_m, without_mismatch.metrics.rmse_m);
    assert!(
        (expected - other).abs() > 1e-3,
        "the mismatch changes the flight: {expected} vs {other}"
    );
    assert!(
        (rmse_m - expected).abs() <= 1e-9,
        "over DDS {rmse_m} m, in-process {expected} m (without the mismatch {other} m)\n{logs}"
    );
}

/// A scenario with a control rate below the physics rate
/// (config/scenarios/yaw_turn.yaml: control at 250 Hz, physics at 1 kHz) flies
/// over DDS as quadsim flies it: the lock-step plant sends odometry every fourth
/// step and holds each command over four steps, the controller steps its law by
/// the control period. (Until 2026-12-20 the nodes ignored `control_rate_hz`.)
#[test]
fn a_scenario_with_a_control_rate_flies_over_dds_as_in_process() {
    let scenario_path = repo_root().join("config/scenarios/yaw_turn.yaml");
    let mut scenario = load_scenario(&scenario_path).expect("yaw_turn.yaml");
    scenario.duration_s = 8.0;
    assert_eq!(scenario.control_hold_steps(), 4);
    let kind = ControllerKind::IntegralBackstepping;
    let in_process = simulate(&scenario, kind, RecordOptions { record_every: 0 }).expect("valid");
    let mut every_step = scenario.clone();
    every_step.control_rate_hz = None;
    let at_full_rate = simulate(&every_step, kind, RecordOptions { record_every: 0 }).expect("valid");

    let (rmse_m, logs) = fly_scenario_file_over_dds(&scenario_path, kind, 8.0);
    assert!(logs.contains("plant: 8000 of 8000 steps"), "{logs}");
    let (expected, other) = (in_process.metrics.rmse_m, at_full_rate.metrics.rmse_m);
    assert!(
        (expected - other).abs() > 1e-9,
        "the control rate changes the flight: {expected} vs {other}"
    );
    assert!(
        (rmse_m - expected).abs() <= 1e-9,
        "over DDS {rmse_m} m, in-process {expected} m (at the full rate {other} m)\n{logs}"
    );
}

/// A reader of `command` that stops acknowledging (SIGSTOP: still matched until
/// its lease ends, 50 s) fills the controller's reliable command window after
/// 8,192 commands. The controller must drop, replace its writer and fly on: at
/// da12f31 it waited on the ghost, and the plant flew on its failsafe from then on
/// (11,232 failsafe steps, 1.44 m RMSE). The ghost is a second real-time plant
/// with its odometry, clock and reference remapped away: it reads `command` only.
///
/// Not a test of command freshness: the flying plant takes commands up to 0.5 s
/// old (20 ms and 50 ms by default), so that a loaded machine (two real-time
/// plants, a controller and a reference node) does not turn into failsafe steps.
#[test]
fn a_dead_reader_of_command_does_not_stall_the_controller() {
    let mut nodes = Nodes::new();
    let probe = probe_status(nodes.domain_id, "status", 1.0);
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", "controller_type:=integral_backstepping"],
    );
    spawn_realtime_plant_with_relaxed_freshness(&mut nodes, 16.0);
    // The ghost (the second plant started).
    nodes.spawn(
        PLANT,
        &[
            "--ros-args",
            "-p",
            "timing_mode:=realtime",
            "-p",
            "duration_s:=60.0",
            "-r",
            "odom:=ghost/odom",
            "-r",
            "/clock:=/ghost/clock",
            "-r",
            "reference:=ghost/reference",
        ],
    );
    let seen = probe.recv_timeout(Duration::from_secs(60));
    assert!(seen.is_ok(), "the controller never flew: {seen:?}");
    // The ghost has long matched the command writer: it goes silent now.
    nodes.signal(PLANT, 1, "STOP");
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    nodes.signal(CONTROLLER, 0, "TERM");
    let (controller_out, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_out}{controller_log}");
    assert!(stdout.contains("plant: 16000 of 16000 steps"), "{logs}");
    let replacements = count_after(&controller_out, "command writer replacements ");
    assert!(replacements >= 1, "the ghost filled the command window:\n{logs}");
    assert!(
        controller_log.contains("command: samples refused"),
        "the controller says why it replaced the writer:\n{logs}"
    );
    // Without the replacement every step from the full window (about 10 s) to the
    // end would be a failsafe step (11,232 of 16,000 at da12f31): the flight
    // would end on the failsafe. With it, the flight ends on commands, and the
    // failsafe steps are the start's hold and a short gap, far fewer.
    assert_flight_ends_on_commands(&stderr, &logs);
    let failsafe_steps = count_after(&stdout, "failsafe steps ");
    println!(
        "failsafe steps {failsafe_steps}; episodes {:?}",
        failsafe_episodes(&stderr)
    );
    assert!(failsafe_steps < 6000, "failsafe steps {failsafe_steps}:\n{logs}");
    assert_eq!(tracking_figures(&stdout)["diverged"].as_bool(), Some(false), "{logs}");
}

/// A plant killed and restarted within the controller's `odom_timeout_s` is a new
/// flight: its time starts again at 0, and the controller must answer it. At
/// da12f31 it dropped every odometry stamped before its last answer, and the new
/// lock-step flight waited at step 0 for ever.
#[test]
fn a_plant_restarted_at_once_is_answered_from_its_first_step() {
    let mut nodes = Nodes::new();
    let probe = probe_status(nodes.domain_id, "status", 2.0);
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "reference_wait_s:=10.0"]);
    nodes.spawn(PLANT, &["--ros-args", "-p", "record_reference:=false"]);
    let seen = probe.recv_timeout(Duration::from_secs(120));
    assert!(seen.is_ok(), "the first flight never reached 2 s: {seen:?}");
    nodes.signal(PLANT, 0, "KILL");
    let _ = nodes.wait_for_exit(PLANT, Duration::from_secs(10));
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=3.0"]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_log}");
    assert!(stdout.contains("plant: 3000 of 3000 steps"), "{logs}");
    assert!(controller_log.contains("a new flight"), "{logs}");
    // Lock-step is deterministic, a restart included: the new flight is the
    // in-process one.
    let scenario = load_scenario(&repo_root().join("config/scenarios/paper.yaml")).expect("paper.yaml");
    let short = quad_sim::Scenario {
        duration_s: 3.0,
        ..scenario
    };
    let in_process = simulate(&short, ControllerKind::Backstepping, RecordOptions { record_every: 0 }).expect("valid");
    let figures = tracking_figures(&stdout);
    let dds = figures["max_tilt_rad"].as_f64().expect("max_tilt_rad");
    assert!(
        (dds - in_process.metrics.max_tilt_rad).abs() <= 1e-9,
        "DDS {dds} vs in-process {}\n{logs}",
        in_process.metrics.max_tilt_rad
    );
}

/// Two controllers answering one lock-step plant: at da12f31 the plant stepped on
/// whichever answer came first (two runs differed by 3.1 m). Now it says so and
/// refuses to step while both send; once one is gone, the flight goes on.
#[test]
fn two_controllers_on_one_lockstep_plant_stop_it_until_one_is_left() {
    let mut nodes = Nodes::new();
    // Sees the endpoints of the nodes, to start the flight once both command
    // writers and the plant's reader are announced.
    let participant =
        ros2_edge::ros2_client::dds::rustdds::DomainParticipant::new(nodes.domain_id).expect("DDS participant");
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"]);
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-r",
            "__node:=second_controller",
            "-r",
            "status:=second/status",
        ],
    );
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=3.0"]);
    // Without references neither controller answers, so the flight waits at
    // step 0 until the reference node comes: by then the plant has normally
    // matched both command writers (a 3 s flight takes about a second of wall
    // time, so a second controller matched later would find it over).
    common::rtps::wait_for_endpoints(&participant, "rt/command", 2, 1, Duration::from_secs(60));
    nodes.spawn(REFERENCE, &[]);
    nodes.wait_for_stderr(PLANT, 0, "2 publishers on `command`", Duration::from_secs(60));
    // Both answer it for a while (it re-sends its odometry while it waits).
    std::thread::sleep(Duration::from_secs(3));
    let still_flying = nodes
        .children
        .iter_mut()
        .find(|(b, _)| b == PLANT)
        .is_some_and(|(_, c)| c.try_wait().ok().flatten().is_none());
    assert!(
        still_flying,
        "the plant finished with two controllers answering:\n{}",
        nodes.stderr_so_far(PLANT)
    );
    nodes.signal(CONTROLLER, 1, "KILL");
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(60));
    let logs = format!("plant:\n{stdout}{stderr}");
    assert!(stdout.contains("plant: 3000 of 3000 steps"), "{logs}");
    let time_of = |what: &str| {
        stderr
            .lines()
            .find(|l| l.contains(what))
            .and_then(time_in)
            .unwrap_or_else(|| panic!("no `{what}` at t = in:\n{logs}"))
    };
    let both_from_s = time_of("2 publishers on `command`");
    let one_again_s = time_of("one publisher on `command` again");
    // Not a step while both sent (seconds of wall time), and during the flight.
    assert_eq!(
        both_from_s, one_again_s,
        "the plant stepped while two controllers answered:\n{logs}"
    );
    assert!(both_from_s < 3.0, "{logs}");
    assert!(
        count_after(&stdout, "commands while more than one publisher sent them ") >= 1,
        "{logs}"
    );
    // The controller that stayed saw the other one's command writer, and said so.
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    assert!(
        controller_log.contains("1 other writer(s) of command: another controller"),
        "{logs}\ncontroller:\n{controller_log}"
    );
}

/// The reference node killed in a real-time flight: at da12f31 the controller
/// said nothing (RMSE 0.56 m, 4.1 m off). Now it says that the per-step stream
/// has stopped and that it holds the newest reference, and the vehicle stays
/// near where the reference stopped instead of chasing stale stamps.
#[test]
fn a_reference_node_killed_in_real_time_is_said_and_the_last_reference_held() {
    let mut nodes = Nodes::new();
    let probe = probe_status(nodes.domain_id, "status", 3.0);
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(CONTROLLER, &[]);
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", "timing_mode:=realtime", "-p", "duration_s:=10.0"],
    );
    // Hang guards only: under load the real-time plant stretches its periods,
    // so its 10 s flight may take several times that on the wall clock.
    let seen = probe.recv_timeout(Duration::from_secs(60));
    assert!(seen.is_ok(), "the flight never reached 3 s: {seen:?}");
    nodes.signal(REFERENCE, 0, "KILL");
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_log}");
    assert!(controller_log.contains("stream has stopped"), "{logs}");
    assert!(stdout.contains("plant: 10000 of 10000 steps"), "{logs}");
    let figures = tracking_figures(&stdout);
    assert_eq!(figures["diverged"].as_bool(), Some(false), "{logs}");
    assert!(figures["max_tilt_rad"].as_f64().expect("tilt") < 0.5, "{logs}");
}

/// The recorder writes a lock-step flight of the nodes that replays in-process
/// to a difference of exactly 0 (issue 13): every step's odometry, command and
/// transform recorded, the scenario carried by the plant's latched `scenario`.
#[test]
fn a_lockstep_flight_recorded_by_the_recorder_replays_in_process_exactly() {
    let mut nodes = Nodes::new();
    let dir = std::env::temp_dir().join(format!("dds-recorder-{}-{}", std::process::id(), nodes.domain_id));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("flight.mcap");
    let output = format!("output:={}", file.display());
    nodes.spawn(RECORDER, &["--ros-args", "-p", &output]);
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=0.5"]);
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"]);
    // The flight starts with the first reference (the controller answers
    // nothing before it has one): only once the recorder has matched the
    // writers of every stream the replay needs.
    wait_for_recorder_matches(&mut nodes, &["/odom", "/command", "/status", "/tf", "/clock"]);
    nodes.spawn(REFERENCE, &[]);
    let (stdout, stderr) = nodes.wait_for(PLANT, Duration::from_secs(120));
    assert!(stdout.contains("plant: 500 of 500 steps"), "{stdout}{stderr}");
    assert!(
        !file.exists(),
        "the file is under its name only once the recorder stops"
    );
    nodes.signal(RECORDER, 0, "INT");
    let (recorder_out, recorder_err) = nodes.wait_for(RECORDER, Duration::from_secs(20));
    assert!(recorder_out.contains("recorder: wrote"), "{recorder_out}{recorder_err}");
    let recording = quad_mcap::Recording::open(&file).expect("a recording");
    let topics = recording.topics().expect("readable");
    for (topic, type_name) in [
        ("/scenario", "std_msgs/msg/String"),
        ("/odom", "nav_msgs/msg/Odometry"),
        ("/command", "quadrotor_msgs/msg/RotorCommand"),
        ("/reference", "quadrotor_msgs/msg/TrajectoryReference"),
        ("/status", "quadrotor_msgs/msg/ControllerStatus"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
    ] {
        let info = topics.get(topic).unwrap_or_else(|| panic!("no {topic} in {topics:?}"));
        assert_eq!(info.type_name, type_name, "{topic}");
    }
    assert_eq!(topics["/scenario"].messages, 1);
    let report = quad_mcap::replay::replay(&file, &quad_mcap::replay::ReplayOptions::default()).expect("replays");
    assert_eq!(report.controller, ControllerKind::Pid, "the law of the recorded status");
    assert_eq!(report.scenario_from, "recording");
    assert_eq!(
        report.missing_odometries, 0,
        "every step's odometry recorded: {report:?}"
    );
    assert_eq!(report.unmatched_odometries, 0, "{report:?}");
    assert!(report.compared_odometries >= 501, "{report:?}");
    assert!(report.compared_commands >= 500, "{report:?}");
    assert_eq!(report.largest_state_difference(), 0.0, "{report:?}");
    assert_eq!(report.rotor_thrust_n.value, 0.0, "{report:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits until the recorder (the first started) says that its reader of each
/// of `topics` is matched with a writer.
fn wait_for_recorder_matches(nodes: &mut Nodes, topics: &[&str]) {
    for topic in topics {
        nodes.wait_for_stderr(
            RECORDER,
            0,
            &format!("] {topic} matched 1 writer(s)"),
            Duration::from_secs(60),
        );
    }
}

/// The simulated time of `/clock` on `domain_id`, watched by a best-effort
/// reader on its own thread: (latest time in s, wall time it last advanced).
/// The thread stops soon after the returned handle is dropped.
fn watch_clock(domain_id: u16) -> std::sync::Arc<std::sync::Mutex<Option<(f64, std::time::Instant)>>> {
    use std::sync::{Arc, Mutex};
    let latest: Arc<Mutex<Option<(f64, std::time::Instant)>>> = Arc::new(Mutex::new(None));
    let shared = Arc::downgrade(&latest);
    spawn_probe::<quad_msgs::Clock>(domain_id, "dds_flight_clock", "/clock", move |tick| {
        let Some(latest) = shared.upgrade() else { return false };
        if let Some(tick) = tick {
            let t = tick.clock.as_seconds();
            let mut latest = latest.lock().expect("clock lock");
            if latest.is_none_or(|(before, _)| t > before) {
                *latest = Some((t, std::time::Instant::now()));
            }
        }
        true
    });
    latest
}

/// The steps of `0..=steps` (1 ms each) of which the recording at `file` holds
/// no reference.
fn reference_steps_missing(file: &Path, steps: usize) -> Vec<usize> {
    let recording = quad_mcap::Recording::open(file).expect("a recording");
    let mut recorded = std::collections::BTreeSet::new();
    recording
        .each_message(|message| {
            if message.topic == "/reference" {
                let reference: quad_msgs::TrajectoryReference = message.decode()?;
                recorded.insert((reference.header.stamp.as_seconds() * 1000.0).round() as usize);
            }
            Ok(())
        })
        .expect("readable");
    (0..=steps).filter(|k| !recorded.contains(k)).collect()
}

/// A recorder of every stream that stops in lock-step for a while (SIGSTOP
/// until the clock has stood still for 2 s, then SIGCONT) loses nothing: the
/// plant waits on its full odometry window (8,192), the reference node never
/// replaces its writer, the recorder's rustdds threads survive the stop
/// (patches/rustdds-0.15.1: an interrupted poll is waited again; before, the
/// recorder came back deaf and the plant replaced its odometry writer twice),
/// and the burst it gets when it comes back fits its readers (with a depth of
/// 1,000 it lost 725 odometry steps; with 8,192, 1,161 to 3,076, as the plant
/// flies on at full speed while the recorder catches up).
#[test]
fn a_recorder_stopped_for_a_while_in_lockstep_loses_no_step_of_either_stream() {
    let steps = 20_000usize;
    let mut nodes = Nodes::new();
    let dir = std::env::temp_dir().join(format!(
        "dds-paused-recorder-{}-{}",
        std::process::id(),
        nodes.domain_id
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("flight.mcap");
    let clock = watch_clock(nodes.domain_id);
    nodes.spawn(RECORDER, &["--ros-args", "-p", &format!("output:={}", file.display())]);
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", &format!("duration_s:={}", steps as f64 / 1000.0)],
    );
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"]);
    // The recorder matched with the plant and the controller before the first
    // step, which waits for the first reference (the controller answers
    // nothing before it has one); the reference node's writer keeps its window
    // for a reader that matches it late. The writers' side of the matches has
    // no line to wait on, and a recorder stopped before the plant's odometry
    // writer has matched it could not hold the plant up: the old settle time
    // stays after the recorder's lines.
    wait_for_recorder_matches(&mut nodes, &["/odom", "/command", "/status", "/tf", "/clock"]);
    std::thread::sleep(Duration::from_secs(3));
    nodes.spawn(REFERENCE, &[]);
    let started = std::time::Instant::now();
    while clock.lock().expect("clock lock").is_none_or(|(t, _)| t < 0.5) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the flight never reached 0.5 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    nodes.signal(RECORDER, 0, "STOP");
    // Held up: the clock stands still for 2 s (the plant waits on the full
    // odometry window), well before the plant would take the recorder for dead
    // (20 s of waiting). Filling the window takes 8,192 steps: seconds in
    // release, up to a minute in a debug build on a slow machine.
    let stopped_at = std::time::Instant::now();
    let held_at_s = loop {
        let (t, advanced) = clock.lock().expect("clock lock").expect("ticking");
        if advanced.elapsed() >= Duration::from_secs(2) {
            break t;
        }
        assert!(
            stopped_at.elapsed() < Duration::from_secs(120),
            "the stopped recorder did not hold up the plant within 120 s (clock at {t} s)"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    nodes.signal(RECORDER, 0, "CONT");
    let (stdout, plant_log) = nodes.wait_for(PLANT, Duration::from_secs(300));
    nodes.signal(REFERENCE, 0, "TERM");
    let (reference_out, reference_log) = nodes.wait_for(REFERENCE, Duration::from_secs(20));
    // The recorder has had every sample once the plant ended (the lock-step
    // plant waits for it); give its writer thread a moment to catch up.
    std::thread::sleep(Duration::from_secs(2));
    nodes.signal(RECORDER, 0, "INT");
    let (recorder_out, recorder_log) = nodes.wait_for(RECORDER, Duration::from_secs(60));
    let logs = format!(
        "held at {held_at_s} s\nplant:\n{stdout}{plant_log}\nreference:\n{reference_out}{reference_log}\n\
         recorder:\n{recorder_out}{recorder_log}"
    );
    println!("held at {held_at_s} s; {}", reference_out.trim());
    assert!(stdout.contains(&format!("plant: {steps} of {steps} steps")), "{logs}");
    assert!(
        held_at_s < steps as f64 / 1000.0,
        "held up before the end of the flight: {logs}"
    );
    assert!(
        plant_log.contains("odometry: the writer's window is full"),
        "the plant waited on the odometry window: {logs}"
    );
    assert_eq!(
        count_after(&reference_out, "reference writer replacements "),
        0,
        "{logs}"
    );
    let missing = reference_steps_missing(&file, steps);
    assert!(
        missing.is_empty(),
        "{} reference steps missing (first {:?}): {logs}",
        missing.len(),
        &missing[..missing.len().min(5)]
    );
    let report = quad_mcap::replay::replay(&file, &quad_mcap::replay::ReplayOptions::default()).expect("replays");
    assert_eq!(
        report.missing_odometries, 0,
        "every step's odometry recorded: {report:?}\n{logs}"
    );
    assert_eq!(report.largest_state_difference(), 0.0, "{report:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A reader of `reference` that stops acknowledging in lock-step (here the
/// recorder, kept off the other streams by remaps, stopped with SIGSTOP) fills
/// the reference node's window after 8,192 references without holding up the
/// plant. The node holds the refused references back only until the flight
/// needs them, then replaces its writer and sends them (it says it was refused
/// for less than `LOCKSTEP_DEAD_READER`: a reference was needed, the reader was
/// not given up for dead): the controller never flies without its step's
/// reference, and the flight equals the in-process one. (A node that waited 5 s for the stopped
/// reader, as the plant does for a silent reader of odometry, left the
/// controller without references: 1.28 m RMSE.)
#[test]
fn a_reader_of_reference_that_stops_holds_up_neither_the_flight_nor_the_law() {
    let kind = ControllerKind::IntegralBackstepping;
    let mut nodes = Nodes::new();
    let dir = std::env::temp_dir().join(format!("dds-stopped-reader-{}-{}", std::process::id(), nodes.domain_id));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let output = format!("output:={}", dir.join("flight.mcap").display());
    nodes.spawn(
        RECORDER,
        &[
            "--ros-args",
            "-p",
            &output,
            "-r",
            "odom:=unread/odom",
            "-r",
            "command:=unread/command",
            "-r",
            "status:=unread/status",
        ],
    );
    nodes.spawn(REFERENCE, &[]);
    let out_arg = format!("output_dir:={}", dir.display());
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", &out_arg, "-p", &format!("run_label:={kind}")],
    );
    // The recorder reads the references before the first step (the flight
    // waits for the controller): its reader has matched the writer. The
    // writer's side of the match has no line to wait on (the reference node
    // does not log its matches), so the old settle time stays after it.
    wait_for_recorder_matches(&mut nodes, &["/reference"]);
    std::thread::sleep(Duration::from_secs(3));
    // The recorder stops before the flight can start (it waits for the
    // controller), so it holds back every reference of the 60 s flight: the
    // writer's window (32,768) fills after about 33 s of it, whatever the load.
    // (Stopped once a probe saw the flight at 0.5 s, as before, a late probe
    // on a loaded machine stopped it so late that the window never filled:
    // `reference writer replacements 0`.)
    nodes.signal(RECORDER, 0, "STOP");
    // A reference wait as long as a loaded machine may need (the new writer's
    // matches): the verdict on timing is why the writer was replaced.
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            &format!("controller_type:={kind}"),
            "-p",
            "reference_wait_s:=10.0",
        ],
    );
    let (stdout, plant_log) = nodes.wait_for(PLANT, Duration::from_secs(600));
    nodes.signal(RECORDER, 0, "CONT");
    nodes.signal(CONTROLLER, 0, "TERM");
    let (_, controller_log) = nodes.wait_for(CONTROLLER, Duration::from_secs(20));
    nodes.signal(REFERENCE, 0, "TERM");
    let (reference_out, reference_log) = nodes.wait_for(REFERENCE, Duration::from_secs(20));
    let logs = format!(
        "plant:\n{stdout}{plant_log}\ncontroller:\n{controller_log}\nreference:\n{reference_out}{reference_log}"
    );
    assert!(stdout.contains("plant: 60000 of 60000 steps"), "{logs}");
    assert!(stdout.contains("steps without a received reference 0"), "{logs}");
    assert!(
        count_after(&reference_out, "reference writer replacements ") >= 1,
        "the stopped recorder filled the window and the writer was replaced:\n{logs}"
    );
    // Replaced because a held-back reference was about to be needed, not
    // because the reader had been silent for LOCKSTEP_DEAD_READER.
    let refused_for_s: Vec<f64> = reference_log
        .lines()
        .filter_map(|l| l.split("reference: samples refused for ").nth(1))
        .filter_map(|rest| rest.split(" s: replaced the writer").next()?.trim().parse().ok())
        .collect();
    assert!(
        !refused_for_s.is_empty()
            && refused_for_s
                .iter()
                .all(|&s| s < quad_nodes::LOCKSTEP_DEAD_READER.as_secs_f64()),
        "replaced after {refused_for_s:?} s of refusals:\n{logs}"
    );
    assert!(
        !controller_log.contains("no reference for t ="),
        "the controller flew without its step's reference:\n{logs}"
    );
    let worst = largest_difference_from_in_process(&dir.join(format!("{kind}.csv")), kind);
    assert!(worst < 1e-9, "{worst:.3e} m from the in-process flight:\n{logs}");
    let _ = std::fs::remove_dir_all(&dir);
}
