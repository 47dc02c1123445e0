//! `recorder`: writes every topic of its vehicle into an MCAP file, as
//! `ros2 bag record -s mcap` does (ros2msg schemas, CDR; `quad_mcap`), readable
//! by `ros2 bag info`, Foxglove, Python's `mcap-ros2-support` and
//! `quadsim replay`.
//!
//! It records the topics the nodes use, under its namespace (`scenario`, `odom`,
//! `command`, `reference`, `setpoint`, `status`, `flown_path`, `reference_path`,
//! `markers`)
//! and the global `/tf`, `/tf_static` and `/clock`; each can be remapped with
//! `-r`. ros2-client reads typed messages only, so each message is decoded as its
//! type and encoded again: for this project's messages the same bytes. Until the
//! recorder stops (SIGINT or SIGTERM) the file is `.NAME.partial` beside the
//! name asked for; then the summary is written and the file renamed.
//!
//! Whenever the number of writers a topic's reader is matched with changes, the
//! recorder says so (`/odom matched 1 writer(s)`): a recording that misses a
//! stream shows why, and a script (or a test) can start a flight once the
//! streams it wants recorded are matched.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context as _};
use futures::stream::{select_all, StreamExt};

use quad_mcap::Recorder;
use quad_msgs::visualization::MarkerArray;
use quad_msgs::{
    Clock, ControllerStatus, Odometry, Path, PoseStamped, RotorCommand, StringMessage, TFMessage, TrajectoryReference,
};
use quad_nodes::recording::{wall_clock_ns, Taker, Topics};
use quad_nodes::{declarations, usage, REFERENCE_WINDOW};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::session::{Session, SharedParameters};
use ros2_edge::{log, qos, ShutdownSignal};

const ABOUT: &str = "recorder: writes every topic of its vehicle into an MCAP file (ros2 bag's format)";
const TOPICS: &str =
    "subscribes scenario, odom, command, reference, setpoint, status, flown_path, reference_path,\n        \
                      markers, /tf, /tf_static, /clock (each as the nodes publish it); publishes nothing.";

/// Depth of the readers of the per-step streams: four writer windows. A
/// recorder back from a stall (a stopped process, a loaded machine) gets a
/// burst of up to a window of samples it had not acknowledged, while the
/// lock-step plant flies on at full speed as soon as they are acknowledged
/// (rustdds acknowledges on reception, not when the recorder takes them): the
/// backlog keeps growing for a while before the recorder catches up, and a
/// reader that keeps fewer drops the oldest. With 1,000 a recorder stopped
/// until the plant's odometry window was full lost 725 odometry steps; with
/// 8,192, 1,161 to 3,076 (`a_recorder_stopped_for_a_while_in_lockstep_loses_no_step_of_either_stream`).
/// Memory only while behind: about 1 kB a sample.
const STREAM_DEPTH: usize = 4 * ros2_edge::writer::DEFAULT_WINDOW;

#[tokio::main(flavor = "current_thread")]
async fn main() {
    quad_nodes::exit_on_error("recorder", run().await);
}

/// After the stop, how long the recorder waits for a sample it has already
/// received to come out of its readers before it closes the file. The samples
/// a reader holds come out at once; this is only for a recorder starved of CPU.
const DRAIN_IDLE: Duration = Duration::from_millis(200);
/// The longest the recorder goes on taking received samples after the stop
/// (a second Ctrl-C ends it at once).
const DRAIN_LIMIT: Duration = Duration::from_secs(10);

/// How often the recorder looks at its readers' matches.
const MATCH_CHECK_EVERY: Duration = Duration::from_millis(100);

async fn run() -> anyhow::Result<()> {
    let mut shutdown = ShutdownSignal::listen()?;
    let Some(setup) = quad_nodes::setup_or_help("recorder", || usage(ABOUT, &declarations::recorder(), TOPICS))? else {
        return Ok(());
    };
    let mut parameters = declarations::recorder();
    setup.apply_overrides(&mut parameters)?;
    let output = declarations::RecorderParameters::read(&parameters)?.output;
    if output.is_empty() {
        bail!("no output file: give one with --ros-args -p output:=FILE.mcap");
    }
    let output = std::path::PathBuf::from(output);
    let library = format!("quadrotor recorder {}", env!("CARGO_PKG_VERSION"));
    // At start-up, so an unwritable place is said before anything flies.
    let mut recorder = Recorder::create(&output, &library).with_context(|| format!("output {}", output.display()))?;

    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let mut session = Session::open(&setup, &parameters, None)?;
    let node = &mut session.node;
    let mut topics = Topics::new(&setup, &mut recorder);
    // Transient-local readers for the latched topics, so a recorder started after
    // the plant still gets them; best effort for `setpoint`, so it matches every
    // publisher (a reliable reader does not match a best-effort writer).
    topics.add::<StringMessage>(node, quad_mcap::SCENARIO_TOPIC, qos::tf_static())?;
    topics.add::<TFMessage>(node, "/tf_static", qos::tf_static())?;
    topics.add::<Odometry>(node, "odom", qos::reliable_with_depth(STREAM_DEPTH))?;
    topics.add::<RotorCommand>(node, "command", qos::reliable_with_depth(STREAM_DEPTH))?;
    // The reference writer's window is larger than the others' (REFERENCE_WINDOW says why).
    topics.add::<TrajectoryReference>(
        node,
        "reference",
        qos::reliable_with_depth(STREAM_DEPTH.max(REFERENCE_WINDOW)),
    )?;
    topics.add::<PoseStamped>(node, "setpoint", qos::reliable().reliability_best_effort())?;
    topics.add::<ControllerStatus>(node, "status", qos::reliable_with_depth(STREAM_DEPTH))?;
    topics.add::<Path>(node, "flown_path", qos::reliable())?;
    topics.add::<Path>(node, "reference_path", qos::reliable())?;
    topics.add::<MarkerArray>(node, "markers", qos::reliable())?;
    topics.add::<TFMessage>(node, "/tf", qos::reliable_with_depth(STREAM_DEPTH))?;
    topics.add::<Clock>(node, "/clock", qos::reliable_with_depth(STREAM_DEPTH))?;
    let Topics {
        channels,
        streams,
        matches,
        ..
    } = topics;
    let names: Vec<&str> = channels.iter().map(|(_, t)| t.as_str()).collect();
    log!(
        node,
        LogLevel::Info,
        &format!(
            "recording {} into {} (Ctrl-C ends it)",
            names.join(" "),
            output.display()
        )
    );

    let mut taker = Taker {
        recorder: &mut recorder,
        channels: &channels,
        unreadable: 0,
    };
    let mut failed = None;
    let mut drained = 0u64;
    let mut matched = vec![0_usize; matches.len()];
    let mut match_check = tokio::time::interval(MATCH_CHECK_EVERY);
    match_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    {
        let mut all = select_all(streams);
        loop {
            tokio::select! {
                biased;
                () = shutdown.recv() => break,
                // Before the samples, which may always be ready; at most every
                // MATCH_CHECK_EVERY.
                _ = match_check.tick() => {
                    for ((count, before), (_, topic)) in matches.iter().zip(&mut matched).zip(&channels) {
                        let now = count(node);
                        if now != *before {
                            *before = now;
                            log!(node, LogLevel::Info, &format!("{topic} matched {now} writer(s)"));
                        }
                    }
                }
                Some((index, _, item)) = all.next() => {
                    if let Err(e) = taker.take(node, index, item) {
                        failed = Some(e);
                        break;
                    }
                }
            }
        }
        if failed.is_none() {
            // What the readers received before the stop is part of the
            // recording: a recorder behind a lock-step burst (starved of CPU)
            // still holds it. What arrives after the stop is not.
            let stop_ns = wall_clock_ns();
            let limit = tokio::time::sleep(DRAIN_LIMIT);
            let idle = tokio::time::sleep(DRAIN_IDLE);
            tokio::pin!(limit, idle);
            loop {
                tokio::select! {
                    biased;
                    () = shutdown.recv() => break,
                    () = &mut limit => {
                        log!(node, LogLevel::Warn, &format!(
                            "still taking samples received before the stop after {} s: closing the file without the rest",
                            DRAIN_LIMIT.as_secs()
                        ));
                        break;
                    }
                    () = &mut idle => break,
                    Some((index, received_ns, item)) = all.next() => {
                        if received_ns.is_some_and(|ns| ns > stop_ns) {
                            continue;
                        }
                        idle.as_mut().reset(tokio::time::Instant::now() + DRAIN_IDLE);
                        drained += 1;
                        if let Err(e) = taker.take(node, index, item) {
                            failed = Some(e);
                            break;
                        }
                    }
                    else => break,
                }
            }
        }
    }
    let unreadable = taker.unreadable;
    session.close().await;
    if let Some(e) = failed {
        recorder.abandon();
        return Err(e);
    }
    let summary = recorder.finish()?;
    let counts: Vec<String> = summary
        .messages
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(t, n)| format!("{t} {n}"))
        .collect();
    println!(
        "recorder: wrote {}: {}; {unreadable} unreadable samples; {drained} taken after the stop (received before it)",
        summary.path.display(),
        if counts.is_empty() {
            "no messages".to_owned()
        } else {
            counts.join(", ")
        }
    );
    Ok(())
}
