//! `controller`: flies the plant with pid, backstepping or integral backstepping.
//!
//! Subscribes `odom` and `reference`, publishes `command` and `status`; what it
//! answers and when is `quad_node_core::controller`. This binary only moves
//! messages between DDS and that core, applies live parameter changes, and
//! re-creates its DDS session when the core says so (or when rustdds's own
//! threads have stopped).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures::StreamExt;
use tokio::sync::mpsc::Receiver;

use quad_control::{ControllerGains, ControllerKind};
use quad_node_core::controller::{ControllerConfig, ControllerCore, LawChange, Output};
use quad_nodes::controller_endpoints::{Delivery, Endpoints};
use quad_nodes::declarations::{self, ControllerParameters};
use quad_nodes::{log_notice, scenario_from_setup, usage};
use ros2_edge::health::{self, DdsThreadsStopped};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::session::{other_writers, ParameterChange, Session, SharedParameters};
use ros2_edge::{log, ShutdownSignal};

const ABOUT: &str = "controller: flies the plant with pid, backstepping or integral_backstepping";
const TOPICS: &str = "subscribes odom (nav_msgs/Odometry), reference (quadrotor_msgs/TrajectoryReference),\n        \
                      setpoint (geometry_msgs/PoseStamped, frame odom: position and yaw; best effort, so any\n        \
                      publisher matches); publishes command (quadrotor_msgs/RotorCommand), status\n        \
                      (quadrotor_msgs/ControllerStatus).";

#[tokio::main(flavor = "current_thread")]
async fn main() {
    quad_nodes::exit_on_error("controller", run().await);
}

async fn run() -> anyhow::Result<()> {
    let mut shutdown = ShutdownSignal::listen()?;
    let Some(setup) = quad_nodes::setup_or_help("controller", || {
        usage(
            ABOUT,
            &declarations::controller(quad_nodes::DEFAULT_SCENARIO, &quad_sim::Scenario::paper()),
            TOPICS,
        )
    })?
    else {
        return Ok(());
    };
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let mut parameters = declarations::controller(&scenario_path, &scenario);
    setup.apply_overrides(&mut parameters)?;
    let settings = ControllerParameters::read(&parameters)?;
    let config = ControllerConfig {
        dt_s: scenario.dt_s,
        // As quad_sim::run_loop: the hold times the step.
        control_dt_s: scenario.control_hold_steps() as f64 * scenario.dt_s,
        odom_timeout_s: settings.odom_timeout_s,
        reference_wait_s: settings.reference_wait_s,
        reference_mode: settings.reference_mode,
        setpoint_timeout_s: settings.setpoint_timeout_s,
        status_period_s: settings.status_period_s,
        reconnect_after_s: settings.reconnect_after_s,
        metrics: scenario.metrics.clone(),
    };
    let kind = settings.controller_type;
    let mut core =
        ControllerCore::new(config, kind, settings.gains, settings.vehicle).context("invalid start-up parameters")?;

    // Before the participant exists, so that its threads inherit the policy.
    let scheduling = quad_nodes::realtime_scheduling(&parameters)?;
    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let (changes_tx, mut changes) = ros2_edge::session::parameter_changes();
    let mut session = Session::open(&setup, &parameters, Some(changes_tx.clone()))?;
    for (level, note) in scheduling {
        log(&session.node, level, &note);
    }
    let mut endpoints = Endpoints::open(&setup, &mut session)?;
    log!(&session.node, LogLevel::Info, &format!("flying {kind}"));

    let mut delivery = Delivery::default();
    let command_topic = setup.topic_name("command")?.to_string();
    loop {
        let outcome = fly(
            &command_topic,
            &mut core,
            &mut session,
            &mut endpoints,
            &parameters,
            &mut changes,
            &mut shutdown,
        )
        .await;
        let why = match outcome {
            Outcome::Shutdown => break,
            Outcome::Reconnect => None,
            Outcome::Repair(stopped) => Some(stopped),
        };
        // Odometry stale for long after having flown, or a participant whose
        // threads have stopped: a new participant, with the parameters as they
        // are now (live changes included); the law, its integrators and the
        // counters stay as they are.
        let now = Instant::now();
        let stale_s = core.odometry_age(now).map_or(0.0, |d| d.as_secs_f64());
        let reconnection = core.reconnect_attempted(now).clone();
        let opened = Session::open(&setup, &parameters, Some(changes_tx.clone())).and_then(|mut fresh| {
            let fresh_endpoints = Endpoints::open(&setup, &mut fresh)?;
            Ok((fresh, fresh_endpoints))
        });
        match opened {
            Ok((fresh, fresh_endpoints)) => {
                delivery.add(&std::mem::replace(&mut endpoints, fresh_endpoints));
                std::mem::replace(&mut session, fresh).close().await;
                let message = match why {
                    Some(stopped) => format!("{stopped}: re-created the DDS participant (#{})", reconnection.total()),
                    None => format!(
                        "no odometry for {stale_s:.1} s: re-created the DDS participant (#{}; next attempt after {} s)",
                        reconnection.total(),
                        reconnection.delay_s()
                    ),
                };
                log!(&session.node, LogLevel::Warn, &message);
            }
            Err(e) => log!(
                &session.node,
                LogLevel::Error,
                &format!(
                    "cannot re-create the DDS participant: {e:#}; next attempt after {} s",
                    reconnection.delay_s()
                ),
            ),
        }
    }
    delivery.add(&endpoints);
    drop(endpoints);
    session.close().await;
    println!(
        "controller: dropped commands {}, command writer replacements {}, dropped status {}, status writer \
         replacements {}",
        delivery.dropped_commands,
        delivery.command_writer_replacements,
        delivery.dropped_status,
        delivery.status_writer_replacements
    );
    Ok(())
}

/// Why [`fly`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Shutdown,
    /// The core asks for a new participant (odometry stale for long).
    Reconnect,
    /// The participant's own threads have stopped.
    Repair(DdsThreadsStopped),
}

/// The controller's loop on one session (`command_topic`: its command topic as
/// remapped, for the count of other writers).
async fn fly(
    command_topic: &str,
    core: &mut ControllerCore,
    session: &mut Session,
    endpoints: &mut Endpoints,
    parameters: &SharedParameters,
    changes: &mut Receiver<ParameterChange>,
    shutdown: &mut ShutdownSignal,
) -> Outcome {
    let odometry = endpoints.odometry.async_stream();
    tokio::pin!(odometry);
    let references = endpoints.reference.async_stream();
    tokio::pin!(references);
    let setpoints = endpoints.setpoint.async_stream();
    tokio::pin!(setpoints);
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut health_check = tokio::time::interval(health::CHECK_PERIOD);
    health_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        let outputs = tokio::select! {
            biased;
            () = shutdown.recv() => return Outcome::Shutdown,
            Some(_) = changes.recv() => match live_law(parameters) {
                // Each is nothing when it is the law already flying.
                Ok((kind, gains)) => {
                    let mut outputs = core.change_law(LawChange::Kind(kind));
                    outputs.extend(core.change_law(LawChange::Gains(Box::new(gains))));
                    outputs
                }
                Err(e) => {
                    log!(&session.node, LogLevel::Error, &format!("accepted a parameter but cannot apply it: {e:#}"));
                    Vec::new()
                }
            },
            Some(received) = odometry.next() => match received {
                Ok((odom, _)) => core.on_odometry(&odom, Instant::now()),
                Err(_) => Vec::new(),
            },
            Some(received) = references.next() => match received {
                Ok((reference, _)) => core.on_reference(&reference, Instant::now()),
                Err(_) => Vec::new(),
            },
            Some(received) = setpoints.next() => match received {
                Ok((setpoint, _)) => core.on_setpoint(&setpoint, Instant::now()),
                Err(_) => Vec::new(),
            },
            _ = tick.tick() => {
                let now = Instant::now();
                if core.reconnect_due(now) {
                    return Outcome::Reconnect;
                }
                core.on_tick(now)
            }
            _ = health_check.tick() => {
                if let Err(stopped) = health::check() {
                    return Outcome::Repair(stopped);
                }
                let others = other_writers(&session.participant(), command_topic);
                core.on_other_command_writers(u32::try_from(others).unwrap_or(u32::MAX))
            }
        };
        for output in outputs {
            let published = match output {
                Output::Command(c) => endpoints.command.publish(&mut session.node, c),
                Output::Status(s) => endpoints.status.publish(&mut session.node, s),
                Output::Notice(n) => {
                    log_notice(&session.node, &n);
                    Ok(())
                }
            };
            // Not a full window (that is dropped and counted): DDS itself failed,
            // or no replacement writer could be made; the participant is repaired.
            if let Err(e) = published {
                log(&session.node, LogLevel::Error, &format!("{e:#}"));
                return Outcome::Reconnect;
            }
        }
    }
}

/// The law the live parameters ask for now: a change is applied to them
/// (validated against its declaration and group) before it is sent here.
fn live_law(parameters: &SharedParameters) -> anyhow::Result<(ControllerKind, ControllerGains)> {
    let set = parameters
        .lock()
        .map_err(|_| anyhow::anyhow!("parameter store poisoned"))?;
    let settings = ControllerParameters::read(&set)?;
    Ok((settings.controller_type, settings.gains))
}
