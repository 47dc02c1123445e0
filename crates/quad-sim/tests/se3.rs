//! The SE(3) controller in closed loop: it takes over mid-flight without a jump,
//! and at matched poles it keeps the offset its law predicts under a wrong mass,
//! as plain backstepping does.

use quad_control::{build_controller, ControllerKind, FlightState, Trajectory};
use quad_model::{Quadrotor, Wind};
use quad_sim::{simulate, Actuation, Flight, RecordOptions, Scenario};

#[test]
fn se3_takes_over_mid_flight_from_integral_backstepping_without_a_jump() {
    let scenario = Scenario::paper();
    let model = Quadrotor::new(scenario.vehicle.clone()).expect("valid");
    let mut flight = Flight::new(&scenario, model, Wind::new(scenario.wind.clone()));
    let mut law =
        build_controller(ControllerKind::IntegralBackstepping, &scenario.gains, &scenario.vehicle).expect("valid");
    let dt = scenario.dt_s;
    let mut last_thrust = 0.0;
    let mut swapped_at = None;
    let mut largest_error_after = 0.0f64;
    while flight.t_s() < 20.0 {
        if swapped_at.is_none() && flight.t_s() >= 10.0 {
            let handover = law.handover();
            law = build_controller(ControllerKind::Se3, &scenario.gains, &scenario.vehicle).expect("valid");
            law.take_over(&handover);
            swapped_at = Some(flight.step_index());
        }
        let reference = scenario.trajectory.reference(flight.t_s());
        let out = law
            .update(&FlightState::from(flight.state()), &reference, dt)
            .expect("finite");
        if swapped_at == Some(flight.step_index()) {
            let jump = (out.requested.thrust_n - last_thrust).abs();
            assert!(jump < 0.05 * last_thrust, "thrust jumps by {jump} N at the swap");
        }
        last_thrust = out.requested.thrust_n;
        if swapped_at.is_some() {
            largest_error_after = largest_error_after.max((reference.position_m - flight.state().position_m).norm());
        }
        flight.step(&Actuation::of(&out));
    }
    assert_eq!(law.kind(), ControllerKind::Se3);
    assert!(
        largest_error_after < 0.05,
        "after the swap the error reached {largest_error_after} m"
    );
}

#[test]
fn with_a_heavier_vehicle_se3_sags_as_plain_backstepping_does() {
    let mut scenario = Scenario::paper();
    scenario.duration_s = 20.0;
    scenario.wind = quad_model::WindParams::None;
    scenario.trajectory = quad_control::TrajectoryParams::hover([0.0, 0.0, 1.0]);
    let believed = scenario.vehicle.clone();
    scenario.vehicle.mass_kg = 2.3;
    scenario.controller_model = Some(believed);
    // k_x on z is 1 + c7 c8 at matched poles: the same offset as backstepping's.
    let predicted_m = 9.81 * (2.3 / 2.0 - 1.0) / scenario.gains.se3.position_kp[2];
    let fly = |kind| {
        simulate(&scenario, kind, RecordOptions { record_every: 0 })
            .expect("valid")
            .metrics
            .steady_state_error_m
    };
    let se3 = fly(ControllerKind::Se3);
    assert!(
        (se3 - predicted_m).abs() < 0.03 * predicted_m,
        "{se3} m against {predicted_m} m"
    );
    let backstepping = fly(ControllerKind::Backstepping);
    assert!(
        (se3 - backstepping).abs() < 0.01 * predicted_m,
        "{se3} m against {backstepping} m"
    );
}
