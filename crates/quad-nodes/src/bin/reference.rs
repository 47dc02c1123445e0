//! `reference`: publishes the scenario's trajectory on `reference`
//! (quadrotor_msgs/TrajectoryReference, frame `odom`), driven by `/clock`.
//!
//! For each clock tick at step k it publishes the references of steps up to
//! k + `lookahead_steps`, each stamped with its own step time, so the controller
//! normally holds the reference for an odometry stamp before the odometry arrives
//! (the lock-step loop then never waits on this node). A repeated tick (the
//! lock-step plant waiting) re-sends the window, so a restarted controller gets
//! what it missed; at most once every [`RESEND_EVERY`] for ticks of one step,
//! since a plant waiting on a slow reader repeats its tick every 20 ms or more
//! and each re-send is a whole window (`lookahead_steps` + 1 references) in
//! every reader's queue. An earlier tick (a restarted plant) is always answered.
//!
//! A full writer window (a reader [`REFERENCE_WINDOW`] references behind:
//! slow, stopped, or killed without a goodbye) holds the references back, in
//! order, instead of dropping them, for as long as nobody needs them: while the
//! oldest one held is more than half the lookahead ahead of the newest clock
//! tick (the plant is at most `clock_every_steps` past its last tick, and the
//! lookahead must exceed that). A slow reader of both `odom` and `reference`
//! (the rclpy harness's recorder) fills the plant's smaller odometry window
//! first, so the lock-step plant waits for it, the clock stops with it, and the
//! reader loses nothing. When the flight does move on towards the references held back (a
//! reader of `reference` only, or real time), the writer is replaced and they go
//! out at once: the live controller never waits, and only the reader that
//! stopped acknowledging loses what the old writer held. A reader silent for
//! `LOCKSTEP_DEAD_READER` is replaced in any case. The window a repeated tick re-sends
//! (for a restarted controller) is only offered: what a full window refuses of
//! it is dropped, never held back and never a reason to replace the writer,
//! since every live reader had it the first time.
//!
//! Whenever the number of readers its writer is matched with changes (checked
//! once a second), it says so: `reference matched 2 reader(s)`.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::anyhow;
use futures::StreamExt;

use quad_control::Trajectory;
use quad_msgs::{reference_to_msg, Clock, Time, TrajectoryReference};
use quad_nodes::reference_window::HeldBack;
use quad_nodes::{declarations, scenario_from_setup, usage, LOCKSTEP_DEAD_READER, REFERENCE_DEPTH, REFERENCE_WINDOW};
use ros2_edge::health::{DdsThreadsStopped, Watch};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::session::{Session, SharedParameters};
use ros2_edge::writer::{ResilientPublisher, WhenRefused, REMATCH_WAIT};
use ros2_edge::{log, qos, ShutdownSignal};

const ABOUT: &str = "reference: publishes the scenario's trajectory, driven by /clock";
const TOPICS: &str =
    "subscribes /clock (rosgraph_msgs/Clock); publishes reference (quadrotor_msgs/TrajectoryReference).";

#[tokio::main(flavor = "current_thread")]
async fn main() {
    quad_nodes::exit_on_error("reference", run().await);
}

async fn run() -> anyhow::Result<()> {
    let mut shutdown = ShutdownSignal::listen()?;
    let Some(setup) = quad_nodes::setup_or_help("reference", || {
        usage(ABOUT, &declarations::reference(quad_nodes::DEFAULT_SCENARIO), TOPICS)
    })?
    else {
        return Ok(());
    };
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let mut parameters = declarations::reference(&scenario_path);
    setup.apply_overrides(&mut parameters)?;
    let lookahead = declarations::ReferenceParameters::read(&parameters)?.lookahead_steps;
    // Before the participant exists, so that its threads inherit the policy.
    let scheduling = quad_nodes::realtime_scheduling(&parameters)?;
    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let mut session = Session::open(&setup, &parameters, None)?;
    let node = &mut session.node;
    for (level, note) in scheduling {
        log(node, level, &note);
    }
    // A full window refuses at once (never blocks the loop); the references it
    // refuses are held back here (see the module's documentation).
    let reference_qos = qos::reliable_with_depth(REFERENCE_DEPTH).max_samples(Some(REFERENCE_WINDOW));
    let reference_topic = setup.topic::<TrajectoryReference>(node, "reference", &reference_qos)?;
    let mut reference_pub = ResilientPublisher::new(
        node,
        "reference",
        reference_topic,
        reference_qos,
        WhenRefused::Drop {
            replace_after: LOCKSTEP_DEAD_READER,
        },
    )?
    // Lock-step needs every reference, and real time the next ones.
    .rematching(REMATCH_WAIT);
    let clock_sub = setup.subscription::<Clock>(node, "/clock", qos::reliable())?;
    let node = &mut session.node;
    log!(
        node,
        LogLevel::Info,
        &format!("publishing `{}` ahead of /clock by {lookahead} steps", scenario.name),
    );

    let dt = scenario.dt_s;
    let mut held_back = HeldBack::new(lookahead);
    let mut published_up_to: Option<usize> = None;
    let mut last_tick: Option<usize> = None;
    let mut last_resend: Option<tokio::time::Instant> = None;
    let mut repeats_not_resent = 0u64;
    let mut stopped: Option<DdsThreadsStopped> = None;
    // Said on every change, as the recorder says its writers: whoever needs a
    // reader matched before the flight (a test that stops one) waits on it.
    let mut matched_readers = 0;
    {
        let clock = clock_sub.async_stream();
        tokio::pin!(clock);
        let mut health = Watch::new();
        loop {
            let retry = tokio::time::sleep(RETRY_PERIOD);
            tokio::select! {
                biased;
                () = shutdown.recv() => break,
                () = retry, if !held_back.is_empty() => {
                    if let Err(e) = held_back.send(node, &mut reference_pub) {
                        log!(node, LogLevel::Warn, &format!("publish reference: {e:#}"));
                    }
                }
                _ = health.due() => {
                    // Without its event loop the participant is deaf: stop, loudly,
                    // so whoever runs the node restarts it.
                    if let Err(e) = health.check(node, "publishing on to the peers matched so far") {
                        log!(node, LogLevel::Error, &format!("{e}: stopping"));
                        stopped = Some(e);
                        break;
                    }
                    let now = reference_pub.matched_readers(node);
                    if now != matched_readers {
                        matched_readers = now;
                        log!(node, LogLevel::Info, &format!("reference matched {now} reader(s)"));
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
                    let now = tokio::time::Instant::now();
                    if again
                        && last_tick == Some(k)
                        && last_resend.is_some_and(|at| now.duration_since(at) < RESEND_EVERY)
                    {
                        repeats_not_resent += 1;
                        continue;
                    }
                    if again {
                        last_resend = Some(now);
                        published_up_to = None;
                    }
                    let from = published_up_to.map_or(k, |up_to| (up_to + 1).max(k));
                    last_tick = Some(k);
                    let mut window = Vec::with_capacity(lookahead + 1);
                    for j in from..=k + lookahead {
                        let tj = j as f64 * dt;
                        let stamp = Time::from_seconds(tj).map_err(|e| anyhow!("stamp: {e}"))?;
                        window.push((j, reference_to_msg(stamp, &scenario.trajectory.reference(tj))));
                    }
                    if let Err(e) = held_back.tick(node, &mut reference_pub, k, again, window) {
                        log!(node, LogLevel::Warn, &format!("publish reference: {e:#}"));
                    }
                    published_up_to = Some(published_up_to.map_or(k + lookahead, |p| p.max(k + lookahead)));
                }
            }
        }
    }
    println!(
        "reference: references held back for a full window {} times, reference writer replacements {}, \
         re-sent references refused {}, repeated ticks not re-sent {}, references still held back at the end {}",
        held_back.times_held,
        reference_pub.replacements,
        held_back.resends_refused,
        repeats_not_resent,
        held_back.len()
    );
    drop((reference_pub, clock_sub));
    session.close().await;
    match stopped {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// A repeated tick of the same step re-sends the window at most this often.
const RESEND_EVERY: Duration = Duration::from_millis(250);

/// How often references held back are offered to the writer again.
const RETRY_PERIOD: Duration = Duration::from_millis(5);
