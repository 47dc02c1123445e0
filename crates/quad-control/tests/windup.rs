//! Integrators at the vehicle's limits: a step on which a limit cuts the command
//! counts as saturated, and the integral controllers stop integrating the error
//! that limit keeps them from correcting (issue 11, findings 1 and 2).
//!
//! These use only `status().saturated` and `handover()`, so they ran unchanged on
//! the code before the fix, where they failed.

use nalgebra::{UnitQuaternion, Vector3};

use quad_control::{build_controller, ControllerGains, ControllerKind, FlightState, Reference};
use quad_model::VehicleParams;

fn at_rest(position_m: Vector3<f64>) -> FlightState {
    FlightState {
        position_m,
        velocity_mps: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates_radps: Vector3::zeros(),
    }
}

const INTEGRAL: [ControllerKind; 2] = [ControllerKind::Pid, ControllerKind::IntegralBackstepping];

/// One second of updates at 1 kHz with the vehicle held where it is.
fn hold_for_one_second(kind: ControllerKind, state: &FlightState, reference: &Reference) -> (bool, Vector3<f64>) {
    let vehicle = VehicleParams::default();
    let mut law = build_controller(kind, &ControllerGains::default(), &vehicle).expect("valid");
    let mut saturated_every_step = true;
    for _ in 0..1000 {
        law.update(state, reference, 0.001).expect("finite");
        saturated_every_step &= law.status().saturated;
    }
    (saturated_every_step, law.handover().position_integral_m_s)
}

#[test]
fn five_metres_above_the_reference_the_rotor_floor_binds_and_z_does_not_wind_up() {
    // The law wants to accelerate down faster than gravity: every rotor at 0 N.
    let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
    let state = at_rest(Vector3::new(0.0, 0.0, 6.0));
    for kind in INTEGRAL {
        let (saturated, integral) = hold_for_one_second(kind, &state, &reference);
        assert!(saturated, "{kind}: rotors pinned at 0 N must count as saturated");
        // Before the fix: -2 m s (the clamp) after one second of a -5 m error. Now
        // only the first step integrates: a step's limits are known once its
        // command is, so the guard acts from the next step on.
        assert_eq!(integral.z, -5.0 * 0.001, "{kind}: z integral {}", integral.z);
    }
}

#[test]
fn ten_metres_beside_the_reference_the_tilt_limit_binds_and_x_does_not_wind_up() {
    let reference = Reference::hold(Vector3::new(10.0, 0.0, 1.0), 0.0);
    let state = at_rest(Vector3::new(0.0, 0.0, 1.0));
    for kind in INTEGRAL {
        let (saturated, integral) = hold_for_one_second(kind, &state, &reference);
        assert!(saturated, "{kind}: a desired tilt past 0.6 rad must count as saturated");
        assert_eq!(integral.x, 10.0 * 0.001, "{kind}: x integral {} (one step)", integral.x);
    }
}

#[test]
fn an_integral_is_held_along_the_cut_and_integrates_again_inside_the_limit() {
    // Wound up toward +x (a handed-over integral), then far on the +x side of the
    // reference: the cut is toward -x, the error too, so x is held; and a small
    // error inside the limit integrates again.
    let vehicle = VehicleParams::default();
    for kind in INTEGRAL {
        let mut law = build_controller(kind, &ControllerGains::default(), &vehicle).expect("valid");
        law.take_over(&quad_control::Handover {
            position_integral_m_s: Vector3::new(1.0, 0.0, 0.0),
            ..Default::default()
        });
        let reference = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
        let far = at_rest(Vector3::new(10.0, 0.0, 1.0));
        // The first step integrates (the guard knows no limit yet), then x is held.
        law.update(&far, &reference, 0.001).expect("finite");
        let after_one = law.handover().position_integral_m_s.x;
        for _ in 0..99 {
            law.update(&far, &reference, 0.001).expect("finite");
        }
        assert_eq!(
            law.handover().position_integral_m_s.x,
            after_one,
            "{kind}: held along the cut"
        );
        let near = at_rest(Vector3::new(-0.01, 0.0, 1.0));
        for _ in 0..100 {
            law.update(&near, &reference, 0.001).expect("finite");
        }
        let x = law.handover().position_integral_m_s.x;
        assert!(x > after_one, "{kind}: integrates again inside the limit ({x})");
    }
}
