//! `reference`: publishes the scenario's trajectory on `reference`
//! (quadrotor_msgs/TrajectoryReference, frame `odom`), driven by `/clock`.
//!
//! For each clock tick at step k it publishes the references of steps up to
//! k + `lookahead_steps`, each stamped with its own step time, so the controller
//! normally holds the reference for an odometry stamp before the odometry arrives
//! (the lock-step loop then never waits on this node). A repeated tick (the
//! lock-step plant waiting) re-sends the window, so a restarted controller gets
//! what it missed.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::anyhow;
use futures::StreamExt;

use quad_control::Trajectory;
use quad_msgs::{reference_to_msg, Clock, Time, TrajectoryReference};
use quad_nodes::{declarations, scenario_from_setup, usage, REFERENCE_DEPTH};
use ros2_edge::health::{DdsThreadsStopped, Watch};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::session::{Session, SharedParameters};
use ros2_edge::writer::{ResilientPublisher, WhenRefused};
use ros2_edge::{log, qos, shutdown_signal, NodeSetup};

const ABOUT: &str = "reference: publishes the scenario's trajectory, driven by /clock";
const TOPICS: &str =
    "subscribes /clock (rosgraph_msgs/Clock); publishes reference (quadrotor_msgs/TrajectoryReference).";

#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("reference: error: {e:#}");
        std::process::exit(1);
    }
}

async fn run() -> anyhow::Result<()> {
    let setup = NodeSetup::from_command_line("reference", || {
        usage(ABOUT, &declarations::reference(quad_nodes::DEFAULT_SCENARIO), TOPICS)
    })?;
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let mut parameters = declarations::reference(&scenario_path);
    setup.apply_overrides(&mut parameters)?;
    let lookahead = usize::try_from(parameters.i64("lookahead_steps")?)?;
    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let mut session = Session::open(&setup, &parameters, None)?;
    let node = &mut session.node;
    // A controller killed without a goodbye, or cut off, stays matched and fills
    // the reliable window after 8,192 references (8 s in real time); waiting for
    // it would starve the live controller, so a refused reference is dropped and
    // the writer replaced (ros2_edge::writer). A dropped reference is re-sent when
    // the lock-step plant repeats its tick; in real time the next ones supersede it.
    let reference_qos = qos::reliable_with_depth(REFERENCE_DEPTH);
    let reference_topic = setup.topic::<TrajectoryReference>(node, "reference", &reference_qos)?;
    let mut reference_pub = ResilientPublisher::new(
        node,
        "reference",
        reference_topic,
        reference_qos,
        WhenRefused::Drop {
            replace_after: Duration::from_millis(100),
        },
    )?;
    let clock_sub = setup.subscription::<Clock>(node, "/clock", qos::reliable())?;
    let node = &mut session.node;
    log!(
        node,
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
        let mut health = Watch::new();
        loop {
            tokio::select! {
                biased;
                () = &mut shutdown => break,
                _ = health.due() => {
                    // Without its event loop the participant is deaf: stop, loudly,
                    // so whoever runs the node restarts it.
                    if let Err(e) = health.check(node, "publishing on to the peers matched so far") {
                        log!(node, LogLevel::Error, &format!("{e}: stopping"));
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
                        if let Err(e) = reference_pub.publish(node, msg) {
                            log!(node, LogLevel::Warn, &format!("publish reference: {e:#}"));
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
    session.close().await;
    match stopped {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}
