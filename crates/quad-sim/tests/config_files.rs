//! The YAML files in `config/` load, validate, and agree with the code's defaults
//! where they say they do; bad files give errors that name the place.

use std::path::{Path, PathBuf};

use quad_control::{IntegralBacksteppingGains, PidGains};
use quad_sim::{load_gains, load_scenario, load_vehicle, ConfigError, ParamFileError, Scenario};

fn config(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config").join(rel)
}

fn write_temp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quad-sim-config-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write temp file");
    path
}

#[test]
fn paper_scenario_file_equals_the_built_in_paper_scenario() {
    let loaded = load_scenario(&config("scenarios/paper.yaml")).expect("paper.yaml loads");
    assert_eq!(loaded, Scenario::paper());
}

#[test]
fn pid_gains_in_the_file_match_the_integral_backstepping_poles() {
    let gains = load_gains(&config("controllers/gains.yaml")).expect("gains.yaml loads");
    assert_eq!(gains.pid, PidGains::matching(&gains.integral_backstepping));
    assert_eq!(gains.integral_backstepping, IntegralBacksteppingGains::default());
}

#[test]
fn unknown_key_is_an_error_with_line_and_column() {
    let path = write_temp(
        "typo.yaml",
        "/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 2.0\n      mas_kg: 3.0\n",
    );
    match load_vehicle(&path) {
        Err(ConfigError::File(ParamFileError::Parse { location, message, .. })) => {
            assert!(message.contains("mas_kg"), "{message}");
            assert_eq!(location.map(|l| l.0), Some(5), "{message}");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn an_unknown_integral_backstepping_gain_is_an_error_at_its_own_line() {
    // The backstepping gains stand beside the integral ones in the file, while
    // the struct holds them in a field of their own: a typo must still be found
    // at its line, with the keys that were expected.
    let text = std::fs::read_to_string(config("controllers/gains.yaml")).expect("gains.yaml reads");
    let text = text.replacen("integral_position:", "integral_positon:", 1);
    let line = 1 + text
        .lines()
        .position(|l| l.contains("integral_positon"))
        .expect("the typo");
    let path = write_temp("gains_typo.yaml", &text);
    match load_gains(&path) {
        Err(ConfigError::File(ParamFileError::Parse { location, message, .. })) => {
            assert!(message.contains("integral_positon"), "{message}");
            assert!(
                message.contains("`command_filter_radps`, `integral_position`"),
                "{message}"
            );
            assert_eq!(location.map(|l| l.0), Some(line), "{message}");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn out_of_range_value_names_field_value_and_range() {
    let path = write_temp(
        "heavy.yaml",
        "/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: -2.0\n",
    );
    let err = load_vehicle(&path).expect_err("negative mass");
    let text = err.to_string();
    assert!(text.contains("vehicle.mass_kg") && text.contains("-2"), "{text}");
}

#[test]
fn missing_file_is_an_io_error_naming_the_path() {
    let err = load_vehicle(Path::new("/nonexistent/vehicle.yaml")).expect_err("missing");
    assert!(matches!(err, ConfigError::File(ParamFileError::Io { .. })));
    assert!(err.to_string().contains("/nonexistent/vehicle.yaml"));
}

#[test]
fn the_monte_carlo_sweep_file_loads_with_at_least_1000_flights() {
    let sweep = quad_sim::load_sweep(&config("sweeps/paper_monte_carlo.yaml")).expect("the sweep loads");
    assert!(sweep.flights() >= 1000, "{} flights", sweep.flights());
    assert_eq!(
        sweep.cases[0].scenario,
        Scenario::paper(),
        "the cases start from the paper's scenario"
    );
    // Every flight of the sweep is a valid scenario (checked on a spread of them).
    for flight in (0..sweep.flights()).step_by(97) {
        sweep.flight(flight).expect("a valid flight");
    }
}

#[test]
fn the_tuned_sweep_flies_the_tuned_gains_on_the_same_draws() {
    let tuned = quad_sim::load_sweep(&config("sweeps/paper_monte_carlo_tuned.yaml")).expect("loads");
    let plain = quad_sim::load_sweep(&config("sweeps/paper_monte_carlo.yaml")).expect("loads");
    let gains = load_gains(&config("controllers/gains_tuned.yaml")).expect("the tuned gains load");
    assert!(tuned.cases.iter().all(|c| c.scenario.gains == gains));
    assert_ne!(gains, plain.cases[0].scenario.gains);
    for flight in [0, 1, 499, 998] {
        assert_eq!(
            tuned.flight(flight).expect("valid").1,
            plain.flight(flight).expect("valid").1
        );
    }
}

#[test]
fn a_resolved_scenario_reads_back_exactly_and_a_bad_one_is_refused_with_its_source() {
    for file in [
        "paper.yaml",
        "mass_mismatch.yaml",
        "turbulence.yaml",
        "yaw_turn.yaml",
        "setpoint_step.yaml",
    ] {
        let path = config(&format!("scenarios/{file}"));
        let scenario = load_scenario(&path).expect("loads");
        let text = serde_json::to_string(&scenario).expect("serialises");
        assert_eq!(
            Scenario::from_resolved_json(&text, file).expect("reads back"),
            scenario,
            "{file}"
        );
    }
    let mut broken = serde_json::to_value(Scenario::paper()).expect("serialises");
    broken["dt_s"] = serde_json::json!(-1.0);
    let error = Scenario::from_resolved_json(&broken.to_string(), "topic /scenario").expect_err("invalid");
    assert!(
        error.to_string().starts_with("topic /scenario: invalid scenario"),
        "{error}"
    );
    let error = Scenario::from_resolved_json("{\"name\": 3}", "x").expect_err("not a scenario");
    assert!(error.to_string().starts_with("x: not a resolved scenario"), "{error}");
}
