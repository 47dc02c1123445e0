//! `visualization_msgs/MarkerArray` of the vehicle for RViz and Foxglove: the
//! body (arms and rotor discs), each rotor's thrust as an arrow, and the wind.
//!
//! | namespace | id | type | frame | what |
//! |---|---|---|---|---|
//! | `body` | 0 | `LINE_LIST` | `base_link` | the four arms, centre to rotor |
//! | `rotors` | 0..3 | `CYLINDER` | `base_link` | rotor discs ([`ROTOR_DISC_PER_ARM`] x arm length across) |
//! | `thrust` | 0..3 | `ARROW` | `base_link` | from each rotor along body +z, [`THRUST_ARROW_M`] long at the rotor's maximum thrust |
//! | `wind` | 0 | `ARROW` | `odom` | from the vehicle along the wind, [`WIND_ARROW_M_PER_MPS`] per m/s; `DELETE` in still air |
//!
//! Frames carry the vehicle's `frame_prefix`; the `base_link` markers are
//! `frame_locked`, so they move with the tf tree.

use quad_model::mixer::rotor_positions_m;
use quad_model::VehicleParams;
use serde::{Deserialize, Serialize};

use crate::convert::{BASE_LINK_FRAME, ODOM_FRAME};
use crate::std_types::{Header, Point, Pose, Time, Vector3};
use crate::tf::prefixed;

/// `std_msgs/msg/ColorRGBA`: 0..1 each.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity.
    pub a: f32,
}

/// `builtin_interfaces/msg/Duration` (the Rust name avoids `std::time::Duration`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename = "Duration")]
pub struct RosDuration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct UVCoordinate {
    /// Texture u.
    pub u: f32,
    /// Texture v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct MeshFile {
    /// The mesh's file name.
    pub filename: String,
    /// Its bytes.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/CompressedImage` (a marker's texture).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CompressedImage {
    /// Acquisition time and frame.
    pub header: Header,
    /// `jpeg`, `png`, ...
    pub format: String,
    /// The compressed image.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (ROS 2 Jazzy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Marker {
    /// Frame and stamp.
    pub header: Header,
    /// Namespace: with `id`, what a later marker replaces.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// `ARROW`, `CYLINDER`, `LINE_LIST`, ...
    #[serde(rename = "type")]
    pub marker_type: i32,
    /// `ADD`, `DELETE`, `DELETEALL`.
    pub action: i32,
    /// Pose in `header.frame_id`.
    pub pose: Pose,
    /// Size (per type: an arrow's shaft and head diameters, a line's width).
    pub scale: Vector3,
    /// Colour of the whole marker.
    pub color: ColorRGBA,
    /// How long it stays (0: until replaced).
    pub lifetime: RosDuration,
    /// Re-transformed with the tf tree every frame.
    pub frame_locked: bool,
    /// Points (arrows from two points, line lists).
    pub points: Vec<Point>,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<ColorRGBA>,
    /// Texture (unused here).
    pub texture_resource: String,
    /// Texture image (unused here).
    pub texture: CompressedImage,
    /// Texture coordinates (unused here).
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text (unused here).
    pub text: String,
    /// Mesh (unused here).
    pub mesh_resource: String,
    /// Mesh file (unused here).
    pub mesh_file: MeshFile,
    /// Mesh materials (unused here).
    pub mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

crate::ros_message_types! {
    ColorRGBA => "std_msgs",
    UVCoordinate => "visualization_msgs",
    MeshFile => "visualization_msgs",
    CompressedImage => "sensor_msgs",
    Marker => "visualization_msgs",
    MarkerArray => "visualization_msgs",
}

impl crate::RosMessageType for RosDuration {
    const PACKAGE: &'static str = "builtin_interfaces";
    const NAME: &'static str = "Duration";
}

/// `Marker.type`: an arrow.
pub const ARROW: i32 = 0;
/// `Marker.type`: a cylinder.
pub const CYLINDER: i32 = 3;
/// `Marker.type`: a list of line segments (point pairs).
pub const LINE_LIST: i32 = 5;
/// `Marker.action`: add or replace.
pub const ADD: i32 = 0;
/// `Marker.action`: remove this namespace and id.
pub const DELETE: i32 = 2;

/// A rotor disc's diameter, per arm length (a 10-inch propeller on the F450's
/// 0.225 m arms).
pub const ROTOR_DISC_PER_ARM: f64 = 1.1;
/// A thrust arrow's length at the rotor's maximum thrust, m.
pub const THRUST_ARROW_M: f64 = 0.3;
/// The wind arrow's length per m/s of wind, m.
pub const WIND_ARROW_M_PER_MPS: f64 = 0.1;

/// What the markers show of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerInput {
    /// When (the step's stamp).
    pub stamp: Time,
    /// The vehicle's position in `odom`, m.
    pub position_m: [f64; 3],
    /// The four rotor thrusts flown, N.
    pub rotor_thrusts_n: [f64; 4],
    /// The wind, world ENU, m/s.
    pub wind_mps: [f64; 3],
}

fn marker(header: Header, ns: &str, id: i32, marker_type: i32, scale: Vector3, color: ColorRGBA) -> Marker {
    Marker {
        header,
        ns: ns.to_owned(),
        id,
        marker_type,
        action: ADD,
        pose: Pose::default(),
        scale,
        color,
        frame_locked: true,
        ..Marker::default()
    }
}

fn point(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

/// The vehicle's markers (see the module docs) under `prefix`.
pub fn vehicle_markers(vehicle: &VehicleParams, prefix: &str, input: &MarkerInput) -> MarkerArray {
    let body = Header::new(input.stamp, &prefixed(prefix, BASE_LINK_FRAME));
    let rotors = rotor_positions_m(vehicle);
    let grey = ColorRGBA {
        r: 0.3,
        g: 0.3,
        b: 0.3,
        a: 1.0,
    };
    let mut markers = Vec::with_capacity(10);
    let mut arms = marker(
        body.clone(),
        "body",
        0,
        LINE_LIST,
        Vector3 {
            x: 0.02,
            y: 0.0,
            z: 0.0,
        },
        grey,
    );
    arms.points = rotors
        .iter()
        .flat_map(|&(x, y)| [point(0.0, 0.0, 0.0), point(x, y, 0.0)])
        .collect();
    markers.push(arms);
    let diameter = ROTOR_DISC_PER_ARM * vehicle.arm_length_m;
    for (id, &(x, y)) in (0..).zip(rotors.iter()) {
        let mut disc = marker(
            body.clone(),
            "rotors",
            id,
            CYLINDER,
            Vector3 {
                x: diameter,
                y: diameter,
                z: 0.01,
            },
            ColorRGBA {
                r: 0.2,
                g: 0.4,
                b: 0.9,
                a: 0.5,
            },
        );
        disc.pose.position = point(x, y, 0.0);
        markers.push(disc);
    }
    let per_newton = THRUST_ARROW_M / vehicle.rotor_max_thrust_n;
    for ((id, &(x, y)), thrust_n) in (0..).zip(rotors.iter()).zip(input.rotor_thrusts_n) {
        let mut arrow = marker(
            body.clone(),
            "thrust",
            id,
            ARROW,
            Vector3 {
                x: 0.01,
                y: 0.02,
                z: 0.0,
            },
            ColorRGBA {
                r: 0.9,
                g: 0.3,
                b: 0.1,
                a: 1.0,
            },
        );
        arrow.points = vec![point(x, y, 0.0), point(x, y, thrust_n * per_newton)];
        markers.push(arrow);
    }
    let odom = Header::new(input.stamp, &prefixed(prefix, ODOM_FRAME));
    let [px, py, pz] = input.position_m;
    let [wx, wy, wz] = input.wind_mps;
    let mut wind = marker(
        odom,
        "wind",
        0,
        ARROW,
        Vector3 {
            x: 0.02,
            y: 0.04,
            z: 0.0,
        },
        ColorRGBA {
            r: 0.1,
            g: 0.7,
            b: 0.9,
            a: 1.0,
        },
    );
    wind.frame_locked = false;
    if wx == 0.0 && wy == 0.0 && wz == 0.0 {
        wind.action = DELETE;
    } else {
        let k = WIND_ARROW_M_PER_MPS;
        wind.points = vec![point(px, py, pz), point(px + k * wx, py + k * wy, pz + k * wz)];
    }
    markers.push(wind);
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_markers_show_the_arms_the_rotors_their_thrust_and_the_wind() {
        let vehicle = VehicleParams::default();
        let input = MarkerInput {
            stamp: Time { sec: 2, nanosec: 0 },
            position_m: [1.0, 2.0, 3.0],
            rotor_thrusts_n: [0.0, 1.0, 2.0, vehicle.rotor_max_thrust_n],
            wind_mps: [4.0, 3.0, 0.0],
        };
        let array = vehicle_markers(&vehicle, "uav1/", &input);
        let ns: Vec<(&str, i32)> = array.markers.iter().map(|m| (m.ns.as_str(), m.id)).collect();
        assert_eq!(ns.len(), 10);
        assert_eq!(ns[0], ("body", 0));
        assert_eq!(ns[9], ("wind", 0));
        for m in &array.markers[..9] {
            assert_eq!(m.header.frame_id, "uav1/base_link");
            assert!(m.frame_locked);
        }
        assert_eq!(array.markers[9].header.frame_id, "uav1/odom");
        // Each arm ends at its rotor, an arm length from the centre.
        let arms = &array.markers[0];
        assert_eq!(arms.points.len(), 8);
        for end in arms.points.chunks(2) {
            let r = (end[1].x.powi(2) + end[1].y.powi(2)).sqrt();
            assert!((r - vehicle.arm_length_m).abs() < 1e-12);
        }
        // Thrust arrows: length in proportion, full length at the maximum.
        let lengths: Vec<f64> = array.markers[5..9]
            .iter()
            .map(|m| m.points[1].z - m.points[0].z)
            .collect();
        assert_eq!(lengths[0], 0.0);
        assert!((lengths[2] - 2.0 * lengths[1]).abs() < 1e-12);
        assert!((lengths[3] - THRUST_ARROW_M).abs() < 1e-12);
        // The wind arrow starts at the vehicle and points along the wind.
        let wind = &array.markers[9];
        assert_eq!(wind.action, ADD);
        assert_eq!((wind.points[0].x, wind.points[0].y, wind.points[0].z), (1.0, 2.0, 3.0));
        assert!((wind.points[1].x - 1.4).abs() < 1e-12 && (wind.points[1].y - 2.3).abs() < 1e-12);
        // Still air: the wind arrow is deleted, not drawn with zero length.
        let still = vehicle_markers(
            &vehicle,
            "",
            &MarkerInput {
                wind_mps: [0.0; 3],
                ..input
            },
        );
        assert_eq!(still.markers[9].action, DELETE);
        assert_eq!(still.markers[0].header.frame_id, "base_link");
    }
}
