//! The plant node's decisions: the flight of the scenario's vehicle driven by
//! `command` messages.
//!
//! The physics is [`quad_sim::Flight`], the figures [`quad_sim::MetricsRecorder`],
//! the same two the in-process loop uses, so a lock-step flight over DDS is the
//! in-process flight by construction (the DDS tests keep checking it).
//!
//! Timing:
//! - lock-step: the plant advances one step only when the command answering its
//!   latest odometry (same `header.stamp`) arrives; simulated time stands still
//!   while it waits. Deterministic.
//! - real time: the node calls [`PlantCore::on_periods`] at `1/dt` on the wall
//!   clock and the step flies the latest valid command, if it is fresh: it came
//!   within `command_timeout_s` of simulated time, *and* the odometry it answers
//!   (its stamp) is at most `max_command_age_s` old. A command that answers a
//!   state tens of milliseconds old (a delayed link, a starved controller) is
//!   not obeyed as if it were current: a few tens of milliseconds of delay in
//!   the loop are enough to make the paper's controllers diverge. Without a
//!   fresh command the plant flies the vehicle itself with the built-in PID,
//!   holding the position where the commands stopped (an autopilot's
//!   position-hold failsafe). At the start, and after each failsafe, it hands
//!   the vehicle to the commands only once they have been fresh on every period
//!   for `command_steady_s`: a link that is still being repaired (discovery
//!   under packet loss, a controller catching up) does not get the vehicle.
//!
//! Tracking figures: each flown step waits in a queue for the reference of its
//! stamp (the `reference` topic), then is recorded in order; a step whose
//! reference never comes is left out of the figures and counted.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use quad_control::{build_controller, BindingLimits, Controller, ControllerKind, FlightState, Reference};
use quad_model::attitude::tilt_rad;
use quad_model::{EulerAngles, ParamError, Quadrotor, VehicleState, Wind};
use quad_msgs::{
    limits_from_command, odometry_from_state, reference_from_msg, rotor_thrusts_from_command, stamp_key, step_stamp,
    Odometry, ReferenceLimits, RotorCommand, Time, TrajectoryReference,
};
use quad_sim::{Actuation, Flight, Metrics, MetricsRecorder, Sample, Scenario};

use crate::{bounded, notice, Notice, Throttle};

mod latency;
mod pacing;
use latency::Latency;
pub use latency::LatencyFigures;
pub use pacing::{RepeatDelay, FIRST_REPEAT, REFERENCE_DRAIN};

/// How the plant paces itself (in the report: `lockstep`, `realtime`, the
/// values of the `timing_mode` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Timing {
    /// One step per answered odometry; deterministic.
    LockStep,
    /// `1/dt` steps per second of wall time, on the latest command.
    RealTime,
}

/// What a real-time plant does with the periods it missed (its loop was kept
/// from running for longer than a period: a loaded machine, a slow write);
/// named `stretch`, `skip` (the `overrun_policy` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OverrunPolicy {
    /// One step per period taken: simulated time falls behind wall time by the
    /// missed periods (the flight is stretched; every step is flown on a command
    /// checked for freshness, with its odometry published).
    Stretch,
    /// Simulated time stays on wall time: the missed periods' steps are flown at
    /// once, each on the command held then (as the real vehicle would have kept
    /// flying), and one odometry is published after them.
    Skip,
}

/// A period start later than this counts as late (the figure of
/// `periods_late_over_100us`).
pub const LATE_PERIOD: Duration = Duration::from_micros(100);

/// The plant's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantConfig {
    /// What to fly (vehicle, wind, duration, step, metrics settings).
    pub scenario: Scenario,
    /// Lock-step or real time.
    pub timing: Timing,
    /// Real time: simulated time without a new command that starts the failsafe, s.
    pub command_timeout_s: f64,
    /// Real time: the oldest odometry (by the command's stamp, simulated s) a
    /// command may answer and still be flown.
    pub max_command_age_s: f64,
    /// Real time: how long commands must have been fresh on every period before
    /// the plant hands them the vehicle (at the start and after a failsafe),
    /// simulated s.
    pub command_steady_s: f64,
    /// Whether references are paired with the flown steps for the figures.
    pub record_reference: bool,
    /// Real time: what missed periods do to simulated time.
    pub overrun_policy: OverrunPolicy,
}

/// Flown steps waiting for their reference, at the most: past this the oldest is
/// recorded without one (a reference stream that lags more than this is broken,
/// and the queue must not grow with the flight).
const PENDING_LIMIT: usize = 20_000;

/// Steps the oldest waiting step may lag the current one, once a reference for a
/// later step has come, before it is recorded without its own: references come
/// in order, so its reference was lost (sent before this plant's reader matched
/// the reference node, typically). Without this, one lost reference at the start
/// held every later step back until the end of the flight. A lock-step plant that
/// waits makes the reference node re-send its window, far less than this.
const REFERENCE_GRACE_STEPS: usize = 1_000;

/// What became of a command.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandOutcome {
    /// Lock-step: it answered the current odometry; the plant flew one step.
    Stepped,
    /// Real time: kept for the next periods.
    Kept,
    /// An answer to an odometry already flown (lock-step), ignored.
    Stale,
    /// Refused (non-finite or out-of-range rotor thrusts); counted, and said
    /// in the notices, throttled (the first, then a count every
    /// [`crate::NOTICE_PERIOD`]).
    Rejected,
    /// Lock-step: refused because more than one publisher sends commands.
    Duplicate,
}

/// Lock-step: how long the first step waits for its reference (wall time).
pub const FIRST_REFERENCE_WAIT: Duration = Duration::from_secs(2);

/// How long a publisher of `command` counts as active after its last command.
pub const SOURCE_WINDOW: Duration = Duration::from_secs(1);

/// Publishers of `command` remembered at the most.
const MAX_SOURCES: usize = 8;

/// The plant's own safety net: position hold with the built-in PID.
struct Failsafe {
    controller: Box<dyn Controller + Send>,
    hold: Option<Reference>,
    active: bool,
}

impl Failsafe {
    /// The failsafe's actuation: its rotor thrusts and the limits that cut them,
    /// recorded like a controller's.
    fn actuation(&mut self, state: &VehicleState, dt_s: f64) -> Actuation {
        let hold = *self.hold.get_or_insert_with(|| {
            let yaw = EulerAngles::from_quaternion(&state.attitude).yaw_rad;
            Reference::hold(state.position_m, yaw)
        });
        match self.controller.update(&FlightState::from(state), &hold, dt_s) {
            Ok(out) => Actuation::of(&out),
            // Only a non-finite state gets here; nothing can fly it.
            Err(_) => Actuation {
                rotor_thrusts_n: [0.0; 4],
                saturated: false,
                limits: BindingLimits::default(),
            },
        }
    }

    fn release(&mut self) {
        self.hold = None;
        self.active = false;
        self.controller.reset();
    }
}

/// What a flight leaves behind (in the flight report, [`crate::report`], as
/// these keys).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightSummary {
    /// The tracking figures (metrics.json's, without `wall_time_s`).
    #[serde(deserialize_with = "crate::report::metrics_with_nulls")]
    pub metrics: Metrics,
    /// Steps flown.
    pub steps: usize,
    /// Steps the scenario asked for.
    pub planned_steps: usize,
    /// The vehicle was lost (non-finite, tilted past 90 degrees, or farther than
    /// the divergence bound).
    pub diverged: bool,
    /// Commands refused.
    pub rejected_commands: u64,
    /// Steps the plant's own failsafe flew.
    pub failsafe_steps: usize,
    /// Flown steps without a received reference (left out of the figures).
    pub steps_without_reference: usize,
    /// Real time: deadlines the loop could not take before the next one passed.
    pub missed_periods: usize,
    /// Real time: deadlines that passed.
    pub periods: u64,
    /// Real time: periods that started more than [`LATE_PERIOD`] late (missed
    /// ones included).
    pub late_periods: u64,
    /// Commands that arrived while more than one publisher sent them (refused in
    /// lock-step).
    pub duplicate_commands: u64,
    /// Real time: failsafe steps flown because the latest command answered
    /// odometry older than `max_command_age_s` (part of `failsafe_steps`).
    pub stale_command_steps: usize,
    /// Odometry-to-command latency.
    pub latency: Option<LatencyFigures>,
    /// Simulated time at which the start-up ended, s: real time, when the
    /// plant first handed the vehicle from its own hold to the controller;
    /// lock-step, at the first step flown. Before it, latency is mostly
    /// discovery and (secured) the key exchange: seconds, not the loop's.
    pub startup_end_s: Option<f64>,
    /// Odometry-to-command latency of the answers after [`Self::startup_end_s`]
    /// (the loop's own; later failsafe episodes included).
    pub latency_after_startup: Option<LatencyFigures>,
    /// The state at the end.
    #[serde(with = "crate::report::final_state")]
    pub final_state: VehicleState,
}

/// The plant's state machine.
pub struct PlantCore {
    config: PlantConfig,
    /// Physics steps per command: the scenario's `control_rate_hz` (1 without).
    hold_steps: usize,
    flight: Flight<Wind>,
    recorder: MetricsRecorder,
    failsafe: Failsafe,
    max_thrust_n: f64,
    reference_limits: ReferenceLimits,
    /// Real time: the latest valid command.
    latest_command: Option<HeldCommand>,
    /// Real time: simulated time since which commands have been fresh on every period.
    fresh_since_s: Option<f64>,
    /// Flown steps waiting for their reference.
    pending: VecDeque<Sample>,
    references: BTreeMap<(i32, u32), [f64; 3]>,
    /// Recorded steps the node has not taken yet (for its CSV).
    finished: Vec<Sample>,
    latency: Latency,
    /// See [`FlightSummary::startup_end_s`].
    startup_end_s: Option<f64>,
    diverged: bool,
    rejected_commands: u64,
    rejected_command_notices: Throttle,
    failsafe_steps: usize,
    steps_without_reference: usize,
    missed_periods: usize,
    stale_command_steps: usize,
    periods: u64,
    late_periods: u64,
    /// Publishers of `command` and when each was last heard.
    sources: Vec<(u64, Instant)>,
    duplicate_commands: u64,
    duplicates_said: bool,
    /// Lock-step: when the first command for step 0 came (the wait for its reference).
    first_command_at: Option<Instant>,
    first_reference_given_up: bool,
    /// The rotor thrusts and the wind of the last step flown (for the markers).
    last_flown: Option<([f64; 4], [f64; 3])>,
}

/// Real time: a valid command as the plant keeps it between periods.
#[derive(Debug, Clone, Copy)]
struct HeldCommand {
    actuation: Actuation,
    /// Simulated time it came at, s.
    received_s: f64,
    /// Simulated time of the odometry it answers (its stamp), s.
    answers_s: f64,
}

impl std::fmt::Debug for PlantCore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlantCore")
            .field("step", &self.flight.step_index())
            .field("timing", &self.config.timing)
            .finish_non_exhaustive()
    }
}

impl PlantCore {
    /// A plant at step 0 of the scenario.
    pub fn new(config: PlantConfig) -> Result<Self, ParamError> {
        let scenario = &config.scenario;
        scenario.validate()?;
        let model = Quadrotor::new(scenario.vehicle.clone())?;
        let flight = Flight::new(scenario, model, Wind::new(scenario.wind.clone()));
        let recorder = MetricsRecorder::new(scenario, flight.onset_s());
        let failsafe = Failsafe {
            controller: build_controller(ControllerKind::Pid, &scenario.gains, &scenario.vehicle)?,
            hold: None,
            // Real time starts in the plant's own hold, until commands are steady.
            active: config.timing == Timing::RealTime,
        };
        Ok(Self {
            hold_steps: scenario.control_hold_steps(),
            max_thrust_n: scenario.vehicle.rotor_max_thrust_n,
            flight,
            recorder,
            failsafe,
            reference_limits: ReferenceLimits::default(),
            latest_command: None,
            fresh_since_s: None,
            pending: VecDeque::new(),
            references: BTreeMap::new(),
            finished: Vec::new(),
            latency: Latency::new(),
            startup_end_s: None,
            diverged: false,
            rejected_commands: 0,
            rejected_command_notices: Throttle::default(),
            failsafe_steps: 0,
            steps_without_reference: 0,
            missed_periods: 0,
            stale_command_steps: 0,
            periods: 0,
            late_periods: 0,
            sources: Vec::new(),
            duplicate_commands: 0,
            duplicates_said: false,
            first_command_at: None,
            first_reference_given_up: false,
            last_flown: None,
            config,
        })
    }

    /// The scenario flown.
    pub fn scenario(&self) -> &Scenario {
        &self.config.scenario
    }

    /// Whether references are paired with the flown steps for the figures.
    pub fn records_reference(&self) -> bool {
        self.config.record_reference
    }

    /// Lock-step or real time.
    pub fn timing(&self) -> Timing {
        self.config.timing
    }

    /// Steps flown so far.
    pub fn steps(&self) -> usize {
        self.flight.step_index()
    }

    /// Simulated time of the current step, s.
    pub fn t_s(&self) -> f64 {
        self.flight.t_s()
    }

    /// The stamp of the current step (of its odometry, and of the command that
    /// answers it).
    pub fn stamp(&self) -> Time {
        step_stamp(self.flight.step_index(), self.flight.dt_s())
    }

    /// Whether the plant is at a control update (a step index that is a
    /// multiple of the scenario's hold: every step without `control_rate_hz`):
    /// the node publishes odometry there only, so the controller runs at the
    /// control rate and its command is held in between (zero-order hold), as
    /// `quad_sim::run_loop` does.
    pub fn at_control_tick(&self) -> bool {
        self.flight.step_index().is_multiple_of(self.hold_steps)
    }

    /// Whether the flight is over: every step flown, or the vehicle lost.
    pub fn is_over(&self) -> bool {
        self.flight.is_over() || self.diverged
    }

    /// Whether the vehicle was lost.
    pub fn diverged(&self) -> bool {
        self.diverged
    }

    /// The rotor thrusts (N) and the wind (world ENU, m/s) of the last step
    /// flown; `None` before the first.
    pub fn last_flown(&self) -> Option<([f64; 4], [f64; 3])> {
        self.last_flown
    }

    /// Whether the real-time failsafe flies the vehicle.
    pub fn failsafe_active(&self) -> bool {
        self.failsafe.active
    }

    /// The odometry of the current step.
    pub fn odometry(&self) -> Odometry {
        odometry_from_state(self.stamp(), &FlightState::from(self.flight.state()))
    }

    /// The node published the current odometry at `now` (for the latency figure).
    pub fn odometry_sent(&mut self, now: Instant) {
        let stamp = self.stamp();
        self.latency.sent(stamp, now);
    }

    /// A command from the publisher `source` (any stable id of the DDS writer)
    /// arrived at `now`. Commands from more than one publisher within
    /// [`SOURCE_WINDOW`] (two controllers, a stray `ros2 topic pub`) are said
    /// (once per episode) and counted; in lock-step they are refused until one
    /// publisher is left, because a flight stepped by whichever answer comes first
    /// is no longer deterministic. A killed publisher stops counting once it has
    /// been silent for the window.
    pub fn on_command_from(
        &mut self,
        command: &RotorCommand,
        source: u64,
        now: Instant,
    ) -> (CommandOutcome, Vec<Notice>) {
        let mut notices = Vec::new();
        self.sources
            .retain(|(_, seen)| now.saturating_duration_since(*seen) <= SOURCE_WINDOW);
        match self.sources.iter_mut().find(|(id, _)| *id == source) {
            Some(entry) => entry.1 = now,
            None => {
                if self.sources.len() >= MAX_SOURCES {
                    self.sources.remove(0);
                }
                self.sources.push((source, now));
            }
        }
        let publishers = self.sources.len();
        if publishers > 1 {
            self.duplicate_commands += 1;
            if !self.duplicates_said {
                self.duplicates_said = true;
                let what = match self.config.timing {
                    Timing::LockStep => {
                        "lock-step: not stepping until one is left (a flight stepped by whichever \
                                         answer comes first would not be deterministic)"
                    }
                    Timing::RealTime => "real time: flying the latest command of any of them",
                };
                notices.push(notice!(
                    Error,
                    "commands from {publishers} publishers on `command` within {} s at t = {:.3} s: more than one \
                     controller (or a stray publisher); {what}",
                    SOURCE_WINDOW.as_secs_f64(),
                    self.t_s()
                ));
            }
            if self.config.timing == Timing::LockStep {
                return (CommandOutcome::Duplicate, notices);
            }
        } else if std::mem::take(&mut self.duplicates_said) {
            notices.push(notice!(
                Info,
                "one publisher on `command` again at t = {:.3} s",
                self.t_s()
            ));
        }
        let (outcome, more) = self.on_command(command, now);
        notices.extend(more);
        (outcome, notices)
    }

    /// A command arrived at `now` (from the one publisher there is: see
    /// [`Self::on_command_from`]). In lock-step a command for the current stamp
    /// flies the step at once.
    pub fn on_command(&mut self, command: &RotorCommand, now: Instant) -> (CommandOutcome, Vec<Notice>) {
        self.latency
            .answered(command.header.stamp, now, self.startup_end_s.is_some());
        let thrusts = match rotor_thrusts_from_command(command, self.max_thrust_n) {
            Ok(t) => t,
            Err(e) => {
                self.rejected_commands += 1;
                let notice = notice!(
                    Warn,
                    "rejected command #{}: {}",
                    self.rejected_commands,
                    bounded(&e.to_string())
                );
                let said = self.rejected_command_notices.say(now, notice);
                return (CommandOutcome::Rejected, said.into_iter().collect());
            }
        };
        match self.config.timing {
            Timing::LockStep if command.header.stamp == self.stamp() && !self.is_over() => {
                if let Some(waiting) = self.wait_for_first_reference(now) {
                    return waiting;
                }
                // The command is held for the scenario's hold (one step without
                // control_rate_hz), up to the end of the flight.
                let actuation = actuation_of_command(command, thrusts);
                let mut notices = Vec::new();
                for _ in 0..self.hold_steps {
                    if self.is_over() || self.diverged {
                        break;
                    }
                    notices.extend(self.fly(&actuation));
                }
                self.startup_end_s.get_or_insert(self.t_s());
                (CommandOutcome::Stepped, notices)
            }
            Timing::LockStep => (CommandOutcome::Stale, Vec::new()),
            Timing::RealTime => {
                self.latest_command = Some(HeldCommand {
                    actuation: actuation_of_command(command, thrusts),
                    received_s: self.t_s(),
                    answers_s: command.header.stamp.as_seconds(),
                });
                (CommandOutcome::Kept, Vec::new())
            }
        }
    }

    /// Lock-step, step 0: the references the reference node sent before this
    /// plant's reader matched it are lost to the figures (volatile durability),
    /// and with them the first window of steps. So the first step waits (the
    /// command is dropped; the node re-sends its odometry and `/clock`, the
    /// reference node re-sends its window, the controller answers the repeat)
    /// until the reference of step 0 is here, for [`FIRST_REFERENCE_WAIT`] at
    /// the most: a plant flown without a reference node still flies.
    fn wait_for_first_reference(&mut self, now: Instant) -> Option<(CommandOutcome, Vec<Notice>)> {
        if !self.config.record_reference || self.flight.step_index() > 0 {
            return None;
        }
        if self.references.contains_key(&stamp_key(&self.stamp())) {
            return None;
        }
        let since = *self.first_command_at.get_or_insert(now);
        if now.saturating_duration_since(since) < FIRST_REFERENCE_WAIT {
            return Some((CommandOutcome::Stale, Vec::new()));
        }
        if std::mem::replace(&mut self.first_reference_given_up, true) {
            return None;
        }
        Some((
            CommandOutcome::Stale,
            vec![notice!(
                Warn,
                "no reference for step 0 after {} s: flying on; steps without their reference are left out of \
                 the figures",
                FIRST_REFERENCE_WAIT.as_secs_f64()
            )],
        ))
    }

    /// Real time: `periods` deadlines have passed since the last call (1 when the
    /// loop kept up), the latest `late_by` ago. Flies one step (or, with
    /// [`OverrunPolicy::Skip`], one per period passed), each on the latest fresh
    /// command or on the failsafe.
    pub fn on_periods(&mut self, periods: u64, late_by: Duration) -> Vec<Notice> {
        let periods = periods.max(1);
        self.periods += periods;
        let missed = periods - 1;
        self.missed_periods += usize::try_from(missed).unwrap_or(usize::MAX);
        // A missed period started a whole period late at least.
        self.late_periods += missed + u64::from(late_by > LATE_PERIOD);
        let steps = match self.config.overrun_policy {
            OverrunPolicy::Stretch => 1,
            OverrunPolicy::Skip => periods,
        };
        let mut notices = Vec::new();
        for _ in 0..steps {
            notices.extend(self.fly_period());
        }
        notices
    }

    fn fly_period(&mut self) -> Vec<Notice> {
        if self.is_over() {
            return Vec::new();
        }
        let dt_s = self.flight.dt_s();
        let t = self.t_s();
        let mut notices = Vec::new();
        if self.flight.step_index() == 0 {
            notices.push(notice!(
                Info,
                "the plant holds the vehicle until commands have been fresh for {} s",
                self.config.command_steady_s
            ));
        }
        let (fresh, stale) = match self.latest_command {
            Some(c) if t - c.received_s <= self.config.command_timeout_s => {
                // Half a step of slack: the stamps and `t` are sums of steps.
                let age_s = t - c.answers_s;
                if age_s <= self.config.max_command_age_s + 0.5 * dt_s {
                    (Some(c.actuation), None)
                } else {
                    (None, Some(age_s))
                }
            }
            _ => (None, None),
        };
        if fresh.is_some() {
            self.fresh_since_s.get_or_insert(t);
        } else {
            self.fresh_since_s = None;
        }
        // Fresh for `command_steady_s` (counted in periods, so that the hand-over
        // does not depend on how the times round).
        let steady = self
            .fresh_since_s
            .is_some_and(|since| t - since >= self.config.command_steady_s - 0.5 * dt_s);
        let actuation = match fresh {
            Some(actuation) if !self.failsafe.active || steady => {
                if self.failsafe.active {
                    self.failsafe.release();
                    self.startup_end_s.get_or_insert(t);
                    notices.push(notice!(
                        Info,
                        "commands are back at t = {t:.3} s (fresh for {} s): failsafe released",
                        self.config.command_steady_s
                    ));
                }
                actuation
            }
            _ => {
                if !self.failsafe.active {
                    self.failsafe.active = true;
                    let why = match (stale, self.latest_command) {
                        (Some(age_s), _) => format!(
                            "the latest command answers odometry {:.1} ms old (max_command_age_s {} s)",
                            age_s * 1e3,
                            self.config.max_command_age_s
                        ),
                        (None, None) => "no command yet".to_owned(),
                        (None, Some(_)) => format!("no new command for {} s", self.config.command_timeout_s),
                    };
                    // Wording kept: "no valid command for .. at t = .." is what
                    // log readers (docker/check_flight.py) look for.
                    notices.push(notice!(
                        Warn,
                        "no valid command for {} s at t = {t:.3} s ({why}): failsafe position hold",
                        self.config.command_timeout_s
                    ));
                }
                if stale.is_some() {
                    self.stale_command_steps += 1;
                }
                self.failsafe_steps += 1;
                let state = *self.flight.state();
                self.failsafe.actuation(&state, dt_s)
            }
        };
        notices.extend(self.fly(&actuation));
        notices
    }

    /// A reference arrived: kept for the figures if the controller would accept
    /// it (a refused reference is not one the vehicle was flying).
    pub fn on_reference(&mut self, msg: &TrajectoryReference) -> Vec<Notice> {
        if !self.config.record_reference || reference_from_msg(msg, &self.reference_limits).is_err() {
            return Vec::new();
        }
        let key = stamp_key(&msg.header.stamp);
        // Older than every step still waiting: its step was recorded already.
        if self
            .pending
            .front()
            .is_some_and(|s| key < stamp_key(&step_stamp_of(s, self.flight.dt_s())))
        {
            return Vec::new();
        }
        self.references
            .insert(key, [msg.position.x, msg.position.y, msg.position.z]);
        self.record_paired()
    }

    /// Whether every flown step has been recorded (its reference came, or none is
    /// awaited).
    pub fn all_recorded(&self) -> bool {
        self.pending.is_empty()
    }

    /// The recorded steps since the last call, in order (for the node's CSV).
    pub fn take_recorded(&mut self) -> Vec<Sample> {
        std::mem::take(&mut self.finished)
    }

    /// Ends the flight: the steps still without a reference are recorded without
    /// one; returns the figures and the counters.
    pub fn finish(&mut self) -> FlightSummary {
        while let Some(sample) = self.pending.pop_front() {
            self.steps_without_reference += 1;
            self.finished.push(sample);
        }
        let steps = self.flight.step_index();
        let figures = |h: &hdrhistogram::Histogram<u64>| {
            (!h.is_empty()).then(|| LatencyFigures {
                answers: h.len(),
                p50_us: h.value_at_quantile(0.5),
                p99_us: h.value_at_quantile(0.99),
                max_us: h.max(),
            })
        };
        FlightSummary {
            metrics: self.recorder.finish(steps, self.diverged),
            steps,
            planned_steps: self.flight.planned_steps(),
            diverged: self.diverged,
            rejected_commands: self.rejected_commands,
            failsafe_steps: self.failsafe_steps,
            steps_without_reference: self.steps_without_reference,
            missed_periods: self.missed_periods,
            stale_command_steps: self.stale_command_steps,
            periods: self.periods,
            late_periods: self.late_periods,
            duplicate_commands: self.duplicate_commands,
            latency: figures(&self.latency.histogram),
            startup_end_s: self.startup_end_s,
            latency_after_startup: figures(&self.latency.after_startup),
            final_state: *self.flight.state(),
        }
    }

    fn fly(&mut self, actuation: &Actuation) -> Vec<Notice> {
        let sample = self.flight.step(actuation);
        self.last_flown = Some((sample.rotor_thrusts_n, sample.wind_mps));
        let state = self.flight.state();
        let mut notices = Vec::new();
        if !state.is_finite() || tilt_rad(&state.attitude) > std::f64::consts::FRAC_PI_2 {
            self.diverged = true;
            notices.push(notice!(Error, "the vehicle is lost at t = {:.3} s", self.t_s()));
        }
        if self.config.record_reference {
            self.pending.push_back(sample);
            while self.pending.len() > PENDING_LIMIT {
                if let Some(old) = self.pending.pop_front() {
                    self.steps_without_reference += 1;
                    self.finished.push(old);
                }
            }
            notices.extend(self.record_paired());
        } else {
            self.finished.push(sample);
        }
        notices
    }

    /// Records, in order, the waiting steps whose reference has come.
    fn record_paired(&mut self) -> Vec<Notice> {
        let dt_s = self.flight.dt_s();
        let mut notices = Vec::new();
        while let Some(front) = self.pending.front() {
            let key = stamp_key(&step_stamp_of(front, dt_s));
            let Some(reference) = self.references.get(&key).copied() else {
                let front_step = (front.t_s / dt_s).round() as usize;
                let lost = self.flight.step_index().saturating_sub(front_step) > REFERENCE_GRACE_STEPS
                    && self.references.range(key..).next().is_some();
                if !lost {
                    break;
                }
                if let Some(sample) = self.pending.pop_front() {
                    self.steps_without_reference += 1;
                    self.finished.push(sample);
                }
                continue;
            };
            let Some(sample) = self.pending.pop_front() else { break };
            let sample = sample.with_reference(reference);
            if sample.error_m > self.config.scenario.metrics.divergence_error_m && !self.diverged {
                self.diverged = true;
                notices.push(notice!(
                    Error,
                    "the vehicle is lost at t = {:.3} s: {:.2} m from the reference",
                    sample.t_s,
                    sample.error_m
                ));
            }
            self.recorder.record_sample(&sample);
            self.finished.push(sample);
            // This step's reference and any older one are done with.
            self.references = self.references.split_off(&key);
            self.references.remove(&key);
        }
        notices
    }
}

/// What the plant flies on a checked command: its rotor thrusts, and the limits
/// the sender says bound (recorded with the step, as the in-process loop records
/// the controller's own).
fn actuation_of_command(command: &RotorCommand, rotor_thrusts_n: [f64; 4]) -> Actuation {
    Actuation {
        rotor_thrusts_n,
        saturated: command.saturated,
        limits: limits_from_command(command),
    }
}

/// The stamp of the step a sample records.
fn step_stamp_of(sample: &Sample, dt_s: f64) -> Time {
    step_stamp((sample.t_s / dt_s).round() as usize, dt_s)
}

#[cfg(test)]
mod tests;
