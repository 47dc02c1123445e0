//! `plant`: simulates the quadrotor of the scenario under its wind, over DDS.
//!
//! Publishes `odom` (nav_msgs/Odometry, frame `odom`, child `base_link`) and
//! `/clock` (rosgraph_msgs/Clock: the plant is the time source; run rclpy tools
//! with `use_sim_time:=true`); subscribes `command` (quadrotor_msgs/RotorCommand)
//! and `reference` (only to compute the tracking figures at the end).
//!
//! Timing modes (`timing_mode`):
//! - `lockstep`: the plant advances one step only when the command answering its
//!   latest odometry (same `header.stamp`) has arrived; simulated time does not
//!   move while it waits, and the odometry is re-sent every `republish_period_s`
//!   so late or restarted controllers pick up. Deterministic.
//! - `realtime`: steps at `1/dt` on the wall clock with the latest command.
//!
//! Failsafe (real time): when the latest valid command is older than
//! `command_timeout_s` of simulated time, the plant flies the vehicle itself with
//! the built-in PID, holding the position where the commands stopped, as an
//! autopilot's position-hold failsafe would; it hands back as soon as commands
//! arrive again. Commands with non-finite or out-of-range rotor thrusts are
//! rejected, counted and logged to /rosout.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use futures::{FutureExt as _, StreamExt};
use nalgebra::Vector3;
use ros2_client::log::LogLevel;
use ros2_client::{Node, ParameterValue};

use quad_control::{build_controller, ControllerKind, FlightState, Reference, Trajectory};
use quad_model::attitude::tilt_rad;
use quad_model::{EulerAngles, Quadrotor, VehicleState, Wind, WindModel};
use quad_msgs::{
    odometry_from_state, reference_from_msg, rotor_thrusts_from_command, Clock, Odometry, ReferenceLimits,
    RotorCommand, Time, TrajectoryReference,
};
use quad_nodes::common::{get_f64, get_string, get_struct, log, resolve_parameters, scenario_from_setup, startup_only};
use quad_nodes::dds_health::{self, DdsThreadsStopped};
use quad_nodes::writer::{ResilientPublisher, WhenRefused};
use quad_nodes::{data_qos, params, shutdown_signal, NodeSetup};
use quad_sim::{Metrics, MetricsRecorder, Sample, Scenario};

const USAGE: &str = "plant: simulates the scenario's quadrotor over DDS

USAGE: plant [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r __ns:=/NS] [-r __node:=NAME] [-r FROM:=TO]...]

Parameters (start-up only):
  scenario_file       string  scenario YAML (default config/scenarios/paper.yaml)
  timing_mode         string  lockstep | realtime (default lockstep)
  duration_s          double  length of the run in simulated seconds (default: the scenario's)
  command_timeout_s   double  realtime: command age (simulated s) that triggers the failsafe (default 0.05)
  republish_period_s  double  lockstep: re-send odometry this often while waiting, wall s (default 0.2)
  output_dir          string  write metrics.json and the CSV time series here at the end (plots: quadsim report) (default: none)
  run_label           string  controller name to file the outputs under (default backstepping)
  clock_every_steps   integer publish /clock every this many steps (default 10: 100 Hz at dt 1 ms)
  record_reference    bool    subscribe `reference` to compute the tracking figures (default true)
  linger_s            double  after the report, keep the writers this long (wall s) so slow reliable
                              readers still get the last odometry; Ctrl-C ends it (default 2.0, up to 3600)
  vehicle.*                   the vehicle (default: the scenario's vehicle file)

Topics: publishes odom (nav_msgs/Odometry), /clock (rosgraph_msgs/Clock);
        subscribes command (quadrotor_msgs/RotorCommand), reference (quadrotor_msgs/TrajectoryReference).
        Relative names follow the namespace (-r __ns:=/uav1); -r odom:=/uav1/state renames one
        (rcl's rules: first match wins, an optional `node:` prefix limits a rule to one node).
Environment: ROS_DOMAIN_ID selects the DDS domain.";

/// How the plant paces itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TimingMode {
    LockStep,
    RealTime,
}

struct PlantConfig {
    scenario: Scenario,
    mode: TimingMode,
    command_timeout_s: f64,
    republish_period_s: f64,
    output_dir: Option<std::path::PathBuf>,
    run_label: ControllerKind,
    clock_every_steps: usize,
    record_reference: bool,
    linger_s: f64,
}

fn declared_parameters(scenario_path: &str, scenario: &Scenario) -> BTreeMap<String, ParameterValue> {
    let mut p = params::flatten("vehicle", &scenario.vehicle);
    p.insert("scenario_file".into(), ParameterValue::String(scenario_path.into()));
    p.insert("timing_mode".into(), ParameterValue::String("lockstep".into()));
    p.insert("duration_s".into(), ParameterValue::Double(scenario.duration_s));
    p.insert("command_timeout_s".into(), ParameterValue::Double(0.05));
    p.insert("republish_period_s".into(), ParameterValue::Double(0.2));
    p.insert("output_dir".into(), ParameterValue::String(String::new()));
    p.insert("run_label".into(), ParameterValue::String("backstepping".into()));
    p.insert("clock_every_steps".into(), ParameterValue::Integer(10));
    p.insert("record_reference".into(), ParameterValue::Boolean(true));
    p.insert("linger_s".into(), ParameterValue::Double(2.0));
    p
}

fn config_from(values: &BTreeMap<String, ParameterValue>, mut scenario: Scenario) -> anyhow::Result<PlantConfig> {
    scenario.vehicle = get_struct(values, "vehicle")?;
    scenario.duration_s = get_f64(values, "duration_s")?;
    scenario.validate().context("invalid plant parameters")?;
    let mode = match get_string(values, "timing_mode")?.as_str() {
        "lockstep" => TimingMode::LockStep,
        "realtime" => TimingMode::RealTime,
        other => bail!("timing_mode `{other}`: expected lockstep or realtime"),
    };
    let command_timeout_s = get_f64(values, "command_timeout_s")?;
    let republish_period_s = get_f64(values, "republish_period_s")?;
    if !(command_timeout_s > 0.0 && command_timeout_s <= 10.0) {
        bail!("command_timeout_s = {command_timeout_s}: allowed (0, 10]");
    }
    if !(republish_period_s > 0.0 && republish_period_s <= 10.0) {
        bail!("republish_period_s = {republish_period_s}: allowed (0, 10]");
    }
    let output_dir = Some(get_string(values, "output_dir")?)
        .filter(|s| !s.is_empty())
        .map(Into::into);
    let run_label = get_string(values, "run_label")?.parse().context("run_label")?;
    let clock_every_steps = match values.get("clock_every_steps") {
        Some(ParameterValue::Integer(n)) if (1..=1000).contains(n) => *n as usize,
        other => bail!("clock_every_steps must be an integer in 1..=1000, got {other:?}"),
    };
    let record_reference = quad_nodes::common::get_bool(values, "record_reference")?;
    let linger_s = get_f64(values, "linger_s")?;
    if !(0.0..=3600.0).contains(&linger_s) {
        bail!("linger_s = {linger_s}: allowed [0, 3600]");
    }
    Ok(PlantConfig {
        linger_s,
        clock_every_steps,
        record_reference,
        run_label,
        scenario,
        mode,
        command_timeout_s,
        republish_period_s,
        output_dir,
    })
}

/// Stamps are simulated time at whole steps: `k * dt`, rounded to the nanosecond
/// the same way in every node, so the lock-step match is exact.
fn stamp(k: usize, dt_s: f64) -> anyhow::Result<Time> {
    Time::from_seconds(k as f64 * dt_s).map_err(|e| anyhow!("time stamp: {e}"))
}

/// The plant's own safety net: position hold with the built-in PID.
struct Failsafe {
    controller: Box<dyn quad_control::Controller + Send>,
    hold: Option<Reference>,
}

impl Failsafe {
    fn rotor_thrusts(&mut self, state: &VehicleState, dt_s: f64) -> [f64; 4] {
        let hold = *self.hold.get_or_insert_with(|| {
            let yaw = EulerAngles::from_quaternion(&state.attitude).yaw_rad;
            Reference::hold(state.position_m, yaw)
        });
        match self.controller.update(&FlightState::from(state), &hold, dt_s) {
            Ok(out) => out.allocation.rotor_thrusts_n,
            // Only a non-finite state gets here; nothing can fly it.
            Err(_) => [0.0; 4],
        }
    }

    fn release(&mut self) {
        self.hold = None;
        self.controller.reset();
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() {
    if let Err(e) = run().await {
        eprintln!("plant: error: {e:#}");
        std::process::exit(1);
    }
}

async fn run() -> anyhow::Result<()> {
    let setup = NodeSetup::from_command_line("plant", USAGE)?;
    let (scenario_path, scenario) = scenario_from_setup(&setup)?;
    let values = resolve_parameters(&setup, declared_parameters(&scenario_path, &scenario))?;
    let config = config_from(&values, scenario)?;
    let started = Arc::new(AtomicBool::new(false));
    let (_context, mut node) = setup.create_node(
        &values,
        Some(startup_only(
            started.clone(),
            "the plant reads its parameters at start-up",
        )),
        None,
    )?;
    started.store(true, Ordering::SeqCst);
    let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
    let spin_task = tokio::spawn(spinner.spin());

    let when_refused = when_refused(config.mode);
    let odom_topic = setup.topic::<Odometry>(&node, "odom")?;
    let clock_topic = setup.topic_of_type(&node, "/clock", "rosgraph_msgs", "Clock")?;
    let mut outlets = Outlets {
        odom: ResilientPublisher::new(&mut node, "odometry", odom_topic, data_qos(), when_refused)?,
        clock: ResilientPublisher::new(&mut node, "/clock", clock_topic, data_qos(), when_refused)?,
        clock_every_steps: config.clock_every_steps,
    };
    let command_sub = node
        .create_subscription::<RotorCommand>(&setup.topic::<RotorCommand>(&node, "command")?, Some(data_qos()))
        .map_err(|e| anyhow!("command subscription: {e:?}"))?;
    let reference_sub = node
        .create_subscription::<TrajectoryReference>(
            &setup.topic::<TrajectoryReference>(&node, "reference")?,
            Some(quad_nodes::deep_qos(quad_nodes::REFERENCE_DEPTH)),
        )
        .map_err(|e| anyhow!("reference subscription: {e:?}"))?;

    let outcome = fly(&mut node, &config, &mut outlets, &command_sub, &reference_sub).await;

    let delivery = Delivery::of(&outlets);
    let result = match outcome {
        Ok(run) => {
            let reported = report(&config, &run, &delivery);
            if reported.is_ok() && !run.interrupted && config.linger_s > 0.0 {
                // A reliable reader that fell behind (a Python recorder on a busy
                // machine) may not have the tail of the flight yet, and dropping the
                // writer would lose it. The report is already out, so whoever reads it
                // can stop the plant as soon as it has what it needs. Listening for
                // SIGTERM/Ctrl-C before saying so: a reader that stops the plant on
                // this line must not find it deaf.
                let mut shutdown = Box::pin(shutdown_signal());
                let _ = (&mut shutdown).now_or_never();
                println!(
                    "plant: flight over; keeping the writers for {} s (Ctrl-C ends this)",
                    config.linger_s
                );
                let _ = tokio::time::timeout(Duration::from_secs_f64(config.linger_s), shutdown).await;
            }
            match run.dds_stopped {
                Some(e) => reported.and(Err(e.into())),
                None => reported,
            }
        }
        Err(e) => Err(e),
    };
    drop((outlets, command_sub, reference_sub));
    node.stop_spinner();
    let _ = tokio::time::timeout(Duration::from_secs(2), spin_task).await;
    result
}

/// How the plant's writers treat a full window (a matched reader that has stopped
/// acknowledging: killed without a goodbye, or cut off from the network).
///
/// Real time: a 1 kHz loop cannot wait, and the flight must go on (the failsafe
/// flies the vehicle when commands stop), so a refused sample is dropped at once.
/// A full window already means some reader is 8,192 samples (8.2 s) behind;
/// 0.1 s of refusals in a row rules out one that is just catching up, and is well
/// inside the controller's `odom_timeout_s` (0.5 s), so a live controller sees a
/// short gap, not its failsafe, when the writer is replaced.
///
/// Lock-step: every odometry must reach a live reader, however slow (the rclpy
/// harness records them all), so the plant waits and retries; a reader that has
/// let nothing through for 5 s of wall time (a live one acknowledges within its
/// writer's heartbeat, 0.1 to 1 s) is taken for dead and the writer is replaced.
fn when_refused(mode: TimingMode) -> WhenRefused {
    match mode {
        TimingMode::RealTime => WhenRefused::Drop {
            replace_after: Duration::from_millis(100),
        },
        TimingMode::LockStep => WhenRefused::Wait {
            replace_after: Duration::from_secs(5),
        },
    }
}

/// The plant's two writers.
struct Outlets {
    odom: ResilientPublisher<Odometry>,
    clock: ResilientPublisher<Clock>,
    clock_every_steps: usize,
}

impl Outlets {
    /// Publishes the odometry of step `k` (and `/clock` every `clock_every_steps`).
    fn publish(&mut self, node: &mut Node, state: &VehicleState, t: Time, k: usize) -> anyhow::Result<()> {
        if k.is_multiple_of(self.clock_every_steps) {
            self.clock.publish(node, Clock { clock: t })?;
        }
        self.odom
            .publish(node, odometry_from_state(t, &FlightState::from(state)))
    }
}

/// What the writers went through, for the report.
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Delivery {
    dropped_odometry: u64,
    odometry_writer_replacements: u64,
    dropped_clock: u64,
    clock_writer_replacements: u64,
}

impl Delivery {
    fn of(outlets: &Outlets) -> Self {
        Self {
            dropped_odometry: outlets.odom.dropped,
            odometry_writer_replacements: outlets.odom.replacements,
            dropped_clock: outlets.clock.dropped,
            clock_writer_replacements: outlets.clock.replacements,
        }
    }
}

/// What a flight leaves behind.
struct Run {
    samples: Vec<Sample>,
    references: BTreeMap<(i32, u32), [f64; 3]>,
    steps: usize,
    diverged: bool,
    interrupted: bool,
    /// The flight stopped because the participant's threads had (see
    /// `quad_nodes::dds_health`).
    dds_stopped: Option<DdsThreadsStopped>,
    rejected_commands: u64,
    failsafe_steps: usize,
    wall_time_s: f64,
    onset_s: Option<f64>,
    final_state: Option<VehicleState>,
    /// Wall time from publishing an odometry to receiving the command with its stamp, s.
    latencies_s: Vec<f64>,
    /// Real time: steps that started more than one period late.
    missed_periods: usize,
    /// Wall time from the first applied command to the end, s (leaves out discovery).
    flight_wall_time_s: f64,
}

#[allow(clippy::too_many_lines)] // One loop with two pacing modes reads best in one place.
async fn fly(
    node: &mut Node,
    config: &PlantConfig,
    outlets: &mut Outlets,
    command_sub: &ros2_client::Subscription<RotorCommand>,
    reference_sub: &ros2_client::Subscription<TrajectoryReference>,
) -> anyhow::Result<Run> {
    let scenario = &config.scenario;
    let dt = scenario.dt_s;
    let steps = scenario.steps();
    let model = Quadrotor::new(scenario.vehicle.clone())?;
    let max_thrust = scenario.vehicle.rotor_max_thrust_n;
    let mut wind = Wind::new(scenario.wind.clone());
    let start = scenario.trajectory.reference(0.0);
    let mut state = VehicleState::hover(
        &scenario.vehicle,
        start.position_m + Vector3::from(scenario.initial_offset_m),
        start.yaw_rad,
    );
    let mut failsafe = Failsafe {
        controller: build_controller(ControllerKind::Pid, &scenario.gains, &scenario.vehicle)?,
        hold: None,
    };
    let mut run = Run {
        samples: Vec::with_capacity(steps),
        references: BTreeMap::new(),
        steps: 0,
        diverged: false,
        interrupted: false,
        dds_stopped: None,
        rejected_commands: 0,
        failsafe_steps: 0,
        wall_time_s: 0.0,
        onset_s: wind.onset_s(),
        final_state: None,
        latencies_s: Vec::with_capacity(steps),
        missed_periods: 0,
        flight_wall_time_s: 0.0,
    };
    let mut first_step_wall: Option<Instant> = None;
    let mut published_at: BTreeMap<(i32, u32), Instant> = BTreeMap::new();
    log(
        node,
        LogLevel::Info,
        &format!(
            "flying scenario `{}` for {} s at dt {} s in {:?} mode",
            scenario.name, scenario.duration_s, dt, config.mode
        ),
    );
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let commands = command_sub.async_stream();
    tokio::pin!(commands);
    let references = reference_sub.async_stream();
    tokio::pin!(references);
    let wall_start = Instant::now();
    let mut k = 0usize;
    let mut wind_mps = wind.velocity_mps(0.0, dt);
    let mut current_stamp = stamp(0, dt)?;
    published_at.insert((current_stamp.sec, current_stamp.nanosec), Instant::now());
    outlets.publish(node, &state, current_stamp, 0)?;
    let mut last_publish = Instant::now();
    let mut latest_command: Option<([f64; 4], RotorCommand, f64)> = None;
    let mut in_failsafe = false;
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(dt));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let republish = Duration::from_secs_f64(config.republish_period_s);

    let mut health = dds_health::Watch::new();
    while k < steps {
        let t = k as f64 * dt;
        // What to apply this step, once known.
        let mut apply: Option<([f64; 4], RotorCommand)> = None;
        tokio::select! {
            biased;
            () = &mut shutdown => {
                run.interrupted = true;
                break;
            }
            _ = health.due() => {
                // A participant without its event loop would leave a lock-step
                // flight waiting for ever, and a real-time one on its failsafe,
                // unseen: stop with the report of what was flown, and an error.
                if let Err(e) = health.check(node, "flying on with the peers matched so far") {
                    log(node, LogLevel::Error, &format!("{e}: stopping the flight at t = {t:.3} s"));
                    run.dds_stopped = Some(e);
                    run.interrupted = true;
                    break;
                }
            }
            Some(received) = commands.next() => {
                let Ok((command, _info)) = received else { continue };
                let key = (command.header.stamp.sec, command.header.stamp.nanosec);
                if let Some(sent) = published_at.remove(&key) {
                    run.latencies_s.push(sent.elapsed().as_secs_f64());
                    // Forget odometry that was never answered (real time moves on).
                    published_at = published_at.split_off(&key);
                }
                match rotor_thrusts_from_command(&command, max_thrust) {
                    Ok(thrusts) => match config.mode {
                        TimingMode::LockStep if command.header.stamp == current_stamp => apply = Some((thrusts, command)),
                        TimingMode::LockStep => {} // an answer to an older odometry: already applied
                        TimingMode::RealTime => latest_command = Some((thrusts, command, t)),
                    },
                    Err(e) => {
                        run.rejected_commands += 1;
                        log(node, LogLevel::Warn, &format!("rejected command #{}: {e}", run.rejected_commands));
                    }
                }
            }
            Some(received) = references.next(), if config.record_reference => {
                if let Ok((r, _)) = received {
                    record_reference(&mut run.references, &r);
                }
            }
            _ = tokio::time::sleep_until((last_publish + republish).into()), if config.mode == TimingMode::LockStep => {
                // Waiting: re-send odometry, and /clock too, so a restarted reference node catches up.
                outlets.clock.publish(node, Clock { clock: current_stamp })?;
                published_at.entry((current_stamp.sec, current_stamp.nanosec)).or_insert_with(Instant::now);
                outlets.odom.publish(node, odometry_from_state(current_stamp, &FlightState::from(&state)))?;
                last_publish = Instant::now();
            }
            deadline = ticker.tick(), if config.mode == TimingMode::RealTime => {
                if deadline.elapsed().as_secs_f64() > dt {
                    run.missed_periods += 1;
                }
                let fresh = latest_command.as_ref().filter(|(_, _, received_t)| t - received_t <= config.command_timeout_s);
                match fresh {
                    Some((thrusts, command, _)) => {
                        if in_failsafe {
                            in_failsafe = false;
                            failsafe.release();
                            log(node, LogLevel::Info, &format!("commands are back at t = {t:.3} s: failsafe released"));
                        }
                        apply = Some((*thrusts, command.clone()));
                    }
                    None => {
                        if !in_failsafe {
                            in_failsafe = true;
                            log(node, LogLevel::Warn, &format!(
                                "no valid command for {} s at t = {t:.3} s: failsafe position hold", config.command_timeout_s));
                        }
                        run.failsafe_steps += 1;
                        let thrusts = failsafe.rotor_thrusts(&state, dt);
                        apply = Some((thrusts, RotorCommand { rotor_thrusts_n: thrusts, ..RotorCommand::default() }));
                    }
                }
            }
        }
        let Some((thrusts, command)) = apply else { continue };
        let angles = EulerAngles::from_quaternion(&state.attitude);
        let wrench = model.mixer().wrench(&thrusts);
        run.samples.push(Sample {
            t_s: t,
            reference_position_m: [f64::NAN; 3], // filled in from `reference` at the end
            position_m: state.position_m.into(),
            velocity_mps: state.velocity_mps.into(),
            attitude_rad: [angles.roll_rad, angles.pitch_rad, angles.yaw_rad],
            body_rates_radps: state.body_rates_radps.into(),
            thrust_n: wrench.thrust_n,
            moment_nm: wrench.moment_nm.into(),
            rotor_thrusts_n: thrusts,
            wind_mps: wind_mps.into(),
            error_m: f64::NAN,
            saturated: command.saturated,
            lyapunov: None,
        });
        state = model.step(&state, &thrusts, &wind_mps, dt);
        first_step_wall.get_or_insert_with(Instant::now);
        k += 1;
        run.steps = k;
        if !state.is_finite() || tilt_rad(&state.attitude) > std::f64::consts::FRAC_PI_2 {
            run.diverged = true;
            log(
                node,
                LogLevel::Error,
                &format!("the vehicle is lost at t = {:.3} s", k as f64 * dt),
            );
            break;
        }
        wind_mps = wind.velocity_mps(k as f64 * dt, dt);
        current_stamp = stamp(k, dt)?;
        published_at.insert((current_stamp.sec, current_stamp.nanosec), Instant::now());
        outlets.publish(node, &state, current_stamp, k)?;
        last_publish = Instant::now();
    }
    // The flight's own figures end here: the drain below is not flying.
    run.wall_time_s = wall_start.elapsed().as_secs_f64();
    run.flight_wall_time_s = first_step_wall.map_or(0.0, |t| t.elapsed().as_secs_f64());
    // The references of the last steps may still be on their way: wait for the
    // last one (at most 2 s; the report counts any step still without one).
    let drain_until = Instant::now() + Duration::from_secs(2);
    let last_flown = stamp(k.saturating_sub(1), dt)?;
    let last_flown_key = (last_flown.sec, last_flown.nanosec);
    while config.record_reference
        && Instant::now() < drain_until
        && !run.interrupted
        && !run.references.contains_key(&last_flown_key)
    {
        match tokio::time::timeout_at(drain_until.into(), references.next()).await {
            Ok(Some(Ok((r, _)))) => record_reference(&mut run.references, &r),
            _ => break,
        }
    }
    run.final_state = Some(state);
    Ok(run)
}

/// Keeps a reference for the tracking figures, if the controller would accept it
/// (a non-finite, out-of-envelope or misframed reference on the topic, which the
/// controller refuses, must not count as the reference the vehicle was flying).
fn record_reference(references: &mut BTreeMap<(i32, u32), [f64; 3]>, r: &TrajectoryReference) {
    if reference_from_msg(r, &ReferenceLimits::default()).is_ok() {
        references.insert(
            (r.header.stamp.sec, r.header.stamp.nanosec),
            [r.position.x, r.position.y, r.position.z],
        );
    }
}

fn report(config: &PlantConfig, run: &Run, delivery: &Delivery) -> anyhow::Result<()> {
    let scenario = &config.scenario;
    let mut samples = run.samples.clone();
    let mut recorder = MetricsRecorder::new(scenario, run.onset_s);
    let mut missing = 0usize;
    let mut diverged = run.diverged;
    for (k, s) in samples.iter_mut().enumerate() {
        let t = stamp(k, scenario.dt_s)?;
        match run.references.get(&(t.sec, t.nanosec)) {
            Some(r) => {
                s.reference_position_m = *r;
                s.error_m = (Vector3::from(*r) - Vector3::from(s.position_m)).norm();
            }
            None => missing += 1,
        }
        if s.error_m.is_finite() {
            let tilt = EulerAngles {
                roll_rad: s.attitude_rad[0],
                pitch_rad: s.attitude_rad[1],
                yaw_rad: s.attitude_rad[2],
            }
            .to_quaternion();
            recorder.record(s.t_s, s.error_m, tilt_rad(&tilt), s.saturated);
            if s.error_m > scenario.metrics.divergence_error_m {
                diverged = true;
            }
        }
    }
    let metrics: Metrics = recorder.finish(run.steps, diverged);
    println!(
        "plant: {} of {} steps in {:.2} s of wall time ({:.0} steps/s){}",
        run.steps,
        scenario.steps(),
        run.wall_time_s,
        run.steps as f64 / run.wall_time_s.max(1e-9),
        if run.interrupted { ", interrupted" } else { "" }
    );
    if run.steps > 1 && run.flight_wall_time_s > 0.0 {
        println!(
            "plant: closed-loop rate after the first step: {:.0} steps/s",
            (run.steps - 1) as f64 / run.flight_wall_time_s
        );
    }
    println!(
        "plant: rejected commands {}, failsafe steps {}, steps without a received reference {missing}",
        run.rejected_commands, run.failsafe_steps
    );
    if !run.latencies_s.is_empty() {
        let mut l = run.latencies_s.clone();
        l.sort_by(f64::total_cmp);
        let at = |q: f64| l[((l.len() - 1) as f64 * q).round() as usize] * 1e6;
        println!(
            "plant: odometry-to-command latency over {} answers: p50 {:.0} us, p99 {:.0} us, max {:.0} us; missed periods {}",
            l.len(),
            at(0.5),
            at(0.99),
            at(1.0),
            run.missed_periods
        );
    }
    println!(
        "plant: dropped odometry samples {}, odometry writer replacements {}, dropped /clock samples {}, \
         /clock writer replacements {}",
        delivery.dropped_odometry,
        delivery.odometry_writer_replacements,
        delivery.dropped_clock,
        delivery.clock_writer_replacements
    );
    println!("plant: tracking figures: {}", serde_json::to_string(&metrics)?);
    if let Some(dir) = &config.output_dir {
        let final_state = run.final_state.context("no final state")?;
        quad_nodes::output::write_run(
            dir,
            scenario,
            config.run_label,
            &samples,
            &metrics,
            final_state,
            run.wall_time_s,
        )?;
        // The plant's own counters, beside the figures (metrics.json has the
        // format every flight of the project shares).
        let counters = serde_json::json!({
            "steps": run.steps,
            "planned_steps": scenario.steps(),
            "interrupted": run.interrupted,
            "rejected_commands": run.rejected_commands,
            "failsafe_steps": run.failsafe_steps,
            "steps_without_reference": missing,
            "missed_periods": run.missed_periods,
            "wall_time_s": run.wall_time_s,
            "delivery": delivery,
        });
        std::fs::write(dir.join("plant.json"), serde_json::to_string_pretty(&counters)? + "\n")
            .with_context(|| format!("cannot write {}", dir.join("plant.json").display()))?;
        println!("plant: wrote {}", dir.display());
    }
    Ok(())
}
