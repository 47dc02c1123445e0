//! `controller`: flies the plant with PID, backstepping or integral backstepping.
//!
//! Subscribes `odom` (nav_msgs/Odometry) and `reference`
//! (quadrotor_msgs/TrajectoryReference); publishes `command`
//! (quadrotor_msgs/RotorCommand) and `status` (quadrotor_msgs/ControllerStatus).
//!
//! Each odometry message is answered by one command stamped with the odometry's
//! stamp, computed with the reference of the same stamp (the `reference` node
//! publishes ahead, so it is normally there; otherwise the controller waits up to
//! `reference_wait_s` and then uses the newest earlier reference, with a warning). A repeated
//! odometry (the lock-step plant re-sending while it waits) is answered with the
//! same command again, never computed twice.
//!
//! Parameters `controller_type` and `gains.*` can be set live through the standard
//! parameter services; a change is validated first (invalid values are refused
//! with a reason and change nothing) and applied between two steps, handing the
//! integrators over so the switch is bumpless.
//!
//! Re-connection: when the odometry has been stale for `reconnect_after_s` (wall
//! time) after having flown, the controller re-creates its DDS participant, node,
//! writers and subscriptions (rustdds joins multicast groups only on the
//! interfaces present at start-up, so a host whose interface went and came back
//! hears nothing otherwise), keeping its control law, gains and live parameter
//! changes; the delay doubles at each attempt that brings no odometry (up to
//! 60 s) and is reset when odometry returns.
//!
//! Failsafe: when no valid odometry has arrived for `odom_timeout_s` (wall time),
//! the controller cannot close the loop, so it commands all four rotors at hover
//! thrust with zero moments (level, no attitude or position correction: the least
//! harmful blind output), every 10 ms, with `status.failsafe_active`. When
//! odometry returns, it restarts its law from the current state, unless the
//! plant's time stood still meanwhile (the odometry continues within a few steps
//! of the last one answered: a lock-step plant that waited on a slow reader, a
//! paused plant): then the vehicle flew only on our commands and the law goes on.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use futures::StreamExt;
use nalgebra::Vector3;
use ros2_client::log::LogLevel;
use ros2_client::{Node, ParameterValue, Publisher};

use quad_control::{build_controller, Controller, ControllerGains, ControllerKind, FlightState, Reference};
use quad_model::{Mixer, VehicleParams, Wrench};
use quad_msgs::{
    flight_state_from_odometry, reference_from_msg, rotor_command_from_output, status_to_msg, ControllerStatus, Header,
    Odometry, ReferenceLimits, RotorCommand, StateLimits, StatusCounters, Time, TrajectoryReference,
};
use quad_nodes::common::{get_f64, get_string, get_struct, log, resolve_parameters, scenario_from_setup};
use quad_nodes::dds_health::{self, DdsThreadsStopped};
use quad_nodes::{data_qos, params, shutdown_signal, NodeSetup};

const USAGE: &str = "controller: flies the plant with pid, backstepping or integral_backstepping

USAGE: controller [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r __ns:=/NS] [-r __node:=NAME] [-r FROM:=TO]...]

Parameters:
  controller_type    string  pid | backstepping | integral_backstepping (default backstepping); live
  gains.*                    all gains (default: the scenario's gains file); live
  scenario_file      string  scenario YAML (start-up only; default config/scenarios/paper.yaml)
  vehicle.*                  the nominal vehicle model (start-up only; default: the scenario's)
  odom_timeout_s     double  odometry age (wall s) that triggers the failsafe (default 0.5)
  reference_wait_s   double  how long to wait (wall s) for the reference of an odometry's stamp before using the newest earlier one (default 0.5)
  status_period_s    double  simulated seconds between status messages (default 0.02)
  reconnect_after_s  double  once it has flown: odometry age (wall s) after which the DDS participant is
                             re-created (a host whose network interface went and came back never
                             receives multicast again otherwise); the delay doubles at each attempt
                             that brings no odometry, up to 60 s, and is reset when odometry returns;
                             the control law, its gains and live parameter changes are kept
                             (default 4, 0 = never; start-up only). Whatever this says, the
                             participant is re-created at once when its rustdds threads have stopped
                             (rustdds 0.15 ends them when the process is stopped and continued, or a
                             debugger attaches)

Topics: subscribes odom, reference; publishes command, status.
        Relative names follow the namespace (-r __ns:=/uav1); -r odom:=/uav1/state renames one
        (rcl's rules: first match wins, an optional `node:` prefix limits a rule to one node).
Environment: ROS_DOMAIN_ID selects the DDS domain.";

/// A parameter change, forwarded from the parameter services to the loop.
type ParamChange = (String, ParameterValue);

fn validate_change(
    shadow: &Mutex<BTreeMap<String, ParameterValue>>,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    if name == "controller_type" {
        return match value {
            ParameterValue::String(s) => s.parse::<ControllerKind>().map(|_| ()).map_err(|e| e.to_string()),
            _ => Err("controller_type must be a string".into()),
        };
    }
    if name.starts_with("gains.") {
        let mut trial = shadow
            .lock()
            .map_err(|_| "parameter store poisoned".to_owned())?
            .clone();
        let Some(current) = trial.get(name).cloned() else {
            return Err(format!("no such gain `{name}`"));
        };
        let coerced = params::coerce(name, &current, value.clone()).map_err(|e| e.to_string())?;
        if let (ParameterValue::DoubleArray(old), ParameterValue::DoubleArray(new)) = (&current, &coerced) {
            if old.len() != new.len() {
                return Err(format!("`{name}` needs {} values, got {}", old.len(), new.len()));
            }
        }
        trial.insert(name.to_owned(), coerced);
        let gains: ControllerGains = params::unflatten("gains", &trial).map_err(|e| e.to_string())?;
        return gains.validate().map_err(|e| format!("gains.{e}"));
    }
    Err(format!("`{name}` cannot change at run time: it is read at start-up"))
}

/// One DDS participant with the controller's node and writers. Re-created whole
/// when the odometry has been stale for long (see [`Reconnection`]).
struct Session {
    node: Node,
    command_pub: Publisher<RotorCommand>,
    status_pub: Publisher<ControllerStatus>,
    spin_task: tokio::task::JoinHandle<()>,
    announcer: Option<tokio::task::AbortHandle>,
    // Last, so the participant goes after everything made from it.
    _context: ros2_client::Context,
}

/// The subscriptions of a [`Session`], apart, because the loop's streams borrow
/// them while the loop changes the [`ControllerNode`].
struct Inputs {
    odom_sub: ros2_client::Subscription<Odometry>,
    reference_sub: ros2_client::Subscription<TrajectoryReference>,
}

impl Session {
    fn open(
        setup: &NodeSetup,
        parameters: &BTreeMap<String, ParameterValue>,
        validator: Box<quad_nodes::ParameterFunc>,
        set_action: Box<quad_nodes::ParameterFunc>,
    ) -> anyhow::Result<(Self, Inputs)> {
        let (context, mut node, announcer) =
            setup.create_node_session(parameters, Some(validator), Some(set_action))?;
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        let spin_task = tokio::spawn(async move {
            let _ = spinner.spin().await;
        });
        let command_pub = node
            .create_publisher::<RotorCommand>(&setup.topic::<RotorCommand>(&node, "command")?, Some(data_qos()))
            .map_err(|e| anyhow!("command publisher: {e:?}"))?;
        let status_pub = node
            .create_publisher::<ControllerStatus>(&setup.topic::<ControllerStatus>(&node, "status")?, Some(data_qos()))
            .map_err(|e| anyhow!("status publisher: {e:?}"))?;
        let odom_sub = node
            .create_subscription::<Odometry>(&setup.topic::<Odometry>(&node, "odom")?, Some(data_qos()))
            .map_err(|e| anyhow!("odom subscription: {e:?}"))?;
        let reference_sub = node
            .create_subscription::<TrajectoryReference>(
                &setup.topic::<TrajectoryReference>(&node, "reference")?,
                Some(quad_nodes::deep_qos(quad_nodes::REFERENCE_DEPTH)),
            )
            .map_err(|e| anyhow!("reference subscription: {e:?}"))?;
        let session = Self {
            node,
            command_pub,
            status_pub,
            spin_task,
            announcer,
            _context: context,
        };
        Ok((
            session,
            Inputs {
                odom_sub,
                reference_sub,
            },
        ))
    }

    async fn close(mut self) {
        if let Some(a) = &self.announcer {
            a.abort();
        }
        self.node.stop_spinner();
        let _ = tokio::time::timeout(Duration::from_secs(2), &mut self.spin_task).await;
    }
}

/// When the controller re-creates its DDS participant.
///
/// rustdds joins its multicast groups on the interfaces present when the
/// participant starts; a host whose interface goes and comes back (a link flap,
/// `docker network disconnect` and `connect`) never receives the plant's
/// multicast odometry again (docs/docker.md, finding 2). A new participant joins
/// them again. Only after having flown (a controller started before the plant
/// waits as long as it takes), and with a delay that doubles at each attempt that
/// brings no odometry, up to [`RECONNECT_DELAY_CAP_S`], so a controller whose
/// plant has simply ended does not churn.
struct Reconnection {
    /// `reconnect_after_s`; 0 = never.
    after_s: f64,
    delay_s: f64,
    last_attempt: Option<Instant>,
    attempts_without_odometry: u32,
    total: u32,
}

/// The longest wait between two re-connections, s.
const RECONNECT_DELAY_CAP_S: f64 = 60.0;

impl Reconnection {
    fn due(&self, last_odom_wall: Option<Instant>) -> bool {
        let Some(last_odom) = last_odom_wall else { return false };
        if self.after_s <= 0.0 {
            return false;
        }
        let since = self.last_attempt.map_or(last_odom, |t| t.max(last_odom));
        since.elapsed().as_secs_f64() > self.delay_s
    }

    fn attempted(&mut self) {
        self.last_attempt = Some(Instant::now());
        self.attempts_without_odometry += 1;
        self.total += 1;
        self.delay_s = (self.delay_s * 2.0).min(RECONNECT_DELAY_CAP_S.max(self.after_s));
    }

    /// Odometry arrived: returns how many attempts it took, when there were any.
    fn odometry_back(&mut self) -> Option<u32> {
        self.delay_s = self.after_s;
        let attempts = std::mem::take(&mut self.attempts_without_odometry);
        (attempts > 0).then_some(attempts)
    }
}

struct ControllerNode {
    io: Session,
    reconnection: Reconnection,
    kind: ControllerKind,
    gains: ControllerGains,
    gain_params: BTreeMap<String, ParameterValue>,
    vehicle: VehicleParams,
    mixer: Mixer,
    law: Box<dyn Controller + Send>,
    dt_s: f64,
    references: BTreeMap<(i32, u32), Reference>,
    pending: Option<(Time, FlightState, Instant)>,
    last_answer: Option<RotorCommand>,
    last_stamp_s: Option<f64>,
    last_odom_wall: Option<Instant>,
    failsafe: bool,
    counters: StatusCounters,
    last_status_s: f64,
    status_period_s: f64,
    state_limits: StateLimits,
    reference_limits: ReferenceLimits,
}

fn key(t: &Time) -> (i32, u32) {
    (t.sec, t.nanosec)
}

/// Simulated time the plant may advance between our last answered odometry and
/// the one that ends a failsafe, for the law to carry on: a few steps, well under
/// the real-time plant's own command timeout (0.05 s), after which it would have
/// flown on its failsafe instead of on our commands.
const CONTINUATION_STEPS: f64 = 10.0;

/// Whether the odometry stamped `t_s`, the first after a failsafe, continues the
/// flight where our last answer (at `last_answered_s`) left it: then the plant's
/// time stood still while our odometry stopped (the lock-step plant never steps
/// without our command), and the law goes on. Otherwise (real time moved on, or a
/// restarted plant's time started again) the law restarts from the new state.
fn plant_waited_for_commands(last_answered_s: Option<f64>, t_s: f64, dt_s: f64) -> bool {
    last_answered_s.is_some_and(|last| {
        let gap_s = t_s - last;
        gap_s >= -1e-9 && gap_s <= CONTINUATION_STEPS * dt_s + 1e-9
    })
}

impl ControllerNode {
    fn on_odometry(&mut self, odom: &Odometry) {
        let state = match flight_state_from_odometry(odom, &self.state_limits) {
            Ok(s) => s,
            Err(e) => {
                self.counters.rejected_odometry += 1;
                log(
                    &self.io.node,
                    LogLevel::Warn,
                    &format!("rejected odometry #{}: {e}", self.counters.rejected_odometry),
                );
                return;
            }
        };
        self.last_odom_wall = Some(Instant::now());
        if let Some(attempts) = self.reconnection.odometry_back() {
            log(
                &self.io.node,
                LogLevel::Info,
                &format!("odometry is back after {attempts} re-connection(s) of the DDS participant"),
            );
        }
        if self.failsafe {
            self.failsafe = false;
            let t_s = odom.header.stamp.as_seconds();
            if plant_waited_for_commands(self.last_stamp_s, t_s, self.dt_s) {
                // The plant's time stood still while we were blind (a lock-step
                // plant waiting on a slow reader of its odometry, a paused
                // process): the vehicle flew only on our commands, so the law's
                // integrators are still the truth. Restarting them here made a
                // lock-step flight leave the in-process one (seen on CI: a slow
                // rclpy reader held the plant for > 0.5 s, twice, in the wind).
                log(
                    &self.io.node,
                    LogLevel::Info,
                    &format!(
                        "odometry is back at t = {t_s:.3} s, where it stopped: failsafe off, control law continues"
                    ),
                );
            } else {
                self.law.reset();
                self.last_stamp_s = None;
                // The odometry may come from a restarted plant, whose time starts again
                // at 0: forget the last answer, or every stamp before it would be taken
                // for a stale repeat and never answered (the lock-step flight would hang).
                self.last_answer = None;
                self.pending = None;
                log(
                    &self.io.node,
                    LogLevel::Info,
                    &format!("odometry is back at t = {t_s:.3} s: failsafe off, control law restarted"),
                );
            }
        }
        let stamp = odom.header.stamp;
        if let Some(answer) = &self.last_answer {
            if stamp == answer.header.stamp {
                // The plant re-sent its odometry: answer again, do not step twice.
                let _ = self.io.command_pub.publish(answer.clone());
                return;
            }
            if key(&stamp) < key(&answer.header.stamp) {
                return;
            }
        }
        self.pending = Some((stamp, state, Instant::now()));
        self.try_answer(false);
    }

    fn on_reference(&mut self, msg: &TrajectoryReference) {
        match reference_from_msg(msg, &self.reference_limits) {
            Ok(r) => {
                self.references.insert(key(&msg.header.stamp), r);
                self.try_answer(false);
            }
            Err(e) => {
                self.counters.rejected_references += 1;
                log(
                    &self.io.node,
                    LogLevel::Warn,
                    &format!("rejected reference #{}: {e}", self.counters.rejected_references),
                );
            }
        }
    }

    /// Answers the pending odometry if its reference is there (or, with `give_up`,
    /// with the newest earlier reference).
    fn try_answer(&mut self, give_up: bool) {
        let Some((stamp, state, _)) = self.pending else { return };
        let reference = match self.references.get(&key(&stamp)) {
            Some(r) => *r,
            None if give_up => match self.references.range(..key(&stamp)).next_back() {
                Some((_, r)) => {
                    log(
                        &self.io.node,
                        LogLevel::Warn,
                        &format!(
                            "no reference for t = {:.3} s in time: using the newest earlier one",
                            stamp.as_seconds()
                        ),
                    );
                    *r
                }
                None => return,
            },
            None => return,
        };
        self.pending = None;
        let t = stamp.as_seconds();
        // The step the plant took; snapped to the scenario's dt when it is that one,
        // so a lock-step run computes exactly what the in-process loop computes.
        let dt = match self.last_stamp_s {
            Some(prev) if (t - prev - self.dt_s).abs() < 1e-9 => self.dt_s,
            Some(prev) if t > prev => t - prev,
            _ => self.dt_s,
        };
        self.last_stamp_s = Some(t);
        match self.law.update(&state, &reference, dt) {
            Ok(out) => {
                let command = rotor_command_from_output(stamp, &out);
                let _ = self.io.command_pub.publish(command.clone());
                self.last_answer = Some(command);
                if t - self.last_status_s >= self.status_period_s - 1e-9 || t < self.last_status_s {
                    self.last_status_s = t;
                    self.publish_status(stamp);
                }
            }
            Err(e) => log(
                &self.io.node,
                LogLevel::Warn,
                &format!("no command at t = {t:.3} s: {e}"),
            ),
        }
        // References older than the one just used are no longer needed.
        self.references = self.references.split_off(&key(&stamp));
    }

    fn publish_status(&self, stamp: Time) {
        let counters = StatusCounters {
            failsafe_active: self.failsafe,
            ..self.counters
        };
        let msg = status_to_msg(stamp, self.kind, &self.law.status(), &counters);
        let _ = self.io.status_pub.publish(msg);
    }

    fn on_tick(&mut self, odom_timeout_s: f64, reference_wait_s: f64) {
        if let Some((_, _, since)) = self.pending {
            if since.elapsed().as_secs_f64() > reference_wait_s {
                self.try_answer(true);
            }
        }
        let stale = self
            .last_odom_wall
            .is_none_or(|t| t.elapsed().as_secs_f64() > odom_timeout_s);
        if !stale || self.last_odom_wall.is_none() {
            return;
        }
        if !self.failsafe {
            self.failsafe = true;
            log(
                &self.io.node,
                LogLevel::Warn,
                &format!("no odometry for {odom_timeout_s} s: failsafe (level, hover thrust)"),
            );
        }
        let hover = Wrench {
            thrust_n: self.vehicle.mass_kg * self.vehicle.gravity_mps2,
            moment_nm: Vector3::zeros(),
        };
        let allocation = self.mixer.allocate(&hover);
        // Half a step after the last odometry answered: newer than any answer, and
        // the stamp of no odometry. A lock-step plant steps only on the command
        // stamped with its odometry, so it never takes this one for the answer it
        // waits for (stamped with the last answer's stamp, as it was, it did when
        // that answer had been lost with a participant whose threads stopped); a
        // real-time plant flies on whatever came last.
        let answered_s = self
            .last_answer
            .as_ref()
            .map(|a| a.header.stamp)
            .or(self.pending.as_ref().map(|(stamp, _, _)| *stamp))
            .unwrap_or_default()
            .as_seconds();
        let stamp = Time::from_seconds(answered_s + 0.5 * self.dt_s).unwrap_or_default();
        let command = RotorCommand {
            header: Header::new(stamp, quad_msgs::BASE_LINK_FRAME),
            collective_thrust_n: allocation.achieved.thrust_n,
            moment_nm: allocation.achieved.moment_nm.into(),
            rotor_thrusts_n: allocation.rotor_thrusts_n,
            saturated: allocation.saturated,
        };
        let _ = self.io.command_pub.publish(command);
        self.publish_status(stamp);
    }

    fn on_parameter(&mut self, (name, value): ParamChange) {
        let handover = self.law.handover();
        if name == "controller_type" {
            let ParameterValue::String(s) = &value else { return };
            let Ok(kind) = s.parse::<ControllerKind>() else { return };
            self.kind = kind;
        } else if name.starts_with("gains.") {
            self.gain_params.insert(name.clone(), value.clone());
            match params::unflatten::<ControllerGains>("gains", &self.gain_params) {
                Ok(g) => self.gains = g,
                Err(e) => {
                    log(
                        &self.io.node,
                        LogLevel::Error,
                        &format!("accepted `{name}` but cannot apply it: {e}"),
                    );
                    return;
                }
            }
        } else {
            return;
        }
        match build_controller(self.kind, &self.gains, &self.vehicle) {
            Ok(mut law) => {
                law.take_over(&handover);
                self.law = law;
                self.last_stamp_s = None;
                log(
                    &self.io.node,
                    LogLevel::Info,
                    &format!("`{name}` = {value:?}: now flying {}", self.kind),
                );
            }
            Err(e) => log(&self.io.node, LogLevel::Error, &format!("`{name}` = {value:?}: {e}")),
        }
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("controller: error: {e:#}");
        std::process::exit(1);
    }
}

async fn run() -> anyhow::Result<()> {
    let setup = NodeSetup::from_command_line("controller", USAGE)?;
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let mut declared = params::flatten("vehicle", &scenario.vehicle);
    let gain_defaults = params::flatten("gains", &scenario.gains);
    declared.extend(gain_defaults);
    declared.insert("scenario_file".into(), ParameterValue::String(scenario_path));
    declared.insert("controller_type".into(), ParameterValue::String("backstepping".into()));
    declared.insert("odom_timeout_s".into(), ParameterValue::Double(0.5));
    declared.insert("reference_wait_s".into(), ParameterValue::Double(0.5));
    declared.insert("status_period_s".into(), ParameterValue::Double(0.02));
    declared.insert("reconnect_after_s".into(), ParameterValue::Double(4.0));
    let values = resolve_parameters(&setup, declared)?;

    let kind: ControllerKind = get_string(&values, "controller_type")?.parse()?;
    let gains: ControllerGains = get_struct(&values, "gains")?;
    gains.validate().context("invalid gains")?;
    let vehicle: VehicleParams = get_struct(&values, "vehicle")?;
    vehicle.validate().context("invalid vehicle")?;
    let odom_timeout_s = get_f64(&values, "odom_timeout_s")?;
    let reference_wait_s = get_f64(&values, "reference_wait_s")?;
    let status_period_s = get_f64(&values, "status_period_s")?;
    for (name, v, max) in [
        ("odom_timeout_s", odom_timeout_s, 60.0),
        ("reference_wait_s", reference_wait_s, 10.0),
        ("status_period_s", status_period_s, 60.0),
    ] {
        if !(v > 0.0 && v <= max) {
            anyhow::bail!("{name} = {v}: allowed (0, {max}]");
        }
    }
    let law = build_controller(kind, &gains, &vehicle)?;

    let reconnect_after_s = get_f64(&values, "reconnect_after_s")?;
    if !(0.0..=3600.0).contains(&reconnect_after_s) {
        anyhow::bail!("reconnect_after_s = {reconnect_after_s}: allowed [0, 3600] (0 = never)");
    }

    let shadow = Arc::new(Mutex::new(values.clone()));
    let (change_tx, mut change_rx) = tokio::sync::mpsc::unbounded_channel::<ParamChange>();
    // The parameter callbacks of one session's node; every session gets its own
    // pair, over the same store and channel, so a live change is never lost.
    // `started` is the session's own: false while ros2-client declares the
    // parameters (which calls them), true once the node is up.
    let callbacks = |started: &Arc<AtomicBool>| -> (Box<quad_nodes::ParameterFunc>, Box<quad_nodes::ParameterFunc>) {
        let validator = {
            let (started, shadow) = (started.clone(), shadow.clone());
            Box::new(move |name: &str, value: &ParameterValue| {
                if !started.load(Ordering::SeqCst) {
                    return Ok(());
                }
                validate_change(&shadow, name, value)
            })
        };
        let set_action = {
            let (started, shadow, change_tx) = (started.clone(), shadow.clone(), change_tx.clone());
            Box::new(move |name: &str, value: &ParameterValue| {
                if started.load(Ordering::SeqCst) {
                    if let Ok(mut s) = shadow.lock() {
                        s.insert(name.to_owned(), value.clone());
                    }
                    let _ = change_tx.send((name.to_owned(), value.clone()));
                }
                Ok(())
            })
        };
        (validator, set_action)
    };
    let started = Arc::new(AtomicBool::new(false));
    let (validator, set_action) = callbacks(&started);
    let (io, mut inputs) = Session::open(&setup, &values, validator, set_action)?;
    started.store(true, Ordering::SeqCst);

    let gain_params = values
        .iter()
        .filter(|(k, _)| k.starts_with("gains."))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let mut me = ControllerNode {
        io,
        reconnection: Reconnection {
            after_s: reconnect_after_s,
            delay_s: reconnect_after_s,
            last_attempt: None,
            attempts_without_odometry: 0,
            total: 0,
        },
        kind,
        gains,
        gain_params,
        mixer: Mixer::new(&vehicle),
        vehicle,
        law,
        dt_s: scenario.dt_s,
        references: BTreeMap::new(),
        pending: None,
        last_answer: None,
        last_stamp_s: None,
        last_odom_wall: None,
        failsafe: false,
        counters: StatusCounters::default(),
        last_status_s: f64::NEG_INFINITY,
        status_period_s,
        state_limits: StateLimits::default(),
        reference_limits: ReferenceLimits::default(),
    };
    log(&me.io.node, LogLevel::Info, &format!("flying {kind}"));

    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let outcome = fly(
            &mut me,
            &inputs,
            &mut change_rx,
            &mut shutdown,
            odom_timeout_s,
            reference_wait_s,
        )
        .await;
        if outcome == Outcome::Shutdown {
            break;
        }
        // Odometry stale for long after having flown, or a participant whose
        // threads have stopped: a new participant, with the parameters as they
        // are now (live changes included); the control law, its integrators and
        // the counters stay as they are.
        if let Outcome::Repair(stopped) = outcome {
            log(
                &me.io.node,
                LogLevel::Error,
                &format!("{stopped}: re-creating the participant"),
            );
        }
        me.reconnection.attempted();
        let current = shadow.lock().map_or_else(|_| values.clone(), |s| s.clone());
        let started = Arc::new(AtomicBool::new(false));
        let (validator, set_action) = callbacks(&started);
        let opened = Session::open(&setup, &current, validator, set_action);
        started.store(true, Ordering::SeqCst);
        match opened {
            Ok((io, fresh_inputs)) => {
                let stale_s = me.last_odom_wall.map_or(0.0, |t| t.elapsed().as_secs_f64());
                drop(std::mem::replace(&mut inputs, fresh_inputs));
                let old = std::mem::replace(&mut me.io, io);
                old.close().await;
                let message = match outcome {
                    Outcome::Repair(_) => format!("re-created the DDS participant (#{})", me.reconnection.total),
                    _ => format!(
                        "no odometry for {stale_s:.1} s: re-created the DDS participant (#{}; next attempt after {} s)",
                        me.reconnection.total, me.reconnection.delay_s
                    ),
                };
                log(&me.io.node, LogLevel::Warn, &message);
            }
            Err(e) => log(
                &me.io.node,
                LogLevel::Error,
                &format!(
                    "cannot re-create the DDS participant: {e:#}; next attempt after {} s",
                    me.reconnection.delay_s
                ),
            ),
        }
    }
    drop(inputs);
    me.io.close().await;
    Ok(())
}

/// Why [`fly`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Shutdown,
    /// The odometry has been stale for longer than the re-connection delay.
    Reconnect,
    /// The participant's own threads have stopped (see `quad_nodes::dds_health`).
    Repair(DdsThreadsStopped),
}

/// The controller's loop on one session.
async fn fly(
    me: &mut ControllerNode,
    inputs: &Inputs,
    change_rx: &mut tokio::sync::mpsc::UnboundedReceiver<ParamChange>,
    shutdown: &mut std::pin::Pin<&mut impl std::future::Future<Output = ()>>,
    odom_timeout_s: f64,
    reference_wait_s: f64,
) -> Outcome {
    let odometry = inputs.odom_sub.async_stream();
    tokio::pin!(odometry);
    let references = inputs.reference_sub.async_stream();
    tokio::pin!(references);
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut health = tokio::time::interval(dds_health::CHECK_PERIOD);
    health.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            biased;
            () = shutdown.as_mut() => return Outcome::Shutdown,
            Some(change) = change_rx.recv() => me.on_parameter(change),
            Some(received) = odometry.next() => {
                if let Ok((odom, _)) = received {
                    me.on_odometry(&odom);
                }
            }
            Some(received) = references.next() => {
                if let Ok((r, _)) = received {
                    me.on_reference(&r);
                }
            }
            _ = tick.tick() => {
                me.on_tick(odom_timeout_s, reference_wait_s);
                if me.reconnection.due(me.last_odom_wall) {
                    return Outcome::Reconnect;
                }
            }
            _ = health.tick() => {
                if let Err(stopped) = dds_health::check() {
                    return Outcome::Repair(stopped);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_law_goes_on_only_when_the_plant_time_stood_still() {
        let dt_s = 0.001;
        // Lock-step plant that waited: the next step, or the same odometry re-sent.
        assert!(plant_waited_for_commands(Some(31.640), 31.641, dt_s));
        assert!(plant_waited_for_commands(Some(31.640), 31.640, dt_s));
        // Real time moved on by the failsafe timeout: restart.
        assert!(!plant_waited_for_commands(Some(31.640), 32.140, dt_s));
        // Just past the few steps the plant may fly on our last command.
        assert!(!plant_waited_for_commands(Some(31.640), 31.6515, dt_s));
        // A restarted plant starts its time again: restart.
        assert!(!plant_waited_for_commands(Some(31.640), 0.0, dt_s));
        // Never answered anything: nothing to go on with.
        assert!(!plant_waited_for_commands(None, 0.001, dt_s));
    }
}
