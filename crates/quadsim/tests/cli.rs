//! The `quadsim` binary as a user runs it: bad input gives a clear message and a
//! non-zero exit code (never a panic), the paper scenario writes every file, and
//! `metrics.json` has exactly the documented shape.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

use quad_sim::record::METRICS_JSON_KEYS;

mod common;
use common::{assert_fails, assert_succeeds, quadsim, stderr, stdout, temp_dir, workspace};

/// Exit codes documented in `quadsim --help`.
const EXIT_USAGE: i32 = 2;
const EXIT_INVALID_SCENARIO: i32 = 3;
const EXIT_OUTPUT: i32 = 4;
const EXIT_FLIGHTS: i32 = 5;

fn config(rel: &str) -> String {
    workspace().join("config").join(rel).display().to_string()
}

/// The path of `config/scenarios/<name>.yaml`.
fn config_scenario(name: &str) -> String {
    config(&format!("scenarios/{name}.yaml"))
}

/// `quadsim run --scenario <scenario> --controller <controller> <options> --out <out>`.
fn run(scenario: &str, controller: &str, options: &[&str], out: &Path) -> Output {
    let out = out.display().to_string();
    let head = ["run", "--scenario", scenario, "--controller", controller];
    quadsim(&[&head[..], options, &["--out", &out]].concat())
}

/// `quadsim compare --scenario <scenario> <options> --out <out>` (`--controllers`,
/// if any, among the options).
fn compare(scenario: &str, options: &[&str], out: &Path) -> Output {
    let out = out.display().to_string();
    quadsim(&[&["compare", "--scenario", scenario], options, &["--out", &out]].concat())
}

/// A scenario file in `dir` with `body` after the paths to the real vehicle and
/// gains files.
fn scenario_file(dir: &Path, name: &str, body: &str) -> String {
    let text = format!(
        "name: test\nvehicle_file: {}\ngains_file: {}\n{body}",
        config("vehicles/f450.yaml"),
        config("controllers/gains.yaml")
    );
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write scenario");
    path.display().to_string()
}

const HOVER_BODY: &str = "duration_s: 2.0\ndt_s: 0.001\ntrajectory:\n  type: hover\n  position_m: [0.0, 0.0, 1.0]\n";

#[test]
fn a_missing_scenario_file_is_exit_3_naming_the_file() {
    let dir = temp_dir("missing");
    let out = run("config/scenarios/no_such_file.yaml", "pid", &[], &dir);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["cannot load scenario", "no_such_file.yaml", "No such file"],
    );
}

#[test]
fn yaml_that_does_not_parse_is_exit_3_with_line_and_column() {
    let dir = temp_dir("syntax");
    let path = dir.join("broken.yaml");
    // A YAML syntax error (not a type error): a second `:` in a plain value on line 3.
    std::fs::write(&path, "name: broken\ndescription: a\nduration_s: 5.0: 3\ndt_s: 0.001\n").expect("write");
    let out = compare(&path.display().to_string(), &[], &dir.join("out"));
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["broken.yaml:3:16:", "mapping values are not allowed"],
    );
    // `path:LINE:COLUMN: message`, the location being where the parser stopped.
    let err = stderr(&out);
    let after = err
        .split("broken.yaml:")
        .find(|rest| rest.starts_with(|c: char| c.is_ascii_digit()))
        .expect("a location after the path");
    let mut parts = after.split(':');
    let line: usize = parts.next().and_then(|l| l.parse().ok()).expect("a line number");
    let column: usize = parts.next().and_then(|c| c.parse().ok()).expect("a column number");
    assert_eq!((line, column), (3, 16), "{err}");
}

#[test]
fn an_unknown_key_is_exit_3_naming_the_key_and_its_line() {
    let dir = temp_dir("unknown-key");
    let path = scenario_file(&dir, "typo.yaml", &format!("{HOVER_BODY}duratoin_s: 3.0\n"));
    let out = quadsim(&["check", "--scenario", &path]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["typo.yaml:", "duratoin_s", "unknown field"],
    );
    // The unknown key is on line 9 of the file (3 header lines, 5 of HOVER_BODY).
    assert!(stderr(&out).contains("typo.yaml:9:1:"), "{}", stderr(&out));
}

#[test]
fn an_unknown_key_in_the_vehicle_file_names_that_file() {
    let dir = temp_dir("unknown-vehicle-key");
    let vehicle = dir.join("vehicle.yaml");
    std::fs::write(
        &vehicle,
        "/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 2.0\n      mas_kg: 3.0\n",
    )
    .expect("write");
    let path = dir.join("scenario.yaml");
    std::fs::write(
        &path,
        format!(
            "name: t\nvehicle_file: vehicle.yaml\ngains_file: {}\n{HOVER_BODY}",
            config("controllers/gains.yaml")
        ),
    )
    .expect("write");
    let out = quadsim(&["check", "--scenario", &path.display().to_string()]);
    assert_fails(&out, EXIT_INVALID_SCENARIO, &["vehicle.yaml:5:", "mas_kg"]);
}

#[test]
fn a_value_out_of_range_in_the_file_is_exit_3_with_field_value_and_range() {
    let dir = temp_dir("range-file");
    let body = HOVER_BODY.replace("dt_s: 0.001", "dt_s: 0.5");
    let path = scenario_file(&dir, "coarse.yaml", &body);
    let out = quadsim(&["check", "--scenario", &path]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["coarse.yaml", "`dt_s` = 0.5", "allowed (0, 0.1]"],
    );
}

#[test]
fn an_override_out_of_range_is_exit_3_with_field_value_and_range() {
    let dir = temp_dir("range-override");
    let out = run(&config_scenario("paper"), "pid", &["--duration-s", "-1"], &dir);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["command-line overrides", "`duration_s` = -1", "allowed"],
    );
}

#[test]
fn an_unknown_controller_is_a_usage_error_listing_the_names() {
    let dir = temp_dir("controller");
    let paper = config_scenario("paper");
    assert_fails(
        &run(&paper, "lqr", &[], &dir),
        EXIT_USAGE,
        &["unknown controller `lqr`", "pid, backstepping, integral_backstepping"],
    );
    assert_fails(
        &compare(&paper, &["--controllers", "pid,sliding_mode"], &dir),
        EXIT_USAGE,
        &["unknown controller `sliding_mode`"],
    );
}

#[test]
fn a_bad_number_is_a_usage_error() {
    let dir = temp_dir("bad-number");
    let paper = config_scenario("paper");
    let out = run(&paper, "pid", &["--dt-s", "fast"], &dir);
    assert_fails(&out, EXIT_USAGE, &["--dt-s", "fast"]);
    let out = run(&paper, "pid", &["--sample-period-s", "0"], &dir);
    assert_fails(&out, EXIT_USAGE, &["--sample-period-s", "not a positive number"]);
}

#[test]
fn an_output_directory_that_cannot_be_written_is_exit_4() {
    let dir = temp_dir("unwritable");
    let file = dir.join("a_file");
    std::fs::write(&file, "not a directory").expect("write");
    for out_dir in [file.clone(), file.join("sub")] {
        let out = run(&config_scenario("hover_gust"), "pid", &["--duration-s", "1"], &out_dir);
        assert_fails(&out, EXIT_OUTPUT, &["output directory", &out_dir.display().to_string()]);
    }
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).expect("metrics.json exists");
    serde_json::from_str(&text).expect("metrics.json parses")
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("png exists");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn the_paper_scenario_writes_every_file_and_metrics_json_has_the_exact_shape() {
    let dir = temp_dir("paper");
    let out = compare(&config_scenario("paper"), &[], &dir);
    assert_succeeds(&out);

    // Every file.
    let names = [
        "metrics.json",
        "metrics.md",
        "pid.csv",
        "backstepping.csv",
        "integral_backstepping.csv",
        "position.png",
        "attitude.png",
        "trajectory.png",
        "error.png",
        "inputs.png",
    ];
    for name in names {
        let meta = std::fs::metadata(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(meta.len() > 100, "{name} is nearly empty");
    }
    for name in names.iter().filter(|n| n.ends_with(".png")) {
        let (w, h) = png_size(&dir.join(name));
        assert!(w >= 1000 && h >= 700, "{name}: {w}x{h}");
    }

    // metrics.json: exactly {"scenario", "controllers"}, the three controllers,
    // exactly the documented keys with the documented types.
    let json = read_json(&dir.join("metrics.json"));
    let top: Vec<&str> = json.as_object().expect("object").keys().map(String::as_str).collect();
    assert_eq!(top, ["controllers", "scenario"]);
    assert_eq!(json["scenario"], "paper");
    let controllers = json["controllers"].as_object().expect("controllers object");
    let mut names: Vec<&str> = controllers.keys().map(String::as_str).collect();
    names.sort_unstable();
    assert_eq!(names, ["backstepping", "integral_backstepping", "pid"]);
    let mut expected_keys = METRICS_JSON_KEYS.to_vec();
    expected_keys.sort_unstable();
    for (name, m) in controllers {
        let mut keys: Vec<&str> = m
            .as_object()
            .expect("metrics object")
            .keys()
            .map(String::as_str)
            .collect();
        keys.sort_unstable();
        assert_eq!(keys, expected_keys, "{name}");
        for key in [
            "rmse_m",
            "steady_state_error_m",
            "max_tilt_rad",
            "saturation_fraction",
            "wall_time_s",
        ] {
            assert!(m[key].as_f64().is_some_and(f64::is_finite), "{name}.{key} = {}", m[key]);
        }
        for key in [
            "rmse_before_disturbance_m",
            "rmse_after_disturbance_m",
            "max_error_after_disturbance_m",
        ] {
            assert!(m[key].is_f64(), "{name}.{key} = {} (the paper has an onset)", m[key]);
        }
        assert!(m["recovery_time_s"].is_null() || m["recovery_time_s"].is_f64());
        assert_eq!(m["diverged"], false, "{name}");
        assert_eq!(m["steps"], 60_000, "{name}");
        assert!(m["wall_time_s"].as_f64().is_some_and(|t| t > 0.0));
    }

    // CSV: a header naming units, one row per 10 ms.
    let csv = std::fs::read_to_string(dir.join("pid.csv")).expect("csv");
    let mut lines = csv.lines();
    let header = lines.next().expect("header");
    for column in [
        "t_s",
        "ref_x_m",
        "x_m",
        "roll_rad",
        "p_radps",
        "thrust_n",
        "moment_x_nm",
        "rotor4_thrust_n",
        "wind_x_mps",
        "error_norm_m",
    ] {
        assert!(header.split(',').any(|c| c == column), "{column} missing from {header}");
    }
    let columns = header.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6000);
    assert!(rows.iter().all(|r| r.split(',').count() == columns));

    // The summary table on stdout: one row per controller.
    let text = stdout(&out);
    for name in ["pid", "backstepping", "integral_backstepping"] {
        assert_eq!(
            text.lines()
                .filter(|l| l.split_whitespace().next() == Some(name))
                .count(),
            1,
            "{text}"
        );
    }
}

#[test]
fn run_writes_one_controller_and_compare_keeps_the_order_given() {
    let dir = temp_dir("run");
    let run_dir = dir.join("run");
    let hover_gust = config_scenario("hover_gust");
    let options = ["--duration-s", "12", "--dt-s", "0.002", "--no-plots"];
    assert_succeeds(&run(&hover_gust, "integral_backstepping", &options, &run_dir));
    let json = read_json(&run_dir.join("metrics.json"));
    let controllers = json["controllers"].as_object().expect("object");
    assert_eq!(controllers.len(), 1);
    assert_eq!(controllers["integral_backstepping"]["steps"], 6000);
    assert!(run_dir.join("integral_backstepping.csv").exists());
    assert!(!run_dir.join("position.png").exists(), "--no-plots");

    let compare_dir = dir.join("compare");
    let options = [
        "--controllers",
        "integral_backstepping,pid,integral_backstepping",
        "--duration-s",
        "3",
        "--no-csv",
        "--no-plots",
    ];
    assert_succeeds(&compare(&hover_gust, &options, &compare_dir));
    let text = std::fs::read_to_string(compare_dir.join("metrics.json")).expect("json");
    let ib = text.find("\"integral_backstepping\"").expect("ib");
    let pid = text.find("\"pid\"").expect("pid");
    assert!(ib < pid, "order as given: {text}");
    assert_eq!(
        read_json(&compare_dir.join("metrics.json"))["controllers"]
            .as_object()
            .map(|o| o.len()),
        Some(2)
    );
    assert!(!compare_dir.join("pid.csv").exists(), "--no-csv");
}

#[test]
fn the_seed_override_draws_another_turbulence_and_the_same_seed_repeats_bit_for_bit() {
    let dir = temp_dir("seed");
    let metrics = |seed: &str, sub: &str| {
        let out_dir = dir.join(sub);
        let options = [
            "--controllers",
            "pid",
            "--duration-s",
            "14",
            "--seed",
            seed,
            "--no-csv",
            "--no-plots",
        ];
        assert_succeeds(&compare(&config_scenario("turbulence"), &options, &out_dir));
        let mut m = read_json(&out_dir.join("metrics.json"))["controllers"]["pid"].clone();
        m.as_object_mut().expect("object").remove("wall_time_s");
        m
    };
    let a = metrics("1", "a");
    let b = metrics("1", "b");
    let c = metrics("2", "c");
    assert_eq!(a, b);
    assert_ne!(a["rmse_after_disturbance_m"], c["rmse_after_disturbance_m"]);
}

#[test]
fn a_seed_for_a_wind_without_randomness_is_noted_not_refused() {
    let dir = temp_dir("seed-note");
    let options = ["--duration-s", "1", "--seed", "5", "--no-plots", "--no-csv"];
    let out = run(&config_scenario("hover_gust"), "pid", &options, &dir);
    assert_succeeds(&out);
    assert!(stderr(&out).contains("--seed 5 has no effect"), "{}", stderr(&out));
}

#[test]
fn every_scenario_file_in_config_checks() {
    let dir = workspace().join("config/scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).expect("config/scenarios") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "yaml") {
            let out = quadsim(&["check", "--scenario", &path.display().to_string()]);
            assert_eq!(out.status.code(), Some(0), "{}: {}", path.display(), stderr(&out));
            count += 1;
        }
    }
    assert!(
        count >= 4,
        "paper plus at least a gust, a constant wind and a turbulence scenario"
    );
}

#[test]
fn every_subcommand_has_help() {
    for (sub, needles) in [
        (
            "run",
            vec![
                "--scenario",
                "--controller",
                "--out",
                "--duration-s",
                "--dt-s",
                "--seed",
            ],
        ),
        ("compare", vec!["--controllers", "--out", "integral_backstepping"]),
        ("check", vec!["--scenario"]),
    ] {
        let out = quadsim(&[sub, "--help"]);
        assert_succeeds(&out);
        let text = stdout(&out);
        for needle in needles {
            assert!(text.contains(needle), "{sub} --help lacks {needle}: {text}");
        }
    }
    let top = stdout(&quadsim(&["--help"]));
    assert!(top.contains("Exit codes") && top.contains("compare"), "{top}");
}

/// `quadsim report --scenario <scenario> <options> --out <out>`.
fn report(scenario: &str, options: &[&str], out: &Path) -> Output {
    let out = out.display().to_string();
    quadsim(&[&["report", "--scenario", scenario], options, &["--out", &out]].concat())
}

/// The metrics of one controller without its wall time (which differs run to run).
fn figures_of(json: &Value, controller: &str) -> Value {
    let mut m = json["controllers"][controller].clone();
    m.as_object_mut().expect("object").remove("wall_time_s");
    m
}

#[test]
fn report_of_recorded_flights_equals_compare_of_the_same_flights() {
    let dir = temp_dir("report");
    let hover_gust = config_scenario("hover_gust");
    let short = ["--duration-s", "12", "--dt-s", "0.002"];
    // One directory per controller, as the DDS plant writes them with output_dir.
    let flights = dir.join("flights");
    for controller in ["integral_backstepping", "pid"] {
        let options = [&short[..], &["--no-plots"]].concat();
        assert_succeeds(&run(&hover_gust, controller, &options, &flights.join(controller)));
    }
    let out = report(&hover_gust, &short, &flights);
    assert_succeeds(&out);

    // What `compare` writes, except the CSV files (they stay in the flight directories).
    for name in [
        "metrics.json",
        "metrics.md",
        "position.png",
        "attitude.png",
        "trajectory.png",
        "error.png",
        "inputs.png",
    ] {
        assert!(flights.join(name).is_file(), "{name} missing");
    }
    assert!(!flights.join("pid.csv").exists());
    let json = read_json(&flights.join("metrics.json"));
    assert_eq!(json["scenario"], "hover_gust");
    let text = std::fs::read_to_string(flights.join("metrics.json")).expect("json");
    let pid = text.find("\"pid\"").expect("pid");
    let ib = text.find("\"integral_backstepping\"").expect("ib");
    assert!(
        pid < ib,
        "without --controllers, in the order pid, backstepping, integral_backstepping"
    );
    for controller in ["integral_backstepping", "pid"] {
        let own = read_json(&flights.join(controller).join("metrics.json"));
        assert_eq!(
            json["controllers"][controller], own["controllers"][controller],
            "{controller}: the recorded entry, wall time included"
        );
    }
    let table = stdout(&out);
    for name in ["pid", "integral_backstepping"] {
        let rows = table
            .lines()
            .filter(|l| l.split_whitespace().next() == Some(name))
            .count();
        assert_eq!(rows, 1, "{table}");
    }

    // The same flights flown by `compare`: the same figures, pixel for pixel (the
    // samples read back from the CSV are the samples compare drew).
    let compared = dir.join("compare");
    let options = [&short[..], &["--controllers", "pid,integral_backstepping"]].concat();
    assert_succeeds(&compare(&hover_gust, &options, &compared));
    let json_compare = read_json(&compared.join("metrics.json"));
    for controller in ["integral_backstepping", "pid"] {
        assert_eq!(
            figures_of(&json, controller),
            figures_of(&json_compare, controller),
            "{controller}"
        );
    }
    for name in [
        "position.png",
        "attitude.png",
        "trajectory.png",
        "error.png",
        "inputs.png",
    ] {
        let a = std::fs::read(flights.join(name)).expect("png");
        let b = std::fs::read(compared.join(name)).expect("png");
        assert!(a == b, "{name} differs between report and compare");
    }

    // --controllers picks and orders; --flights reads elsewhere; --no-plots.
    let elsewhere = dir.join("elsewhere");
    let flights_arg = flights.display().to_string();
    let options = [
        &short[..],
        &[
            "--flights",
            &flights_arg,
            "--controllers",
            "integral_backstepping,pid",
            "--no-plots",
        ],
    ]
    .concat();
    assert_succeeds(&report(&hover_gust, &options, &elsewhere));
    let text = std::fs::read_to_string(elsewhere.join("metrics.json")).expect("json");
    assert!(
        text.find("\"integral_backstepping\"") < text.find("\"pid\""),
        "order as given: {text}"
    );
    assert!(!elsewhere.join("position.png").exists(), "--no-plots");
}

#[test]
fn report_without_recorded_flights_is_exit_5_naming_what_is_missing() {
    let dir = temp_dir("report-missing");
    let hover_gust = config_scenario("hover_gust");
    let absent = dir.join("no_such_dir");
    assert_fails(
        &report(&hover_gust, &[], &absent),
        EXIT_FLIGHTS,
        &[&absent.display().to_string(), "is not a directory"],
    );
    assert!(!absent.exists(), "nothing created for a failed report");
    assert_fails(
        &report(&hover_gust, &[], &dir),
        EXIT_FLIGHTS,
        &["no recorded flight under", &dir.display().to_string()],
    );

    // A flight recorded, another one asked for.
    let options = ["--duration-s", "1", "--no-plots"];
    assert_succeeds(&run(&hover_gust, "pid", &options, &dir.join("pid")));
    let missing = dir.join("backstepping").join("metrics.json");
    assert_fails(
        &report(&hover_gust, &["--controllers", "pid,backstepping"], &dir),
        EXIT_FLIGHTS,
        &["cannot read the flight of backstepping", &missing.display().to_string()],
    );

    // The flight of another scenario.
    assert_fails(
        &report(&config_scenario("paper"), &[], &dir),
        EXIT_FLIGHTS,
        &["is a flight of scenario `hover_gust`, not of `paper`"],
    );

    // A directory whose metrics.json is another controller's.
    std::fs::create_dir_all(dir.join("backstepping")).expect("mkdir");
    std::fs::copy(dir.join("pid").join("metrics.json"), &missing).expect("copy");
    assert_fails(
        &report(&hover_gust, &["--controllers", "backstepping"], &dir),
        EXIT_FLIGHTS,
        &[&missing.display().to_string(), "has no entry for `backstepping`"],
    );
}

#[test]
fn report_of_a_damaged_csv_is_exit_5_with_line_and_column() {
    let dir = temp_dir("report-damaged");
    let hover_gust = config_scenario("hover_gust");
    let options = ["--duration-s", "1", "--no-plots"];
    assert_succeeds(&run(&hover_gust, "pid", &options, &dir.join("pid")));
    let csv = dir.join("pid").join("pid.csv");
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<&str> = lines[5].split(',').collect();
    cells[4] = "oops";
    lines[5] = cells.join(",");
    std::fs::write(&csv, lines.join("\n")).expect("write");
    assert_fails(
        &report(&hover_gust, &[], &dir),
        EXIT_FLIGHTS,
        &[
            &csv.display().to_string(),
            "line 6, column 5 `x_m`",
            "invalid float literal",
        ],
    );
}

#[test]
fn report_has_help() {
    let out = quadsim(&["report", "--help"]);
    assert_succeeds(&out);
    let text = stdout(&out);
    for needle in [
        "--scenario",
        "--out",
        "--flights",
        "--controllers",
        "--no-plots",
        "metrics.json",
        "<controller>.csv",
        "output_dir",
    ] {
        assert!(text.contains(needle), "report --help lacks {needle}: {text}");
    }
    let top = stdout(&quadsim(&["--help"]));
    assert!(top.contains("report") && top.contains("5 recorded flights"), "{top}");
}

// --- issue 11: the flight core at its limits, odd inputs, whole outputs ---------

#[test]
fn a_hover_in_an_updraft_reports_the_rotor_floor_in_metrics_json_the_csv_and_the_table() {
    let dir = temp_dir("updraft");
    let body = "duration_s: 4.0\ndt_s: 0.001\ntrajectory:\n  type: hover\n  position_m: [0.0, 0.0, 1.0]\n\
                wind:\n  model: constant\n  velocity_mps: [0.0, 0.0, 20.0]\n";
    let path = scenario_file(&dir, "updraft.yaml", body);
    let out = run(&path, "integral_backstepping", &[], &dir.join("out"));
    assert_succeeds(&out);
    let json = read_json(&dir.join("out/metrics.json"));
    let m = &json["controllers"]["integral_backstepping"];
    let floor = m["rotor_floor_fraction"].as_f64().expect("a number");
    // Before the fix: saturation_fraction 0.0, with every rotor at 0 N.
    assert!(floor > 0.8, "{m}");
    assert_eq!(m["saturation_fraction"].as_f64(), Some(floor));
    assert_eq!(m["tilt_limit_fraction"].as_f64(), Some(0.0));
    let csv = std::fs::read_to_string(dir.join("out/integral_backstepping.csv")).expect("csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let column = |name: &str| header.iter().position(|c| *c == name).expect(name);
    let (saturated, rotor_floor) = (column("saturated"), column("rotor_floor"));
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let pinned = rows.iter().filter(|r| r[rotor_floor] == "1").count();
    assert!(pinned as f64 > 0.8 * rows.len() as f64, "{pinned} of {}", rows.len());
    assert!(rows.iter().all(|r| r[rotor_floor] == "0" || r[saturated] == "1"));
    let table = stdout(&out);
    let row = table
        .lines()
        .find(|l| l.starts_with("integral_backstepping"))
        .expect("a row");
    assert!(
        row.split_whitespace()
            .nth(9)
            .is_some_and(|c| c.ends_with('%') && c != "0.0%"),
        "{table}"
    );
}

#[test]
fn a_pid_behind_a_fast_circle_has_lost_track_in_metrics_json_and_the_table() {
    let dir = temp_dir("lost");
    let body = "duration_s: 20.0\ndt_s: 0.001\ntrajectory:\n  type: spiral\n  center_m: [0.0, 0.0, 1.0]\n  \
                radius_m: 2.0\n  angular_rate_radps: 1.5707963267948966\n  climb_rate_mps: 0.0\n";
    let path = scenario_file(&dir, "fast.yaml", body);
    let out = compare(
        &path,
        &["--controllers", "pid,backstepping", "--no-plots", "--no-csv"],
        &dir.join("out"),
    );
    assert_succeeds(&out);
    let json = read_json(&dir.join("out/metrics.json"));
    // Before the fix there was no verdict: `diverged` false, the error metres off.
    assert_eq!(json["controllers"]["pid"]["lost_track"], true);
    assert_eq!(json["controllers"]["pid"]["diverged"], false);
    assert_eq!(json["controllers"]["backstepping"]["lost_track"], false);
    let table = stdout(&out);
    let lost = |name: &str| {
        table
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .and_then(|l| l.split_whitespace().nth(14))
            .map(str::to_owned)
    };
    assert_eq!(lost("pid").as_deref(), Some("yes"), "{table}");
    assert_eq!(lost("backstepping").as_deref(), Some("no"), "{table}");
}

#[test]
fn zero_steps_and_a_fraction_of_a_step_are_exit_3_naming_duration_s() {
    let dir = temp_dir("steps");
    let paper = config_scenario("paper");
    let out = run(
        &paper,
        "pid",
        &["--dt-s", "0.1", "--duration-s", "0.01"],
        &dir.join("zero"),
    );
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["`duration_s` = 0.01", "at least one step"],
    );
    assert!(!dir.join("zero/metrics.json").exists(), "nothing written");
    let out = run(
        &paper,
        "pid",
        &["--dt-s", "0.1", "--duration-s", "0.15"],
        &dir.join("half"),
    );
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["`duration_s` = 0.15", "whole number of steps", "1.5 steps"],
    );
}

#[test]
fn an_unknown_key_inside_trajectory_or_wind_is_reported_at_its_own_line() {
    let dir = temp_dir("nested-key");
    // Line 9: the typo inside `trajectory:` (3 header lines, then 5 of HOVER_BODY).
    let path = scenario_file(&dir, "t.yaml", &format!("{HOVER_BODY}  positon_m: [0.0, 0.0, 1.0]\n"));
    let out = quadsim(&["check", "--scenario", &path]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["t.yaml:9:3: trajectory: unknown field `positon_m`"],
    );
    let body = format!("{HOVER_BODY}wind: {{model: constant, velocity_mps: [1.0, 0.0, 0.0], gust: 2.0}}\n");
    let path = scenario_file(&dir, "w.yaml", &body);
    let out = quadsim(&["check", "--scenario", &path]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["w.yaml:9:", "wind: unknown field `gust`"],
    );
}

#[test]
fn a_scenario_that_is_not_a_regular_file_is_exit_3_and_each_cause_is_said_once() {
    let dir = temp_dir("not-regular");
    let fifo = dir.join("fifo.yaml");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    // Before the fix this waited for a writer forever.
    let out = quadsim(&["check", "--scenario", &fifo.display().to_string()]);
    assert_fails(&out, EXIT_INVALID_SCENARIO, &["fifo.yaml", "not a regular file"]);
    let a_dir = dir.join("dir.yaml");
    std::fs::create_dir(&a_dir).expect("dir");
    let vehicle_dir = dir.join("vehicle.yaml");
    std::fs::create_dir(&vehicle_dir).expect("dir");
    let with_vehicle_dir = dir.join("s.yaml");
    std::fs::write(
        &with_vehicle_dir,
        format!(
            "name: t\nvehicle_file: vehicle.yaml\ngains_file: {}\n{HOVER_BODY}",
            config("controllers/gains.yaml")
        ),
    )
    .expect("write");
    for path in [&a_dir, &with_vehicle_dir, &dir.join("missing.yaml")] {
        let out = quadsim(&["check", "--scenario", &path.display().to_string()]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(EXIT_INVALID_SCENARIO), "{err}");
        // "a: b: b" would repeat the cause: no segment after the first may repeat.
        let segments: Vec<&str> = err.trim_end().split(": ").collect();
        for (i, s) in segments.iter().enumerate().skip(2) {
            assert!(!segments[2..i].contains(s), "`{s}` said twice: {err}");
        }
    }
}

#[test]
fn a_write_failure_leaves_no_metrics_behind_and_no_partial_files() {
    let dir = temp_dir("disk-full");
    let out_dir = dir.join("out");
    // A file size limit of 200 blocks (512 or 1024 bytes each): the CSV (3.5 MB)
    // cannot be written whole. SIGXFSZ ignored, so the write fails with EFBIG
    // as on a full disk instead of killing the process.
    let cmd = format!(
        "ulimit -f 200; trap '' XFSZ; exec '{}' run --scenario '{}' --controller pid --out '{}'",
        env!("CARGO_BIN_EXE_quadsim"),
        config_scenario("paper"),
        out_dir.display()
    );
    let out = Command::new("sh").arg("-c").arg(&cmd).output().expect("sh");
    assert_fails(&out, EXIT_OUTPUT, &["pid.csv"]);
    let left: Vec<String> = std::fs::read_dir(&out_dir)
        .expect("the directory was created")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    // Before the fix: metrics.json and metrics.md looking whole, a cut pid.csv.
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn metrics_json_and_metrics_md_agree_on_values_that_are_null() {
    // Shorter than the 5 s transient: no RMSE (null in metrics.json).
    let dir = temp_dir("null");
    let out = run(
        &config_scenario("paper"),
        "pid",
        &["--duration-s", "2", "--no-plots"],
        &dir,
    );
    assert_succeeds(&out);
    let json = read_json(&dir.join("metrics.json"));
    assert!(json["controllers"]["pid"]["rmse_m"].is_null());
    let md = std::fs::read_to_string(dir.join("metrics.md")).expect("md");
    assert!(md.contains("| `rmse_m` | - |"), "{md}");
    assert!(
        !md.contains("NaN") && !stdout(&out).contains("NaN"),
        "{md}\n{}",
        stdout(&out)
    );
}

const EXIT_DIFFERENT: i32 = 6;

#[test]
fn run_with_mcap_records_the_flight_and_replay_finds_it_exactly_the_in_process_one() {
    let dir = temp_dir("mcap");
    let mcap = dir.join("flight.mcap").display().to_string();
    let out = run(
        &config_scenario("paper"),
        "integral_backstepping",
        &["--duration-s", "0.5", "--no-plots", "--no-csv", "--mcap", &mcap],
        &dir.join("out"),
    );
    assert_succeeds(&out);
    assert!(stdout(&out).contains("/odom 500"), "{}", stdout(&out));
    let out = quadsim(&["replay", &mcap, "--max-difference", "0"]);
    assert_succeeds(&out);
    let text = stdout(&out);
    assert!(text.contains("(from the recording), integral_backstepping"), "{text}");
    assert!(text.contains("500 recorded, 500 compared"), "{text}");
    assert!(text.contains("largest state difference: 0e0"), "{text}");
    // As JSON.
    let out = quadsim(&["replay", &mcap, "--json"]);
    assert_succeeds(&out);
    let report: Value = serde_json::from_str(&stdout(&out)).expect("JSON");
    assert_eq!(report["largest_state_difference"], 0.0);
    assert_eq!(report["compared_commands"], 500);
    // Another law is another flight: beyond --max-difference 0 is exit 6.
    let out = quadsim(&["replay", &mcap, "--controller", "pid", "--max-difference", "0"]);
    assert_fails(&out, EXIT_DIFFERENT, &["more than --max-difference 0e0"]);
    assert!(
        stdout(&out).contains(", pid, flown by the in-process loop\n"),
        "{}",
        stdout(&out)
    );
}

#[test]
fn replay_of_a_file_that_is_not_a_recording_is_exit_5_and_a_bad_tolerance_a_usage_error() {
    let dir = temp_dir("replay-bad");
    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, "hello").expect("written");
    let shown = not_mcap.display().to_string();
    assert_fails(
        &quadsim(&["replay", &shown]),
        EXIT_FLIGHTS,
        &["cannot replay", "not a readable MCAP file"],
    );
    assert_fails(
        &quadsim(&["replay", &dir.join("missing.mcap").display().to_string()]),
        EXIT_FLIGHTS,
        &["missing.mcap"],
    );
    assert_fails(
        &quadsim(&["replay", &shown, "--max-difference", "-1"]),
        EXIT_USAGE,
        &["not a finite number >= 0"],
    );
}

/// The example of `quadsim replay --help` replays a recording that is there
/// (it named a `paper-0.3s` file after the golden one had become `paper-0.2s`).
#[test]
fn the_replay_help_example_names_the_golden_recording() {
    let out = quadsim(&["replay", "--help"]);
    assert_succeeds(&out);
    let text = stdout(&out);
    let file = text
        .split_whitespace()
        .find(|w| w.ends_with(".mcap") && w.starts_with("tests/golden/"))
        .expect("an example recording");
    assert!(workspace().join(file).is_file(), "{file} is not there: {text}");
}

/// The golden recording (scripts/record-golden.sh: the three nodes over DDS,
/// lock-step, 0.2 s of the paper with integral_backstepping, written by the
/// `recorder` node) still replays to exactly the in-process flight: a change to
/// the physics, a law, the messages or the recording format shows here.
#[test]
fn the_golden_recording_of_the_nodes_replays_to_exactly_zero() {
    let golden = workspace()
        .join("tests/golden/paper-0.2s-lockstep.mcap")
        .display()
        .to_string();
    let out = quadsim(&["replay", &golden, "--max-difference", "0", "--json"]);
    assert_succeeds(&out);
    let report: Value = serde_json::from_str(&stdout(&out)).expect("JSON");
    assert_eq!(report["flown_by"], "nodes");
    assert_eq!(report["controller"], "integral_backstepping");
    assert_eq!(report["scenario_from"], "recording");
    assert_eq!(report["missing_odometries"], 0);
    assert_eq!(report["unmatched_odometries"], 0);
    assert!(
        report["compared_odometries"].as_u64().is_some_and(|n| n >= 201),
        "{report}"
    );
    assert!(
        report["compared_commands"].as_u64().is_some_and(|n| n >= 200),
        "{report}"
    );
    assert_eq!(report["largest_state_difference"], 0.0);
    assert_eq!(report["rotor_thrust_n"]["value"], 0.0);
}
