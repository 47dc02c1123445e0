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

mod reconnection;
pub use reconnection::Reconnection;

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
mod tests;
