//! `quadsim batch` as a user runs it: the files do not depend on the thread
//! count, shards merged are bit for bit one run, and bad sweeps or shards are
//! refused with the documented exit codes.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{assert_fails, assert_succeeds, quadsim, stderr, temp_dir, workspace};

const EXIT_INVALID_SCENARIO: i32 = 3;
const EXIT_FLIGHTS: i32 = 5;

/// The files one whole run writes.
const OUTPUTS: [&str; 8] = [
    "sweep.json",
    "runs.csv",
    "summary.json",
    "report.md",
    "box_rmse_m.png",
    "box_max_error_after_disturbance_m.png",
    "box_steady_state_error_m.png",
    "box_max_tilt_rad.png",
];

/// A small sweep (6 s flights, so that a debug build flies it in seconds):
/// two cases of 3 and 2 draws, three controllers, 15 flights.
fn small_sweep(dir: &Path, extra_case: &str) -> String {
    let paper = workspace().join("config/scenarios/paper.yaml");
    let text = format!(
        "name: small\nseed: 11\ncontrollers: [pid, backstepping, integral_backstepping]\ncases:\n\
         - name: wind\n  scenario: {paper}\n  duration_s: 6.0\n  draws: 3\n  wind:\n    model: step\n    \
         speed_mps: {{uniform: [2.0, 8.0]}}\n    azimuth_rad: {{uniform: [0.0, 6.28]}}\n    \
         onset_s: {{uniform: [5.0, 5.5]}}\n  mass_error_fraction: {{uniform: [-0.1, 0.1]}}\n\
         - name: turbulence\n  scenario: {paper}\n  duration_s: 6.0\n  draws: 2\n  wind:\n    \
         model: turbulence\n    speed_mps: 3.0\n    intensity_mps: {{uniform: [0.5, 1.5]}}\n    onset_s: 5.0\n{extra_case}",
        paper = paper.display()
    );
    let path = dir.join("sweep.yaml");
    std::fs::write(&path, text).expect("write sweep");
    path.display().to_string()
}

fn batch(sweep: &str, out: &Path, options: &[&str]) -> Output {
    let out = out.display().to_string();
    quadsim(&[&["batch", "--sweep", sweep, "--out", &out][..], options].concat())
}

fn assert_same_files(a: &Path, b: &Path) {
    for name in OUTPUTS {
        let (x, y) = (std::fs::read(a.join(name)), std::fs::read(b.join(name)));
        let x = x.unwrap_or_else(|e| panic!("{}: {e}", a.join(name).display()));
        let y = y.unwrap_or_else(|e| panic!("{}: {e}", b.join(name).display()));
        assert!(x == y, "{name} differs between {} and {}", a.display(), b.display());
    }
}

/// `sweep` run twice: into `dir`'s folder `first.0` with the options `first.1`,
/// and into `second.0` with `second.1`. Both succeed and write the same files;
/// returns the two output folders.
fn assert_batches_alike(
    dir: &Path,
    sweep: &str,
    first: (&str, &[&str]),
    second: (&str, &[&str]),
) -> (PathBuf, PathBuf) {
    let (a, b) = (dir.join(first.0), dir.join(second.0));
    assert_succeeds(&batch(sweep, &a, first.1));
    assert_succeeds(&batch(sweep, &b, second.1));
    assert_same_files(&a, &b);
    (a, b)
}

#[test]
fn the_files_do_not_depend_on_the_thread_count() {
    let dir = temp_dir("threads");
    let sweep = small_sweep(&dir, "");
    let (one, _) = assert_batches_alike(
        &dir,
        &sweep,
        ("one", &["--threads", "1"]),
        ("three", &["--threads", "3"]),
    );
    // 15 flights, one row each, in flight order, every controller of a draw.
    let runs = std::fs::read_to_string(one.join("runs.csv")).expect("runs.csv");
    let rows: Vec<&str> = runs.lines().skip(1).collect();
    assert_eq!(rows.len(), 15);
    for (i, row) in rows.iter().enumerate() {
        assert!(row.starts_with(&format!("{i},")), "{row}");
    }
    let draw_of = |row: &str| row.split(',').skip(4).take(9).collect::<Vec<_>>().join(",");
    assert_eq!(draw_of(rows[0]), draw_of(rows[2]), "the three controllers fly one draw");
    assert_ne!(draw_of(rows[0]), draw_of(rows[3]), "draws differ");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("summary.json")).expect("summary")).expect("json");
    assert_eq!(summary["flights"], 15);
    let case = &summary["cases"][0];
    assert_eq!(case["controllers"][0]["controller"], "pid");
    assert_eq!(case["controllers"][0]["flights"], 3);
    assert_eq!(case["controllers"][0]["metrics"]["rmse_m"]["n"], 3);
    // A plain progress line when stderr is not a terminal.
    let out = batch(&sweep, &dir.join("again"), &["--threads", "2"]);
    assert!(stderr(&out).contains("15/15 flights (100 %)"), "{}", stderr(&out));
}

#[test]
fn shards_merged_are_bit_for_bit_the_single_run() {
    let dir = temp_dir("shards");
    let sweep = small_sweep(&dir, "");
    let whole = dir.join("whole");
    assert_succeeds(&batch(&sweep, &whole, &["--threads", "2"]));
    let mut shard_dirs = Vec::new();
    // In reverse order, and 4 slices of 15 flights (of 3, 4, 4, 4).
    for i in (0..4).rev() {
        let shard = dir.join(format!("shard{i}"));
        assert_succeeds(&batch(
            &sweep,
            &shard,
            &["--shard", &format!("{i}/4"), "--threads", "1"],
        ));
        assert!(shard.join("shard.json").is_file());
        assert!(
            !shard.join("summary.json").exists(),
            "a slice has no statistics of its own"
        );
        shard_dirs.push(shard.display().to_string());
    }
    let merged = dir.join("merged");
    let merged_arg = merged.display().to_string();
    let mut args = vec!["batch", "merge", "--out", &merged_arg];
    args.extend(shard_dirs.iter().map(String::as_str));
    assert_succeeds(&quadsim(&args));
    assert_same_files(&whole, &merged);

    // Three of four slices are not a sweep.
    let partial = dir.join("partial").display().to_string();
    let mut args = vec!["batch", "merge", "--out", &partial];
    args.extend(shard_dirs[1..].iter().map(String::as_str));
    assert_fails(&quadsim(&args), EXIT_FLIGHTS, &["slices"]);

    // A slice of another sweep is refused by its fingerprint.
    let other_dir = temp_dir("shards-other");
    let other = small_sweep(&other_dir, "").replace("sweep.yaml", "other.yaml");
    let text = std::fs::read_to_string(other_dir.join("sweep.yaml"))
        .expect("sweep")
        .replace("seed: 11", "seed: 12");
    std::fs::write(&other, text).expect("write");
    let foreign = other_dir.join("shard0");
    assert_succeeds(&batch(&other, &foreign, &["--shard", "0/4"]));
    let foreign = foreign.display().to_string();
    let mut args = vec!["batch", "merge", "--out", &partial, &foreign];
    args.extend(shard_dirs[..3].iter().map(String::as_str));
    assert_fails(&quadsim(&args), EXIT_FLIGHTS, &["another sweep"]);
}

#[test]
fn a_bad_sweep_is_exit_3_naming_the_field() {
    let dir = temp_dir("bad-sweep");
    let extra = format!(
        "- name: heavy\n  scenario: {}\n  draws: 1\n  mass_error_fraction: {{uniform: [0.0, 2.0]}}\n",
        workspace().join("config/scenarios/paper.yaml").display()
    );
    let sweep = small_sweep(&dir, &extra);
    let out = batch(&sweep, &dir.join("out"), &[]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["cannot load sweep", "`cases[2].mass_error_fraction` = 2"],
    );
    assert!(!dir.join("out/sweep.json").exists(), "nothing written");
    let sweep = small_sweep(&dir, "").replace("sweep.yaml", "typo.yaml");
    let text = std::fs::read_to_string(dir.join("sweep.yaml"))
        .expect("sweep")
        .replace("draws: 2", "draws: 2\n  drawz: 3");
    std::fs::write(&sweep, text).expect("write");
    assert_fails(&batch(&sweep, &dir.join("out"), &[]), EXIT_INVALID_SCENARIO, &["drawz"]);
    let out = quadsim(&["batch", "--sweep", &sweep, "--out", "x", "--shard", "4/4"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

#[test]
fn a_scenario_with_an_odd_control_rate_is_exit_3_naming_it() {
    let dir = temp_dir("rate");
    let path = dir.join("rate.yaml");
    let text = std::fs::read_to_string(workspace().join("config/scenarios/yaw_turn.yaml"))
        .expect("yaw_turn.yaml")
        .replace("control_rate_hz: 250.0", "control_rate_hz: 300.0")
        .replace("../", &format!("{}/config/", workspace().display()));
    std::fs::write(&path, text).expect("write");
    let out = quadsim(&["check", "--scenario", &path.display().to_string()]);
    assert_fails(
        &out,
        EXIT_INVALID_SCENARIO,
        &["`control_rate_hz` = 300", "whole number of physics steps"],
    );
}

#[test]
fn check_says_what_the_controllers_believe_and_their_rate() {
    let out = quadsim(&["check", "--scenario", "config/scenarios/mass_mismatch.yaml"]);
    assert_succeeds(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("vehicle: 2.3 kg") && text.contains("controllers believe: 2 kg"),
        "{text}"
    );
    let out = quadsim(&["check", "--scenario", "config/scenarios/yaw_turn.yaml"]);
    assert_succeeds(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("control at 250 Hz: every 4 steps"), "{text}");
}

#[test]
fn keep_series_writes_each_flights_time_series_and_changes_no_other_file() {
    let dir = temp_dir("series");
    let sweep = small_sweep(&dir, "");
    let (plain, series) = assert_batches_alike(&dir, &sweep, ("plain", &[]), ("series", &["--keep-series"]));
    assert!(!plain.join("series").exists(), "no time series unless asked");
    for flight in 0..15 {
        let csv = std::fs::read_to_string(series.join(format!("series/{flight}.csv"))).expect("a series per flight");
        // 6 s at one sample every 0.01 s, and a header.
        assert_eq!(csv.lines().count(), 601, "flight {flight}");
    }
}
