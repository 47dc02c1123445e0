//! Physical properties the model must have, checked over many random cases.

use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

use quad_model::attitude::{euler_rates_from_body_rates, rotation_matrix_eq4};
use quad_model::{EulerAngles, FrameConfig, Quadrotor, VehicleParams, VehicleState, Wrench};

fn angles() -> impl Strategy<Value = EulerAngles> {
    (-3.0..3.0f64, -1.5..1.5f64, -3.1..3.1f64).prop_map(|(roll_rad, pitch_rad, yaw_rad)| EulerAngles {
        roll_rad,
        pitch_rad,
        yaw_rad,
    })
}

fn vector(limit: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-limit..limit, -limit..limit, -limit..limit).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        // Integration tests have no lib.rs next to them for proptest's regression
        // files; failures print their minimal case instead.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Eq. (4), corrected, is the quaternion's rotation matrix and is orthonormal;
    /// eq. (1)'s position rows are `R [u v w]^T`.
    #[test]
    fn rotation_matrix_agrees_with_eq1_and_is_orthonormal(a in angles(), body_velocity in vector(5.0)) {
        let r = rotation_matrix_eq4(a);
        let from_quaternion = a.to_quaternion().to_rotation_matrix().into_inner();
        prop_assert!((r - from_quaternion).abs().max() < 1e-12);
        prop_assert!((r.transpose() * r - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        let (u, v, w) = (body_velocity.x, body_velocity.y, body_velocity.z);
        let (sf, cf) = a.roll_rad.sin_cos();
        let (st, ct) = a.pitch_rad.sin_cos();
        let (sp, cp) = a.yaw_rad.sin_cos();
        // Eq. (1) exactly as printed (it is correct).
        let eq1 = Vector3::new(
            w * (sf * sp + cf * cp * st) - v * (cf * sp - cp * sf * st) + u * (cp * ct),
            v * (cf * cp + sf * sp * st) - w * (cp * sf - cf * sp * st) + u * (ct * sp),
            w * (cf * ct) - u * st + v * (ct * sf),
        );
        prop_assert!((eq1 - r * body_velocity).norm() < 1e-12);
    }

}

proptest! {
    #![proptest_config(config(32))]

    /// Integrating fast body rates keeps the attitude a unit quaternion, and the
    /// Euler-angle rates of eq. (1) match the change of the Euler angles.
    #[test]
    fn attitude_stays_orthonormal_and_follows_eq1_euler_rates(a in angles(), rates in vector(8.0)) {
        prop_assume!(a.pitch_rad.abs() < 1.2);
        let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
        let mut state = VehicleState::hover(model.params(), Vector3::zeros(), 0.0);
        state.attitude = a.to_quaternion();
        state.body_rates_radps = rates;
        state.rotor_thrusts_n = [0.0; 4];
        let dt = 1e-4;
        let predicted = euler_rates_from_body_rates(a, &rates).expect("away from the singularity");
        let next = model.step(&state, &[0.0; 4], &Vector3::zeros(), dt);
        let b = EulerAngles::from_quaternion(&next.attitude);
        let wrap = |x: f64| (x + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let numeric = Vector3::new(
            wrap(b.roll_rad - a.roll_rad),
            wrap(b.pitch_rad - a.pitch_rad),
            wrap(b.yaw_rad - a.yaw_rad),
        ) / dt;
        // One step of 1e-4 s: the difference quotient is first-order accurate.
        prop_assert!((numeric - predicted).norm() < 5e-2 * (1.0 + predicted.norm()),
            "numeric {numeric:?} vs eq. (1) {predicted:?}");
        let mut s = state;
        for _ in 0..2000 {
            s = model.step(&s, &[0.0; 4], &Vector3::zeros(), 1e-3);
        }
        let r = s.attitude.to_rotation_matrix().into_inner();
        prop_assert!((r.transpose() * r - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
    }

    /// With no torque the world-frame angular momentum is conserved (the full
    /// gyroscopic term of eq. (3) at work), here on an asymmetric body.
    #[test]
    fn angular_momentum_is_conserved_without_torque(a in angles(), rates in vector(6.0)) {
        let params = VehicleParams { inertia_kg_m2: [0.0035, 0.0045, 0.0060], ..VehicleParams::nominal() };
        let model = Quadrotor::new(params).expect("valid");
        let mut state = VehicleState::hover(model.params(), Vector3::zeros(), 0.0);
        state.attitude = a.to_quaternion();
        state.body_rates_radps = rates;
        let l0 = model.angular_momentum_world(&state);
        for _ in 0..3000 {
            state = model.step(&state, &[0.0; 4], &Vector3::zeros(), 1e-3);
        }
        let l1 = model.angular_momentum_world(&state);
        prop_assert!((l1 - l0).norm() <= 1e-8 * (1.0 + l0.norm()), "L0 {l0:?} L(3 s) {l1:?}");
    }

}

proptest! {
    #![proptest_config(config(512))]

    /// Mixer and inverse compose to identity for any rotor thrusts inside the
    /// limits, for both frame layouts, and allocation leaves such a request alone.
    #[test]
    fn mixer_and_inverse_compose_to_identity(t in prop::array::uniform4(0.0..10.0f64), plus in any::<bool>()) {
        let frame = if plus { FrameConfig::Plus } else { FrameConfig::X };
        let params = VehicleParams { frame, ..VehicleParams::nominal() };
        let model = Quadrotor::new(params).expect("valid");
        let mixer = model.mixer();
        let wrench = mixer.wrench(&t);
        let back = mixer.rotor_thrusts_unlimited(&wrench);
        for (b, x) in back.iter().zip(&t) {
            prop_assert!((b - x).abs() < 1e-9);
        }
        let allocation = mixer.allocate(&wrench);
        // Rounding can put a rotor at the limit a hair outside it.
        prop_assert!(!allocation.saturated || t.iter().any(|x| *x < 1e-9 || *x > 10.0 - 1e-9));
        for (a, x) in allocation.rotor_thrusts_n.iter().zip(&t) {
            prop_assert!((a - x).abs() < 1e-9);
        }
    }

    /// Allocation never leaves the rotor limits, and when it must give way, the
    /// roll/pitch moment keeps its direction.
    #[test]
    fn allocation_stays_in_limits_and_keeps_roll_pitch_direction(
        thrust in 0.0..60.0f64, moment in vector(4.0)) {
        let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
        let requested = Wrench { thrust_n: thrust, moment_nm: moment };
        let allocation = model.mixer().allocate(&requested);
        for t in allocation.rotor_thrusts_n {
            prop_assert!((0.0..=10.0).contains(&t));
        }
        let got = allocation.achieved.moment_nm.xy();
        let want = moment.xy();
        if got.norm() > 1e-9 {
            let cos = got.dot(&want) / (got.norm() * want.norm());
            prop_assert!(cos > 1.0 - 1e-9, "roll/pitch direction changed: {want:?} -> {got:?}");
        }
    }

    /// Drag is zero at zero airspeed and always opposes the airspeed.
    #[test]
    fn drag_is_zero_at_zero_airspeed_and_opposes_it(a in angles(), velocity in vector(20.0), wind in vector(10.0)) {
        let model = Quadrotor::new(VehicleParams::default()).expect("valid");
        let q = a.to_quaternion();
        prop_assert_eq!(model.drag_force_n(&q, &wind, &wind), Vector3::zeros());
        let airspeed = velocity - wind;
        prop_assume!(airspeed.norm() > 1e-3);
        let force = model.drag_force_n(&q, &velocity, &wind);
        prop_assert!(force.dot(&airspeed) < 0.0);
    }
}

#[test]
fn free_fall_accelerates_at_minus_g() {
    let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
    let mut state = VehicleState::hover(model.params(), Vector3::new(0.0, 0.0, 100.0), 0.3);
    state.attitude = UnitQuaternion::from_euler_angles(0.4, -0.2, 0.3);
    for _ in 0..1000 {
        state = model.step(&state, &[0.0; 4], &Vector3::zeros(), 1e-3);
    }
    let g = 9.81;
    assert!(
        (state.velocity_mps - Vector3::new(0.0, 0.0, -g)).norm() < 1e-12,
        "{:?}",
        state.velocity_mps
    );
    assert!(
        (state.position_m.z - (100.0 - 0.5 * g)).abs() < 1e-9,
        "{}",
        state.position_m.z
    );
    assert!(state.position_m.xy().norm() < 1e-12);
}

#[test]
fn exact_hover_thrust_holds_a_hover_with_lagging_motors_too() {
    for tau in [0.0, 0.02] {
        let params = VehicleParams {
            motor_time_constant_s: tau,
            ..VehicleParams::default()
        };
        let model = Quadrotor::new(params).expect("valid");
        let start = VehicleState::hover(model.params(), Vector3::new(1.0, 2.0, 3.0), 0.7);
        let mut state = start;
        let hover = [model.params().hover_rotor_thrust_n(); 4];
        for _ in 0..10_000 {
            state = model.step(&state, &hover, &Vector3::zeros(), 1e-3);
        }
        assert!(
            (state.position_m - start.position_m).norm() < 1e-9,
            "tau {tau}: {:?}",
            state.position_m
        );
        assert!(state.body_rates_radps.norm() < 1e-12);
    }
}

#[test]
fn motor_thrust_follows_a_first_order_lag() {
    let model = Quadrotor::new(VehicleParams::default()).expect("valid");
    let mut state = VehicleState::hover(model.params(), Vector3::zeros(), 0.0);
    state.rotor_thrusts_n = [0.0; 4];
    let tau = model.params().motor_time_constant_s;
    let steps = (tau / 1e-4).round() as usize;
    for _ in 0..steps {
        state = model.step(&state, &[8.0; 4], &Vector3::zeros(), 1e-4);
    }
    let expected = 8.0 * (1.0 - (-1.0f64).exp());
    assert!(
        (state.rotor_thrusts_n[0] - expected).abs() < 1e-6,
        "{:?}",
        state.rotor_thrusts_n
    );
}

#[test]
fn rotor_commands_outside_the_limits_are_clamped() {
    let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
    let state = VehicleState::hover(model.params(), Vector3::zeros(), 0.0);
    let next = model.step(&state, &[50.0, -3.0, f64::NAN, 5.0], &Vector3::zeros(), 1e-3);
    assert_eq!(next.rotor_thrusts_n, [10.0, 0.0, 0.0, 5.0]);
}

#[test]
fn x_mixer_signs_match_the_documented_numbering() {
    let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
    let mixer = model.mixer();
    let d = 0.225 / std::f64::consts::SQRT_2;
    // More thrust on the left rotors (2, 3) rolls right side down: positive roll in FLU.
    let w = mixer.wrench(&[0.0, 1.0, 1.0, 0.0]);
    assert!((w.moment_nm.x - 2.0 * d).abs() < 1e-12 && w.moment_nm.y.abs() < 1e-12);
    // More thrust on the rear rotors (2, 4) pitches nose down: positive pitch about +y.
    let w = mixer.wrench(&[0.0, 1.0, 0.0, 1.0]);
    assert!((w.moment_nm.y - 2.0 * d).abs() < 1e-12 && w.moment_nm.x.abs() < 1e-12);
    // Clockwise rotors (3, 4) push the body counter-clockwise: positive yaw.
    let w = mixer.wrench(&[0.0, 0.0, 1.0, 1.0]);
    assert!((w.moment_nm.z - 2.0 * 0.016).abs() < 1e-12);
}

#[test]
fn yaw_gives_way_first_when_rotors_saturate() {
    let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
    let mixer = model.mixer();
    let requested = Wrench {
        thrust_n: 20.0,
        moment_nm: Vector3::new(0.5, 0.0, 0.3),
    };
    let allocation = mixer.allocate(&requested);
    assert!(allocation.saturated);
    assert!((allocation.achieved.moment_nm.x - 0.5).abs() < 1e-9, "roll kept");
    assert!((allocation.achieved.thrust_n - 20.0).abs() < 1e-9, "thrust kept");
    assert!(
        allocation.achieved.moment_nm.z < 0.3 && allocation.achieved.moment_nm.z >= 0.0,
        "yaw reduced"
    );
}

#[test]
fn allocation_says_which_rotor_limit_bound() {
    let model = Quadrotor::new(VehicleParams::nominal()).expect("valid");
    let mixer = model.mixer();
    let allocate = |thrust_n: f64, roll_nm: f64| {
        mixer.allocate(&Wrench {
            thrust_n,
            moment_nm: Vector3::new(roll_nm, 0.0, 0.0),
        })
    };
    // Less than nothing: every rotor at 0 N, the floor bound.
    let down = allocate(-5.0, 0.0);
    assert_eq!(down.rotor_thrusts_n, [0.0; 4]);
    assert!(down.saturated && down.rotor_floor && !down.rotor_ceiling);
    // More than four full rotors: the ceiling.
    let up = allocate(50.0, 0.0);
    assert_eq!(up.rotor_thrusts_n, [10.0; 4]);
    assert!(up.saturated && up.rotor_ceiling && !up.rotor_floor);
    // A roll moment larger than the rotors' range at hover thrust: both ends.
    let both = allocate(20.0, 5.0);
    assert!(both.saturated && both.rotor_floor && both.rotor_ceiling);
    // Inside the limits: neither.
    let fine = allocate(20.0, 0.1);
    assert!(!fine.saturated && !fine.rotor_floor && !fine.rotor_ceiling);
}
