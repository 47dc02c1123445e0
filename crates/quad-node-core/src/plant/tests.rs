use super::*;
use quad_control::Trajectory;
use quad_msgs::{flight_state_from_odometry, reference_to_msg, rotor_command_from_output, StateLimits};
use quad_sim::{simulate, RecordOptions};

fn config(timing: Timing, duration_s: f64) -> PlantConfig {
    let mut scenario = Scenario::paper();
    scenario.duration_s = duration_s;
    PlantConfig {
        scenario,
        timing,
        command_timeout_s: 0.05,
        max_command_age_s: 0.02,
        command_steady_s: 0.1,
        record_reference: true,
        overrun_policy: OverrunPolicy::Stretch,
    }
}

/// Flies `config` in lock-step with a law in the loop, passing every message
/// through its ROS form, as the nodes do.
fn fly_lockstep(config: PlantConfig, kind: ControllerKind) -> (FlightSummary, Vec<Sample>) {
    let scenario = config.scenario.clone();
    let mut plant = PlantCore::new(config).expect("valid");
    let mut law = build_controller(kind, &scenario.gains, &scenario.vehicle).expect("valid");
    let now = Instant::now();
    let mut samples = Vec::new();
    let hold = scenario.control_hold_steps();
    let control_dt_s = hold as f64 * scenario.dt_s;
    while !plant.is_over() {
        assert!(plant.at_control_tick());
        let odometry = plant.odometry();
        plant.odometry_sent(now);
        let t = plant.t_s();
        let reference = scenario.trajectory.reference(t);
        // The reference node sends every step's reference, those of the held
        // steps too.
        let k = (t / scenario.dt_s).round() as usize;
        for i in 0..hold {
            let t_i = (k + i) as f64 * scenario.dt_s;
            plant.on_reference(&reference_to_msg(
                quad_msgs::step_stamp(k + i, scenario.dt_s),
                &scenario.trajectory.reference(t_i),
            ));
        }
        let state = flight_state_from_odometry(&odometry, &StateLimits::default()).expect("valid");
        let out = law.update(&state, &reference, control_dt_s).expect("flies");
        let command = rotor_command_from_output(odometry.header.stamp, &out);
        let (outcome, _) = plant.on_command(&command, now);
        assert_eq!(outcome, CommandOutcome::Stepped);
        samples.extend(plant.take_recorded());
    }
    let summary = plant.finish();
    samples.extend(plant.take_recorded());
    (summary, samples)
}

/// The largest distance between the positions of two flights, step by step, m.
fn largest_position_difference_m(flown: &[Sample], in_process: &[Sample]) -> f64 {
    flown
        .iter()
        .zip(in_process)
        .map(|(a, b)| (nalgebra::Vector3::from(a.position_m) - nalgebra::Vector3::from(b.position_m)).norm())
        .fold(0.0_f64, f64::max)
}

#[test]
fn a_lockstep_flight_through_messages_is_the_in_process_flight() {
    let kind = ControllerKind::IntegralBackstepping;
    let config = config(Timing::LockStep, 30.0);
    let scenario = config.scenario.clone();
    let (summary, samples) = fly_lockstep(config, kind);
    let in_process = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
    assert_eq!(summary.steps, in_process.metrics.steps);
    assert_eq!(samples.len(), in_process.samples.len());
    let largest = largest_position_difference_m(&samples, &in_process.samples);
    // Odometry carries the state exactly (f64 in CDR), so the flights are equal.
    assert!(largest <= 1e-12, "largest position difference {largest} m");
    assert!((summary.metrics.rmse_m - in_process.metrics.rmse_m).abs() <= 1e-12);
    assert_eq!(summary.steps_without_reference, 0);
    // Lock-step's start-up is the answer of step 0 (discovery): every later one counts.
    let startup_end_s = summary.startup_end_s.expect("stepped");
    assert!((startup_end_s - scenario.dt_s).abs() < 1e-12, "{startup_end_s}");
    let (all, after) = (
        summary.latency.expect("answered"),
        summary.latency_after_startup.expect("answered"),
    );
    assert_eq!((all.answers, after.answers), (30_000, 29_999));
}

#[test]
fn a_lockstep_flight_at_a_control_rate_holds_each_command_as_the_in_process_flight_does() {
    let kind = ControllerKind::Backstepping;
    let mut config = config(Timing::LockStep, 10.0);
    config.scenario.control_rate_hz = Some(250.0);
    let scenario = config.scenario.clone();
    assert_eq!(scenario.control_hold_steps(), 4);
    let (summary, samples) = fly_lockstep(config, kind);
    let in_process = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
    assert_eq!(summary.steps, in_process.metrics.steps);
    assert_eq!(samples.len(), in_process.samples.len());
    let largest = largest_position_difference_m(&samples, &in_process.samples);
    assert!(largest <= 1e-12, "largest position difference {largest} m");
    assert_eq!(summary.steps_without_reference, 0);
    let mut every_step = scenario.clone();
    every_step.control_rate_hz = None;
    let full_rate = simulate(&every_step, kind, RecordOptions::default()).expect("valid");
    assert!(
        (full_rate.metrics.rmse_m - summary.metrics.rmse_m).abs() > 1e-12,
        "the hold is flown: the flight differs from the one at the full rate"
    );
}

#[test]
fn a_lockstep_flight_at_the_limits_records_them_as_the_in_process_flight_does() {
    // A circle out of tilt reach, with an updraft step: tilt limit and rotor floor bind.
    let mut config = config(Timing::LockStep, 5.0);
    config.scenario.trajectory =
        quad_control::TrajectoryParams::spiral([0.0, 0.0, 1.0], 2.0, std::f64::consts::TAU / 3.5, 0.0);
    config.scenario.wind = quad_model::WindParams::Step {
        onset_s: 3.5,
        initial_speed_mps: 0.0,
        final_speed_mps: 25.0,
        direction: [0.0, 0.0, 1.0],
    };
    let kind = ControllerKind::IntegralBackstepping;
    let scenario = config.scenario.clone();
    let (summary, samples) = fly_lockstep(config, kind);
    let in_process = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
    let m = &in_process.metrics;
    assert!(m.tilt_limit_fraction > 0.3 && m.rotor_floor_fraction > 0.1, "{m:?}");
    assert!(!m.diverged, "a diverged run ends a step apart in the two loops");
    assert_eq!(samples.len(), in_process.samples.len());
    for (a, b) in samples.iter().zip(&in_process.samples) {
        assert_eq!((a.saturated, a.limits), (b.saturated, b.limits), "t = {}", a.t_s);
    }
    let fractions = |m: &Metrics| {
        [
            m.saturation_fraction,
            m.rotor_floor_fraction,
            m.rotor_ceiling_fraction,
            m.tilt_limit_fraction,
            m.thrust_boost_cap_fraction,
        ]
    };
    assert_eq!(fractions(&summary.metrics), fractions(m));
    assert_eq!(summary.metrics.lost_track, m.lost_track);
}

#[test]
fn lockstep_ignores_answers_to_other_stamps_and_refuses_bad_thrusts() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 1.0)).expect("valid");
    let now = Instant::now();
    let first = reference_to_msg(step_stamp(0, 0.001), &plant.scenario().trajectory.reference(0.0));
    plant.on_reference(&first);
    let hover = plant.scenario().vehicle.hover_rotor_thrust_n();
    let mut command = RotorCommand {
        header: quad_msgs::Header::new(step_stamp(5, 0.001), quad_msgs::BASE_LINK_FRAME),
        rotor_thrusts_n: [hover; 4],
        ..RotorCommand::default()
    };
    assert_eq!(plant.on_command(&command, now).0, CommandOutcome::Stale);
    assert_eq!(plant.steps(), 0);
    command.header.stamp = plant.stamp();
    command.rotor_thrusts_n[2] = f64::NAN;
    let (outcome, notices) = plant.on_command(&command, now);
    assert_eq!(outcome, CommandOutcome::Rejected);
    assert_eq!(notices.len(), 1, "the first refusal is said: {notices:?}");
    command.rotor_thrusts_n[2] = hover;
    assert_eq!(plant.on_command(&command, now).0, CommandOutcome::Stepped);
    assert_eq!(plant.steps(), 1);
    assert_eq!(plant.finish().rejected_commands, 1);
}

#[test]
fn a_flood_of_bad_commands_is_said_once_then_counted_every_period() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 1.0)).expect("valid");
    let t0 = Instant::now();
    let command = RotorCommand {
        header: quad_msgs::Header::new(plant.stamp(), &"x".repeat(1_000_000)),
        rotor_thrusts_n: [f64::NAN; 4],
        ..RotorCommand::default()
    };
    let mut said = Vec::new();
    // 10,000 refusals a second for 12 s.
    for k in 0..120_000u64 {
        let (outcome, notices) = plant.on_command(&command, t0 + Duration::from_micros(100 * k));
        assert_eq!(outcome, CommandOutcome::Rejected);
        said.extend(notices);
    }
    // At 0 s, 5 s and 10 s: the first, then two reports with the count.
    assert_eq!(said.len(), 3, "{said:?}");
    assert!(said[0].text.starts_with("rejected command #1:"), "{}", said[0].text);
    assert!(said[1].text.contains("(49999 more like it"), "{}", said[1].text);
    assert!(said[2].text.contains("(49999 more like it"), "{}", said[2].text);
    assert!(said.iter().all(|n| n.text.len() < 1_000), "bounded lines");
    // Said from where the core decided it (the /rosout record's site).
    assert_eq!(said[0].site.function, "quad_node_core::plant::PlantCore::on_command");
    assert!(said[0].site.file.ends_with("plant.rs"), "{:?}", said[0].site);
    assert_eq!(plant.finish().rejected_commands, 120_000);
}

#[test]
fn realtime_without_commands_flies_the_failsafe_and_hands_back() {
    let mut plant = PlantCore::new(config(Timing::RealTime, 2.0)).expect("valid");
    let start = plant.odometry().pose.pose.position;
    let notices = plant.on_periods(1, Duration::ZERO);
    assert!(plant.failsafe_active());
    assert!(notices
        .iter()
        .any(|n| n.text.contains("holds the vehicle until commands")));
    for _ in 0..999 {
        plant.on_periods(1, Duration::ZERO);
    }
    let held = plant.odometry().pose.pose.position;
    let drift = ((held.x - start.x).powi(2) + (held.y - start.y).powi(2) + (held.z - start.z).powi(2)).sqrt();
    assert!(drift < 0.05, "held within 5 cm, drifted {drift} m");
    // Fresh commands, one per period: handed back once they have been fresh
    // for command_steady_s (0.1 s: 100 periods), not at the first one.
    let mut released_after = None;
    for k in 0..200 {
        let command = hover_command(&plant, plant.stamp());
        assert_eq!(plant.on_command(&command, Instant::now()).0, CommandOutcome::Kept);
        // The first one taken three periods late: two missed, flown as one step.
        let periods = if k == 0 { 3 } else { 1 };
        let notices = plant.on_periods(periods, Duration::from_micros(150));
        if notices.iter().any(|n| n.text.contains("released")) {
            released_after = Some(k);
        }
    }
    assert_eq!(released_after, Some(100), "released after 0.1 s of fresh commands");
    assert!(!plant.failsafe_active());
    let summary = plant.finish();
    assert_eq!(summary.failsafe_steps, 1100);
    assert_eq!(summary.missed_periods, 2);
    assert_eq!(summary.periods, 1202);
    // The two missed and the 200 taken 150 us late.
    assert_eq!(summary.late_periods, 202);
    assert_eq!(summary.stale_command_steps, 0);
}

#[test]
fn the_latency_after_the_start_up_leaves_out_the_answers_the_start_up_hold_waited_for() {
    let mut plant = PlantCore::new(config(Timing::RealTime, 1.0)).expect("valid");
    let t0 = Instant::now();
    for k in 0..300 {
        let sent = t0 + Duration::from_millis(k);
        plant.odometry_sent(sent);
        // Slow answers while the plant holds the vehicle (discovery, a key
        // exchange still going on), fast ones once it has handed it over.
        let delay = if plant.failsafe_active() {
            Duration::from_millis(40)
        } else {
            Duration::from_micros(200)
        };
        plant.on_command(&hover_command(&plant, plant.stamp()), sent + delay);
        plant.on_periods(1, Duration::ZERO);
    }
    assert!(!plant.failsafe_active());
    let summary = plant.finish();
    // Released after 0.1 s of fresh commands (the hold's 101 answers, from t = 0 to 0.1 s).
    let startup_end_s = summary.startup_end_s.expect("released");
    assert!((startup_end_s - 0.1).abs() < 1e-9, "{startup_end_s}");
    let all = summary.latency.expect("answered");
    assert_eq!((all.answers, all.p50_us), (300, 200));
    // 40 ms at the histogram's 3 significant figures (its bucket's top: 40,031 us).
    assert!((40_000..40_100).contains(&all.p99_us), "{all:?}");
    let after = summary.latency_after_startup.expect("answered");
    assert_eq!(
        (after.answers, after.p50_us, after.p99_us, after.max_us),
        (199, 200, 200, 200)
    );
}

#[test]
fn missed_periods_stretch_simulated_time_or_are_flown_at_once_never_as_a_burst_of_odometry() {
    for (policy, steps) in [(OverrunPolicy::Stretch, 1), (OverrunPolicy::Skip, 5)] {
        let mut config = config(Timing::RealTime, 1.0);
        config.overrun_policy = policy;
        let mut plant = PlantCore::new(config).expect("valid");
        plant.on_periods(5, Duration::ZERO);
        assert_eq!(plant.steps(), steps, "{policy:?}");
        let summary = plant.finish();
        assert_eq!((summary.periods, summary.missed_periods), (5, 4), "{policy:?}");
    }
}

fn hover_command(plant: &PlantCore, stamp: Time) -> RotorCommand {
    RotorCommand {
        header: quad_msgs::Header::new(stamp, quad_msgs::BASE_LINK_FRAME),
        rotor_thrusts_n: [plant.scenario().vehicle.hover_rotor_thrust_n(); 4],
        ..RotorCommand::default()
    }
}

#[test]
fn realtime_commands_that_answer_old_odometry_are_not_flown() {
    let mut plant = PlantCore::new(config(Timing::RealTime, 2.0)).expect("valid");
    // A controller 10 steps behind (10 ms: inside max_command_age_s, 20 ms)
    // gets the vehicle after 0.1 s of steady commands.
    for _ in 0..150 {
        let stamp = step_stamp(plant.steps().saturating_sub(10), 0.001);
        plant.on_command(&hover_command(&plant, stamp), Instant::now());
        plant.on_periods(1, Duration::ZERO);
    }
    assert!(!plant.failsafe_active());
    // The link slows to 30 steps behind: every such command arrives in time
    // (no gap), but answers a state 30 ms old, and is not obeyed.
    let mut notices = Vec::new();
    for _ in 0..100 {
        let stamp = step_stamp(plant.steps() - 30, 0.001);
        plant.on_command(&hover_command(&plant, stamp), Instant::now());
        notices.extend(plant.on_periods(1, Duration::ZERO));
    }
    assert!(plant.failsafe_active());
    let said: Vec<_> = notices.iter().map(|n| n.text.as_str()).collect();
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(said[0].contains("answers odometry 30.0 ms old"), "{said:?}");
    let summary = plant.finish();
    assert_eq!(summary.stale_command_steps, 100);
    // The start's hold (100 periods before the hand-over) and the stale ones.
    assert_eq!(summary.failsafe_steps, 200);
}

#[test]
fn steps_wait_for_their_reference_and_are_recorded_in_order() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 1.0)).expect("valid");
    let now = Instant::now();
    let trajectory = plant.scenario().trajectory.clone();
    // Step 0 flies once its reference is here (see wait_for_first_reference).
    assert_eq!(
        plant.on_command(&hover_command(&plant, plant.stamp()), now).0,
        CommandOutcome::Stale
    );
    plant.on_reference(&reference_to_msg(step_stamp(0, 0.001), &trajectory.reference(0.0)));
    for _ in 0..4 {
        plant.on_command(&hover_command(&plant, plant.stamp()), now);
    }
    assert_eq!(plant.steps(), 4);
    assert_eq!(
        plant.take_recorded().iter().map(|s| s.t_s).collect::<Vec<_>>(),
        vec![0.0]
    );
    // The reference of step 2 first: step 1 still waits, so nothing is recorded.
    plant.on_reference(&reference_to_msg(step_stamp(2, 0.001), &trajectory.reference(0.002)));
    assert!(plant.take_recorded().is_empty());
    plant.on_reference(&reference_to_msg(step_stamp(1, 0.001), &trajectory.reference(0.001)));
    let recorded = plant.take_recorded();
    assert_eq!(recorded.iter().map(|s| s.t_s).collect::<Vec<_>>(), vec![0.001, 0.002]);
    assert!(recorded.iter().all(|s| s.error_m.is_finite()));
    let summary = plant.finish();
    assert_eq!(summary.steps_without_reference, 1, "step 3 never got its reference");
    assert_eq!(plant.take_recorded().len(), 1);
}

#[test]
fn references_lost_before_the_reader_matched_do_not_hold_the_later_steps_back() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 3.0)).expect("valid");
    let t0 = Instant::now();
    // Step 0 waits for its reference, then gives up and says so.
    let hover = hover_command(&plant, plant.stamp());
    assert_eq!(plant.on_command(&hover, t0).0, CommandOutcome::Stale);
    let now = t0 + FIRST_REFERENCE_WAIT;
    let (outcome, said) = plant.on_command(&hover, now);
    assert_eq!(outcome, CommandOutcome::Stale);
    assert!(
        said.iter().any(|n| n.text.contains("no reference for step 0")),
        "{said:?}"
    );
    let trajectory = plant.scenario().trajectory.clone();
    let mut recorded = 0;
    for k in 0..3000 {
        // The references of the first 10 steps never reach this plant.
        if k >= 10 {
            let t = k as f64 * 0.001;
            plant.on_reference(&reference_to_msg(step_stamp(k, 0.001), &trajectory.reference(t)));
        }
        plant.on_command(&hover_command(&plant, plant.stamp()), now);
        recorded += plant.take_recorded().iter().filter(|s| s.error_m.is_finite()).count();
    }
    let summary = plant.finish();
    assert_eq!(summary.steps_without_reference, 10);
    assert_eq!(recorded, 2990, "every step after the lost references has its reference");
}

#[test]
fn two_command_publishers_in_lockstep_stop_the_flight_until_one_is_left() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 1.0)).expect("valid");
    let t0 = Instant::now();
    plant.on_reference(&reference_to_msg(
        step_stamp(0, 0.001),
        &plant.scenario().trajectory.reference(0.0),
    ));
    let (outcome, said) = plant.on_command_from(&hover_command(&plant, plant.stamp()), 1, t0);
    assert_eq!((outcome, said.len()), (CommandOutcome::Stepped, 0));
    // A second controller answers the same odometry: refused, said once.
    let later = t0 + Duration::from_millis(1);
    let (outcome, said) = plant.on_command_from(&hover_command(&plant, plant.stamp()), 2, later);
    assert_eq!(outcome, CommandOutcome::Duplicate);
    assert!(said.len() == 1 && said[0].text.contains("2 publishers"), "{said:?}");
    let (outcome, said) = plant.on_command_from(&hover_command(&plant, plant.stamp()), 1, later);
    assert_eq!((outcome, said.len()), (CommandOutcome::Duplicate, 0));
    assert_eq!(plant.steps(), 1, "no step while both send");
    // The second goes silent: after the window, the first flies again.
    let after = later + SOURCE_WINDOW + Duration::from_millis(10);
    let (outcome, said) = plant.on_command_from(&hover_command(&plant, plant.stamp()), 1, after);
    assert_eq!(outcome, CommandOutcome::Stepped);
    assert!(said.iter().any(|n| n.text.contains("one publisher")), "{said:?}");
    assert_eq!(plant.finish().duplicate_commands, 2);
}

#[test]
fn a_vehicle_far_from_its_reference_is_lost() {
    let mut plant = PlantCore::new(config(Timing::LockStep, 1.0)).expect("valid");
    let hover = plant.scenario().vehicle.hover_rotor_thrust_n();
    let command = RotorCommand {
        header: quad_msgs::Header::new(plant.stamp(), quad_msgs::BASE_LINK_FRAME),
        rotor_thrusts_n: [hover; 4],
        ..RotorCommand::default()
    };
    let mut far = reference_to_msg(step_stamp(0, 0.001), &plant.scenario().trajectory.reference(0.0));
    far.position.x += 50.0;
    plant.on_reference(&far);
    let (_, notices) = plant.on_command(&command, Instant::now());
    assert!(plant.diverged() && plant.is_over());
    assert!(notices.iter().any(|n| n.text.contains("lost")));
}
