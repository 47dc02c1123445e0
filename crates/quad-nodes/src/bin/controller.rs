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
use tokio::sync::mpsc::UnboundedReceiver;

use quad_control::{ControllerGains, ControllerKind};
use quad_msgs::{ControllerStatus, Odometry, PoseStamped, RotorCommand, TrajectoryReference};
use quad_node_core::controller::{ControllerConfig, ControllerCore, LawChange, Output};
use quad_nodes::{declarations, log_notice, scenario_from_setup, usage, REFERENCE_DEPTH};
use ros2_edge::health::{self, DdsThreadsStopped};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::{ParameterValue, Publisher, Subscription};
use ros2_edge::session::{ParameterChange, Session, SharedParameters};
use ros2_edge::{log, qos, shutdown_signal, NodeSetup, ParameterSet};

const ABOUT: &str = "controller: flies the plant with pid, backstepping or integral_backstepping";
const TOPICS: &str = "subscribes odom (nav_msgs/Odometry), reference (quadrotor_msgs/TrajectoryReference),\n        \
                      setpoint (geometry_msgs/PoseStamped, frame odom: position and yaw; best effort, so any\n        \
                      publisher matches); publishes command (quadrotor_msgs/RotorCommand), status\n        \
                      (quadrotor_msgs/ControllerStatus).";

#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("controller: error: {e:#}");
        std::process::exit(1);
    }
}

/// The session's endpoints.
struct Endpoints {
    command: Publisher<RotorCommand>,
    status: Publisher<ControllerStatus>,
    odometry: Subscription<Odometry>,
    reference: Subscription<TrajectoryReference>,
    setpoint: Subscription<PoseStamped>,
}

impl Endpoints {
    fn open(setup: &NodeSetup, session: &mut Session) -> anyhow::Result<Self> {
        let node = &mut session.node;
        Ok(Self {
            command: setup.publisher(node, "command", qos::reliable())?,
            status: setup.publisher(node, "status", qos::reliable())?,
            odometry: setup.subscription(node, "odom", qos::reliable())?,
            reference: setup.subscription(node, "reference", qos::reliable_with_depth(REFERENCE_DEPTH))?,
            setpoint: setup.subscription(node, "setpoint", qos::reliable().reliability_best_effort())?,
        })
    }
}

async fn run() -> anyhow::Result<()> {
    let setup = NodeSetup::from_command_line("controller", || {
        usage(
            ABOUT,
            &declarations::controller(quad_nodes::DEFAULT_SCENARIO, &quad_sim::Scenario::paper()),
            TOPICS,
        )
    })?;
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let mut parameters = declarations::controller(&scenario_path, &scenario);
    setup.apply_overrides(&mut parameters)?;
    let config = ControllerConfig {
        dt_s: scenario.dt_s,
        odom_timeout_s: parameters.f64("odom_timeout_s")?,
        reference_wait_s: parameters.f64("reference_wait_s")?,
        reference_mode: parameters
            .string("reference_mode")?
            .parse()
            .map_err(anyhow::Error::msg)?,
        setpoint_timeout_s: parameters.f64("setpoint_timeout_s")?,
        status_period_s: parameters.f64("status_period_s")?,
        reconnect_after_s: parameters.f64("reconnect_after_s")?,
    };
    let kind: ControllerKind = parameters.string("controller_type")?.parse()?;
    let mut core = ControllerCore::new(config, kind, parameters.group("gains")?, parameters.group("vehicle")?)
        .context("invalid start-up parameters")?;

    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let (changes_tx, mut changes) = tokio::sync::mpsc::unbounded_channel();
    let mut session = Session::open(&setup, &parameters, Some(changes_tx.clone()))?;
    let mut endpoints = Endpoints::open(&setup, &mut session)?;
    log!(&session.node, LogLevel::Info, &format!("flying {kind}"));

    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let outcome = fly(
            &mut core,
            &session,
            &endpoints,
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
                drop(std::mem::replace(&mut endpoints, fresh_endpoints));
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
    drop(endpoints);
    session.close().await;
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

/// The controller's loop on one session.
async fn fly(
    core: &mut ControllerCore,
    session: &Session,
    endpoints: &Endpoints,
    parameters: &SharedParameters,
    changes: &mut UnboundedReceiver<ParameterChange>,
    shutdown: &mut std::pin::Pin<&mut impl std::future::Future<Output = ()>>,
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
            () = shutdown.as_mut() => return Outcome::Shutdown,
            Some(change) = changes.recv() => match law_change(change, parameters) {
                Ok(change) => core.change_law(change),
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
                Vec::new()
            }
        };
        for output in outputs {
            // A refused sample is a dead reader's doing; the next one goes out.
            match output {
                Output::Command(c) => {
                    let _ = endpoints.command.publish(c);
                }
                Output::Status(s) => {
                    let _ = endpoints.status.publish(s);
                }
                Output::Notice(n) => log_notice(&session.node, &n),
            }
        }
    }
}

/// The typed law change a parameter change makes (the value was validated
/// against its declaration and group before it got here).
fn law_change((name, value): ParameterChange, parameters: &SharedParameters) -> anyhow::Result<LawChange> {
    if name == "controller_type" {
        let ParameterValue::String(kind) = value else {
            anyhow::bail!("controller_type is not a string");
        };
        return Ok(LawChange::Kind(kind.parse()?));
    }
    let set = parameters
        .lock()
        .map_err(|_| anyhow::anyhow!("parameter store poisoned"))?;
    let gains: ControllerGains = ParameterSet::group(&set, "gains")?;
    Ok(LawChange::Gains(Box::new(gains)))
}
