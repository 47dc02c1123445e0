//! The three nodes over real DDS (rustdds on loopback), each test on its own
//! `ROS_DOMAIN_ID`, every process stopped when the test ends, also on failure.
//!
//! These fly whole scenarios: run them in release (`cargo test --release -p
//! quad-nodes`); a debug build flies about 7 times slower.

use std::path::{Path, PathBuf};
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
fn lockstep_paper_flight_over_dds_matches_the_in_process_run() -> Outcome {
    let kind = ControllerKind::IntegralBackstepping;
    let out = std::env::temp_dir().join(format!("quad-nodes-dds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // The controller's default reference mode; a long reference wait: on a
    // loaded machine a late reference must be waited for, never replaced by an
    // older one, or the run is no longer deterministic.
    let flight = Lockstep {
        scenario_file: scenario_file("paper.yaml"),
        duration_s: None,
        kind,
        controller_params: &[],
        output_dir: Some(&out),
    };
    // Every figure of metrics.json but the wall time.
    let every_figure: Vec<&str> = quad_sim::record::METRICS_JSON_KEYS
        .into_iter()
        .filter(|&name| name != "wall_time_s")
        .collect();
    let flown = fly_as_in_process(&flight, &every_figure)?;
    println!("{}", flown.logs);
    assert_eq!(flown.over_dds["diverged"].as_bool(), Some(false));
    let worst = largest_difference_from_in_process(&out.join(format!("{kind}.csv")), kind);
    println!("largest position difference DDS vs in-process over every step: {worst:.3e} m");
    assert!(worst <= 1e-9, "positions differ by up to {worst} m");
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

/// `-r __ns:=/uav1` moves every topic of every node; a vehicle in another
/// namespace on the same domain does not interfere.
#[test]
fn a_namespace_moves_the_whole_vehicle() -> Outcome {
    let mut nodes = launcher()?;
    let ns = ["--ros-args", "-r", "__ns:=/uav1"];
    nodes.spawn(REFERENCE, &ns)?;
    nodes.spawn(CONTROLLER, &ns)?;
    // A second, lone controller at the root namespace must not answer /uav1's plant.
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"])?;
    nodes.spawn(PLANT, &["--ros-args", "-r", "__ns:=/uav1", "-p", "duration_s:=6.0"])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, .. } = plant;
    let figures = figures(&report);
    assert_eq!(figures["steps"].as_u64(), Some(6000));
    assert_eq!(report.summary.rejected_commands, 0, "{stdout}");
    let rmse = figures["rmse_m"].as_f64().expect("rmse after 5 s");
    assert!(rmse < 0.05, "rmse {rmse}");
    Ok(())
}

/// In real time with no controller at all, the plant's failsafe holds the
/// vehicle where it is instead of letting it fall.
#[test]
fn realtime_plant_without_commands_holds_position_on_its_failsafe() -> Outcome {
    let mut nodes = launcher()?;
    nodes.spawn(REFERENCE, &[])?;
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
    )?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(60))?;
    let report = plant.report()?;
    let Finished { stderr, .. } = plant;
    assert!(stderr.contains("holds the vehicle until commands"), "{stderr}");
    let failsafe_steps = report.summary.failsafe_steps;
    assert_eq!(failsafe_steps, 3000, "every step flew on the failsafe: {report:?}");
    let figures = figures(&report);
    assert_eq!(figures["diverged"].as_bool(), Some(false));
    assert!(figures["max_tilt_rad"].as_f64().expect("tilt") < 0.05, "{figures}");
    Ok(())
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
fn realtime_plant_keeps_flying_when_a_reader_goes_silent() -> Outcome {
    let mut nodes = launcher()?;
    let domain_id = nodes.domain_id();
    nodes.spawn(REFERENCE, &[])?;
    let controller_args = ["--ros-args", "-p", "controller_type:=integral_backstepping"];
    // The first controller's status goes to its own topic, so the probe knows
    // when it flies (a fixed wait once stopped a controller not matched yet).
    let probe = probe_status(domain_id, "first/status", 1.0);
    nodes.spawn(
        CONTROLLER,
        &[&controller_args[..], &["-r", "status:=first/status"]].concat(),
    )?;
    spawn_realtime_plant_with_relaxed_freshness(&mut nodes, 16.0)?;
    let seen = probe.recv_timeout(Duration::from_secs(60));
    nodes.signal(CONTROLLER, 0, "STOP")?;
    let stopped_at_s = match seen {
        Ok(status) => status.header.stamp.as_seconds(),
        other => panic!("the first controller never flew: {other:?}"),
    };
    // Its window fills 8.2 s after the stop: it must come early enough for the
    // replacement and the second controller's flight to fit in the 16 s.
    assert!(stopped_at_s < 6.0, "the first controller flew late ({stopped_at_s} s)");
    nodes.spawn(CONTROLLER, &controller_args)?;
    // 16 s of flight in real time, more on a loaded machine (the plant stretches
    // its periods: over 40 s beside two CPU hogs); the old plant gave up 18 s after
    // the silence.
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, 16000, &stdout);
    let dropped = report.delivery.dropped_odometry;
    let replacements = report.delivery.odometry_writer_replacements;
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
        report.summary.failsafe_steps,
        failsafe_episodes(&stderr)
    );
    assert_eq!(figures(&report)["diverged"].as_bool(), Some(false));
    Ok(())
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
fn spawn_recording_plant(nodes: &mut Launcher, out: &Path, kind: ControllerKind) -> Outcome {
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
    )?;
    Ok(())
}

/// The environment of a node that a test stops (SIGSTOP) and needs matched
/// while it is stopped: a participant lease of 900 s (`QUAD_DDS_LEASE_S`).
/// With rustdds's 50 s, a stopped reader was dropped before a slow flight (a
/// debug build at a load of 20, 452 steps/s in release at a load of 13) had
/// filled the writer's window that the test waits to see full.
const STOPPED_NODE_ENV: [(&str, &str); 1] = [(ros2_edge::dds_lease::ENV, "900")];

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
fn a_plant_that_waits_on_a_silent_reader_flies_on_and_the_law_carries_on() -> Outcome {
    let silent = [
        "--ros-args",
        "-r",
        "__node:=silent_reader",
        "-r",
        "command:=silent/command",
        "-r",
        "status:=silent/status",
    ];
    let flight = InterruptedFlight {
        tag: "silent",
        extra_controller: Some(&silent),
        probed_status: "silent/status",
        plant_timeout: Duration::from_secs(600),
    };
    // The silent reader answered an odometry of this time: it is matched.
    let Interrupted {
        mut nodes,
        out,
        interrupted_at_s: silenced_at_s,
        plant,
        report,
        worst_m: worst,
    } = flight.fly(|nodes| nodes.signal(CONTROLLER, 1, "STOP"))?;
    let Finished { stdout, stderr, .. } = plant;
    assert!(stderr.contains("waiting"), "the plant never waited:\n{stderr}");
    assert!(
        report.delivery.odometry_writer_replacements >= 1,
        "the silent reader filled the window:\n{stdout}\n{stderr}"
    );
    assert_eq!(report.delivery.dropped_odometry, 0, "{stdout}");
    println!(
        "silent reader from {silenced_at_s:.3} s; largest position difference from the in-process flight: {worst:.3e} m"
    );
    assert!(worst <= 1e-9, "positions differ by up to {worst} m");
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    assert!(
        controller_log.contains("failsafe (level, hover thrust)"),
        "{controller_log}"
    );
    assert!(
        controller_log.contains("where it stopped: failsafe off, control law continues"),
        "{controller_log}"
    );
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

/// The lock-step integral-backstepping paper flight, interrupted in the wind (the
/// gust starts at 25 s, where the integrators hold the vehicle) and compared
/// with the in-process one. The whole 60 s flight, so a probe that matches late
/// still sees the flight before its end.
struct InterruptedFlight<'a> {
    /// Names the output directory.
    tag: &'static str,
    /// A second controller's arguments, spawned after the flying one.
    extra_controller: Option<&'a [&'a str]>,
    /// The status topic whose stamp at 27 s says when to interrupt.
    probed_status: &'static str,
    /// How long the plant may take after the interruption.
    plant_timeout: Duration,
}

/// An [`InterruptedFlight`] flown: the plant has ended, the other nodes run on.
struct Interrupted {
    nodes: Launcher,
    out: PathBuf,
    /// The stamp of the probed status the interruption followed.
    interrupted_at_s: f64,
    plant: Finished,
    report: FlightReport,
    /// The largest position difference from the in-process flight (m).
    worst_m: f64,
}

impl InterruptedFlight<'_> {
    /// Flies it, calling `interrupt` once the probed status has reached 27 s,
    /// and checks that the interruption came before the end of the flight and
    /// that the plant flew every step.
    fn fly(self, interrupt: impl FnOnce(&mut Launcher) -> Result<(), LaunchError>) -> Result<Interrupted, LaunchError> {
        let kind = ControllerKind::IntegralBackstepping;
        let out = std::env::temp_dir().join(format!("quad-nodes-{}-{}", self.tag, std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut nodes = launcher()?;
        let domain_id = nodes.domain_id();
        nodes.spawn(REFERENCE, &[])?;
        spawn_waiting_controller(&mut nodes, kind, &[])?;
        if let Some(args) = self.extra_controller {
            nodes.spawn_with_env(CONTROLLER, args, &STOPPED_NODE_ENV)?;
        }
        let interrupt_at_s = 27.0;
        let probe = probe_status(domain_id, self.probed_status, interrupt_at_s);
        spawn_recording_plant(&mut nodes, &out, kind)?;
        let seen = probe.recv_timeout(Duration::from_secs(300));
        interrupt(&mut nodes)?;
        let interrupted_at_s = match seen {
            Ok(status) => status.header.stamp.as_seconds(),
            other => panic!("no status on {} from {interrupt_at_s} s: {other:?}", self.probed_status),
        };
        assert!(
            interrupted_at_s < 55.0,
            "interrupted at the end of the flight ({interrupted_at_s} s)"
        );
        let plant = nodes.wait_for(PLANT, self.plant_timeout)?;
        let report = plant.report()?;
        assert_flew_all(&report, 60000, &plant.stdout);
        let worst_m = largest_difference_from_in_process(&out.join(format!("{kind}.csv")), kind);
        Ok(Interrupted {
            nodes,
            out,
            interrupted_at_s,
            plant,
            report,
            worst_m,
        })
    }
}

/// A controller stopped and continued (SIGSTOP, 1.5 s, SIGCONT: Ctrl-Z and `fg`,
/// a debugger attaching) often came back with its rustdds threads gone (rustdds
/// 0.15.1 ended them on an interrupted poll, until the patch's fix of
/// 2026-12-21), deaf for good: the lock-step flight then waited for ever. The controller sees it (`ros2_edge::health`),
/// re-creates its participant, and carries its law on: the flight ends, equal to
/// the in-process one. (When the threads survive the pause, the same holds.)
#[test]
fn a_controller_stopped_and_continued_flies_on() -> Outcome {
    let flight = InterruptedFlight {
        tag: "sigstop",
        extra_controller: None,
        probed_status: "status",
        plant_timeout: Duration::from_secs(600),
    };
    let Interrupted {
        mut nodes,
        out,
        interrupted_at_s: paused_at_s,
        worst_m: worst,
        ..
    } = flight.fly(|nodes| {
        nodes.signal(CONTROLLER, 0, "STOP")?;
        std::thread::sleep(Duration::from_millis(1500));
        nodes.signal(CONTROLLER, 0, "CONT")
    })?;
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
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
    Ok(())
}

/// A plant stopped and continued (SIGSTOP 1.5 s mid-flight, SIGCONT) often
/// comes back without its rustdds event loop (see `ros2_edge::health`), and
/// then its lock-step flight waited for ever. Now it ends either way: the whole
/// flight when its threads survived (or only discovery was lost), or the report
/// of what was flown and exit code 1 with the reason.
#[test]
fn a_plant_stopped_and_continued_never_hangs() -> Outcome {
    let mut nodes = launcher()?;
    let domain_id = nodes.domain_id();
    spawn_reference_and_controller(&mut nodes)?;
    let pause_at_s = 20.0;
    let probe = probe_status(domain_id, "status", pause_at_s);
    nodes.spawn(PLANT, &["--ros-args", "-p", "record_reference:=false"])?;
    let seen = probe.recv_timeout(Duration::from_secs(300));
    nodes.signal(PLANT, 0, "STOP")?;
    std::thread::sleep(Duration::from_millis(1500));
    nodes.signal(PLANT, 0, "CONT")?;
    assert!(seen.is_ok(), "the flight never reached {pause_at_s} s: {seen:?}");
    let plant = nodes.wait_for_exit(PLANT, Duration::from_secs(600))?;
    // Either way, the report of what was flown.
    let report = plant.report()?;
    let Finished {
        status, stdout, stderr, ..
    } = plant;
    let event_loop_lost = stderr.contains("event-loop thread has stopped");
    println!("plant exit {status}; event loop lost: {event_loop_lost}");
    if event_loop_lost {
        assert_eq!(status.code(), Some(1), "{stdout}\n{stderr}");
        assert!(report.interrupted, "{report:?}\n{stdout}");
    } else {
        assert!(status.success(), "{stdout}\n{stderr}");
        assert_flew_all(&report, 60000, &stdout);
    }
    Ok(())
}

/// A controller whose odometry has stopped for longer than `reconnect_after_s`
/// after having flown (here: the plant's flight ended) re-creates its DDS
/// participant, backs off while nothing comes, and the re-created participant
/// flies the next plant to the end. (What it is for, a network interface that
/// went and came back, needs network namespaces: `docker/run.sh --only
/// partition`.)
#[test]
fn controller_recreates_its_participant_when_odometry_stays_away() -> Outcome {
    let mut nodes = launcher()?;
    nodes.spawn(REFERENCE, &[])?;
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            "controller_type:=integral_backstepping",
            "-p",
            "reconnect_after_s:=1.0",
        ],
    )?;
    let plant_args = ["--ros-args", "-p", "duration_s:=3.0", "-p", "record_reference:=false"];
    nodes.spawn(PLANT, &plant_args)?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(60))?;
    let report = plant.report()?;
    let Finished { stdout: first, .. } = plant;
    assert_flew_all(&report, 3000, &first);
    // Stale from the end of the first flight: attempts after 1 s and 3 s. The
    // controller's descriptors after the first re-connection and after the
    // second: a leak per re-connection shows as growth. (A new participant is
    // made before the old one is closed, so for a moment there are both: the
    // fewest of a few looks.)
    let controller_pid = nodes.pid(CONTROLLER, 0)?;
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
    )?;
    let fds_connected = fewest_descriptors();
    nodes.wait_for_stderr(
        CONTROLLER,
        0,
        "re-created the DDS participant (#2; next attempt after 4 s)",
        Duration::from_secs(30),
    )?;
    let fds_reconnected = fewest_descriptors();
    assert!(
        fds_reconnected <= fds_connected + 8,
        "{fds_connected} descriptors after the first re-connection, {fds_reconnected} after the second"
    );
    // The next plant, now that the controller backs off by 4 s: its odometry
    // normally comes before the third attempt, but on a loaded machine it may
    // come after a later one.
    nodes.spawn(PLANT, &plant_args)?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(60))?;
    let report = plant.report()?;
    let Finished { stdout: second, .. } = plant;
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    assert_flew_all(&report, 3000, &second);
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
    Ok(())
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
        let output = Command::new(common::binary(binary))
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
fn the_controller_status_says_lost_track_as_the_plants_figures_do() -> Outcome {
    let scenario_path = scenario_file("fast_circle.yaml");
    let scenario = load_scenario(&scenario_path).expect("fast_circle.yaml");
    let in_process = in_process_figures(&scenario, ControllerKind::Pid);
    assert!(
        in_process["lost_track"] == true && in_process["diverged"] == false,
        "{in_process}"
    );

    let mut nodes = launcher()?;
    let probe = probe_status_where(nodes.domain_id(), "status", |s| s.lost_track);
    let scenario_arg = format!("scenario_file:={}", scenario_path.display());
    nodes.spawn(REFERENCE, &["--ros-args", "-p", &scenario_arg])?;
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
    )?;
    nodes.spawn(PLANT, &["--ros-args", "-p", &scenario_arg])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(300))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_figures_match(
        &figures(&report),
        &in_process,
        &["lost_track", "diverged"],
        &format!("{stdout}{stderr}"),
    );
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
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    assert!(controller_log.contains("lost track at t = "), "{controller_log}");
    Ok(())
}

/// Starts a controller flying `kind` that waits up to 10 s of wall time for the
/// reference of each odometry (a loaded machine's late reference is waited
/// for, never replaced by an older one, so that the lock-step flight stays the
/// in-process one), with `args` after its own.
fn spawn_waiting_controller(nodes: &mut Launcher, kind: ControllerKind, args: &[&str]) -> Outcome {
    let controller_type = format!("controller_type:={kind}");
    let mut all = vec!["--ros-args", "-p", &controller_type, "-p", "reference_wait_s:=10.0"];
    all.extend_from_slice(args);
    nodes.spawn(CONTROLLER, &all)?;
    Ok(())
}

/// What the controller and the reference node said, ended after a flight.
struct Ended {
    controller_log: String,
    reference_out: String,
    reference_log: String,
    /// All of it, the plant's too, for a failure's message.
    logs: String,
}

/// Ends the controller and the reference node (SIGTERM) after the plant's
/// flight, whose output was `plant_out` and `plant_log`.
fn end_controller_and_reference(nodes: &mut Launcher, plant_out: &str, plant_log: &str) -> Result<Ended, LaunchError> {
    let controller_log = nodes.end(CONTROLLER, Duration::from_secs(20))?.stderr;
    let Finished {
        stdout: reference_out,
        stderr: reference_log,
        ..
    } = nodes.end(REFERENCE, Duration::from_secs(20))?;
    let logs = format!(
        "plant:\n{plant_out}{plant_log}\ncontroller:\n{controller_log}\nreference:\n{reference_out}{reference_log}"
    );
    Ok(Ended {
        controller_log,
        reference_out,
        reference_log,
        logs,
    })
}

/// A deterministic lock-step flight of the three nodes for [`fly_as_in_process`].
struct Lockstep<'a> {
    /// The scenario file the nodes read.
    scenario_file: PathBuf,
    /// Only its first `duration_s`, when given.
    duration_s: Option<f64>,
    kind: ControllerKind,
    /// More `-p` assignments for the controller.
    controller_params: &'a [&'a str],
    /// Where the plant writes its outputs (`<kind>.csv`, one row per step).
    output_dir: Option<&'a Path>,
}

/// What [`fly_as_in_process`] flew: the plant's figures, the in-process
/// flight's, and what the nodes said.
struct AsInProcess {
    report: FlightReport,
    over_dds: serde_json::Value,
    in_process: serde_json::Value,
    logs: String,
}

/// Flies `flight` over DDS and its scenario in-process, and asserts that the
/// figures `names` are the same ([`assert_figures_match`]), and that no step
/// went without its reference: the plant had one for each, and the
/// controller never flew one without its own.
///
/// Deterministic, so that the figures can be compared at 1e-9: the controller
/// waits for the reference of each odometry as long as a loaded machine may
/// take (`reference_wait_s:=10.0`; with the default 0.5 s of wall time it flew
/// an older reference when the reference node was descheduled);
/// `reference_mode:=stamped` in `controller_params` makes it answer each
/// odometry with the reference of its own stamp, never the newest one held.
fn fly_as_in_process(flight: &Lockstep, names: &[&str]) -> Result<AsInProcess, LaunchError> {
    let mut scenario = load_scenario(&flight.scenario_file).expect("the scenario file");
    if let Some(duration_s) = flight.duration_s {
        scenario.duration_s = duration_s;
    }
    let in_process = in_process_figures(&scenario, flight.kind);

    let mut nodes = launcher()?;
    let scenario_arg = format!("scenario_file:={}", flight.scenario_file.display());
    nodes.spawn(REFERENCE, &["--ros-args", "-p", &scenario_arg])?;
    let mut controller_args = vec!["-p", &scenario_arg];
    for param in flight.controller_params {
        controller_args.extend(["-p", param]);
    }
    spawn_waiting_controller(&mut nodes, flight.kind, &controller_args)?;
    let mut plant_args = vec!["--ros-args".to_owned(), "-p".to_owned(), scenario_arg.clone()];
    if let Some(duration_s) = flight.duration_s {
        plant_args.extend(["-p".to_owned(), format!("duration_s:={duration_s}")]);
    }
    if let Some(dir) = flight.output_dir {
        plant_args.extend(["-p".to_owned(), format!("output_dir:={}", dir.display())]);
        plant_args.extend(["-p".to_owned(), format!("run_label:={}", flight.kind)]);
    }
    let plant_args: Vec<&str> = plant_args.iter().map(String::as_str).collect();
    nodes.spawn(PLANT, &plant_args)?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(600))?;
    let report = plant.report()?;
    if let (Some(dir), Some(report_file)) = (flight.output_dir, &plant.report_file) {
        // The same report in both places the plant writes it.
        let in_output_dir = std::fs::read_to_string(dir.join("report.json")).ok();
        assert_eq!(in_output_dir, std::fs::read_to_string(report_file).ok());
    }
    // Whatever the nodes had to say (a failsafe, a late reference, a re-created
    // participant), so that a difference can be traced to its cause.
    let Ended {
        controller_log, logs, ..
    } = end_controller_and_reference(&mut nodes, &plant.stdout, &plant.stderr)?;
    assert_eq!(report.summary.steps_without_reference, 0, "{logs}");
    assert!(
        !controller_log.contains("no reference for t ="),
        "the controller flew without its step's reference:\n{logs}"
    );
    let over_dds = figures(&report);
    assert_figures_match(&over_dds, &in_process, names, &logs);
    Ok(AsInProcess {
        report,
        over_dds,
        in_process,
        logs,
    })
}

/// The scenario file `name` of config/scenarios.
fn scenario_file(name: &str) -> PathBuf {
    repo_root().join("config/scenarios").join(name)
}

/// The deterministic controller of a flight compared with the in-process one
/// at a scenario's own stamps (see [`fly_as_in_process`]).
const STAMPED: &[&str] = &["reference_mode:=stamped"];

/// A scenario whose controllers believe another vehicle (`controller_model`,
/// config/scenarios/mass_mismatch.yaml: 20 % heavier than the laws think) flies
/// over DDS as quadsim flies it: the controller node's `vehicle` defaults to the
/// scenario's controller model. (Until 2026-12-20 it took the plant's vehicle,
/// so the mismatch was silently not flown over DDS.)
#[test]
fn a_scenario_with_a_controller_model_flies_over_dds_as_in_process() -> Outcome {
    let flight = Lockstep {
        scenario_file: scenario_file("mass_mismatch.yaml"),
        duration_s: Some(8.0),
        kind: ControllerKind::Backstepping,
        controller_params: STAMPED,
        output_dir: None,
    };
    let mut known = load_scenario(&flight.scenario_file).expect("mass_mismatch.yaml");
    assert!(known.controller_model.is_some(), "the scenario has a controller model");
    known.duration_s = 8.0;
    known.controller_model = None;
    let without_mismatch = in_process_figures(&known, flight.kind);
    let flown = fly_as_in_process(&flight, &["rmse_m", "max_tilt_rad", "steps"])?;
    let (expected, other) = (&flown.in_process["rmse_m"], &without_mismatch["rmse_m"]);
    assert!(
        (expected.as_f64().expect("rmse_m") - other.as_f64().expect("rmse_m")).abs() > 1e-3,
        "the mismatch changes the flight: {expected} vs {other}\n{}",
        flown.logs
    );
    Ok(())
}

/// A scenario with a control rate below the physics rate
/// (config/scenarios/yaw_turn.yaml: control at 250 Hz, physics at 1 kHz) flies
/// over DDS as quadsim flies it: the lock-step plant sends odometry every fourth
/// step and holds each command over four steps, the controller steps its law by
/// the control period. (Until 2026-12-20 the nodes ignored `control_rate_hz`.)
#[test]
fn a_scenario_with_a_control_rate_flies_over_dds_as_in_process() -> Outcome {
    let flight = Lockstep {
        scenario_file: scenario_file("yaw_turn.yaml"),
        duration_s: Some(8.0),
        kind: ControllerKind::IntegralBackstepping,
        controller_params: STAMPED,
        output_dir: None,
    };
    let mut every_step = load_scenario(&flight.scenario_file).expect("yaw_turn.yaml");
    assert_eq!(every_step.control_hold_steps(), 4);
    every_step.duration_s = 8.0;
    every_step.control_rate_hz = None;
    let at_full_rate = in_process_figures(&every_step, flight.kind);
    let flown = fly_as_in_process(&flight, &["rmse_m", "max_tilt_rad", "steps"])?;
    assert_flew_all(&flown.report, 8000, &flown.logs);
    let (expected, other) = (&flown.in_process["rmse_m"], &at_full_rate["rmse_m"]);
    assert!(
        (expected.as_f64().expect("rmse_m") - other.as_f64().expect("rmse_m")).abs() > 1e-9,
        "the control rate changes the flight: {expected} vs {other}\n{}",
        flown.logs
    );
    Ok(())
}

/// A reader of `command` that stops acknowledging (SIGSTOP, with the lease of
/// [`STOPPED_NODE_ENV`]: still matched) fills the controller's reliable command
/// window after 8,192 commands. The controller must drop, replace its writer
/// and fly on: at da12f31 it waited on the ghost, and the plant flew on its
/// failsafe from then on (11,232 failsafe steps, 1.44 m RMSE). The ghost is a
/// second real-time plant with its odometry, clock and reference remapped away:
/// it reads `command` only.
///
/// Not a test of command freshness: the flying plant takes commands up to 0.5 s
/// old (20 ms and 50 ms by default), so that a loaded machine (two real-time
/// plants, a controller and a reference node) does not turn into failsafe steps.
#[test]
fn a_dead_reader_of_command_does_not_stall_the_controller() -> Outcome {
    let mut nodes = launcher()?;
    let probe = probe_status(nodes.domain_id(), "status", 1.0);
    spawn_reference_and_controller(&mut nodes)?;
    spawn_realtime_plant_with_relaxed_freshness(&mut nodes, 16.0)?;
    // The ghost (the second plant started).
    nodes.spawn_with_env(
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
        &STOPPED_NODE_ENV,
    )?;
    let seen = probe.recv_timeout(Duration::from_secs(60));
    assert!(seen.is_ok(), "the controller never flew: {seen:?}");
    // The ghost has long matched the command writer: it goes silent now.
    nodes.signal(PLANT, 1, "STOP")?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    let Finished {
        stdout: controller_out,
        stderr: controller_log,
        ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_out}{controller_log}");
    assert_flew_all(&report, 16000, &logs);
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
    let failsafe_steps = report.summary.failsafe_steps;
    println!(
        "failsafe steps {failsafe_steps}; episodes {:?}",
        failsafe_episodes(&stderr)
    );
    assert!(failsafe_steps < 6000, "failsafe steps {failsafe_steps}:\n{logs}");
    assert_eq!(figures(&report)["diverged"].as_bool(), Some(false), "{logs}");
    Ok(())
}

/// A plant killed and restarted within the controller's `odom_timeout_s` is a new
/// flight: its time starts again at 0, and the controller must answer it. At
/// da12f31 it dropped every odometry stamped before its last answer, and the new
/// lock-step flight waited at step 0 for ever.
#[test]
fn a_plant_restarted_at_once_is_answered_from_its_first_step() -> Outcome {
    let mut nodes = launcher()?;
    let probe = probe_status(nodes.domain_id(), "status", 2.0);
    nodes.spawn(REFERENCE, &[])?;
    // An odometry timeout that a loaded machine's restart fits in (the default,
    // 0.5 s, was once exceeded by the new plant's start-up beside two other
    // test processes: the controller then rightly restarted its law on its
    // failsafe instead, which is another test's case).
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-p",
            "reference_wait_s:=10.0",
            "-p",
            "odom_timeout_s:=5.0",
        ],
    )?;
    nodes.spawn(PLANT, &["--ros-args", "-p", "record_reference:=false"])?;
    let seen = probe.recv_timeout(Duration::from_secs(120));
    assert!(seen.is_ok(), "the first flight never reached 2 s: {seen:?}");
    nodes.signal(PLANT, 0, "KILL")?;
    nodes.wait_for_exit(PLANT, Duration::from_secs(10))?;
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=3.0"])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_log}");
    assert_flew_all(&report, 3000, &logs);
    assert!(controller_log.contains("a new flight"), "{logs}");
    // Lock-step is deterministic, a restart included: the new flight is the
    // in-process one.
    let mut short = load_scenario(&scenario_file("paper.yaml")).expect("paper.yaml");
    short.duration_s = 3.0;
    let in_process = in_process_figures(&short, ControllerKind::Backstepping);
    assert_figures_match(&figures(&report), &in_process, &["max_tilt_rad"], &logs);
    Ok(())
}

/// Two controllers answering one lock-step plant: at da12f31 the plant stepped on
/// whichever answer came first (two runs differed by 3.1 m). Now it says so and
/// refuses to step while both send; once one is gone, the flight goes on.
#[test]
fn two_controllers_on_one_lockstep_plant_stop_it_until_one_is_left() -> Outcome {
    let mut nodes = launcher()?;
    // Sees the endpoints of the nodes, to start the flight once both command
    // writers and the plant's reader are announced.
    let participant =
        ros2_edge::ros2_client::dds::rustdds::DomainParticipant::new(nodes.domain_id()).expect("DDS participant");
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"])?;
    nodes.spawn(
        CONTROLLER,
        &[
            "--ros-args",
            "-r",
            "__node:=second_controller",
            "-r",
            "status:=second/status",
        ],
    )?;
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=3.0"])?;
    // Without references neither controller answers, so the flight waits at
    // step 0 until the reference node comes: by then the plant has normally
    // matched both command writers (a 3 s flight takes about a second of wall
    // time, so a second controller matched later would find it over).
    common::rtps::wait_for_endpoints(&participant, "rt/command", 2, 1, Duration::from_secs(60));
    nodes.spawn(REFERENCE, &[])?;
    nodes.wait_for_stderr(PLANT, 0, "2 publishers on `command`", Duration::from_secs(60))?;
    // Both answer it for a while (it re-sends its odometry while it waits).
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        nodes.is_running(PLANT, 0)?,
        "the plant finished with two controllers answering:\n{}",
        nodes.stderr_so_far(PLANT, 0)?
    );
    nodes.signal(CONTROLLER, 1, "KILL")?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(60))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    let logs = format!("plant:\n{stdout}{stderr}");
    assert_flew_all(&report, 3000, &logs);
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
    assert!(report.summary.duplicate_commands >= 1, "{logs}");
    // The controller that stayed saw the other one's command writer, and said so.
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    assert!(
        controller_log.contains("1 other writer(s) of command: another controller"),
        "{logs}\ncontroller:\n{controller_log}"
    );
    Ok(())
}

/// The reference node killed in a real-time flight: at da12f31 the controller
/// said nothing (RMSE 0.56 m, 4.1 m off). Now it says that the per-step stream
/// has stopped and that it holds the newest reference, and the vehicle stays
/// near where the reference stopped instead of chasing stale stamps.
#[test]
fn a_reference_node_killed_in_real_time_is_said_and_the_last_reference_held() -> Outcome {
    let mut nodes = launcher()?;
    let probe = probe_status(nodes.domain_id(), "status", 3.0);
    nodes.spawn(REFERENCE, &[])?;
    nodes.spawn(CONTROLLER, &[])?;
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", "timing_mode:=realtime", "-p", "duration_s:=10.0"],
    )?;
    // Hang guards only: under load the real-time plant stretches its periods,
    // so its 10 s flight may take several times that on the wall clock.
    let seen = probe.recv_timeout(Duration::from_secs(60));
    assert!(seen.is_ok(), "the flight never reached 3 s: {seen:?}");
    nodes.signal(REFERENCE, 0, "KILL")?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    let Finished {
        stderr: controller_log, ..
    } = nodes.end(CONTROLLER, Duration::from_secs(20))?;
    let logs = format!("plant:\n{stdout}{stderr}\ncontroller:\n{controller_log}");
    assert!(controller_log.contains("stream has stopped"), "{logs}");
    assert_flew_all(&report, 10000, &logs);
    let figures = figures(&report);
    assert_eq!(figures["diverged"].as_bool(), Some(false), "{logs}");
    assert!(figures["max_tilt_rad"].as_f64().expect("tilt") < 0.5, "{logs}");
    Ok(())
}

/// The recorder writes a lock-step flight of the nodes that replays in-process
/// to a difference of exactly 0 (issue 13): every step's odometry, command and
/// transform recorded, the scenario carried by the plant's latched `scenario`.
#[test]
fn a_lockstep_flight_recorded_by_the_recorder_replays_in_process_exactly() -> Outcome {
    let mut nodes = launcher()?;
    let dir = std::env::temp_dir().join(format!("dds-recorder-{}-{}", std::process::id(), nodes.domain_id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("flight.mcap");
    let output = format!("output:={}", file.display());
    nodes.spawn(RECORDER, &["--ros-args", "-p", &output])?;
    nodes.spawn(PLANT, &["--ros-args", "-p", "duration_s:=0.5"])?;
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"])?;
    // The flight starts with the first reference (the controller answers
    // nothing before it has one): only once the recorder has matched the
    // writers of every stream the replay needs.
    wait_for_recorder_matches(&mut nodes, &["/odom", "/command", "/status", "/tf", "/clock"])?;
    nodes.spawn(REFERENCE, &[])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, 500, &format!("{stdout}{stderr}"));
    assert!(
        !file.exists(),
        "the file is under its name only once the recorder stops"
    );
    nodes.signal(RECORDER, 0, "INT")?;
    let Finished {
        stdout: recorder_out,
        stderr: recorder_err,
        ..
    } = nodes.wait_for(RECORDER, Duration::from_secs(20))?;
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
    Ok(())
}

/// Waits until the recorder (the first started) says that its reader of each
/// of `topics` is matched with a writer.
fn wait_for_recorder_matches(nodes: &mut Launcher, topics: &[&str]) -> Outcome {
    for topic in topics {
        nodes.wait_for_stderr(
            RECORDER,
            0,
            &format!("] {topic} matched 1 writer(s)"),
            Duration::from_secs(60),
        )?;
    }
    Ok(())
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
fn a_recorder_stopped_for_a_while_in_lockstep_loses_no_step_of_either_stream() -> Outcome {
    let steps = 20_000usize;
    let mut nodes = launcher()?;
    let dir = std::env::temp_dir().join(format!(
        "dds-paused-recorder-{}-{}",
        std::process::id(),
        nodes.domain_id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("flight.mcap");
    let clock = watch_clock(nodes.domain_id());
    nodes.spawn_with_env(
        RECORDER,
        &["--ros-args", "-p", &format!("output:={}", file.display())],
        &STOPPED_NODE_ENV,
    )?;
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", &format!("duration_s:={}", steps as f64 / 1000.0)],
    )?;
    nodes.spawn(CONTROLLER, &["--ros-args", "-p", "controller_type:=pid"])?;
    // The recorder matched with the plant and the controller before the first
    // step, which waits for the first reference (the controller answers
    // nothing before it has one); the reference node's writer keeps its window
    // for a reader that matches it late. A recorder stopped before the plant's
    // odometry writer knows it could not hold the plant up, so the flight
    // starts once the writer's side has both readers too (the controller's and
    // the recorder's), not after a fixed settle time.
    wait_for_recorder_matches(&mut nodes, &["/odom", "/command", "/status", "/tf", "/clock"])?;
    nodes.wait_for_stderr(PLANT, 0, "odom matched 2 reader(s)", Duration::from_secs(60))?;
    nodes.spawn(REFERENCE, &[])?;
    let started = std::time::Instant::now();
    while clock.lock().expect("clock lock").is_none_or(|(t, _)| t < 0.5) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the flight never reached 0.5 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    nodes.signal(RECORDER, 0, "STOP")?;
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
    nodes.signal(RECORDER, 0, "CONT")?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(300))?;
    let report = plant.report()?;
    let Finished {
        stdout,
        stderr: plant_log,
        ..
    } = plant;
    let Finished {
        stdout: reference_out,
        stderr: reference_log,
        ..
    } = nodes.end(REFERENCE, Duration::from_secs(20))?;
    // The recorder has had every sample once the plant ended (the lock-step
    // plant waits for it); give its writer thread a moment to catch up.
    std::thread::sleep(Duration::from_secs(2));
    nodes.signal(RECORDER, 0, "INT")?;
    let Finished {
        stdout: recorder_out,
        stderr: recorder_log,
        ..
    } = nodes.wait_for(RECORDER, Duration::from_secs(60))?;
    let logs = format!(
        "held at {held_at_s} s\nplant:\n{stdout}{plant_log}\nreference:\n{reference_out}{reference_log}\n\
         recorder:\n{recorder_out}{recorder_log}"
    );
    println!("held at {held_at_s} s; {}", reference_out.trim());
    assert_flew_all(&report, steps, &logs);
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
    Ok(())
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
fn a_reader_of_reference_that_stops_holds_up_neither_the_flight_nor_the_law() -> Outcome {
    let kind = ControllerKind::IntegralBackstepping;
    let mut nodes = launcher()?;
    let dir = std::env::temp_dir().join(format!(
        "dds-stopped-reader-{}-{}",
        std::process::id(),
        nodes.domain_id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let output = format!("output:={}", dir.join("flight.mcap").display());
    nodes.spawn_with_env(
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
        &STOPPED_NODE_ENV,
    )?;
    nodes.spawn(REFERENCE, &[])?;
    let out_arg = format!("output_dir:={}", dir.display());
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", &out_arg, "-p", &format!("run_label:={kind}")],
    )?;
    // The recorder reads the references before the first step (the flight
    // waits for the controller): its reader has matched the writer, and the
    // writer both readers, the recorder's and the plant's (a fixed 3 s for the
    // writer's side were once not enough under load: the writer never knew
    // the stopped reader, and its window never filled).
    wait_for_recorder_matches(&mut nodes, &["/reference"])?;
    nodes.wait_for_stderr(REFERENCE, 0, "reference matched 2 reader(s)", Duration::from_secs(60))?;
    // The recorder stops before the flight can start (it waits for the
    // controller), so it holds back every reference of the 60 s flight: the
    // writer's window (32,768) fills after about 33 s of it, whatever the load.
    // (Stopped once a probe saw the flight at 0.5 s, as before, a late probe
    // on a loaded machine stopped it so late that the window never filled:
    // `reference writer replacements 0`.)
    nodes.signal(RECORDER, 0, "STOP")?;
    // A reference wait as long as a loaded machine may need (the new writer's
    // matches): the verdict on timing is why the writer was replaced.
    spawn_waiting_controller(&mut nodes, kind, &[])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(600))?;
    let report = plant.report()?;
    nodes.signal(RECORDER, 0, "CONT")?;
    let Ended {
        controller_log,
        reference_out,
        reference_log,
        logs,
    } = end_controller_and_reference(&mut nodes, &plant.stdout, &plant.stderr)?;
    assert_flew_all(&report, 60000, &logs);
    assert_eq!(report.summary.steps_without_reference, 0, "{logs}");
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
    Ok(())
}
