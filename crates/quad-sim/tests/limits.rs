//! The flight core at the vehicle's limits (issue 11): what the metrics say when
//! a rotor, the tilt limit or the reference is out of reach.

use quad_control::{ControllerKind, TrajectoryParams};
use quad_model::WindParams;
use quad_sim::{simulate, Metrics, RecordOptions, Scenario};

/// A flat circle of radius 2 m, one turn every `period_s`, in still air, 30 s.
fn circle(period_s: f64) -> Scenario {
    Scenario {
        name: "circle".into(),
        duration_s: 30.0,
        trajectory: TrajectoryParams::spiral([0.0, 0.0, 1.0], 2.0, std::f64::consts::TAU / period_s, 0.0),
        wind: WindParams::None,
        ..Scenario::paper()
    }
}

/// The figures of `kind` flying `scenario` (no samples kept: only the metrics are looked at).
fn metrics(scenario: &Scenario, kind: ControllerKind) -> Metrics {
    simulate(scenario, kind, RecordOptions { record_every: 0 })
        .expect("valid")
        .metrics
}

#[test]
fn a_hover_in_a_20_mps_updraft_pins_the_rotors_at_their_floor_and_says_so() {
    let scenario = Scenario {
        name: "updraft".into(),
        duration_s: 10.0,
        trajectory: TrajectoryParams::hover([0.0, 0.0, 1.0]),
        wind: WindParams::Constant {
            velocity_mps: [0.0, 0.0, 20.0],
        },
        ..Scenario::paper()
    };
    for kind in ControllerKind::ALL {
        let m = metrics(&scenario, kind);
        println!(
            "{kind}: saturated {:.3}, rotor floor {:.3}",
            m.saturation_fraction, m.rotor_floor_fraction
        );
        // Before the fix: 0.0 for every controller, with every rotor at 0 N.
        assert!(m.saturation_fraction > 0.9, "{kind}: {}", m.saturation_fraction);
        assert_eq!(
            m.rotor_floor_fraction, m.saturation_fraction,
            "{kind}: the floor is what binds"
        );
        assert_eq!((m.rotor_ceiling_fraction, m.tilt_limit_fraction), (0.0, 0.0), "{kind}");
        assert!(m.diverged, "{kind}: blown away, as before");
    }
}

#[test]
fn on_a_reference_out_of_tilt_reach_integral_backstepping_is_no_worse_than_plain() {
    // One turn in 3.5 s needs about 0.62 rad of tilt with drag: past the 0.6 rad limit.
    let scenario = circle(3.5);
    let plain = metrics(&scenario, ControllerKind::Backstepping);
    let integral = metrics(&scenario, ControllerKind::IntegralBackstepping);
    println!(
        "RMSE: backstepping {:.4} m, integral backstepping {:.4} m; tilt limit bound on {:.3} / {:.3} of the steps",
        plain.rmse_m, integral.rmse_m, plain.tilt_limit_fraction, integral.tilt_limit_fraction
    );
    assert!(plain.tilt_limit_fraction > 0.9 && integral.tilt_limit_fraction > 0.9);
    assert_eq!(plain.saturation_fraction, 1.0, "the tilt limit counts as saturation");
    // Before the fix: 2.88 m against 1.07 m, the integrators winding up against
    // the tilt limit. With them held, the laws differ only by the yaw integrator
    // and the first step, which the tolerance (0.1 %) covers.
    assert!(
        integral.rmse_m <= plain.rmse_m * 1.001,
        "integral {} m, plain {} m",
        integral.rmse_m,
        plain.rmse_m
    );
}

#[test]
fn a_pid_orbiting_behind_the_reference_has_lost_track_without_diverging() {
    // One turn in 4 s: 27 degrees of tilt would do, but the PID (no reference
    // feed-forward) falls behind and settles into an orbit metres behind.
    let scenario = circle(4.0);
    let pid = metrics(&scenario, ControllerKind::Pid);
    println!(
        "pid: RMSE {:.3} m, lost track {}, diverged {}",
        pid.rmse_m, pid.lost_track, pid.diverged
    );
    assert!(pid.rmse_m > 2.0);
    assert!(pid.lost_track && !pid.diverged);
    // Backstepping follows it (its feed-forward needs no error to turn).
    let bs = metrics(&scenario, ControllerKind::Backstepping);
    assert!(bs.rmse_m < 0.1 && !bs.lost_track, "{bs:?}");
}

#[test]
fn the_paper_scenario_is_inside_every_limit_and_on_track() {
    for kind in ControllerKind::ALL {
        let m = metrics(&Scenario::paper(), kind);
        assert_eq!(m.saturation_fraction, 0.0, "{kind}");
        assert!(!m.lost_track && !m.diverged, "{kind}");
    }
}

#[test]
fn lost_track_needs_the_error_above_its_bound_for_the_whole_time() {
    // A 1.5 m setpoint step at 10 s: the error is above 1 m for well under the
    // 5 s the verdict needs, so the flight is on track; with a bound of 1 m held
    // for 0.3 s it is not.
    let mut scenario = Scenario {
        name: "step".into(),
        duration_s: 20.0,
        trajectory: TrajectoryParams::step([0.0, 0.0, 1.0], [1.5, 0.0, 1.0], 10.0),
        wind: WindParams::None,
        ..Scenario::paper()
    };
    let kind = ControllerKind::Backstepping;
    assert!(!metrics(&scenario, kind).lost_track);
    scenario.metrics.lost_track_time_s = 0.3;
    assert!(metrics(&scenario, kind).lost_track);
}
