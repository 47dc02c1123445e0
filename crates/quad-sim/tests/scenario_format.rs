//! The scenario format's model-mismatch, heading and control-rate sections: they
//! load, they change the flight the way they say, and bad values are refused
//! naming the field.

use std::path::{Path, PathBuf};

use quad_control::{ControllerKind, TrajectoryParams};
use quad_model::WindParams;
use quad_sim::{load_scenario, simulate, ConfigError, ParamFileError, RecordOptions, Scenario};

fn config(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config").join(rel)
}

/// Writes a scenario file (hover at 1 m for 2 s unless `body` says otherwise)
/// naming the real vehicle and gains files, and returns its path.
fn scenario_file(test: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quad-sim-format-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("scenario.yaml");
    let text = format!(
        "name: t\nvehicle_file: {}\ngains_file: {}\n{body}",
        config("vehicles/f450.yaml").display(),
        config("controllers/gains.yaml").display()
    );
    std::fs::write(&path, text).expect("write scenario");
    path
}

const HOVER: &str = "duration_s: 2.0\ndt_s: 0.001\ntrajectory:\n  type: hover\n  position_m: [0.0, 0.0, 1.0]\n";

fn refused(test: &str, body: &str) -> String {
    match load_scenario(&scenario_file(test, body)) {
        Err(e @ (ConfigError::Invalid { .. } | ConfigError::File(ParamFileError::Parse { .. }))) => e.to_string(),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

fn hover(duration_s: f64) -> Scenario {
    Scenario {
        name: "hover".into(),
        duration_s,
        trajectory: TrajectoryParams::hover([0.0, 0.0, 1.0]),
        wind: WindParams::None,
        ..Scenario::paper()
    }
}

#[test]
fn a_controller_model_section_scales_the_controllers_vehicle_only() {
    let body = format!(
        "{HOVER}controller_model:\n  mass_error_fraction: -0.1\n  inertia_error_fraction: [0.2, 0.2, -0.1]\n  \
         arm_length_error_fraction: 0.05\n"
    );
    let scenario = load_scenario(&scenario_file("model", &body)).expect("loads");
    assert_eq!(scenario.vehicle.mass_kg, 2.0, "the plant keeps its mass");
    let model = scenario.controller_vehicle();
    assert_eq!(model.mass_kg, 2.0 * (1.0 - 0.1));
    assert_eq!(model.inertia_kg_m2, [0.0035 * 1.2, 0.0035 * 1.2, 0.0050 * (1.0 - 0.1)]);
    assert_eq!(model.arm_length_m, 0.225 * 1.05);
    assert_eq!(model.rotor_max_thrust_n, scenario.vehicle.rotor_max_thrust_n);

    let plain = load_scenario(&scenario_file("no-model", HOVER)).expect("loads");
    assert_eq!(plain.controller_model, None);
    assert_eq!(plain.controller_vehicle(), &plain.vehicle);
}

#[test]
fn a_controller_model_may_name_its_own_vehicle_file() {
    let dir = std::env::temp_dir().join(format!("quad-sim-format-{}-own-file", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let light = dir.join("light.yaml");
    std::fs::write(&light, "/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 1.5\n").expect("write");
    let body = format!(
        "{HOVER}controller_model:\n  vehicle_file: {}\n  mass_error_fraction: 0.2\n",
        light.display()
    );
    let scenario = load_scenario(&scenario_file("own-file", &body)).expect("loads");
    assert_eq!(scenario.controller_vehicle().mass_kg, 1.5 * 1.2);
    assert_eq!(scenario.vehicle.mass_kg, 2.0);
}

/// Plain backstepping has no integral: a controller that believes the vehicle
/// lighter than it is asks for too little thrust and sags by
/// `g (m / m_c - 1) / (1 + c7 c8)` (its altitude law at rest: `a_des = (1 + c7 c8) e`,
/// and the thrust `m_c (a_des + g)` must carry `m g`). Integral backstepping and
/// PID remove the offset.
#[test]
fn with_a_heavier_vehicle_than_it_believes_plain_backstepping_sags_as_its_law_predicts() {
    let mut scenario = hover(20.0);
    scenario.vehicle.mass_kg = 2.3;
    let mut model = scenario.vehicle.clone();
    model.mass_kg = 2.0;
    scenario.controller_model = Some(model);
    let (c7, c8) = (
        scenario.gains.backstepping.position[2],
        scenario.gains.backstepping.velocity[2],
    );
    let predicted_m = 9.81 * (2.3 / 2.0 - 1.0) / (1.0 + c7 * c8);
    let run = |scenario: &Scenario, kind| simulate(scenario, kind, RecordOptions { record_every: 0 }).expect("valid");
    let plain = run(&scenario, ControllerKind::Backstepping)
        .metrics
        .steady_state_error_m;
    assert!(
        (plain - predicted_m).abs() < 0.03 * predicted_m,
        "plain backstepping sags {plain} m, its law predicts {predicted_m} m"
    );
    for kind in [ControllerKind::IntegralBackstepping, ControllerKind::Pid] {
        let steady = run(&scenario, kind).metrics.steady_state_error_m;
        assert!(steady < 0.1 * predicted_m, "{kind} keeps {steady} m");
    }
    // Known exactly, the same vehicle hovers on the spot.
    scenario.controller_model = None;
    let known = run(&scenario, ControllerKind::Backstepping)
        .metrics
        .steady_state_error_m;
    assert!(known < 1e-3, "{known} m");
}

#[test]
fn the_vehicle_starts_at_the_given_heading_and_turns_to_the_reference() {
    let mut scenario = hover(8.0);
    scenario.initial_yaw_rad = Some(1.0);
    let run = simulate(
        &scenario,
        ControllerKind::IntegralBackstepping,
        RecordOptions::default(),
    )
    .expect("valid");
    assert!((run.samples[0].attitude_rad[2] - 1.0).abs() < 1e-12);
    let last = run.samples.last().expect("samples");
    assert!(
        last.attitude_rad[2].abs() < 0.01,
        "yaw at the end {}",
        last.attitude_rad[2]
    );
}

/// Unwraps a sequence of angles in [-pi, pi] into a continuous one.
fn unwrapped(angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for a in angles {
        let next = match out.last() {
            None => a,
            Some(&prev) => prev + quad_control::common::wrap_angle(a - prev),
        };
        out.push(next);
    }
    out
}

#[test]
fn every_controller_follows_a_turning_and_stepping_heading() {
    let mut scenario = hover(12.0);
    scenario.trajectory = TrajectoryParams::Hover {
        position_m: [0.0, 0.0, 1.0],
        yaw_rad: 0.0,
        yaw_rate_radps: 0.5,
        yaw_steps: vec![quad_control::YawStep {
            time_s: 6.0,
            change_rad: -1.0,
        }],
    };
    for kind in ControllerKind::ALL {
        let run = simulate(&scenario, kind, RecordOptions::default()).expect("valid");
        let yaw = unwrapped(run.samples.iter().map(|s| s.attitude_rad[2]));
        // Past the start and well after the step, the heading follows 0.5 t (- 1).
        for (sample, yaw) in run.samples.iter().zip(&yaw) {
            let t = sample.t_s;
            let expected = 0.5 * t - if t >= 6.0 { 1.0 } else { 0.0 };
            if (3.0..6.0).contains(&t) || t >= 9.0 {
                assert!(
                    (yaw - expected).abs() < 0.05,
                    "{kind} at {t} s: yaw {yaw}, reference {expected}"
                );
            }
        }
        assert!(
            run.metrics.rmse_m < 0.01,
            "{kind} holds its position: {}",
            run.metrics.rmse_m
        );
    }
}

#[test]
fn a_slower_control_rate_holds_each_command_for_its_steps() {
    let mut scenario = hover(8.0);
    scenario.initial_offset_m = [0.3, -0.2, 0.1];
    scenario.control_rate_hz = Some(250.0);
    assert_eq!(scenario.control_hold_steps(), 4);
    let run = simulate(&scenario, ControllerKind::Pid, RecordOptions::default()).expect("valid");
    for block in run.samples.chunks(4) {
        assert!(block.iter().all(|s| s.rotor_thrusts_n == block[0].rotor_thrusts_n));
    }
    let changes = run
        .samples
        .windows(2)
        .filter(|w| w[0].rotor_thrusts_n != w[1].rotor_thrusts_n)
        .count();
    assert!(
        changes > run.samples.len() / 8,
        "the command changes between blocks ({changes})"
    );
    assert!(
        run.metrics.steady_state_error_m < 0.05,
        "{}",
        run.metrics.steady_state_error_m
    );

    // The physics rate as control rate is the flight without a control rate, bit for bit.
    scenario.control_rate_hz = Some(1000.0);
    let every_step = simulate(&scenario, ControllerKind::Pid, RecordOptions::default()).expect("valid");
    scenario.control_rate_hz = None;
    let unset = simulate(&scenario, ControllerKind::Pid, RecordOptions::default()).expect("valid");
    assert_eq!(every_step, unset);
}

/// At 100 Hz the paper flight tracks as at 1 kHz (within 10 %); at 20 Hz a
/// step of the held command (50 ms) is most of the attitude loop's time
/// constant (1/16 s) and the flight diverges. (Measured: 1 kHz 0.0304 m,
/// 100 Hz 0.0301 m, 40 Hz 0.0294 m, 25 Hz and below diverged.)
#[test]
fn the_paper_flight_tracks_at_100_hz_and_diverges_at_20_hz() {
    let mut scenario = Scenario::paper();
    scenario.duration_s = 30.0;
    let fly = |scenario: &Scenario| {
        simulate(
            scenario,
            ControllerKind::IntegralBackstepping,
            RecordOptions { record_every: 0 },
        )
        .expect("valid")
        .metrics
    };
    let at_1khz = fly(&scenario);
    scenario.control_rate_hz = Some(100.0);
    let at_100hz = fly(&scenario);
    assert!(!at_100hz.diverged);
    assert!(
        (at_100hz.rmse_m - at_1khz.rmse_m).abs() < 0.1 * at_1khz.rmse_m,
        "100 Hz {} m against 1 kHz {} m",
        at_100hz.rmse_m,
        at_1khz.rmse_m
    );
    assert_ne!(at_100hz.rmse_m, at_1khz.rmse_m, "the hold changes the flight");
    scenario.control_rate_hz = Some(20.0);
    assert!(fly(&scenario).diverged, "20 Hz is too slow for the attitude loop");
}

#[test]
fn bad_values_of_the_new_sections_are_refused_naming_the_field() {
    let cases: [(&str, String, &str); 7] = [
        (
            "rate-fraction",
            format!("{HOVER}control_rate_hz: 300.0\n"),
            "`control_rate_hz` = 300",
        ),
        (
            "rate-high",
            format!("{HOVER}control_rate_hz: 2000.0\n"),
            "`control_rate_hz` = 2000",
        ),
        (
            "rate-zero",
            format!("{HOVER}control_rate_hz: 0.0\n"),
            "`control_rate_hz` = 0",
        ),
        (
            "mass",
            format!("{HOVER}controller_model:\n  mass_error_fraction: 1.5\n"),
            "`controller_model.mass_error_fraction` = 1.5",
        ),
        (
            "unknown",
            format!("{HOVER}controller_model:\n  drag_known: true\n"),
            "controller_model: unknown field `drag_known`",
        ),
        (
            "yaw-rate",
            format!("{HOVER}  yaw_rate_radps: 5.0\n"),
            "`trajectory.yaw_rate_radps` = 5",
        ),
        (
            "heading",
            format!("{HOVER}initial_yaw_rad: .nan\n"),
            "`initial_yaw_rad` = NaN",
        ),
    ];
    for (test, body, needle) in cases {
        let message = refused(test, &body);
        assert!(message.contains(needle), "{test}: expected {needle:?} in {message}");
    }
}

#[test]
fn the_mass_mismatch_file_flies_a_heavier_vehicle_than_its_controllers_believe() {
    let scenario = load_scenario(&config("scenarios/mass_mismatch.yaml")).expect("loads");
    assert_eq!(scenario.vehicle.mass_kg, 2.3);
    assert_eq!(scenario.controller_vehicle().mass_kg, 2.0);
    let plain = simulate(
        &scenario,
        ControllerKind::Backstepping,
        RecordOptions { record_every: 0 },
    )
    .expect("valid")
    .metrics;
    let predicted_m = 9.81 * (2.3 / 2.0 - 1.0) / (1.0 + 3.0 * 3.0);
    assert!((plain.steady_state_error_m - predicted_m).abs() < 0.03 * predicted_m);
}

#[test]
fn the_yaw_turn_file_loads_with_its_heading_and_rate() {
    let scenario = load_scenario(&config("scenarios/yaw_turn.yaml")).expect("loads");
    assert_eq!(scenario.control_hold_steps(), 4);
    assert_eq!(scenario.initial_yaw_rad, Some(std::f64::consts::FRAC_PI_2));
    use quad_control::Trajectory;
    let r = scenario.trajectory.reference(13.0);
    assert!((r.yaw_rad - (0.3 * 13.0 - std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
}
