//! The figures of a short flight: every file, of its size, and an error naming the
//! file when it cannot be written.

use std::path::{Path, PathBuf};

use quad_control::ControllerKind;
use quad_report::{write_figures, Disturbance, FlightRecord, ReportError, FIGURES};
use quad_sim::{simulate, RecordOptions, Scenario};

fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quad-report-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("png exists");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

fn short_paper() -> Scenario {
    let mut scenario = Scenario::paper();
    scenario.duration_s = 30.0;
    scenario
}

#[test]
fn two_flights_give_every_figure() {
    let scenario = short_paper();
    let runs: Vec<_> = [ControllerKind::Pid, ControllerKind::IntegralBackstepping]
        .into_iter()
        .map(|kind| simulate(&scenario, kind, RecordOptions { record_every: 10 }).expect("valid"))
        .collect();
    let flights: Vec<FlightRecord> = runs
        .iter()
        .map(|r| FlightRecord {
            kind: r.controller,
            samples: &r.samples,
            metrics: r.metrics,
            wall_time_s: 0.5,
        })
        .collect();
    let dir = temp_dir("two");
    let written = write_figures(&dir, &scenario, &flights).expect("draws");
    assert_eq!(written, FIGURES.map(|f| dir.join(f)));
    let sizes = FIGURES.map(|f| png_size(&dir.join(f)));
    assert_eq!(
        sizes,
        [(1400, 1050), (1400, 1050), (1600, 820), (1400, 1400), (1400, 1250)]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_figure_that_cannot_be_written_names_its_file() {
    let scenario = short_paper();
    let missing = temp_dir("unwritable").join("no/such/dir");
    let err = write_figures(&missing, &scenario, &[]).expect_err("no directory");
    assert!(matches!(&err, ReportError::Io { path, .. } if path == &missing.join("position.png")));
    assert!(err.to_string().starts_with("cannot write "), "{err}");
}

#[test]
fn the_disturbance_is_where_the_wind_model_starts() {
    let d = Disturbance::of(&short_paper().wind).expect("the paper has a wind step");
    assert_eq!(d.onset_s, 25.0);
    assert_eq!(d.end_s, None);
    assert_eq!(d.label, "wind step 0 \u{2192} 6 m/s at 25 s");
    assert_eq!(Disturbance::of(&quad_model::WindParams::None), None);
}
