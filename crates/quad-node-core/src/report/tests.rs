use std::time::{Duration, Instant};

use quad_control::Trajectory as _;
use quad_msgs::{reference_to_msg, Header, RotorCommand, BASE_LINK_FRAME};
use quad_sim::Scenario;

use super::*;
use crate::plant::{OverrunPolicy, PlantConfig, PlantCore};

/// A lock-step plant flown `duration_s` on hover commands, each answering its
/// odometry 150 us after it was sent, every step with its reference, and its
/// summary (every figure measured: no transient left out).
fn hover_flight(duration_s: f64) -> FlightSummary {
    let mut scenario = Scenario::paper();
    scenario.duration_s = duration_s;
    scenario.metrics.transient_s = 0.0;
    scenario.metrics.steady_state_window_s = duration_s;
    let trajectory = scenario.trajectory.clone();
    let mut plant = PlantCore::new(PlantConfig {
        scenario,
        timing: Timing::LockStep,
        command_timeout_s: 0.05,
        max_command_age_s: 0.02,
        command_steady_s: 0.1,
        record_reference: true,
        overrun_policy: OverrunPolicy::Stretch,
    })
    .expect("valid");
    let hover = [plant.scenario().vehicle.hover_rotor_thrust_n(); 4];
    let now = Instant::now();
    while !plant.is_over() {
        plant.on_reference(&reference_to_msg(plant.stamp(), &trajectory.reference(plant.t_s())));
        plant.odometry_sent(now);
        let command = RotorCommand {
            header: Header::new(plant.stamp(), BASE_LINK_FRAME),
            rotor_thrusts_n: hover,
            ..RotorCommand::default()
        };
        plant.on_command(&command, now + Duration::from_micros(150));
    }
    plant.finish()
}

fn report_of(summary: FlightSummary) -> FlightReport {
    FlightReport::new(
        "paper",
        Timing::LockStep,
        summary,
        RunFigures {
            interrupted: false,
            wall_time_s: 1.25,
            flight_wall_time_s: 0.75,
        },
        Delivery {
            dropped_odometry: 1,
            odometry_writer_replacements: 2,
            dropped_clock: 3,
            clock_writer_replacements: 4,
            dropped_tf: 5,
        },
    )
}

#[test]
fn a_report_reads_back_as_written() {
    let report = report_of(hover_flight(0.05));
    assert_eq!(report.summary.steps, 50);
    let m = &report.summary.metrics;
    assert!(m.rmse_m.is_finite() && m.steady_state_error_m.is_finite(), "{m:?}");
    assert!(report.summary.latency.is_some() && report.summary.final_state.is_finite());
    let back = FlightReport::from_json(&report.to_json(), "test").expect("reads back");
    assert_eq!(back, report);
}

#[test]
fn the_report_has_its_documented_keys_and_units() {
    let report = report_of(hover_flight(0.05));
    let json: serde_json::Value = serde_json::from_str(&report.to_json()).expect("JSON");
    let keys: Vec<&str> = json
        .as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect();
    // The keys docs/nodes.md documents and the readers of the report use:
    // renaming one is a new version.
    let mut documented = [
        "format",
        "version",
        "scenario",
        "timing_mode",
        "interrupted",
        "wall_time_s",
        "flight_wall_time_s",
        "metrics",
        "steps",
        "planned_steps",
        "diverged",
        "rejected_commands",
        "failsafe_steps",
        "steps_without_reference",
        "missed_periods",
        "periods",
        "late_periods",
        "duplicate_commands",
        "stale_command_steps",
        "latency",
        "startup_end_s",
        "latency_after_startup",
        "final_state",
        "delivery",
    ];
    let mut keys = keys;
    keys.sort_unstable();
    documented.sort_unstable();
    assert_eq!(keys, documented);
    assert_eq!(json["format"], REPORT_FORMAT);
    assert_eq!(json["timing_mode"], "lockstep");
    assert_eq!(
        json["metrics"],
        serde_json::to_value(report.summary.metrics).expect("JSON")
    );
    let latency = report.summary.latency.expect("answers");
    assert_eq!(json["latency"]["p99_us"], latency.p99_us);
    assert_eq!(json["delivery"]["dropped_tf"], 5);
    let state = &report.summary.final_state;
    assert_eq!(json["final_state"]["position_m"][2], state.position_m.z);
    assert_eq!(json["final_state"]["attitude_wxyz"][0], state.attitude.w);
}

#[test]
fn figures_json_cannot_hold_are_null_and_read_back_as_nan() {
    // A flight too short to measure, a vehicle lost to a non-finite state.
    let mut summary = hover_flight(0.05);
    summary.metrics.rmse_m = f64::NAN;
    summary.metrics.recovery_time_s = None;
    summary.final_state.position_m.x = f64::INFINITY;
    let text = report_of(summary).to_json();
    let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert!(
        json["metrics"]["rmse_m"].is_null() && json["final_state"].is_null(),
        "{text}"
    );
    let back = FlightReport::from_json(&text, "test").expect("reads back");
    assert!(back.summary.metrics.rmse_m.is_nan());
    assert_eq!(back.summary.metrics.recovery_time_s, None);
    assert!(!back.summary.final_state.is_finite());
    assert_eq!(back.to_json(), text);
}

#[test]
fn another_format_or_version_is_refused() {
    let report = report_of(hover_flight(0.01));
    for (key, value) in [
        ("version", serde_json::json!(REPORT_VERSION + 1)),
        ("format", "other".into()),
    ] {
        let mut json: serde_json::Value = serde_json::from_str(&report.to_json()).expect("JSON");
        json[key] = value;
        let refused = FlightReport::from_json(&json.to_string(), "r.json");
        assert!(
            matches!(refused, Err(ReportError::Version { .. })),
            "{key}: {refused:?}"
        );
    }
    let truncated = &report.to_json()[..100];
    assert!(matches!(
        FlightReport::from_json(truncated, "r.json"),
        Err(ReportError::Json { .. })
    ));
}
