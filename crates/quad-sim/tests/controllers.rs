//! Closed-loop behaviour of each controller, in-process.

use nalgebra::{UnitQuaternion, Vector3};

use quad_control::TrajectoryParams;
use quad_control::{build_controller, ControlError, ControllerGains, ControllerKind, FlightState, Reference};
use quad_model::{Quadrotor, VehicleParams, Wind, WindParams};
use quad_sim::{run_loop, simulate, RecordOptions, Scenario};

/// The steady wind of the integral-action tests: 6 m/s along +x.
const STEADY_WIND: WindParams = WindParams::Constant {
    velocity_mps: [6.0, 0.0, 0.0],
};

fn hover_scenario(offset_m: [f64; 3], wind: WindParams, duration_s: f64) -> Scenario {
    Scenario {
        name: "hover".into(),
        description: String::new(),
        duration_s,
        trajectory: TrajectoryParams::hover([0.0, 0.0, 2.0]),
        wind,
        initial_offset_m: offset_m,
        ..Scenario::paper()
    }
}

#[test]
fn every_controller_brings_the_vehicle_from_a_1_m_offset_to_hover() {
    // 1 m off in a diagonal direction, so x, y and z loops all work.
    let d = 1.0 / 3.0f64.sqrt();
    let scenario = hover_scenario([d, -d, d], WindParams::None, 15.0);
    for kind in ControllerKind::ALL {
        let result = simulate(&scenario, kind, RecordOptions::default()).expect("valid scenario");
        let m = result.metrics;
        assert!(!m.diverged, "{kind} diverged");
        let final_error = (result.final_state.position_m - Vector3::new(0.0, 0.0, 2.0)).norm();
        println!(
            "{kind}: final error {final_error:.2e} m, max tilt {:.3} rad",
            m.max_tilt_rad
        );
        assert!(final_error < 1e-3, "{kind}: final error {final_error} m");
        // Settled: no sample in the last 5 s is more than 1 cm off.
        let late_max = result
            .samples
            .iter()
            .filter(|s| s.t_s >= 10.0)
            .map(|s| s.error_m)
            .fold(0.0, f64::max);
        assert!(late_max < 0.01, "{kind}: error {late_max} m after 10 s");
    }
}

#[test]
fn every_controller_tracks_the_spiral_without_wind() {
    let scenario = Scenario {
        wind: WindParams::None,
        duration_s: 40.0,
        ..Scenario::paper()
    };
    for kind in ControllerKind::ALL {
        let m = simulate(&scenario, kind, RecordOptions { record_every: 0 })
            .expect("valid")
            .metrics;
        println!(
            "{kind}: spiral RMSE {:.4} m, steady-state {:.4} m",
            m.rmse_m, m.steady_state_error_m
        );
        assert!(!m.diverged, "{kind} diverged");
        assert!(m.rmse_m < 0.03, "{kind}: spiral RMSE {} m", m.rmse_m);
        assert_eq!(m.rmse_after_disturbance_m, None);
    }
}

/// Flies `kind` on the nominal model from a start with errors in every subsystem
/// (position, attitude, rates, yaw) toward a hover, and returns the Lyapunov
/// values [x, y, z, roll, pitch, yaw] at every step and whether any step saturated.
fn lyapunov_run(kind: ControllerKind, dt_s: f64, duration_s: f64) -> (Vec<[f64; 6]>, bool) {
    let vehicle = VehicleParams::nominal();
    let model = Quadrotor::new(vehicle.clone()).expect("valid");
    let mut controller = build_controller(kind, &ControllerGains::default(), &vehicle).expect("valid");
    let reference = Reference::hold(Vector3::new(0.0, 0.0, 2.0), 0.3);
    let mut state = quad_model::VehicleState::hover(&vehicle, Vector3::new(0.1, -0.1, 1.9), 0.0);
    state.attitude = UnitQuaternion::from_euler_angles(0.1, -0.1, 0.0);
    state.body_rates_radps = Vector3::new(1.0, -0.8, 0.5);
    let mut values = Vec::new();
    let mut saturated = false;
    for _ in 0..(duration_s / dt_s).round() as usize {
        let out = controller
            .update(&FlightState::from(&state), &reference, dt_s)
            .expect("finite");
        saturated |= out.allocation.saturated;
        values.push(controller.status().lyapunov.expect("backstepping reports V"));
        state = model.step(&state, &out.allocation.rotor_thrusts_n, &Vector3::zeros(), dt_s);
    }
    (values, saturated)
}

/// Largest one-step rise of subsystem `index`, relative to its initial value.
fn worst_relative_rise(values: &[[f64; 6]], index: usize) -> f64 {
    let v0 = values[0][index];
    values
        .windows(2)
        .map(|w| (w[1][index] - w[0][index]) / v0)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// On the nominal model (ideal rotors, no drag) with no disturbance, the Lyapunov
/// function of each of the paper's four subsystems (altitude, roll, pitch, yaw)
/// must not increase: `V' = -c_i e_i^2 - c_{i+1} e_{i+1}^2` in continuous time.
///
/// The controller holds its command over each step (zero-order hold), which the
/// continuous-time argument does not cover, so a sampled run may rise by a
/// discretisation floor that vanishes as dt -> 0. Stated tolerance: at the paper's
/// 1 ms and at 0.1 ms, no step may raise V by more than 1e-6 of its initial value,
/// and after 5 s V must be below 1e-3 of it. (x and y are our outer loop acting
/// through the attitude, a cascade: their V is not monotone during the attitude
/// transient and is not asserted.)
#[test]
fn backstepping_lyapunov_functions_do_not_increase_on_the_nominal_model() {
    let names = ["altitude", "roll", "pitch", "yaw"];
    for kind in [ControllerKind::Backstepping, ControllerKind::IntegralBackstepping] {
        let (fine, saturated) = lyapunov_run(kind, 1e-4, 5.0);
        assert!(!saturated, "{kind}: the argument assumes unsaturated rotors");
        let (coarse, _) = lyapunov_run(kind, 1e-3, 5.0);
        for (name, index) in names.iter().zip([2usize, 3, 4, 5]) {
            let rise_fine = worst_relative_rise(&fine, index);
            let rise_coarse = worst_relative_rise(&coarse, index);
            let v0 = coarse[0][index];
            let v_end = coarse[coarse.len() - 1][index];
            println!(
                "{kind} {name}: V(0) = {v0:.3e}, V(5 s) = {v_end:.3e}, worst one-step rise / V(0): \
                 {rise_coarse:.1e} at 1 ms, {rise_fine:.1e} at 0.1 ms"
            );
            assert!(v0 > 1e-4, "{kind} {name}: the start must excite this subsystem");
            assert!(
                rise_coarse <= 1e-6,
                "{kind} {name}: V rose by {rise_coarse:.2e} of V(0) in one 1 ms step"
            );
            assert!(
                rise_fine <= 1e-6,
                "{kind} {name}: V rose by {rise_fine:.2e} of V(0) in one 0.1 ms step"
            );
            assert!(
                v_end < 1e-3 * v0,
                "{kind} {name}: V fell only to {v_end:.3e} from {v0:.3e}"
            );
        }
    }
}

#[test]
fn under_constant_wind_integral_backstepping_removes_the_offset_plain_backstepping_keeps() {
    let scenario = hover_scenario([0.0; 3], STEADY_WIND, 30.0);
    let plain = simulate(
        &scenario,
        ControllerKind::Backstepping,
        RecordOptions { record_every: 0 },
    )
    .expect("valid");
    let integral = simulate(
        &scenario,
        ControllerKind::IntegralBackstepping,
        RecordOptions { record_every: 0 },
    )
    .expect("valid");
    let pid = simulate(&scenario, ControllerKind::Pid, RecordOptions { record_every: 0 }).expect("valid");
    let (p, i) = (
        plain.metrics.steady_state_error_m,
        integral.metrics.steady_state_error_m,
    );
    println!(
        "steady-state error in 6 m/s wind: backstepping {p:.4} m, integral backstepping {i:.2e} m, pid {:.2e} m",
        pid.metrics.steady_state_error_m
    );
    assert!(i < 0.02, "integral backstepping steady-state error {i} m");
    assert!(p > 0.05, "plain backstepping should keep an offset, got {p} m");
    // The offset is where the law balances drag: (1 + c c_v) e = F_drag / m.
    let drag_n = 0.25 * 6.0 + 0.03 * 36.0;
    let expected = drag_n / 2.0 / (1.0 + 2.5 * 2.5);
    assert!(
        (p - expected).abs() < 0.1 * expected,
        "offset {p} m, static balance predicts {expected} m"
    );
}

#[test]
fn all_three_controllers_stay_stable_in_the_paper_scenario() {
    let scenario = Scenario::paper();
    for kind in ControllerKind::ALL {
        let m = simulate(&scenario, kind, RecordOptions { record_every: 0 })
            .expect("valid")
            .metrics;
        println!("{kind}: {m:?}");
        assert!(!m.diverged, "{kind} diverged");
        assert_eq!(m.steps, 60_000);
        assert!(m.max_tilt_rad < 0.6, "{kind}: tilt {}", m.max_tilt_rad);
        assert!(m.max_error_after_disturbance_m.expect("has onset") < 0.5);
    }
}

#[test]
fn two_runs_with_the_same_seed_are_bit_identical_and_another_seed_differs() {
    let turbulence = |seed| WindParams::Turbulence {
        mean_velocity_mps: [3.0, 1.0, 0.0],
        sigma_mps: [1.0, 1.0, 0.5],
        length_scale_m: [20.0, 20.0, 5.0],
        onset_s: 1.0,
        seed,
    };
    let run = |seed| {
        simulate(
            &hover_scenario([0.0; 3], turbulence(seed), 8.0),
            ControllerKind::IntegralBackstepping,
            RecordOptions::default(),
        )
        .expect("valid")
    };
    let (a, b, c) = (run(5), run(5), run(6));
    assert_eq!(a.samples.len(), b.samples.len());
    for (x, y) in a.samples.iter().zip(&b.samples) {
        for (u, v) in x.position_m.iter().zip(&y.position_m) {
            assert_eq!(u.to_bits(), v.to_bits());
        }
        assert_eq!(x.rotor_thrusts_n.map(f64::to_bits), y.rotor_thrusts_n.map(f64::to_bits));
    }
    assert_ne!(a.final_state.position_m, c.final_state.position_m);
}

#[test]
fn a_custom_controller_and_wind_plug_into_the_same_loop() {
    let scenario = hover_scenario([0.0; 3], WindParams::None, 1.0);
    let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid");
    let mut controller =
        build_controller(ControllerKind::Pid, &ControllerGains::default(), &scenario.vehicle).expect("valid");
    let mut wind = Wind::new(WindParams::None);
    let result = run_loop(
        &scenario,
        &model,
        controller.as_mut(),
        &mut wind,
        RecordOptions::default(),
    );
    assert_eq!(result.samples.len(), 1000);
    assert!(result.metrics.steady_state_error_m < 1e-6);
}

#[test]
fn controllers_refuse_non_finite_input_and_stay_bounded_near_the_singularity() {
    let vehicle = VehicleParams::default();
    let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
    let good = FlightState {
        position_m: Vector3::new(0.0, 0.0, 1.0),
        velocity_mps: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates_radps: Vector3::zeros(),
    };
    for kind in ControllerKind::ALL {
        let mut c = build_controller(kind, &ControllerGains::default(), &vehicle).expect("valid");
        let mut nan_state = good;
        nan_state.velocity_mps.x = f64::NAN;
        assert_eq!(
            c.update(&nan_state, &reference, 1e-3),
            Err(ControlError::NonFiniteState)
        );
        let mut bad_ref = reference;
        bad_ref.acceleration_mps2.z = f64::INFINITY;
        assert_eq!(c.update(&good, &bad_ref, 1e-3), Err(ControlError::NonFiniteReference));
        assert!(matches!(
            c.update(&good, &reference, 0.0),
            Err(ControlError::InvalidTimeStep(_))
        ));
        // Tilted 85 degrees: cos(phi)cos(theta) -> 0 must not blow the thrust up.
        let tilted = FlightState {
            attitude: UnitQuaternion::from_euler_angles(85f64.to_radians(), 0.0, 0.0),
            ..good
        };
        let out = c.update(&tilted, &reference, 1e-3).expect("finite input");
        assert!(out.requested.thrust_n.is_finite() && out.requested.moment_nm.iter().all(|m| m.is_finite()));
        assert!(
            out.requested.thrust_n <= 2.0 * 2.0 * 9.81 * 2.0,
            "thrust {}",
            out.requested.thrust_n
        );
        // Pitch at 90 degrees: the Euler-rate map is singular there.
        let vertical = FlightState {
            attitude: UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            body_rates_radps: Vector3::new(0.1, 0.2, 0.3),
            ..good
        };
        let out = c.update(&vertical, &reference, 1e-3).expect("finite input");
        assert!(out.allocation.rotor_thrusts_n.iter().all(|t| t.is_finite()));
    }
}

/// Swapping controllers mid-flight in a steady wind: with the integrators handed
/// over, the vehicle hardly moves; without them, the new controller must relearn
/// the wind and the error grows (but stays bounded).
#[test]
fn a_mid_flight_swap_with_handover_is_bumpless() {
    let scenario = hover_scenario([0.0; 3], STEADY_WIND, 1.0);
    let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid");
    let reference = Reference::hold(Vector3::new(0.0, 0.0, 2.0), 0.0);
    let wind = Vector3::new(6.0, 0.0, 0.0);
    let dt = scenario.dt_s;
    let fly = |handover: bool, from: ControllerKind, to: ControllerKind| {
        let mut first = build_controller(from, &scenario.gains, &scenario.vehicle).expect("valid");
        let mut state = quad_model::VehicleState::hover(&scenario.vehicle, Vector3::new(0.0, 0.0, 2.0), 0.0);
        for _ in 0..20_000 {
            let out = first
                .update(&FlightState::from(&state), &reference, dt)
                .expect("finite");
            state = model.step(&state, &out.allocation.rotor_thrusts_n, &wind, dt);
        }
        let mut second = build_controller(to, &scenario.gains, &scenario.vehicle).expect("valid");
        if handover {
            second.take_over(&first.handover());
        }
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            let out = second
                .update(&FlightState::from(&state), &reference, dt)
                .expect("finite");
            state = model.step(&state, &out.allocation.rotor_thrusts_n, &wind, dt);
            worst = worst.max((state.position_m - reference.position_m).norm());
        }
        worst
    };
    for (from, to) in [
        (ControllerKind::IntegralBackstepping, ControllerKind::Pid),
        (ControllerKind::Pid, ControllerKind::IntegralBackstepping),
    ] {
        let with = fly(true, from, to);
        let without = fly(false, from, to);
        println!("{from} -> {to} in 6 m/s wind: worst error {with:.2e} m with handover, {without:.4} m without");
        assert!(with < 0.01, "{from} -> {to}: {with} m");
        assert!(
            without > 5.0 * with && without < 0.5,
            "{from} -> {to}: without handover {without} m"
        );
    }
}
