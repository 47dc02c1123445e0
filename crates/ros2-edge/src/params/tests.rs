use super::*;
use quad_model::VehicleParams;

#[test]
fn cli_values_take_ros_types() {
    assert_eq!(from_cli("1"), Ok(ParameterValue::Integer(1)));
    assert_eq!(from_cli("1.5"), Ok(ParameterValue::Double(1.5)));
    assert_eq!(from_cli("true"), Ok(ParameterValue::Boolean(true)));
    assert_eq!(from_cli("pid"), Ok(ParameterValue::String("pid".into())));
    assert_eq!(from_cli("[1, 2.5]"), Ok(ParameterValue::DoubleArray(vec![1.0, 2.5])));
}

#[test]
fn structs_round_trip_through_dotted_parameters() {
    let vehicle = VehicleParams::default();
    let flat = flatten("vehicle", &vehicle);
    assert_eq!(flat.get("vehicle.mass_kg"), Some(&ParameterValue::Double(2.0)));
    assert_eq!(flat.get("vehicle.frame"), Some(&ParameterValue::String("x".into())));
    assert!(flat.contains_key("vehicle.drag.linear_n_per_mps"));
    let back: VehicleParams = unflatten("vehicle", &flat).expect("round trip");
    assert_eq!(back, vehicle);
}

#[test]
fn wrong_array_length_is_an_error() {
    let mut flat = flatten("vehicle", &VehicleParams::default());
    flat.insert(
        "vehicle.inertia_kg_m2".into(),
        ParameterValue::DoubleArray(vec![1.0, 2.0]),
    );
    assert!(unflatten::<VehicleParams>("vehicle", &flat).is_err());
}

#[test]
fn integers_become_doubles_but_strings_do_not() {
    let d = ParameterValue::Double(0.0);
    assert_eq!(
        coerce("x", &d, ParameterValue::Integer(2)),
        Ok(ParameterValue::Double(2.0))
    );
    assert!(coerce("x", &d, ParameterValue::String("a".into())).is_err());
}

#[test]
fn params_file_entries_merge_from_general_to_specific() {
    let dir = std::env::temp_dir().join(format!("ros2-edge-params-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("p.yaml");
    std::fs::write(
        &path,
        "/**:\n  ros__parameters:\n    a: 1\n    g:\n      b: [1.0, 2.0]\ncontroller:\n  ros__parameters:\n    a: 2\n/uav1/controller:\n  ros__parameters:\n    c: x\nplant:\n  ros__parameters:\n    a: 9\n",
    )
    .expect("write");
    let p = load_params_file(&path, "/", "controller").expect("loads");
    assert_eq!(p.get("a"), Some(&ParameterValue::Integer(2)));
    let p = load_params_file(&path, "/uav1", "controller").expect("loads");
    // `controller` names the root-namespace node only (rclcpp's rule).
    assert_eq!(p.get("a"), Some(&ParameterValue::Integer(1)));
    assert_eq!(p.get("g.b"), Some(&ParameterValue::DoubleArray(vec![1.0, 2.0])));
    assert_eq!(p.get("c"), Some(&ParameterValue::String("x".into())));
    let bad = dir.join("bad.yaml");
    std::fs::write(&bad, "controller:\n  ros__parameters:\n    a: [1\n").expect("write");
    let err = load_params_file(&bad, "", "controller").expect_err("bad yaml");
    assert!(err.to_string().contains("line"), "{err}");
}

fn set_for_tests() -> ParameterSet {
    let mut set = ParameterSet::new();
    set.declare(
        "odom_timeout_s",
        ParameterValue::Double(0.5),
        Mutability::StartUp,
        Constraint::positive_up_to(60.0),
        "odometry age that triggers the failsafe, s",
    )
    .declare(
        "controller_type",
        ParameterValue::String("pid".into()),
        Mutability::Live,
        Constraint::one_of("controller", ["pid", "backstepping"]),
        "control law",
    )
    .declare_struct(
        "vehicle",
        &VehicleParams::default(),
        Mutability::Live,
        "vehicle model",
        |v: &VehicleParams| v.validate().map_err(|e| e.to_string()),
    );
    set
}

#[test]
fn a_declaration_decides_every_refusal() {
    let mut set = set_for_tests();
    assert_eq!(
        set.set("odom_timeout_s", ParameterValue::Double(1.0)),
        Err(Refusal::ReadOnly("odom_timeout_s".into()))
    );
    assert!(matches!(
        set.set("controller_type", ParameterValue::String("lqr".into())),
        Err(Refusal::Invalid { .. })
    ));
    assert!(matches!(
        set.set("controller_type", ParameterValue::Integer(1)),
        Err(Refusal::Invalid { .. })
    ));
    assert_eq!(
        set.set("nope", ParameterValue::Integer(1)),
        Err(Refusal::Unknown("nope".into()))
    );
    // The group check: a negative mass makes an invalid vehicle.
    let refused = set.set("vehicle.mass_kg", ParameterValue::Double(-1.0));
    assert!(matches!(refused, Err(Refusal::Invalid { .. })), "{refused:?}");
    assert_eq!(set.f64("vehicle.mass_kg"), Ok(2.0), "nothing changed on a refusal");
    // An integer is a double where a double is declared.
    assert_eq!(
        set.set("vehicle.mass_kg", ParameterValue::Integer(3)),
        Ok(ParameterValue::Double(3.0))
    );
    assert_eq!(set.group::<VehicleParams>("vehicle").map(|v| v.mass_kg), Ok(3.0));
    assert_eq!(
        set.set("controller_type", ParameterValue::String("backstepping".into())),
        Ok(ParameterValue::String("backstepping".into()))
    );
}

#[test]
fn descriptors_come_from_the_declarations() {
    let set = set_for_tests();
    let d = set.descriptor("odom_timeout_s").expect("declared");
    assert_eq!(d.description, "odometry age that triggers the failsafe, s");
    assert!(d.read_only, "start-up only");
    assert!(matches!(
        d.range,
        NumericRange::FloatingPointRange { from_value, to_value, .. } if from_value == 0.0 && to_value == 60.0
    ));
    assert_eq!(d.additional_constraints, "greater than 0");
    let d = set.descriptor("controller_type").expect("declared");
    assert!(!d.read_only, "live");
    assert_eq!(d.additional_constraints, "one of: pid, backstepping");
    let d = set.descriptor("vehicle.mass_kg").expect("declared");
    assert_eq!(d.description, "vehicle model: mass_kg");
    assert!(
        d.additional_constraints.contains("`vehicle.*`"),
        "{}",
        d.additional_constraints
    );
    assert!(set.descriptor("nope").is_none());
}

#[test]
fn start_up_overrides_are_checked_and_unknown_names_returned() {
    let mut set = set_for_tests();
    let overrides: BTreeMap<String, ParameterValue> = [
        ("odom_timeout_s".to_owned(), ParameterValue::Double(2.0)),
        ("someone_elses".to_owned(), ParameterValue::Integer(1)),
    ]
    .into_iter()
    .collect();
    assert_eq!(set.apply_overrides(&overrides), Ok(vec!["someone_elses".to_owned()]));
    assert_eq!(set.f64("odom_timeout_s"), Ok(2.0));
    let too_long: BTreeMap<String, ParameterValue> = [("odom_timeout_s".to_owned(), ParameterValue::Double(0.0))]
        .into_iter()
        .collect();
    let err = set.apply_overrides(&too_long).expect_err("out of range");
    assert!(err.to_string().contains("(0, 60]"), "{err}");
    let help = set.help();
    assert!(
        help.contains("odom_timeout_s") && help.contains("(0, 60]") && help.contains("vehicle.*"),
        "{help}"
    );
}
