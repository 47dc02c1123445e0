//! The two forms of the quadratic drag against their formulas.

use nalgebra::{UnitQuaternion, Vector3};
use quad_model::{QuadraticDrag, Quadrotor, VehicleParams};

fn drag_magnitude_n(form: QuadraticDrag, wind_mps: Vector3<f64>) -> f64 {
    let mut params = VehicleParams::default();
    params.drag.quadratic_form = form;
    let model = Quadrotor::new(params).expect("valid");
    model
        .drag_force_n(&UnitQuaternion::identity(), &Vector3::zeros(), &wind_mps)
        .norm()
}

#[test]
fn per_axis_drag_is_weaker_off_axis_and_isotropic_drag_is_not() {
    let along_x = Vector3::new(6.0, 0.0, 0.0);
    let at_45 = Vector3::new(6.0, 6.0, 0.0) / 2.0_f64.sqrt();
    // Along x both forms are 0.25 * 6 + 0.03 * 6 * 6 = 2.58 N.
    for form in [QuadraticDrag::PerAxis, QuadraticDrag::Isotropic] {
        assert!((drag_magnitude_n(form, along_x) - 2.58).abs() < 1e-12, "{form:?}");
    }
    // At 45 degrees: per axis each component sees 6/sqrt(2), so the quadratic
    // part shrinks by sqrt(2); isotropic keeps 2.58 N.
    let v = 6.0 / 2.0_f64.sqrt();
    let per_axis = 2.0_f64.sqrt() * (0.25 * v + 0.03 * v * v);
    assert!((drag_magnitude_n(QuadraticDrag::PerAxis, at_45) - per_axis).abs() < 1e-12);
    assert!((drag_magnitude_n(QuadraticDrag::Isotropic, at_45) - 2.58).abs() < 1e-12);
    let shortfall = 1.0 - per_axis / 2.58;
    assert!(
        (shortfall - 0.1226).abs() < 1e-3,
        "per-axis is {shortfall} weaker at 45 degrees"
    );
}

#[test]
fn the_form_is_read_from_a_vehicle_file() {
    let yaml = "mass_kg: 2.0\ndrag:\n  quadratic_form: isotropic\n";
    let params: VehicleParams = serde_yaml_ng::from_str(yaml).expect("parses");
    assert_eq!(params.drag.quadratic_form, QuadraticDrag::Isotropic);
    let bad = "drag:\n  quadratic_form: round\n";
    assert!(serde_yaml_ng::from_str::<VehicleParams>(bad).is_err());
}
