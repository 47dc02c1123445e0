//! The tf2 tree of a vehicle: `odom -> base_link` from the odometry (on `/tf`)
//! and the fixed `base_link -> rotor_N` frames (on `/tf_static`), with the
//! `frame_prefix` that keeps namespaced vehicles apart (`uav1/odom`).

use quad_model::mixer::rotor_positions_m;
use quad_model::VehicleParams;

use crate::convert::BASE_LINK_FRAME;
use crate::error::InputError;
use crate::std_types::{Header, Odometry, Quaternion, TFMessage, Time, Transform, TransformStamped, Vector3};

/// The longest `frame_prefix` accepted, bytes.
pub const MAX_FRAME_PREFIX_BYTES: usize = 200;

/// The rotor frames' names, rotors 1..4 in `quad_model::mixer`'s numbering.
pub const ROTOR_FRAMES: [&str; 4] = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"];

/// A tf2 frame prefix from the `frame_prefix` parameter: empty for none, else
/// the names of tf2 frames (letters, digits, `_`, and `/` between them) with one
/// `/` at the end, so `uav1` and `uav1/` both give `uav1/` and frames read
/// `uav1/odom`. tf2 frame ids have no leading `/`, so one is refused.
pub fn frame_prefix(text: &str) -> Result<String, InputError> {
    let trimmed = text.strip_suffix('/').unwrap_or(text);
    if trimmed.is_empty() {
        return Ok(String::new());
    }
    let valid = trimmed.len() <= MAX_FRAME_PREFIX_BYTES
        && trimmed
            .split('/')
            .all(|token| !token.is_empty() && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
    if !valid {
        return Err(InputError::InvalidName {
            field: "frame_prefix",
            found: text.chars().take(64).collect(),
            why: "tf2 frame names: letters, digits and `_` between single `/`, no leading `/`",
        });
    }
    Ok(format!("{trimmed}/"))
}

/// `frame` under `prefix` (from [`frame_prefix`]).
pub fn prefixed(prefix: &str, frame: &str) -> String {
    format!("{prefix}{frame}")
}

/// The `odom -> base_link` transform of an odometry message: the pose of
/// `child_frame_id` in `header.frame_id`, at the odometry's stamp, both frames
/// under `prefix` (the odometry's own frames are taken as they are).
pub fn odometry_transform(odom: &Odometry, prefix: &str) -> TransformStamped {
    let pose = &odom.pose.pose;
    TransformStamped {
        header: Header::new(odom.header.stamp, &prefixed(prefix, &odom.header.frame_id)),
        child_frame_id: prefixed(prefix, &odom.child_frame_id),
        transform: Transform {
            translation: Vector3 {
                x: pose.position.x,
                y: pose.position.y,
                z: pose.position.z,
            },
            rotation: pose.orientation,
        },
    }
}

/// The fixed frames of the vehicle: `base_link -> rotor_N` at each rotor's
/// centre (body frame, FLU, no rotation), under `prefix`, stamped `stamp`.
/// One message with all four, as tf2_ros's static broadcaster sends them.
pub fn rotor_transforms(vehicle: &VehicleParams, stamp: Time, prefix: &str) -> TFMessage {
    let parent = prefixed(prefix, BASE_LINK_FRAME);
    let transforms = rotor_positions_m(vehicle)
        .iter()
        .zip(ROTOR_FRAMES)
        .map(|(&(x, y), child)| TransformStamped {
            header: Header::new(stamp, &parent),
            child_frame_id: prefixed(prefix, child),
            transform: Transform {
                translation: Vector3 { x, y, z: 0.0 },
                rotation: Quaternion::default(),
            },
        })
        .collect();
    TFMessage { transforms }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::odometry_from_state;
    use quad_control::FlightState;

    #[test]
    fn prefixes_are_normalised_and_bad_ones_refused() {
        assert_eq!(frame_prefix(""), Ok(String::new()));
        assert_eq!(frame_prefix("/"), Ok(String::new()));
        assert_eq!(frame_prefix("uav1"), Ok("uav1/".to_owned()));
        assert_eq!(frame_prefix("uav1/"), Ok("uav1/".to_owned()));
        assert_eq!(frame_prefix("fleet/uav_2"), Ok("fleet/uav_2/".to_owned()));
        for bad in ["/uav1", "uav 1", "a//b", "uav1//", "é", &"x".repeat(1_000)] {
            assert!(frame_prefix(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_odometry_transform_is_the_odometry_pose_under_the_prefix() {
        let state = FlightState {
            position_m: nalgebra::Vector3::new(1.0, -2.0, 3.5),
            attitude: nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
            velocity_mps: nalgebra::Vector3::new(0.3, 0.0, 0.0),
            body_rates_radps: nalgebra::Vector3::zeros(),
        };
        let stamp = Time::from_seconds(4.25).expect("valid");
        let odom = odometry_from_state(stamp, &state);
        let tf = odometry_transform(&odom, "uav1/");
        assert_eq!(tf.header.stamp, stamp);
        assert_eq!(tf.header.frame_id, "uav1/odom");
        assert_eq!(tf.child_frame_id, "uav1/base_link");
        let p = odom.pose.pose.position;
        assert_eq!(
            (
                tf.transform.translation.x,
                tf.transform.translation.y,
                tf.transform.translation.z
            ),
            (p.x, p.y, p.z)
        );
        assert_eq!(tf.transform.rotation, odom.pose.pose.orientation);
        assert_eq!(odometry_transform(&odom, "").header.frame_id, "odom");
    }

    #[test]
    fn rotor_frames_sit_at_the_arm_ends_in_the_body_plane() {
        let vehicle = VehicleParams::default();
        let msg = rotor_transforms(&vehicle, Time::default(), "uav1/");
        assert_eq!(msg.transforms.len(), 4);
        for (t, name) in msg.transforms.iter().zip(ROTOR_FRAMES) {
            assert_eq!(t.header.frame_id, "uav1/base_link");
            assert_eq!(t.child_frame_id, format!("uav1/{name}"));
            let v = t.transform.translation;
            assert!((v.x.hypot(v.y) - vehicle.arm_length_m).abs() < 1e-12, "{name}: {v:?}");
            assert_eq!(v.z, 0.0);
        }
        // Rotor 1 is front right (x forward, y left).
        let r1 = msg.transforms[0].transform.translation;
        assert!(r1.x > 0.0 && r1.y < 0.0, "{r1:?}");
    }
}
