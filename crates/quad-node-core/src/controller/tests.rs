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
