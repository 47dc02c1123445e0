//! `reference`: publishes the scenario's trajectory on `reference`
//! (quadrotor_msgs/TrajectoryReference, frame `odom`), driven by `/clock`.
//!
//! For each clock tick at step k it publishes the references of steps up to
//! k + `lookahead_steps`, each stamped with its own step time, so the controller
//! normally holds the reference for an odometry stamp before the odometry arrives
//! (the lock-step loop then never waits on this node). A repeated tick (the
//! lock-step plant waiting) re-sends the window, so a restarted controller gets
//! what it missed.

use std::time::Duration;

use anyhow::anyhow;
use futures::StreamExt;
use ros2_client::log::LogLevel;
use ros2_client::ParameterValue;

use quad_control::Trajectory;
use quad_msgs::{reference_to_msg, Clock, Time, TrajectoryReference};
use quad_nodes::common::{log, resolve_parameters, scenario_from_setup, startup_only};
use quad_nodes::dds_health::{self, DdsThreadsStopped};
use quad_nodes::writer::{ResilientPublisher, WhenRefused};
use quad_nodes::{data_qos, shutdown_signal, NodeSetup};

const USAGE: &str = "reference: publishes the scenario's trajectory, driven by /clock

USAGE: reference [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r __ns:=/NS] [-r __node:=NAME] [-r FROM:=TO]...]

Parameters (start-up only):
  scenario_file     string   scenario YAML (default config/scenarios/paper.yaml)
  lookahead_steps   integer  publish this many steps ahead of /clock (default 100; keep it above the plant's clock_every_steps)

Topics: subscribes /clock (rosgraph_msgs/Clock); publishes reference (quadrotor_msgs/TrajectoryReference).
        Relative names follow the namespace (-r __ns:=/uav1); -r odom:=/uav1/state renames one
        (rcl's rules: first match wins, an optional `node:` prefix limits a rule to one node).
Environment: ROS_DOMAIN_ID selects the DDS domain.";

#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("reference: error: {e:#}");
        std::process::exit(1);
    }
}

async fn run() -> anyhow::Result<()> {
    let setup = NodeSetup::from_command_line("reference", USAGE)?;
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let declared = [
        ("scenario_file".to_owned(), ParameterValue::String(scenario_path)),
        ("lookahead_steps".to_owned(), ParameterValue::Integer(100)),
    ]
    .into_iter()
    .collect();
    let values = resolve_parameters(&setup, declared)?;
    let lookahead = match values.get("lookahead_steps") {
        Some(ParameterValue::Integer(n)) if (0..=1000).contains(n) => *n as usize,
        other => anyhow::bail!("lookahead_steps must be an integer in 0..=1000, got {other:?}"),
    };
    let started = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (_context, mut node) =
        setup.create_node(&values, Some(startup_only(started.clone(), "read at start-up")), None)?;
    started.store(true, std::sync::atomic::Ordering::SeqCst);
    let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
    let spin_task = tokio::spawn(spinner.spin());
    // A controller killed without a goodbye, or cut off, stays matched and fills
    // the reliable window after 8,192 references (8 s in real time); waiting for
    // it would starve the live controller (and used to hold this node up by
    // 100 ms a reference), so a refused reference is dropped and the writer
    // replaced (see quad_nodes::writer). A dropped reference is re-sent when the
    // lock-step plant repeats its tick; in real time the next ones supersede it.
    let reference_topic = setup.topic::<TrajectoryReference>(&node, "reference")?;
    let mut reference_pub = ResilientPublisher::new(
        &mut node,
        "reference",
        reference_topic,
        quad_nodes::deep_qos(quad_nodes::REFERENCE_DEPTH),
        WhenRefused::Drop {
            replace_after: Duration::from_millis(100),
        },
    )?;
    let clock_sub = node
        .create_subscription::<Clock>(
            &setup.topic_of_type(&node, "/clock", "rosgraph_msgs", "Clock")?,
            Some(data_qos()),
        )
        .map_err(|e| anyhow!("clock subscription: {e:?}"))?;
    log(
        &node,
        LogLevel::Info,
        &format!("publishing `{}` ahead of /clock by {lookahead} steps", scenario.name),
    );

    let dt = scenario.dt_s;
    let mut published_up_to: Option<usize> = None;
    let mut last_tick: Option<usize> = None;
    let mut stopped: Option<DdsThreadsStopped> = None;
    {
        let shutdown = shutdown_signal();
        tokio::pin!(shutdown);
        let clock = clock_sub.async_stream();
        tokio::pin!(clock);
        let mut health = dds_health::Watch::new();
        loop {
            tokio::select! {
                biased;
                () = &mut shutdown => break,
                _ = health.due() => {
                    // Without its event loop the participant is deaf: stop, loudly,
                    // so whoever runs the node restarts it.
                    if let Err(e) = health.check(&node, "publishing on to the peers matched so far") {
                        log(&node, LogLevel::Error, &format!("{e}: stopping"));
                        stopped = Some(e);
                        break;
                    }
                }
                Some(received) = clock.next() => {
                    let Ok((tick, _)) = received else { continue };
                    let t = tick.clock.as_seconds();
                    if !(t.is_finite() && t >= 0.0) {
                        continue;
                    }
                    let k = (t / dt).round() as usize;
                    // A repeated or earlier tick: the plant is waiting or restarted; re-send
                    // the whole window and start counting from it again. A new tick: only
                    // the steps not sent yet (the window `k..=k + lookahead` minus what
                    // earlier ticks covered), so each reference goes out once in a steady
                    // flight.
                    let again = last_tick.is_some_and(|prev| k <= prev);
                    if again {
                        published_up_to = None;
                    }
                    let from = published_up_to.map_or(k, |up_to| (up_to + 1).max(k));
                    last_tick = Some(k);
                    for j in from..=k + lookahead {
                        let tj = j as f64 * dt;
                        let stamp = Time::from_seconds(tj).map_err(|e| anyhow!("stamp: {e}"))?;
                        let msg = reference_to_msg(stamp, &scenario.trajectory.reference(tj));
                        if let Err(e) = reference_pub.publish(&mut node, msg) {
                            log(&node, LogLevel::Warn, &format!("publish reference: {e:#}"));
                        }
                    }
                    published_up_to = Some(published_up_to.map_or(k + lookahead, |p| p.max(k + lookahead)));
                }
            }
        }
    }
    println!(
        "reference: dropped references {}, reference writer replacements {}",
        reference_pub.dropped, reference_pub.replacements
    );
    drop((reference_pub, clock_sub));
    node.stop_spinner();
    let _ = tokio::time::timeout(Duration::from_secs(2), spin_task).await;
    match stopped {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}
