//! The controller node's decisions.
//!
//! Each odometry message is answered by one command stamped with the odometry's
//! stamp. Which reference it flies to (`reference_mode`):
//!
//! - `stamped`: the reference of the same stamp. The `reference` node publishes
//!   ahead of the plant, so it is normally there; otherwise the controller waits
//!   up to `reference_wait_s` and then uses the newest earlier reference, and
//!   says so. This keeps a lock-step flight deterministic.
//! - `latest`: the newest valid reference received (a `TrajectoryReference` on
//!   `reference` or a `geometry_msgs/PoseStamped` set-point on `setpoint`),
//!   whatever its stamp, held as it is (zero-order: its position, and its
//!   velocity and acceleration as feed-forward if it has them) until a newer one
//!   arrives. This is how a planner, a joystick node or `ros2 topic pub` drives
//!   the vehicle, at any rate.
//! - `auto` (the default): `stamped` while a per-step reference stream runs,
//!   `latest` otherwise. A per-step stream (the `reference` node) is one that
//!   answered an odometry of the last [`PER_STEP_MEMORY_S`] of simulated time
//!   by its exact stamp while it held references for later steps too.
//!   Simulated time, not wall time: a lock-step flight that stands still (a
//!   controller re-connecting for seconds) keeps its stream. When the wait for
//!   a missing stamped reference ends (`reference_wait_s`), the stream counts
//!   as stopped (a reference node that died), and `latest` flies on at once.
//!
//! A held set-point older than `setpoint_timeout_s` (wall time since it
//! arrived) is stale: the vehicle holds the set-point's position and yaw with
//! zero velocity and acceleration (no feed-forward from a sender that has gone
//! quiet), and the controller says so, once, until a fresh one comes.
//!
//! A repeated odometry (the lock-step plant re-sending while it waits) is
//! answered with the same command again, never computed twice. The law is never
//! stepped over more than [`MAX_LAW_STEP_S`] at once: after a longer gap between
//! answers its integrators advance by that bound, not by the gap.
//!
//! Failsafe: when no valid odometry has arrived for `odom_timeout_s`, the
//! controller cannot close the loop, so it commands all four rotors at hover
//! thrust with zero moments (level, no correction: the least harmful blind
//! output) at every tick, with `status.failsafe_active`. When odometry returns,
//! it restarts its law from the current state, unless the plant's time stood
//! still meanwhile (a lock-step plant that waited on a slow reader, a paused
//! plant): then the vehicle flew only on our commands and the law goes on.
//!
//! Swaps: a new `controller_type` or new gains build a new law that takes the
//! old one's integrators over (bumpless), between two steps.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use nalgebra::Vector3;

use quad_control::{build_controller, Controller, ControllerGains, ControllerKind, FlightState, Reference};
use quad_model::{Mixer, VehicleParams, Wrench};
use quad_msgs::{
    flight_state_from_odometry, reference_from_msg, reference_from_pose, rotor_command_from_output, stamp_key,
    status_to_msg, ControllerStatus, Header, Odometry, PoseStamped, ReferenceLimits, RotorCommand, StateLimits,
    StatusCounters, Time, TrajectoryReference,
};

use crate::{notice, Notice, Throttle};

/// What the controller sends.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// On `command`.
    Command(RotorCommand),
    /// On `status`.
    Status(ControllerStatus),
    /// To the log.
    Notice(Notice),
}

/// The controller's settings (start-up parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerConfig {
    /// The scenario's step: the time step of the law when odometry comes at it, s.
    pub dt_s: f64,
    /// The scenario's control period (`dt_s` times its hold; `dt_s` without
    /// `control_rate_hz`): the plant sends odometry at this period, and the law
    /// steps exactly this when two stamps are one period apart, as
    /// `quad_sim::run_loop` does.
    pub control_dt_s: f64,
    /// Odometry older than this (wall time) triggers the failsafe, s.
    pub odom_timeout_s: f64,
    /// How long to wait for the reference of an odometry's stamp, wall s.
    pub reference_wait_s: f64,
    /// Which reference an odometry is answered with.
    pub reference_mode: ReferenceMode,
    /// A held set-point older than this (wall s since it arrived) is stale.
    pub setpoint_timeout_s: f64,
    /// Simulated time between status messages, s.
    pub status_period_s: f64,
    /// Once it has flown: odometry age (wall s) after which the DDS participant
    /// is re-created; 0 = never.
    pub reconnect_after_s: f64,
    /// The scenario's figures of merit: `status.lost_track` uses its transient and
    /// lost-track bounds, so the controller's verdict is the plant's metrics.json's.
    pub metrics: quad_sim::MetricsParams,
}

/// Which reference an odometry is answered with (see the module docs); named
/// `auto`, `stamped`, `latest` (the `reference_mode` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReferenceMode {
    /// `stamped` while a reference stream runs ahead, `latest` otherwise.
    Auto,
    /// The reference of the odometry's stamp (deterministic lock-step).
    Stamped,
    /// The newest valid reference or set-point, held.
    Latest,
}

/// How long, in simulated seconds, a reference stream that paired an odometry
/// by its exact stamp counts as a per-step stream.
pub const PER_STEP_MEMORY_S: f64 = 1.0;

/// The longest time step the law is integrated over in one update, s: 20 steps
/// of the paper's 1 kHz. A longer gap between two answered odometries (a plant
/// that flew on its own, a lost link) would otherwise enter the integrators and
/// the command filter as one huge step.
pub const MAX_LAW_STEP_S: f64 = 0.02;

/// The newest reference received, whatever its source.
#[derive(Debug, Clone, Copy)]
struct Latest {
    reference: Reference,
    received: Instant,
}

/// A change to the law, from the live parameters (already validated).
#[derive(Debug, Clone, PartialEq)]
pub enum LawChange {
    /// Fly another controller.
    Kind(ControllerKind),
    /// New gains for every controller.
    Gains(Box<ControllerGains>),
}

/// Simulated time the plant may advance between our last answered odometry and
/// the one that ends a failsafe, for the law to carry on: a few steps, well under
/// the real-time plant's own command timeout (0.05 s), after which it would have
/// flown on its failsafe instead of on our commands.
const CONTINUATION_STEPS: f64 = 10.0;

/// The longest wait between two re-connections, s.
const RECONNECT_DELAY_CAP_S: f64 = 60.0;

/// Whether the odometry stamped `t_s`, the first after a failsafe, continues the
/// flight where our last answer (at `last_answered_s`) left it: then the plant's
/// time stood still while our odometry stopped (the lock-step plant never steps
/// without our command), and the law goes on. Otherwise (real time moved on, or a
/// restarted plant's time started again) the law restarts from the new state.
pub fn plant_waited_for_commands(last_answered_s: Option<f64>, t_s: f64, dt_s: f64) -> bool {
    last_answered_s.is_some_and(|last| {
        let gap_s = t_s - last;
        gap_s >= -1e-9 && gap_s <= CONTINUATION_STEPS * dt_s + 1e-9
    })
}

/// When the controller re-creates its DDS participant.
///
/// rustdds 0.15 joins its multicast groups on the interfaces present when the
/// participant starts; a host whose interface goes and comes back (a link flap,
/// `docker network disconnect` and `connect`) never receives the plant's
/// multicast odometry again (docs/docker.md, finding 2). A new participant joins
/// them again. Only after having flown (a controller started before the plant
/// waits as long as it takes), and with a delay that doubles at each attempt that
/// brings no odometry, up to 60 s (`RECONNECT_DELAY_CAP_S`), so a controller whose
/// plant has simply ended does not churn.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconnection {
    after_s: f64,
    delay_s: f64,
    last_attempt: Option<Instant>,
    attempts_without_odometry: u32,
    total: u32,
}

impl Reconnection {
    /// Re-connects after `after_s` without odometry; 0 never.
    pub fn new(after_s: f64) -> Self {
        Self {
            after_s,
            delay_s: after_s,
            last_attempt: None,
            attempts_without_odometry: 0,
            total: 0,
        }
    }

    /// Whether to re-create the participant now, the last odometry having come at
    /// `last_odometry` (never: no).
    pub fn due(&self, last_odometry: Option<Instant>, now: Instant) -> bool {
        let Some(last_odometry) = last_odometry else {
            return false;
        };
        if self.after_s <= 0.0 {
            return false;
        }
        let since = self.last_attempt.map_or(last_odometry, |t| t.max(last_odometry));
        now.saturating_duration_since(since).as_secs_f64() > self.delay_s
    }

    /// A re-connection was made at `now`: the next waits twice as long.
    pub fn attempted(&mut self, now: Instant) {
        self.last_attempt = Some(now);
        self.attempts_without_odometry += 1;
        self.total += 1;
        self.delay_s = (self.delay_s * 2.0).min(RECONNECT_DELAY_CAP_S.max(self.after_s));
    }

    /// Odometry arrived: returns how many attempts it took, when there were any.
    pub fn odometry_back(&mut self) -> Option<u32> {
        self.delay_s = self.after_s;
        let attempts = std::mem::take(&mut self.attempts_without_odometry);
        (attempts > 0).then_some(attempts)
    }

    /// Re-connections so far.
    pub fn total(&self) -> u32 {
        self.total
    }

    /// The current delay, s.
    pub fn delay_s(&self) -> f64 {
        self.delay_s
    }
}

/// Why the controller could not start.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The gains or the vehicle do not make a law.
    #[error("cannot build the {kind} law: {error}")]
    Law {
        /// Which law.
        kind: ControllerKind,
        /// Why (in the message, not as `source()`: printed once).
        error: quad_model::ParamError,
    },
}

/// An odometry waiting for its reference.
#[derive(Debug, Clone, Copy)]
struct Pending {
    stamp: Time,
    state: FlightState,
    since: Instant,
}

/// The controller's state machine.
pub struct ControllerCore {
    config: ControllerConfig,
    kind: ControllerKind,
    gains: ControllerGains,
    vehicle: VehicleParams,
    mixer: Mixer,
    law: Box<dyn Controller + Send>,
    references: BTreeMap<(i32, u32), Reference>,
    pending: Option<Pending>,
    last_answer: Option<RotorCommand>,
    last_stamp_s: Option<f64>,
    last_odometry: Option<Instant>,
    failsafe: bool,
    counters: StatusCounters,
    last_status_s: f64,
    state_limits: StateLimits,
    reference_limits: ReferenceLimits,
    reconnection: Reconnection,
    latest: Option<Latest>,
    /// When a reference stamped ahead of the newest odometry last arrived.
    /// Simulated time of the last odometry answered with the reference of its
    /// own stamp.
    last_exact_s: Option<f64>,
    /// The latest stamp of any `reference` message received, s.
    newest_reference_s: Option<f64>,
    stale_setpoint: bool,
    clamped_steps: u64,
    throttles: Throttles,
    track: quad_sim::LostTrackMonitor,
}

/// One throttle per kind of repeated notice.
#[derive(Debug, Clone, Default)]
struct Throttles {
    rejected_odometry: Throttle,
    rejected_reference: Throttle,
    fallback: Throttle,
    clamped: Throttle,
}

impl std::fmt::Debug for ControllerCore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerCore")
            .field("kind", &self.kind)
            .field("failsafe", &self.failsafe)
            .field("last_stamp_s", &self.last_stamp_s)
            .finish_non_exhaustive()
    }
}

impl ControllerCore {
    /// A controller flying `kind` with `gains` on the nominal `vehicle`.
    pub fn new(
        config: ControllerConfig,
        kind: ControllerKind,
        gains: ControllerGains,
        vehicle: VehicleParams,
    ) -> Result<Self, ControllerError> {
        let law = build_controller(kind, &gains, &vehicle).map_err(|error| ControllerError::Law { kind, error })?;
        Ok(Self {
            reconnection: Reconnection::new(config.reconnect_after_s),
            config,
            kind,
            gains,
            mixer: Mixer::new(&vehicle),
            vehicle,
            law,
            references: BTreeMap::new(),
            pending: None,
            last_answer: None,
            last_stamp_s: None,
            last_odometry: None,
            failsafe: false,
            counters: StatusCounters::default(),
            last_status_s: f64::NEG_INFINITY,
            state_limits: StateLimits::default(),
            reference_limits: ReferenceLimits::default(),
            latest: None,
            last_exact_s: None,
            newest_reference_s: None,
            stale_setpoint: false,
            clamped_steps: 0,
            throttles: Throttles::default(),
            track: quad_sim::LostTrackMonitor::default(),
        })
    }

    /// Law updates whose time step was cut to [`MAX_LAW_STEP_S`].
    pub fn clamped_steps(&self) -> u64 {
        self.clamped_steps
    }

    /// The law flying now.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// Whether the failsafe is on.
    pub fn failsafe_active(&self) -> bool {
        self.failsafe
    }

    /// The status counters.
    pub fn counters(&self) -> StatusCounters {
        StatusCounters {
            failsafe_active: self.failsafe,
            lost_track: self.track.lost_track(),
            ..self.counters
        }
    }

    /// Other participants' writers of the command topic, as DDS discovery shows
    /// them now (the node counts them once a second): in
    /// `status.other_command_writers`, and said when they appear and when the
    /// last is gone. Two controllers on one plant fight for it: a real-time
    /// plant flies whichever command came last, a lock-step plant refuses to
    /// step while both answer (it detects them itself).
    pub fn on_other_command_writers(&mut self, count: u32) -> Vec<Output> {
        let before = std::mem::replace(&mut self.counters.other_command_writers, count);
        if before == 0 && count > 0 {
            vec![Output::Notice(notice!(
                Warn,
                "{count} other writer(s) of command: another controller, or a tool, commands this controller's \
                 plant (counted in status.other_command_writers)"
            ))]
        } else if before > 0 && count == 0 {
            vec![Output::Notice(notice!(
                Info,
                "no other writer of command any more: this controller commands the plant alone"
            ))]
        } else {
            Vec::new()
        }
    }

    /// An odometry message arrived at `now`.
    pub fn on_odometry(&mut self, odom: &Odometry, now: Instant) -> Vec<Output> {
        let mut out = Vec::new();
        let state = match flight_state_from_odometry(odom, &self.state_limits) {
            Ok(s) => s,
            Err(e) => {
                self.counters.rejected_odometry += 1;
                let notice = notice!(
                    Warn,
                    "rejected odometry #{}: {}",
                    self.counters.rejected_odometry,
                    crate::bounded(&e.to_string())
                );
                out.extend(self.throttles.rejected_odometry.say(now, notice).map(Output::Notice));
                return out;
            }
        };
        self.last_odometry = Some(now);
        if let Some(attempts) = self.reconnection.odometry_back() {
            out.push(Output::Notice(notice!(
                Info,
                "odometry is back after {attempts} re-connection(s) of the DDS participant"
            )));
        }
        if self.failsafe {
            self.failsafe = false;
            let t_s = odom.header.stamp.as_seconds();
            // The last answer's stamp, not `last_stamp_s`: a law change clears
            // that (its next step is the scenario's), and a swap during the
            // failsafe must not be taken for a new flight.
            let last_answered_s = self.last_answer.as_ref().map(|a| a.header.stamp.as_seconds());
            if plant_waited_for_commands(last_answered_s, t_s, self.config.control_dt_s) {
                out.push(Output::Notice(notice!(
                    Info,
                    "odometry is back at t = {t_s:.3} s, where it stopped: failsafe off, control law continues"
                )));
            } else {
                self.start_new_flight(odom.header.stamp);
                out.push(Output::Notice(notice!(
                    Info,
                    "odometry is back at t = {t_s:.3} s: failsafe off, control law restarted"
                )));
            }
        }
        let stamp = odom.header.stamp;
        if let Some(answer) = &self.last_answer {
            if stamp == answer.header.stamp {
                // The plant re-sent its odometry: answer again, do not step twice.
                out.push(Output::Command(answer.clone()));
                return out;
            }
            if stamp_key(&stamp) < stamp_key(&answer.header.stamp) {
                let answered_s = answer.header.stamp.as_seconds();
                let t_s = stamp.as_seconds();
                if answered_s - t_s <= CONTINUATION_STEPS * self.config.control_dt_s + 1e-9 {
                    // A little behind our last answer: a late repeat of this flight.
                    return out;
                }
                // Time went back by more than a repeat can: a new flight (a plant
                // restarted within odom_timeout_s, before our failsafe could see
                // the gap). Left as it was, every odometry stamped before our last
                // answer would be dropped as a repeat: the new lock-step flight
                // would wait at step 0 for ever.
                self.start_new_flight(stamp);
                out.push(Output::Notice(notice!(
                    Warn,
                    "odometry went back from t = {answered_s:.3} s to t = {t_s:.3} s: a new flight (a restarted \
                     plant?); control law restarted"
                )));
            }
        }
        // The wait for a reference runs from the first odometry left unanswered:
        // in real time a new odometry comes every step, and restarting the wait
        // with each would never let it end.
        let since = self.pending.map_or(now, |p| p.since);
        self.pending = Some(Pending { stamp, state, since });
        self.try_answer(now, false, &mut out);
        out
    }

    /// Forgets the flight flown so far: the law restarts from the next state, and
    /// nothing answered before counts (a restarted plant's time starts again at 0).
    /// `first` is the stamp of the new flight's first odometry.
    fn start_new_flight(&mut self, first: Time) {
        // A per-step reference stream belongs to the old flight's time: neither
        // its stamped references nor its newest one may fly the new flight's
        // first steps (the reference node re-sends the window of the new time).
        // A set-point (no per-step stream) stays: it is not tied to a time.
        if self.last_exact_s.is_some() {
            self.latest = None;
        }
        // Except the new flight's own: references stamped from its first odometry
        // up to (not including) our last answer can only have come after that
        // answer (every older one was dropped when it was used), so they are the
        // new time's window, which often arrives before the odometry that shows
        // the restart. Dropping them made the first step fly the newest
        // reference instead of its own (a DDS test saw the tilt differ by 3e-5).
        // Odometry that comes back after a failsafe further on than our last
        // answer (a plant that flew on without us) has no such window: the range
        // would be empty, and BTreeMap::range panics on a reversed one.
        let new_flight = match &self.last_answer {
            Some(answer) if stamp_key(&first) < stamp_key(&answer.header.stamp) => self
                .references
                .range(stamp_key(&first)..stamp_key(&answer.header.stamp))
                .map(|(k, r)| (*k, *r))
                .collect(),
            _ => BTreeMap::new(),
        };
        self.references = new_flight;
        self.law.reset();
        self.last_stamp_s = None;
        self.track = quad_sim::LostTrackMonitor::default();
        self.last_answer = None;
        self.pending = None;
        self.last_exact_s = None;
        self.newest_reference_s = None;
        self.last_status_s = f64::NEG_INFINITY;
    }

    /// A reference message arrived at `now`.
    pub fn on_reference(&mut self, msg: &TrajectoryReference, now: Instant) -> Vec<Output> {
        let mut out = Vec::new();
        match reference_from_msg(msg, &self.reference_limits) {
            Ok(r) => {
                let stamp_s = msg.header.stamp.as_seconds();
                self.newest_reference_s = Some(self.newest_reference_s.map_or(stamp_s, |n| n.max(stamp_s)));
                // Stamped references are kept for the pairing only while they can
                // still be asked for, and only as many as a lookahead window.
                if self.references.len() >= MAX_STAMPED_REFERENCES {
                    self.references.pop_first();
                }
                self.references.insert(stamp_key(&msg.header.stamp), r);
                self.receive(r, now, &mut out);
            }
            Err(e) => self.reject_reference(&e, now, &mut out),
        }
        out
    }

    /// A `geometry_msgs/PoseStamped` set-point arrived at `now` (frame `odom`;
    /// position and yaw, velocity and acceleration zero).
    pub fn on_setpoint(&mut self, msg: &PoseStamped, now: Instant) -> Vec<Output> {
        let mut out = Vec::new();
        match reference_from_pose(msg, &self.reference_limits) {
            Ok(r) => self.receive(r, now, &mut out),
            Err(e) => self.reject_reference(&e, now, &mut out),
        }
        out
    }

    fn receive(&mut self, reference: Reference, now: Instant, out: &mut Vec<Output>) {
        self.latest = Some(Latest {
            reference,
            received: now,
        });
        if std::mem::take(&mut self.stale_setpoint) {
            out.push(Output::Notice(notice!(Info, "a fresh set-point: following it again")));
        }
        self.try_answer(now, false, out);
    }

    fn reject_reference(&mut self, e: &quad_msgs::InputError, now: Instant, out: &mut Vec<Output>) {
        self.counters.rejected_references += 1;
        let notice = notice!(
            Warn,
            "rejected reference #{}: {}",
            self.counters.rejected_references,
            crate::bounded(&e.to_string())
        );
        out.extend(self.throttles.rejected_reference.say(now, notice).map(Output::Notice));
    }

    /// The periodic tick (every 10 ms): gives up waiting for a reference after
    /// `reference_wait_s`, and flies the failsafe when odometry is stale.
    pub fn on_tick(&mut self, now: Instant) -> Vec<Output> {
        let mut out = Vec::new();
        if let Some(p) = self.pending {
            if now.saturating_duration_since(p.since).as_secs_f64() > self.config.reference_wait_s {
                self.try_answer(now, true, &mut out);
            }
        }
        let Some(last) = self.last_odometry else { return out };
        let silent_s = now.saturating_duration_since(last).as_secs_f64();
        if silent_s <= self.config.odom_timeout_s {
            return out;
        }
        if !self.failsafe {
            self.failsafe = true;
            // The silence as measured here, on the controller's clock: how late the
            // failsafe came, without the delays of whoever reads the log or status.
            out.push(Output::Notice(notice!(
                Warn,
                "no odometry for {silent_s:.3} s: failsafe (level, hover thrust), odom_timeout_s = {} s",
                self.config.odom_timeout_s
            )));
        }
        let hover = Wrench {
            thrust_n: self.vehicle.mass_kg * self.vehicle.gravity_mps2,
            moment_nm: Vector3::zeros(),
        };
        let allocation = self.mixer.allocate(&hover);
        // Half a step after the last odometry answered: newer than any answer, and
        // the stamp of no odometry. A lock-step plant steps only on the command
        // stamped with its odometry, so it never takes this one for the answer it
        // waits for; a real-time plant flies on whatever came last.
        let answered_s = self
            .last_answer
            .as_ref()
            .map(|a| a.header.stamp)
            .or(self.pending.map(|p| p.stamp))
            .unwrap_or_default()
            .as_seconds();
        let stamp = Time::from_seconds(answered_s + 0.5 * self.config.dt_s).unwrap_or_default();
        out.push(Output::Command(RotorCommand {
            header: Header::new(stamp, quad_msgs::BASE_LINK_FRAME),
            collective_thrust_n: allocation.achieved.thrust_n,
            moment_nm: allocation.achieved.moment_nm.into(),
            rotor_thrusts_n: allocation.rotor_thrusts_n,
            saturated: allocation.saturated,
            rotor_floor: allocation.rotor_floor,
            rotor_ceiling: allocation.rotor_ceiling,
            tilt_limit: false,
            thrust_boost_cap: false,
        }));
        out.push(Output::Status(self.status(stamp)));
        out
    }

    /// Whether the DDS participant should be re-created now.
    pub fn reconnect_due(&self, now: Instant) -> bool {
        self.reconnection.due(self.last_odometry, now)
    }

    /// The participant was re-created at `now` (or the attempt failed): the next
    /// attempt waits longer.
    pub fn reconnect_attempted(&mut self, now: Instant) -> &Reconnection {
        self.reconnection.attempted(now);
        &self.reconnection
    }

    /// How long odometry has been away at `now`.
    pub fn odometry_age(&self, now: Instant) -> Option<Duration> {
        self.last_odometry.map(|t| now.saturating_duration_since(t))
    }

    /// Applies a validated live change, handing the integrators over.
    /// A change that changes nothing (the law and gains flying now, set again:
    /// a tool that writes back every parameter) leaves the law untouched, so the
    /// flight is exactly what it would have been; a real change applies from the
    /// next odometry answered.
    pub fn change_law(&mut self, change: LawChange) -> Vec<Output> {
        let (kind, gains) = match change {
            LawChange::Kind(kind) => (kind, self.gains.clone()),
            LawChange::Gains(gains) => (self.kind, *gains),
        };
        if kind == self.kind && gains == self.gains {
            return Vec::new();
        }
        let handover = self.law.handover();
        match build_controller(kind, &gains, &self.vehicle) {
            Ok(mut law) => {
                law.take_over(&handover);
                let changed_kind = kind != self.kind;
                self.law = law;
                self.kind = kind;
                self.gains = gains;
                // The next step's dt is the scenario's: the handed-over state is
                // what the old law held at the last answer.
                self.last_stamp_s = None;
                let what = if changed_kind { "controller_type" } else { "gains" };
                vec![Output::Notice(notice!(Info, "new {what}: now flying {kind}"))]
            }
            Err(e) => vec![Output::Notice(notice!(
                Error,
                "cannot build the {kind} law: {e}; still flying {}",
                self.kind
            ))],
        }
    }

    fn status(&self, stamp: Time) -> ControllerStatus {
        status_to_msg(stamp, self.kind, &self.law.status(), &self.counters())
    }

    /// Whether the odometry at `t_s` is answered by its stamp (see the module docs).
    fn pairs_by_stamp(&self, t_s: f64) -> bool {
        match self.config.reference_mode {
            ReferenceMode::Stamped => true,
            ReferenceMode::Latest => false,
            ReferenceMode::Auto => self
                .last_exact_s
                .is_some_and(|e| t_s >= e && t_s - e <= PER_STEP_MEMORY_S),
        }
    }

    /// The reference for the odometry stamped `stamp`, if it can be answered now.
    fn reference_for(&mut self, stamp: Time, now: Instant, give_up: bool, out: &mut Vec<Output>) -> Option<Reference> {
        if let Some(r) = self.references.get(&stamp_key(&stamp)) {
            if self.config.reference_mode != ReferenceMode::Latest {
                let t_s = stamp.as_seconds();
                // A stream with references for later steps too: a per-step one.
                if self.newest_reference_s.is_some_and(|n| n > t_s) {
                    self.last_exact_s = Some(t_s);
                }
                return Some(*r);
            }
        }
        if self.pairs_by_stamp(stamp.as_seconds()) {
            if !give_up {
                return None;
            }
            let (_, r) = self.references.range(..stamp_key(&stamp)).next_back()?;
            let r = *r;
            let notice = if self.config.reference_mode == ReferenceMode::Auto {
                self.last_exact_s = None;
                notice!(
                    Warn,
                    "no reference for t = {:.3} s in time: the per-step reference stream has stopped; flying \
                     the newest reference or set-point, held",
                    stamp.as_seconds()
                )
            } else {
                notice!(
                    Warn,
                    "no reference for t = {:.3} s in time: using the newest earlier one",
                    stamp.as_seconds()
                )
            };
            out.extend(self.throttles.fallback.say(now, notice).map(Output::Notice));
            return Some(r);
        }
        let latest = self.latest?;
        let age_s = now.saturating_duration_since(latest.received).as_secs_f64();
        if age_s <= self.config.setpoint_timeout_s {
            return Some(latest.reference);
        }
        if !self.stale_setpoint {
            self.stale_setpoint = true;
            out.push(Output::Notice(notice!(
                Warn,
                "no set-point for {age_s:.2} s (setpoint_timeout_s = {} s): holding the last one's position and yaw",
                self.config.setpoint_timeout_s
            )));
        }
        Some(Reference::hold(latest.reference.position_m, latest.reference.yaw_rad))
    }

    /// Answers the pending odometry if its reference is known (or, with
    /// `give_up`, with the newest earlier reference).
    fn try_answer(&mut self, now: Instant, give_up: bool, out: &mut Vec<Output>) {
        let Some(Pending { stamp, state, .. }) = self.pending else {
            return;
        };
        let Some(reference) = self.reference_for(stamp, now, give_up, out) else {
            return;
        };
        self.pending = None;
        let t = stamp.as_seconds();
        // The time this answer stands for in the lost-track verdict: the whole gap,
        // even when the law's step is cut below.
        let gap_s = self.last_stamp_s.map_or(self.config.control_dt_s, |prev| t - prev);
        // The step the plant took; snapped to the scenario's control period when
        // it is that one, so a lock-step run computes exactly what the in-process
        // loop does.
        let dt = match self.last_stamp_s {
            Some(prev) if (t - prev - self.config.control_dt_s).abs() < 1e-9 => self.config.control_dt_s,
            Some(prev) if (t - prev - self.config.dt_s).abs() < 1e-9 => self.config.dt_s,
            Some(prev) if t - prev > MAX_LAW_STEP_S => {
                self.clamped_steps += 1;
                let notice = notice!(
                    Warn,
                    "{:.3} s since the last answered odometry: the law steps {MAX_LAW_STEP_S} s, not the gap \
                     ({} such steps so far)",
                    t - prev,
                    self.clamped_steps
                );
                out.extend(self.throttles.clamped.say(now, notice).map(Output::Notice));
                MAX_LAW_STEP_S
            }
            Some(prev) if t > prev => t - prev,
            _ => self.config.control_dt_s,
        };
        self.last_stamp_s = Some(t);
        match self.law.update(&state, &reference, dt) {
            Ok(law_output) => {
                let was_lost = self.track.lost_track();
                let error_m = self.law.status().position_error_m.norm();
                self.track.observe(t, error_m, gap_s, &self.config.metrics);
                if self.track.lost_track() && !was_lost {
                    out.push(Output::Notice(notice!(
                        Warn,
                        "lost track at t = {t:.3} s: the position error has stayed above {} m for {} s \
                         (status.lost_track is set for the rest of the flight)",
                        self.config.metrics.lost_track_error_m,
                        self.config.metrics.lost_track_time_s
                    )));
                }
                let command = rotor_command_from_output(stamp, &law_output);
                out.push(Output::Command(command.clone()));
                self.last_answer = Some(command);
                if t - self.last_status_s >= self.config.status_period_s - 1e-9 || t < self.last_status_s {
                    self.last_status_s = t;
                    out.push(Output::Status(self.status(stamp)));
                }
            }
            Err(e) => {
                out.push(Output::Notice(notice!(Warn, "no command at t = {t:.3} s: {e}")));
            }
        }
        // References older than the one just used are no longer needed.
        self.references = self.references.split_off(&stamp_key(&stamp));
    }
}

/// Stamped references kept for the pairing, at the most: far above the
/// `reference` node's lookahead (100 steps, at most 1,000), so memory stays
/// bounded whatever a sender does.
const MAX_STAMPED_REFERENCES: usize = 5_000;

#[cfg(test)]
mod tests {
    use super::*;
    use quad_control::Trajectory;
    use quad_msgs::{odometry_from_state, reference_to_msg};
    use quad_sim::Scenario;

    use crate::Level;

    fn core(kind: ControllerKind) -> (ControllerCore, Scenario) {
        core_with(kind, 0.5)
    }

    fn core_with(kind: ControllerKind, odom_timeout_s: f64) -> (ControllerCore, Scenario) {
        let scenario = Scenario::paper();
        let config = ControllerConfig {
            dt_s: scenario.dt_s,
            control_dt_s: scenario.dt_s,
            odom_timeout_s,
            reference_wait_s: 0.5,
            reference_mode: ReferenceMode::Auto,
            setpoint_timeout_s: 1.0,
            status_period_s: 0.02,
            reconnect_after_s: 4.0,
            metrics: scenario.metrics.clone(),
        };
        let core = ControllerCore::new(config, kind, scenario.gains.clone(), scenario.vehicle.clone()).expect("valid");
        (core, scenario)
    }

    fn odometry(scenario: &Scenario, k: usize) -> Odometry {
        let state = quad_sim::initial_state(scenario);
        odometry_from_state(quad_msgs::step_stamp(k, scenario.dt_s), &FlightState::from(&state))
    }

    fn reference(scenario: &Scenario, k: usize) -> TrajectoryReference {
        let t = k as f64 * scenario.dt_s;
        reference_to_msg(
            quad_msgs::step_stamp(k, scenario.dt_s),
            &scenario.trajectory.reference(t),
        )
    }

    fn commands(out: &[Output]) -> Vec<&RotorCommand> {
        out.iter()
            .filter_map(|o| match o {
                Output::Command(c) => Some(c),
                _ => None,
            })
            .collect()
    }

    fn statuses(out: &[Output]) -> Vec<&ControllerStatus> {
        out.iter()
            .filter_map(|o| match o {
                Output::Status(s) => Some(s),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_second_command_writer_is_said_when_it_appears_and_when_it_is_gone_and_counted_in_status() {
        let (mut core, scenario) = core(ControllerKind::Pid);
        let t0 = Instant::now();
        assert!(core.on_other_command_writers(0).is_empty(), "alone: nothing to say");
        let appeared = core.on_other_command_writers(1);
        assert!(
            matches!(appeared.as_slice(), [Output::Notice(n)] if n.level == Level::Warn && n.text.contains("another controller")),
            "{appeared:?}"
        );
        assert!(core.on_other_command_writers(1).is_empty(), "said once");
        assert!(
            core.on_other_command_writers(2).is_empty(),
            "still not alone: said already"
        );
        core.on_reference(&reference(&scenario, 0), t0);
        let out = core.on_odometry(&odometry(&scenario, 0), t0);
        let status = statuses(&out);
        assert_eq!(status.len(), 1, "{out:?}");
        assert_eq!(status[0].other_command_writers, 2);
        let gone = core.on_other_command_writers(0);
        assert!(
            matches!(gone.as_slice(), [Output::Notice(n)] if n.level == Level::Info && n.text.contains("alone")),
            "{gone:?}"
        );
        assert_eq!(core.counters().other_command_writers, 0);
    }

    #[test]
    fn an_odometry_is_answered_once_its_reference_is_there_and_a_repeat_gets_the_same_answer() {
        let (mut core, scenario) = core(ControllerKind::Pid);
        let t0 = Instant::now();
        assert!(
            commands(&core.on_odometry(&odometry(&scenario, 0), t0)).is_empty(),
            "no reference yet"
        );
        let out = core.on_reference(&reference(&scenario, 0), t0);
        let answer = commands(&out);
        assert_eq!(answer.len(), 1);
        assert_eq!(answer[0].header.stamp, quad_msgs::step_stamp(0, scenario.dt_s));
        let first = answer[0].clone();
        let again = core.on_odometry(&odometry(&scenario, 0), t0 + Duration::from_millis(200));
        assert_eq!(
            commands(&again),
            vec![&first],
            "the re-sent odometry gets the same command"
        );
    }

    #[test]
    fn with_a_stream_ahead_a_missing_reference_is_waited_for_then_the_newest_earlier_one_flies() {
        let (mut core, scenario) = core_with(ControllerKind::Backstepping, 2.0);
        let t0 = Instant::now();
        // References for steps 0 and 2, ahead of the odometry: a reference node;
        // step 1's is lost.
        core.on_reference(&reference(&scenario, 0), t0);
        core.on_reference(&reference(&scenario, 2), t0);
        assert_eq!(commands(&core.on_odometry(&odometry(&scenario, 0), t0)).len(), 1);
        // In real time odometry keeps coming; the wait runs from the first one.
        for ms in 1..=5 {
            let out = core.on_odometry(&odometry(&scenario, 1), t0 + Duration::from_millis(ms));
            assert!(commands(&out).is_empty(), "waits for step 1's reference");
        }
        assert!(
            commands(&core.on_tick(t0 + Duration::from_millis(400))).is_empty(),
            "still waiting"
        );
        let out = core.on_tick(t0 + Duration::from_millis(600));
        assert_eq!(commands(&out).len(), 1);
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("stream has stopped"))));
    }

    #[test]
    fn a_per_step_stream_keeps_pairing_while_the_flight_stands_still_and_is_left_once_it_ends() {
        let (mut core, scenario) = core_with(ControllerKind::IntegralBackstepping, 60.0);
        let t0 = Instant::now();
        for k in (0..=20).filter(|k| *k != 5) {
            core.on_reference(&reference(&scenario, k), t0);
        }
        for k in 0..5 {
            assert_eq!(commands(&core.on_odometry(&odometry(&scenario, k), t0)).len(), 1);
        }
        // Seconds of wall time without anything (a re-connecting controller, a
        // waiting lock-step plant): step 5's reference is still waited for.
        let later = t0 + Duration::from_secs(5);
        assert!(commands(&core.on_odometry(&odometry(&scenario, 5), later)).is_empty());
        core.on_reference(&reference(&scenario, 5), later);
        for k in 6..=20 {
            assert_eq!(commands(&core.on_odometry(&odometry(&scenario, k), later)).len(), 1);
        }
        // The stream ended at step 20 (a reference node that died): step 21 waits
        // `reference_wait_s`, then flies the last reference; step 22 at once.
        assert!(commands(&core.on_odometry(&odometry(&scenario, 21), later)).is_empty());
        let out = core.on_tick(later + Duration::from_millis(600));
        assert_eq!(commands(&out).len(), 1);
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("stream has stopped"))));
        assert_eq!(commands(&core.on_odometry(&odometry(&scenario, 22), later)).len(), 1);
    }

    #[test]
    fn a_vehicle_held_far_from_its_set_point_is_lost_once_the_bound_has_held_after_the_transient() {
        let (mut core, scenario) = core_with(ControllerKind::Pid, 1e3);
        let m = &scenario.metrics;
        let t0 = Instant::now();
        // The vehicle never moves (the odometry is the start state), the set-point is 3 m away.
        let mut setpoint = reference(&scenario, 0);
        setpoint.position.z += 3.0;
        core.on_reference(&setpoint, t0);
        let steps_to = |t_s: f64| (t_s / scenario.dt_s).round() as usize;
        let lost_at = steps_to(m.transient_s + m.lost_track_time_s);
        let mut notices = 0;
        for k in 0..lost_at + 10 {
            let out = core.on_odometry(&odometry(&scenario, k), t0);
            assert_eq!(commands(&out).len(), 1, "step {k}");
            notices += out
                .iter()
                .filter(|o| matches!(o, Output::Notice(n) if n.text.contains("lost track")))
                .count();
            let lost = core.counters().lost_track;
            // Lost only after the transient plus the whole time bound (half a step of
            // slack, and the step at the transient counts), then for good.
            if k + 2 < lost_at {
                assert!(!lost, "step {k}: lost too early");
            } else if k >= lost_at {
                assert!(lost, "step {k}: not lost yet");
            }
        }
        assert_eq!(notices, 1, "said once");
        assert!(core.status(quad_msgs::step_stamp(lost_at, scenario.dt_s)).lost_track);
    }

    #[test]
    fn a_plain_set_point_publisher_is_followed_at_once_whatever_its_stamps() {
        let (mut core, scenario) = core_with(ControllerKind::Pid, 2.0);
        let t0 = Instant::now();
        // `ros2 topic pub` stamps 0; a node stamps the latest /clock, behind the odometry.
        let mut setpoint = reference(&scenario, 0);
        setpoint.position = quad_msgs::Point { x: 1.0, y: 1.0, z: 2.0 };
        core.on_reference(&setpoint, t0);
        for k in 0..200 {
            let out = core.on_odometry(&odometry(&scenario, k), t0 + Duration::from_millis(k as u64));
            let answer = commands(&out);
            assert_eq!(answer.len(), 1, "step {k} answered at once");
            assert_eq!(answer[0].header.stamp, quad_msgs::step_stamp(k, scenario.dt_s));
        }
        // The law flies to the set-point: its error is set-point minus position.
        let start = quad_sim::initial_state(&scenario).position_m;
        let e = core.status(quad_msgs::step_stamp(199, scenario.dt_s)).position_error;
        for (got, want) in [(e.x, 1.0 - start.x), (e.y, 1.0 - start.y), (e.z, 2.0 - start.z)] {
            assert!((got - want).abs() < 1e-12, "error {e:?}, start {start:?}");
        }
    }

    #[test]
    fn a_pose_set_point_is_flown_and_goes_stale_into_a_hold() {
        let (mut core, scenario) = core_with(ControllerKind::IntegralBackstepping, 5.0);
        let t0 = Instant::now();
        let pose = PoseStamped {
            header: Header::new(Time::default(), "odom"),
            pose: quad_msgs::Pose {
                position: quad_msgs::Point {
                    x: 0.5,
                    y: -0.5,
                    z: 1.5,
                },
                orientation: quad_msgs::Quaternion::default(),
            },
        };
        core.on_setpoint(&pose, t0);
        let out = core.on_odometry(&odometry(&scenario, 0), t0);
        assert_eq!(commands(&out).len(), 1);
        // Past setpoint_timeout_s (1 s): a hold at the set-point, said once.
        let out = core.on_odometry(&odometry(&scenario, 1), t0 + Duration::from_millis(1500));
        assert_eq!(commands(&out).len(), 1);
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("holding"))));
        let out = core.on_odometry(&odometry(&scenario, 2), t0 + Duration::from_millis(1501));
        assert!(
            !out.iter().any(|o| matches!(o, Output::Notice(_))),
            "said once: {out:?}"
        );
        let out = core.on_setpoint(&pose, t0 + Duration::from_millis(1600));
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("fresh"))));
    }

    #[test]
    fn a_long_gap_between_answers_is_not_integrated_as_one_step() {
        let (mut core, scenario) = core_with(ControllerKind::IntegralBackstepping, 5.0);
        let t0 = Instant::now();
        let setpoint = reference(&scenario, 0);
        core.on_reference(&setpoint, t0);
        core.on_odometry(&odometry(&scenario, 0), t0);
        core.on_odometry(&odometry(&scenario, 1), t0);
        assert_eq!(core.clamped_steps(), 0);
        let out = core.on_odometry(&odometry(&scenario, 300), t0);
        assert_eq!(commands(&out).len(), 1);
        assert_eq!(core.clamped_steps(), 1);
    }

    #[test]
    fn a_flood_of_bad_odometry_is_counted_and_said_once_per_period() {
        let (mut core, scenario) = core(ControllerKind::Pid);
        let t0 = Instant::now();
        let mut bad = odometry(&scenario, 0);
        bad.header.frame_id = "x".repeat(1_000_000);
        let mut notices = 0;
        for i in 0..10_000 {
            let out = core.on_odometry(&bad, t0 + Duration::from_micros(i * 100));
            for o in &out {
                if let Output::Notice(n) = o {
                    notices += 1;
                    assert!(n.text.len() < 1_000, "a bounded line, not {} bytes", n.text.len());
                }
            }
        }
        assert_eq!(core.counters().rejected_odometry, 10_000);
        // One second of flood: the first occurrence only.
        assert_eq!(notices, 1);
        let out = core.on_odometry(&bad, t0 + Duration::from_secs(6));
        assert!(
            matches!(&out[0], Output::Notice(n) if n.text.contains("9999 more")),
            "{out:?}"
        );
    }

    #[test]
    fn stale_odometry_starts_the_failsafe_and_fresh_odometry_ends_it() {
        let (mut core, scenario) = core(ControllerKind::IntegralBackstepping);
        let t0 = Instant::now();
        for k in 0..3 {
            core.on_reference(&reference(&scenario, k), t0);
        }
        core.on_odometry(&odometry(&scenario, 0), t0);
        core.on_odometry(&odometry(&scenario, 1), t0);
        assert!(!core.failsafe_active());
        let out = core.on_tick(t0 + Duration::from_millis(600));
        assert!(core.failsafe_active());
        assert!(
            out.iter().any(|o| matches!(o, Output::Notice(n)
                if n.text.starts_with("no odometry for 0.600 s: failsafe") && n.text.contains("odom_timeout_s = 0.5 s"))),
            "the notice says the silence measured: {out:?}"
        );
        let failsafe = commands(&out);
        assert_eq!(failsafe.len(), 1);
        let hover = scenario.vehicle.mass_kg * scenario.vehicle.gravity_mps2;
        assert!((failsafe[0].collective_thrust_n - hover).abs() < 1e-9);
        // Stamped half a step after the last answer: no lock-step plant takes it.
        assert!((failsafe[0].header.stamp.as_seconds() - 0.0015).abs() < 1e-9);
        // The plant's time stood still: the law carries on (the next step is answered).
        let out = core.on_odometry(&odometry(&scenario, 2), t0 + Duration::from_millis(700));
        assert!(!core.failsafe_active());
        assert_eq!(commands(&out).len(), 1);
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("continues"))));
    }

    /// A PID core that answered steps 0..=600 (all at `t0`).
    fn flown_600_steps(t0: Instant) -> (ControllerCore, Scenario) {
        let (mut core, scenario) = core(ControllerKind::Pid);
        for k in 0..=600 {
            core.on_reference(&reference(&scenario, k), t0);
            core.on_odometry(&odometry(&scenario, k), t0);
        }
        (core, scenario)
    }

    /// As [`flown_600_steps`], then gone to its failsafe (no odometry for 1 s);
    /// with its scenario and the start time.
    fn flown_600_steps_then_failsafe() -> (ControllerCore, Scenario, Instant) {
        let t0 = Instant::now();
        let (mut core, scenario) = flown_600_steps(t0);
        core.on_tick(t0 + Duration::from_secs(1));
        assert!(core.failsafe_active());
        (core, scenario, t0)
    }

    #[test]
    fn a_restarted_plant_whose_time_starts_again_is_answered() {
        let (mut core, scenario, t0) = flown_600_steps_then_failsafe();
        for k in 0..2 {
            core.on_reference(&reference(&scenario, k), t0);
        }
        let out = core.on_odometry(&odometry(&scenario, 0), t0 + Duration::from_millis(1100));
        assert_eq!(commands(&out).len(), 1, "{out:?}");
        let (mut fresh, _) = core_with(ControllerKind::Pid, 0.5);
        fresh.on_reference(&reference(&scenario, 0), t0);
        let first = fresh.on_odometry(&odometry(&scenario, 0), t0);
        assert_eq!(
            commands(&first),
            commands(&out),
            "the new flight's step 0 flew another reference"
        );
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("restarted"))));
    }

    #[test]
    fn a_swap_during_a_failsafe_carries_the_law_on_when_the_plant_waited() {
        // Seen in the rclpy harness's live-swap flight on a slow machine: the
        // swap cleared the last step's time, and the odometry that ended the
        // failsafe one step on was taken for a new flight ("control law
        // restarted"), integrators reset: 0.11 m off the in-process flight.
        let (mut swapped, scenario, t0) = flown_600_steps_then_failsafe();
        swapped.change_law(LawChange::Kind(ControllerKind::Backstepping));
        swapped.on_reference(&reference(&scenario, 601), t0);
        let out = swapped.on_odometry(&odometry(&scenario, 601), t0 + Duration::from_millis(1100));
        assert!(
            out.iter()
                .any(|o| matches!(o, Output::Notice(n) if n.text.contains("control law continues"))),
            "{out:?}"
        );
        let (mut twin, _) = flown_600_steps(t0);
        twin.change_law(LawChange::Kind(ControllerKind::Backstepping));
        twin.on_reference(&reference(&scenario, 601), t0);
        let without_failsafe = twin.on_odometry(&odometry(&scenario, 601), t0);
        assert_eq!(
            commands(&out),
            commands(&without_failsafe),
            "the failsafe changed the law's state"
        );
    }

    #[test]
    fn odometry_back_after_a_failsafe_further_on_than_the_last_answer_starts_a_new_flight() {
        // Seen in the rclpy harness on a loaded machine: the controller panicked
        // ("range start is greater than range end in BTreeMap").
        let (mut core, scenario, t0) = flown_600_steps_then_failsafe();
        for k in 700..=702 {
            core.on_reference(&reference(&scenario, k), t0);
        }
        let out = core.on_odometry(&odometry(&scenario, 700), t0 + Duration::from_millis(1100));
        assert!(!core.failsafe_active());
        assert_eq!(commands(&out).len(), 1, "{out:?}");
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("restarted"))));
    }

    #[test]
    fn a_plant_restarted_before_the_failsafe_noticed_is_a_new_flight() {
        let (mut core, scenario) = core(ControllerKind::Pid);
        let t0 = Instant::now();
        for k in 0..=600 {
            core.on_reference(&reference(&scenario, k), t0);
            core.on_odometry(&odometry(&scenario, k), t0);
        }
        // A late repeat a few steps back is not a new flight.
        let out = core.on_odometry(&odometry(&scenario, 595), t0);
        assert!(out.is_empty(), "{out:?}");
        // The new plant's odometry arrives within odom_timeout_s: no failsafe.
        for k in 0..2 {
            core.on_reference(&reference(&scenario, k), t0);
        }
        let out = core.on_odometry(&odometry(&scenario, 0), t0 + Duration::from_millis(100));
        assert!(!core.failsafe_active());
        let answer = commands(&out);
        assert_eq!(answer.len(), 1, "step 0 of the new flight is answered: {out:?}");
        assert_eq!(answer[0].header.stamp, quad_msgs::step_stamp(0, scenario.dt_s));
        // With its own reference (which came before the odometry showing the
        // restart), exactly as a fresh controller answers step 0.
        let (mut fresh, _) = core_with(ControllerKind::Pid, 0.5);
        fresh.on_reference(&reference(&scenario, 0), t0);
        let first = fresh.on_odometry(&odometry(&scenario, 0), t0);
        assert_eq!(
            commands(&first),
            answer,
            "the new flight's step 0 flew another reference"
        );
        assert!(out
            .iter()
            .any(|o| matches!(o, Output::Notice(n) if n.text.contains("a new flight"))));
        // And the new flight goes on.
        let out = core.on_odometry(&odometry(&scenario, 1), t0 + Duration::from_millis(101));
        assert_eq!(commands(&out).len(), 1);
    }

    #[test]
    fn a_change_that_changes_nothing_leaves_the_flight_exactly_as_it_was() {
        let fly = |touch: bool| {
            let (mut core, scenario) = core(ControllerKind::IntegralBackstepping);
            let t0 = Instant::now();
            let mut thrusts = Vec::new();
            for k in 0..400 {
                if touch && k % 50 == 25 {
                    assert!(core
                        .change_law(LawChange::Kind(ControllerKind::IntegralBackstepping))
                        .is_empty());
                    assert!(core
                        .change_law(LawChange::Gains(Box::new(scenario.gains.clone())))
                        .is_empty());
                }
                core.on_reference(&reference(&scenario, k), t0);
                let mut state = quad_sim::initial_state(&scenario);
                // A state that moves, so that the integrators hold something.
                state.position_m.x += 1e-3 * k as f64;
                let odom = odometry_from_state(quad_msgs::step_stamp(k, scenario.dt_s), &FlightState::from(&state));
                for c in commands(&core.on_odometry(&odom, t0)) {
                    thrusts.push(c.rotor_thrusts_n);
                }
            }
            thrusts
        };
        let untouched = fly(false);
        assert_eq!(untouched.len(), 400);
        assert_eq!(fly(true), untouched, "bit for bit");
    }

    #[test]
    fn a_swap_is_bumpless_and_a_later_step_flies_the_new_law() {
        let (mut core, scenario) = core(ControllerKind::IntegralBackstepping);
        let t0 = Instant::now();
        for k in 0..50 {
            core.on_reference(&reference(&scenario, k), t0);
            core.on_odometry(&odometry(&scenario, k), t0);
        }
        let out = core.change_law(LawChange::Kind(ControllerKind::Pid));
        assert_eq!(core.kind(), ControllerKind::Pid);
        assert!(matches!(&out[0], Output::Notice(n) if n.text.contains("now flying pid")));
        core.on_reference(&reference(&scenario, 50), t0);
        let out = core.on_odometry(&odometry(&scenario, 50), t0);
        assert_eq!(commands(&out).len(), 1);
        let status = out.iter().find_map(|o| match o {
            Output::Status(s) => Some(s),
            _ => None,
        });
        if let Some(s) = status {
            assert_eq!(s.active_controller, "pid");
        }
    }

    #[test]
    fn bad_odometry_is_counted_and_never_answered() {
        let (mut core, scenario) = core(ControllerKind::Pid);
        let mut odom = odometry(&scenario, 0);
        odom.pose.pose.position.x = f64::NAN;
        let out = core.on_odometry(&odom, Instant::now());
        assert!(commands(&out).is_empty());
        assert_eq!(core.counters().rejected_odometry, 1);
    }

    #[test]
    fn the_law_goes_on_only_when_the_plant_time_stood_still() {
        let dt_s = 0.001;
        assert!(plant_waited_for_commands(Some(31.640), 31.641, dt_s));
        assert!(plant_waited_for_commands(Some(31.640), 31.640, dt_s));
        assert!(!plant_waited_for_commands(Some(31.640), 32.140, dt_s));
        assert!(!plant_waited_for_commands(Some(31.640), 31.6515, dt_s));
        assert!(!plant_waited_for_commands(Some(31.640), 0.0, dt_s));
        assert!(!plant_waited_for_commands(None, 0.001, dt_s));
    }

    #[test]
    fn re_connections_back_off_and_reset_when_odometry_returns() {
        let t0 = Instant::now();
        let mut r = Reconnection::new(4.0);
        assert!(!r.due(None, t0 + Duration::from_secs(100)), "never flown: never");
        assert!(!r.due(Some(t0), t0 + Duration::from_secs(3)));
        assert!(r.due(Some(t0), t0 + Duration::from_secs(5)));
        r.attempted(t0 + Duration::from_secs(5));
        assert!(!r.due(Some(t0), t0 + Duration::from_secs(12)), "8 s after the attempt");
        assert!(r.due(Some(t0), t0 + Duration::from_secs(14)));
        assert_eq!(r.odometry_back(), Some(1));
        assert!((r.delay_s() - 4.0).abs() < 1e-12);
        assert!(!Reconnection::new(0.0).due(Some(t0), t0 + Duration::from_secs(1000)));
    }
}
