//! The record files through the file system: a flown run's CSV and metrics read
//! back exactly as written, and so does any `f64` the format may ever hold.

use std::path::{Path, PathBuf};

use proptest::prelude::*;

use quad_control::ControllerKind;
use quad_sim::record::{read_metrics, read_samples, read_samples_from, write_metrics, write_samples, CsvSink};
use quad_sim::record::{ControllerMetrics, MetricsFile};
use quad_sim::{simulate, Metrics, RecordOptions, Sample, Scenario};

fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quad-sim-record-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn a_flown_run_reads_back_equal() {
    let mut scenario = Scenario::paper();
    scenario.duration_s = 30.0;
    let result = simulate(
        &scenario,
        ControllerKind::IntegralBackstepping,
        RecordOptions { record_every: 7 },
    )
    .expect("valid scenario");
    let dir = temp_dir("flown");

    let csv = dir.join("integral_backstepping.csv");
    write_samples(&csv, &result.samples).expect("writes");
    let back = read_samples(&csv).expect("reads");
    let expected: Vec<Sample> = result.samples.iter().map(|s| Sample { lyapunov: None, ..*s }).collect();
    assert_eq!(
        back, expected,
        "every value equal (no NaN in a run that did not diverge)"
    );

    let mut file = MetricsFile::new(scenario.name.clone());
    file.insert(result.controller, ControllerMetrics::new(result.metrics, 1.25));
    let json = dir.join("metrics.json");
    write_metrics(&json, &file).expect("writes");
    assert_eq!(read_metrics(&json).expect("reads"), file);
    let _ = std::fs::remove_dir_all(&dir);
}

fn sample_of(v: &[f64; 27], saturated: bool) -> Sample {
    let three = |i: usize| [v[i], v[i + 1], v[i + 2]];
    Sample {
        t_s: v[0],
        reference_position_m: three(1),
        position_m: three(4),
        velocity_mps: three(7),
        attitude_rad: three(10),
        body_rates_radps: three(13),
        thrust_n: v[16],
        moment_nm: three(17),
        rotor_thrusts_n: [v[20], v[21], v[22], v[23]],
        wind_mps: three(24),
        error_m: v[0] * 0.5,
        saturated,
        limits: quad_control::BindingLimits {
            rotor_floor: saturated,
            tilt: !saturated,
            ..Default::default()
        },
        lyapunov: None,
    }
}

/// Same bits, or both NaN (the CSV keeps no NaN payload or sign).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        // Failures print their minimal case; no regression file beside the test.
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_f64_in_any_cell_reads_back(
        v in proptest::array::uniform27(proptest::num::f64::ANY),
        saturated in any::<bool>(),
    ) {
        let sample = sample_of(&v, saturated);
        let mut sink = CsvSink::new(Vec::new()).expect("memory");
        sink.write(&sample).expect("memory");
        let bytes = sink.finish().expect("memory");
        let back = read_samples_from(bytes.as_slice(), Path::new("p.csv")).expect("reads");
        prop_assert_eq!(back.len(), 1);
        for (a, b) in sample.values().into_iter().zip(back[0].values()) {
            prop_assert!(same(a, b), "{} read back as {}", a, b);
        }
        prop_assert_eq!(back[0].saturated, saturated);
        prop_assert_eq!(back[0].limits, sample.limits);
    }

    #[test]
    fn any_finite_metric_reads_back_bit_for_bit(
        v in proptest::array::uniform8(proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO),
        some in proptest::array::uniform4(any::<bool>()),
        diverged in any::<bool>(),
        steps in any::<u32>(),
    ) {
        let opt = |i: usize| some[i].then_some(v[i + 1]);
        let metrics = Metrics {
            rmse_m: v[0],
            rmse_before_disturbance_m: opt(0),
            rmse_after_disturbance_m: opt(1),
            max_error_after_disturbance_m: opt(2),
            recovery_time_s: opt(3),
            steady_state_error_m: v[5],
            max_tilt_rad: v[6],
            saturation_fraction: v[7],
            rotor_floor_fraction: v[7] * 0.5,
            rotor_ceiling_fraction: v[1],
            tilt_limit_fraction: v[2],
            thrust_boost_cap_fraction: v[3],
            diverged,
            lost_track: !diverged,
            steps: steps as usize,
        };
        let mut file = MetricsFile::new("s");
        file.insert(ControllerKind::Pid, ControllerMetrics::new(metrics, v[4]));
        let back = MetricsFile::from_json(&file.to_json(), Path::new("m.json")).expect("reads");
        let (a, b) = (&file.controllers[0].1, &back.controllers[0].1);
        let bits = |m: &ControllerMetrics| {
            let o = |x: Option<f64>| x.map(f64::to_bits);
            (
                m.metrics.rmse_m.to_bits(),
                [o(m.metrics.rmse_before_disturbance_m), o(m.metrics.rmse_after_disturbance_m)],
                [o(m.metrics.max_error_after_disturbance_m), o(m.metrics.recovery_time_s)],
                [m.metrics.steady_state_error_m, m.metrics.max_tilt_rad, m.metrics.saturation_fraction, m.wall_time_s]
                    .map(f64::to_bits),
                [
                    m.metrics.rotor_floor_fraction,
                    m.metrics.rotor_ceiling_fraction,
                    m.metrics.tilt_limit_fraction,
                    m.metrics.thrust_boost_cap_fraction,
                ]
                .map(f64::to_bits),
                (m.metrics.diverged, m.metrics.lost_track, m.metrics.steps),
            )
        };
        prop_assert_eq!(bits(a), bits(b));
    }
}
