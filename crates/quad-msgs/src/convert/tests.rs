use super::*;
use quad_model::{Mixer, VehicleParams, Wrench};
use std::f64::consts::FRAC_PI_2;

/// A way to spoil a message, and the field the error must name.
type Corruption<T> = (fn(&mut T), &'static str);

/// Each corruption of `good` is refused by `check` as too large, naming its field.
fn assert_too_large_refused<M: Clone, T: std::fmt::Debug>(
    good: &M,
    cases: &[Corruption<M>],
    check: impl Fn(&M) -> Result<T, InputError>,
) {
    for (corrupt, field) in cases {
        let mut msg = good.clone();
        corrupt(&mut msg);
        match check(&msg) {
            Err(InputError::TooLarge { field: f, .. }) => assert_eq!(f, *field),
            other => panic!("{field}: {other:?}"),
        }
    }
}

fn stamp() -> Time {
    Time {
        sec: 3,
        nanosec: 250_000_000,
    }
}

fn tilted_state() -> FlightState {
    FlightState {
        position_m: NaVector3::new(1.0, -2.0, 3.5),
        velocity_mps: NaVector3::new(0.4, 1.2, -0.3),
        attitude: UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5),
        body_rates_radps: NaVector3::new(0.3, -0.1, 0.7),
    }
}

fn close(a: &NaVector3<f64>, b: &NaVector3<f64>) -> bool {
    (a - b).norm() < 1e-12
}

#[test]
fn odometry_round_trips_the_flight_state() {
    let state = tilted_state();
    let odometry = odometry_from_state(stamp(), &state);
    assert_eq!(odometry.header.frame_id, "odom");
    assert_eq!(odometry.child_frame_id, "base_link");
    assert_eq!(odometry.header.stamp, stamp());
    let back = flight_state_from_odometry(&odometry, &StateLimits::default()).expect("valid");
    assert!(close(&back.position_m, &state.position_m));
    assert!(close(&back.velocity_mps, &state.velocity_mps));
    assert!(back.attitude.angle_to(&state.attitude) < 1e-12);
    assert!(close(&back.body_rates_radps, &state.body_rates_radps));
}

#[test]
fn a_vehicle_yawed_90_degrees_flying_north_moves_forward_in_its_body_frame() {
    // REP-103: odom is ENU; yaw +90 deg points base_link's x (forward) at world +y.
    let v = 2.0;
    let state = FlightState {
        position_m: NaVector3::zeros(),
        velocity_mps: NaVector3::new(0.0, v, 0.0),
        attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2),
        body_rates_radps: NaVector3::new(0.0, 0.0, 0.5),
    };
    let odometry = odometry_from_state(stamp(), &state);
    let linear = odometry.twist.twist.linear;
    assert!((linear.x - v).abs() < 1e-12, "{linear:?}");
    assert!(linear.y.abs() < 1e-12 && linear.z.abs() < 1e-12, "{linear:?}");
    assert_eq!(odometry.twist.twist.angular.z, 0.5);
    let q = odometry.pose.pose.orientation;
    let half = FRAC_PI_2 / 2.0;
    assert!(
        (q.z - half.sin()).abs() < 1e-12 && (q.w - half.cos()).abs() < 1e-12,
        "{q:?}"
    );
}

#[test]
fn a_slightly_denormalised_quaternion_is_normalised() {
    let mut odometry = odometry_from_state(stamp(), &tilted_state());
    let o = &mut odometry.pose.pose.orientation;
    for c in [&mut o.x, &mut o.y, &mut o.z, &mut o.w] {
        *c *= 1.0005;
    }
    let state = flight_state_from_odometry(&odometry, &StateLimits::default()).expect("within tolerance");
    assert!((state.attitude.quaternion().norm() - 1.0).abs() < 1e-15);
    assert!(state.attitude.angle_to(&tilted_state().attitude) < 1e-12);
}

#[test]
fn a_quaternion_far_from_unit_norm_is_refused() {
    let mut odometry = odometry_from_state(stamp(), &tilted_state());
    odometry.pose.pose.orientation = crate::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 0.0,
    };
    assert!(matches!(
        flight_state_from_odometry(&odometry, &StateLimits::default()),
        Err(InputError::NotUnitQuaternion { .. })
    ));
    odometry.pose.pose.orientation.w = 1.01;
    assert!(matches!(
        flight_state_from_odometry(&odometry, &StateLimits::default()),
        Err(InputError::NotUnitQuaternion { .. })
    ));
}

#[test]
fn non_finite_odometry_is_refused_naming_the_field() {
    let good = odometry_from_state(stamp(), &tilted_state());
    let limits = StateLimits::default();
    let cases: [Corruption<Odometry>; 4] = [
        (|o| o.pose.pose.position.y = f64::NAN, "pose.pose.position"),
        (|o| o.pose.pose.orientation.x = f64::INFINITY, "pose.pose.orientation"),
        (|o| o.twist.twist.linear.z = f64::NAN, "twist.twist.linear"),
        (|o| o.twist.twist.angular.x = f64::NEG_INFINITY, "twist.twist.angular"),
    ];
    for (corrupt, field) in cases {
        let mut odometry = good.clone();
        corrupt(&mut odometry);
        assert_eq!(
            flight_state_from_odometry(&odometry, &limits),
            Err(InputError::NonFinite { field })
        );
    }
}

#[test]
fn absurd_odometry_is_refused() {
    let good = odometry_from_state(stamp(), &tilted_state());
    let limits = StateLimits::default();
    let cases: [Corruption<Odometry>; 3] = [
        (|o| o.pose.pose.position.x = 1e5, "pose.pose.position"),
        (|o| o.twist.twist.linear.y = 101.0, "twist.twist.linear"),
        (|o| o.twist.twist.angular.z = -1e3, "twist.twist.angular"),
    ];
    assert_too_large_refused(&good, &cases, |odometry| flight_state_from_odometry(odometry, &limits));
}

#[test]
fn frame_ids_must_be_odom_and_base_link_possibly_prefixed() {
    for (frame, expected, ok) in [
        ("odom", "odom", true),
        ("uav1/odom", "odom", true),
        ("/odom", "odom", true),
        ("base_link", "base_link", true),
        ("ns/uav1/base_link", "base_link", true),
        ("", "odom", false),
        ("map", "odom", false),
        ("world", "odom", false),
        ("myodom", "odom", false),
        ("odom/", "odom", false),
        ("base_footprint", "base_link", false),
        ("odom_base_link", "base_link", false),
    ] {
        assert_eq!(frame_matches(frame, expected), ok, "{frame:?} as {expected:?}");
    }
    let good = odometry_from_state(stamp(), &tilted_state());
    let limits = StateLimits::default();
    let mut wrong_parent = good.clone();
    wrong_parent.header.frame_id = "map".into();
    assert!(matches!(
        flight_state_from_odometry(&wrong_parent, &limits),
        Err(InputError::WrongFrame {
            field: "header.frame_id",
            ..
        })
    ));
    let mut empty_child = good.clone();
    empty_child.child_frame_id.clear();
    assert!(matches!(
        flight_state_from_odometry(&empty_child, &limits),
        Err(InputError::WrongFrame {
            field: "child_frame_id",
            ..
        })
    ));
    // A twist given in the world frame is refused, not misread as body-frame.
    let mut world_twist = good;
    world_twist.child_frame_id = "odom".into();
    assert!(flight_state_from_odometry(&world_twist, &limits).is_err());
}

#[test]
fn a_huge_frame_id_is_quoted_short_in_the_error() {
    let mut odom = odometry_from_state(stamp(), &tilted_state());
    odom.header.frame_id = "é".repeat(500_000);
    let e = flight_state_from_odometry(&odom, &StateLimits::default()).expect_err("wrong frame");
    let text = e.to_string();
    assert!(text.len() < 300, "{} bytes", text.len());
    assert!(text.contains("(1000000 bytes)"), "{text}");
}

#[test]
fn invalid_limits_are_refused() {
    let odometry = odometry_from_state(stamp(), &tilted_state());
    let limits = StateLimits {
        max_speed_mps: f64::NAN,
        ..StateLimits::default()
    };
    assert!(matches!(
        flight_state_from_odometry(&odometry, &limits),
        Err(InputError::InvalidLimit {
            name: "max_speed_mps",
            ..
        })
    ));
    let limits = ReferenceLimits {
        max_jerk_mps3: 0.0,
        ..ReferenceLimits::default()
    };
    assert!(limits.validate().is_err());
    assert!(StateLimits::default().validate().is_ok());
    assert!(ReferenceLimits::default().validate().is_ok());
}

fn moving_reference() -> Reference {
    Reference {
        position_m: NaVector3::new(2.0, 0.5, 1.2),
        velocity_mps: NaVector3::new(-0.1, 0.6, 0.1),
        acceleration_mps2: NaVector3::new(-0.2, -0.01, 0.0),
        jerk_mps3: NaVector3::new(0.003, -0.06, 0.0),
        yaw_rad: -0.7,
        yaw_rate_radps: 0.2,
        yaw_acceleration_radps2: -0.05,
    }
}

#[test]
fn references_round_trip_exactly() {
    let reference = moving_reference();
    let msg = reference_to_msg(stamp(), &reference);
    assert_eq!(msg.header.frame_id, "odom");
    assert_eq!(reference_from_msg(&msg, &ReferenceLimits::default()), Ok(reference));
}

#[test]
fn the_paper_spiral_fits_the_default_reference_envelope() {
    use quad_control::{Trajectory, TrajectoryParams};
    let spiral = TrajectoryParams::paper_spiral();
    for i in 0..=400 {
        let reference = spiral.reference(f64::from(i) * 0.1);
        let msg = reference_to_msg(stamp(), &reference);
        assert_eq!(reference_from_msg(&msg, &ReferenceLimits::default()), Ok(reference));
    }
}

#[test]
fn non_finite_huge_or_misframed_references_are_refused() {
    let good = reference_to_msg(stamp(), &moving_reference());
    let limits = ReferenceLimits::default();
    let non_finite: [Corruption<TrajectoryReference>; 7] = [
        (|m| m.position.z = f64::NAN, "position"),
        (|m| m.velocity.x = f64::INFINITY, "velocity"),
        (|m| m.acceleration.y = f64::NAN, "acceleration"),
        (|m| m.jerk.z = f64::NAN, "jerk"),
        (|m| m.yaw = f64::NAN, "yaw"),
        (|m| m.yaw_rate = f64::INFINITY, "yaw_rate"),
        (|m| m.yaw_acceleration = f64::NAN, "yaw_acceleration"),
    ];
    for (corrupt, field) in non_finite {
        let mut msg = good.clone();
        corrupt(&mut msg);
        assert_eq!(reference_from_msg(&msg, &limits), Err(InputError::NonFinite { field }));
    }
    let huge: [Corruption<TrajectoryReference>; 6] = [
        (|m| m.position.x = 1001.0, "position"),
        (|m| m.velocity.z = -21.0, "velocity"),
        (|m| m.acceleration.x = 25.0, "acceleration"),
        (|m| m.jerk.y = 300.0, "jerk"),
        (|m| m.yaw_rate = -11.0, "yaw_rate"),
        (|m| m.yaw_acceleration = 101.0, "yaw_acceleration"),
    ];
    assert_too_large_refused(&good, &huge, |msg| reference_from_msg(msg, &limits));
    let mut body_frame = good;
    body_frame.header.frame_id = "base_link".into();
    assert!(matches!(
        reference_from_msg(&body_frame, &limits),
        Err(InputError::WrongFrame { .. })
    ));
}

fn nominal_output(wrench: Wrench) -> (ControlOutput, f64) {
    let params = VehicleParams::default();
    let mixer = Mixer::new(&params);
    let allocation = mixer.allocate(&wrench);
    let output = ControlOutput {
        requested: wrench,
        allocation,
        limits: BindingLimits {
            rotor_floor: allocation.rotor_floor,
            rotor_ceiling: allocation.rotor_ceiling,
            ..BindingLimits::default()
        },
    };
    (output, mixer.max_thrust_n())
}

#[test]
fn rotor_commands_carry_the_achieved_wrench_and_round_trip() {
    let params = VehicleParams::default();
    let hover = Wrench {
        thrust_n: params.mass_kg * params.gravity_mps2,
        moment_nm: NaVector3::new(0.001, -0.002, 0.0005),
    };
    let (output, max) = nominal_output(hover);
    assert!(!output.allocation.saturated);
    let command = rotor_command_from_output(stamp(), &output);
    assert_eq!(command.header, Header::new(stamp(), "base_link"));
    assert_eq!(command.collective_thrust_n, output.allocation.achieved.thrust_n);
    assert_eq!(command.rotor_thrusts_n, output.allocation.rotor_thrusts_n);
    assert_eq!(
        rotor_thrusts_from_command(&command, max),
        Ok(output.allocation.rotor_thrusts_n)
    );

    // A request beyond the rotors: the command reports what the rotors give.
    let (saturated, _) = nominal_output(Wrench {
        thrust_n: 1e3,
        moment_nm: NaVector3::new(0.0, 0.0, 5.0),
    });
    let command = rotor_command_from_output(stamp(), &saturated);
    assert!(command.saturated && command.rotor_ceiling && !command.rotor_floor);
    assert_eq!(limits_from_command(&command), saturated.limits);
    assert_eq!(command.collective_thrust_n, saturated.allocation.achieved.thrust_n);
    assert!(command.collective_thrust_n < 1e3);
    assert_eq!(
        nalgebra::Vector3::from(command.moment_nm),
        saturated.allocation.achieved.moment_nm
    );
    assert!(rotor_thrusts_from_command(&command, max).is_ok());

    // A limit of the law (here the tilt limit) saturates a command whose
    // rotors fit: `saturated` is any limit, and each is carried.
    let tilted = ControlOutput {
        limits: BindingLimits {
            tilt: true,
            ..BindingLimits::default()
        },
        ..output
    };
    let command = rotor_command_from_output(stamp(), &tilted);
    assert!(command.saturated && command.tilt_limit);
    assert!(!(command.rotor_floor || command.rotor_ceiling || command.thrust_boost_cap));
    assert_eq!(limits_from_command(&command), tilted.limits);
}

#[test]
fn rotor_thrusts_outside_the_limits_or_non_finite_are_refused() {
    let max = 4.0;
    let mut command = RotorCommand {
        header: Header::new(stamp(), "base_link"),
        rotor_thrusts_n: [1.0, 2.0, 3.0, 4.0],
        ..RotorCommand::default()
    };
    assert_eq!(rotor_thrusts_from_command(&command, max), Ok([1.0, 2.0, 3.0, 4.0]));
    // Rounding residue is clamped in.
    command.rotor_thrusts_n = [-1e-12, 2.0, 3.0, 4.0 + 1e-12];
    assert_eq!(rotor_thrusts_from_command(&command, max), Ok([0.0, 2.0, 3.0, 4.0]));
    command.rotor_thrusts_n = [1.0, 2.0, 4.1, 1.0];
    assert!(matches!(
        rotor_thrusts_from_command(&command, max),
        Err(InputError::OutOfRange {
            field: "rotor_thrusts_n[2]",
            ..
        })
    ));
    command.rotor_thrusts_n = [1.0, -0.5, 1.0, 1.0];
    assert!(matches!(
        rotor_thrusts_from_command(&command, max),
        Err(InputError::OutOfRange {
            field: "rotor_thrusts_n[1]",
            ..
        })
    ));
    command.rotor_thrusts_n = [1.0, 1.0, 1.0, f64::NAN];
    assert_eq!(
        rotor_thrusts_from_command(&command, max),
        Err(InputError::NonFinite {
            field: "rotor_thrusts_n[3]"
        })
    );
    command.rotor_thrusts_n = [1.0; 4];
    command.moment_nm.y = f64::NAN;
    assert_eq!(
        rotor_thrusts_from_command(&command, max),
        Err(InputError::NonFinite { field: "moment_nm" })
    );
    command.moment_nm.y = 0.0;
    command.header.frame_id = "odom".into();
    assert!(matches!(
        rotor_thrusts_from_command(&command, max),
        Err(InputError::WrongFrame { .. })
    ));
    command.header.frame_id = "base_link".into();
    assert!(matches!(
        rotor_thrusts_from_command(&command, f64::NAN),
        Err(InputError::InvalidLimit { .. })
    ));
}

#[test]
fn status_messages_name_the_controller_and_zero_a_missing_lyapunov() {
    let counters = StatusCounters {
        rejected_odometry: 3,
        rejected_references: 1,
        failsafe_active: true,
        lost_track: true,
        other_command_writers: 2,
    };
    let pid = quad_control::ControllerStatus {
        position_error_m: NaVector3::new(0.1, -0.2, 0.3),
        attitude_error_rad: NaVector3::new(0.01, 0.02, -0.03),
        lyapunov: None,
        saturated: true,
        desired_roll_pitch_rad: [0.05, -0.04],
        limits: BindingLimits {
            rotor_floor: true,
            thrust_boost: true,
            ..BindingLimits::default()
        },
    };
    let msg = status_to_msg(stamp(), ControllerKind::Pid, &pid, &counters);
    assert_eq!(msg.active_controller, "pid");
    assert_eq!(msg.header, Header::new(stamp(), "odom"));
    assert!(!msg.has_lyapunov);
    assert_eq!(msg.lyapunov, [0.0; 6]);
    assert_eq!(msg.position_error.y, -0.2);
    assert_eq!(msg.attitude_error.z, -0.03);
    assert!(msg.saturated);
    assert_eq!(msg.desired_roll_pitch, [0.05, -0.04]);
    assert_eq!((msg.rejected_odometry, msg.rejected_references), (3, 1));
    assert!(msg.failsafe_active);
    assert!(msg.rotor_floor && msg.thrust_boost_cap && !msg.rotor_ceiling && !msg.tilt_limit);
    assert_eq!(msg.other_command_writers, 2);

    let backstepping = quad_control::ControllerStatus {
        lyapunov: Some([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        ..pid
    };
    let msg = status_to_msg(
        stamp(),
        ControllerKind::IntegralBackstepping,
        &backstepping,
        &StatusCounters::default(),
    );
    assert_eq!(msg.active_controller, "integral_backstepping");
    assert!(msg.has_lyapunov);
    assert_eq!(msg.lyapunov, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert!(!msg.failsafe_active);
}

#[test]
fn a_pose_set_point_is_a_hold_at_its_position_and_heading() {
    let yaw = 0.7_f64;
    let mut msg = PoseStamped {
        header: Header::new(stamp(), "odom"),
        pose: Pose {
            position: crate::Point { x: 1.0, y: 1.0, z: 2.0 },
            orientation: crate::Quaternion {
                x: 0.0,
                y: 0.0,
                z: (yaw / 2.0).sin(),
                w: (yaw / 2.0).cos(),
            },
        },
    };
    let r = reference_from_pose(&msg, &ReferenceLimits::default()).expect("valid");
    assert_eq!(r.position_m, NaVector3::new(1.0, 1.0, 2.0));
    assert!((r.yaw_rad - yaw).abs() < 1e-12);
    assert_eq!(r.velocity_mps, NaVector3::zeros());
    assert_eq!(r.acceleration_mps2, NaVector3::zeros());
    // The default orientation of `ros2 topic pub` (0, 0, 0, 1) is heading 0.
    msg.pose.orientation = crate::Quaternion::default();
    assert_eq!(
        reference_from_pose(&msg, &ReferenceLimits::default())
            .expect("valid")
            .yaw_rad,
        0.0
    );
    msg.pose.orientation.w = 0.0;
    assert!(matches!(
        reference_from_pose(&msg, &ReferenceLimits::default()),
        Err(InputError::NotUnitQuaternion { .. })
    ));
    msg.pose.orientation.w = 1.0;
    msg.header.frame_id = "map".into();
    assert!(matches!(
        reference_from_pose(&msg, &ReferenceLimits::default()),
        Err(InputError::WrongFrame { .. })
    ));
    msg.header.frame_id = "odom".into();
    msg.pose.position.x = f64::NAN;
    assert!(matches!(
        reference_from_pose(&msg, &ReferenceLimits::default()),
        Err(InputError::NonFinite { .. })
    ));
}
