//! Keeps each Rust mirror in step with its ROS definition.
//!
//! `ros2-client` serialises a message by walking its serde struct, so the Rust
//! fields must have the `.msg` file's names, order and types exactly. This test
//! reflects on each struct through serde (a recording `Serializer` run on a
//! `Default` instance) and compares the result with
//!
//! - `msgs/quadrotor_msgs/msg/*.msg`, parsed here (every `.msg` file must have a
//!   Rust mirror, and every Rust quadrotor_msgs type a `.msg` file);
//! - the ROS 2 Jazzy definitions of the standard types, written out below.
//!
//! Renaming, reordering or retyping a field on either side fails the test.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use serde::ser::{self, Serialize};

use quad_msgs::definitions::{QUADROTOR_DEFINITIONS, STANDARD_DEFINITIONS};
use quad_msgs::*;

// --- the shape of a Rust type, as serde sees it ------------------------------------

/// The ROS-visible shape of a serialised value.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    /// A ROS primitive type name: `float64`, `bool`, `string`, ...
    Primitive(&'static str),
    /// A fixed-size array `T[N]`.
    Array(Box<Shape>, usize),
    /// A variable-length sequence `T[]` (element shape unknown when empty).
    Sequence(Option<Box<Shape>>),
    /// A struct: its Rust name and its fields in order.
    Struct(&'static str, Vec<(&'static str, Shape)>),
}

#[derive(Debug)]
struct ReflectError(String);

impl fmt::Display for ReflectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReflectError {}

impl ser::Error for ReflectError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Self(msg.to_string())
    }
}

fn unsupported<T>(what: &str) -> Result<T, ReflectError> {
    Err(ReflectError(format!("{what} has no ROS message equivalent here")))
}

/// A serde `Serializer` that records the shape of what it is given instead of
/// encoding it.
struct Reflect;

struct CollectElements {
    elements: Vec<Shape>,
    fixed: bool,
}

struct CollectFields {
    name: &'static str,
    fields: Vec<(&'static str, Shape)>,
}

fn same_elements(elements: &[Shape]) -> Result<Option<Box<Shape>>, ReflectError> {
    match elements.split_first() {
        None => Ok(None),
        Some((first, rest)) => {
            if rest.iter().all(|e| e == first) {
                Ok(Some(Box::new(first.clone())))
            } else {
                Err(ReflectError(format!("array with mixed element types {elements:?}")))
            }
        }
    }
}

impl ser::SerializeTuple for CollectElements {
    type Ok = Shape;
    type Error = ReflectError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), ReflectError> {
        self.elements.push(value.serialize(Reflect)?);
        Ok(())
    }
    fn end(self) -> Result<Shape, ReflectError> {
        let len = self.elements.len();
        match same_elements(&self.elements)? {
            Some(element) if self.fixed => Ok(Shape::Array(element, len)),
            element if !self.fixed => Ok(Shape::Sequence(element)),
            _ => unsupported("a zero-length fixed array"),
        }
    }
}

impl ser::SerializeSeq for CollectElements {
    type Ok = Shape;
    type Error = ReflectError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), ReflectError> {
        ser::SerializeTuple::serialize_element(self, value)
    }
    fn end(self) -> Result<Shape, ReflectError> {
        ser::SerializeTuple::end(self)
    }
}

impl ser::SerializeStruct for CollectFields {
    type Ok = Shape;
    type Error = ReflectError;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, key: &'static str, value: &T) -> Result<(), ReflectError> {
        self.fields.push((key, value.serialize(Reflect)?));
        Ok(())
    }
    fn end(self) -> Result<Shape, ReflectError> {
        Ok(Shape::Struct(self.name, self.fields))
    }
}

impl ser::Serializer for Reflect {
    type Ok = Shape;
    type Error = ReflectError;
    type SerializeSeq = CollectElements;
    type SerializeTuple = CollectElements;
    type SerializeTupleStruct = ser::Impossible<Shape, ReflectError>;
    type SerializeTupleVariant = ser::Impossible<Shape, ReflectError>;
    type SerializeMap = ser::Impossible<Shape, ReflectError>;
    type SerializeStruct = CollectFields;
    type SerializeStructVariant = ser::Impossible<Shape, ReflectError>;

    fn serialize_bool(self, _: bool) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("bool"))
    }
    fn serialize_i8(self, _: i8) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("int8"))
    }
    fn serialize_i16(self, _: i16) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("int16"))
    }
    fn serialize_i32(self, _: i32) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("int32"))
    }
    fn serialize_i64(self, _: i64) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("int64"))
    }
    fn serialize_u8(self, _: u8) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("uint8"))
    }
    fn serialize_u16(self, _: u16) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("uint16"))
    }
    fn serialize_u32(self, _: u32) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("uint32"))
    }
    fn serialize_u64(self, _: u64) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("uint64"))
    }
    fn serialize_f32(self, _: f32) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("float32"))
    }
    fn serialize_f64(self, _: f64) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("float64"))
    }
    fn serialize_char(self, _: char) -> Result<Shape, ReflectError> {
        unsupported("char")
    }
    fn serialize_str(self, _: &str) -> Result<Shape, ReflectError> {
        Ok(Shape::Primitive("string"))
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Shape, ReflectError> {
        Ok(Shape::Sequence(Some(Box::new(Shape::Primitive("uint8")))))
    }
    fn serialize_none(self) -> Result<Shape, ReflectError> {
        unsupported("Option")
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<Shape, ReflectError> {
        unsupported("Option")
    }
    fn serialize_unit(self) -> Result<Shape, ReflectError> {
        unsupported("()")
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<Shape, ReflectError> {
        unsupported(name)
    }
    fn serialize_unit_variant(self, name: &'static str, _: u32, _: &'static str) -> Result<Shape, ReflectError> {
        unsupported(name)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(self, name: &'static str, _: &T) -> Result<Shape, ReflectError> {
        unsupported(name)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Shape, ReflectError> {
        unsupported(name)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<CollectElements, ReflectError> {
        Ok(CollectElements {
            elements: Vec::with_capacity(len.unwrap_or(0)),
            fixed: false,
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<CollectElements, ReflectError> {
        Ok(CollectElements {
            elements: Vec::with_capacity(len),
            fixed: true,
        })
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        _: usize,
    ) -> Result<ser::Impossible<Shape, ReflectError>, ReflectError> {
        unsupported(name)
    }
    fn serialize_tuple_variant(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<ser::Impossible<Shape, ReflectError>, ReflectError> {
        unsupported(name)
    }
    fn serialize_map(self, _: Option<usize>) -> Result<ser::Impossible<Shape, ReflectError>, ReflectError> {
        unsupported("a map")
    }
    fn serialize_struct(self, name: &'static str, len: usize) -> Result<CollectFields, ReflectError> {
        Ok(CollectFields {
            name,
            fields: Vec::with_capacity(len),
        })
    }
    fn serialize_struct_variant(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<ser::Impossible<Shape, ReflectError>, ReflectError> {
        unsupported(name)
    }
}

// --- Rust types and their ROS names ------------------------------------------------

/// A Rust mirror: its ROS name and the fields serde gives, as `(ROS type, name)`.
struct Mirror {
    ros_name: String,
    rust_name: &'static str,
    shape: Shape,
}

fn mirror<T: RosMessageType + Serialize + Default>() -> Mirror {
    mirror_of(&T::default())
}

/// The mirror of `value`: for a type with a sequence, a value with an element in
/// it (the element type of an empty sequence cannot be seen).
fn mirror_of<T: RosMessageType + Serialize>(value: &T) -> Mirror {
    let shape = value.serialize(Reflect).expect("a ROS-shaped type");
    let Shape::Struct(rust_name, _) = shape else {
        panic!("{} does not serialise as a struct", T::NAME);
    };
    Mirror {
        ros_name: format!("{}/{}", T::PACKAGE, T::NAME),
        rust_name,
        shape,
    }
}

fn all_mirrors() -> Vec<Mirror> {
    vec![
        mirror::<Time>(),
        mirror::<Header>(),
        mirror::<Vector3>(),
        mirror::<Point>(),
        mirror::<Quaternion>(),
        mirror::<Pose>(),
        mirror::<PoseStamped>(),
        mirror::<PoseWithCovariance>(),
        mirror::<Twist>(),
        mirror::<TwistWithCovariance>(),
        mirror::<Odometry>(),
        mirror::<Clock>(),
        mirror::<StringMessage>(),
        mirror::<quad_msgs::visualization::ColorRGBA>(),
        mirror::<quad_msgs::visualization::RosDuration>(),
        mirror::<quad_msgs::visualization::UVCoordinate>(),
        mirror_of(&quad_msgs::visualization::MeshFile {
            data: vec![0],
            ..Default::default()
        }),
        mirror_of(&quad_msgs::visualization::CompressedImage {
            data: vec![0],
            ..Default::default()
        }),
        mirror_of(&marker_with_every_sequence()),
        mirror_of(&quad_msgs::visualization::MarkerArray {
            markers: vec![marker_with_every_sequence()],
        }),
        mirror::<Transform>(),
        mirror::<TransformStamped>(),
        mirror_of(&TFMessage {
            transforms: vec![TransformStamped::default()],
        }),
        mirror_of(&Path {
            poses: vec![PoseStamped::default()],
            ..Path::default()
        }),
        mirror::<RotorCommand>(),
        mirror::<TrajectoryReference>(),
        mirror::<ControllerStatus>(),
    ]
}

/// A marker whose sequences are not empty (the reflection sees an element type
/// only in a non-empty sequence).
fn marker_with_every_sequence() -> quad_msgs::visualization::Marker {
    use quad_msgs::visualization::*;
    Marker {
        points: vec![Point::default()],
        colors: vec![ColorRGBA::default()],
        uv_coordinates: vec![UVCoordinate::default()],
        texture: CompressedImage {
            data: vec![0],
            ..Default::default()
        },
        mesh_file: MeshFile {
            data: vec![0],
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Rust struct name -> ROS name (`pkg/Type`), from the `RosMessageType` impls.
fn ros_names(mirrors: &[Mirror]) -> BTreeMap<&'static str, String> {
    let mut names = BTreeMap::new();
    for m in mirrors {
        // The struct name serde reports must be the ROS type name (no renames).
        assert_eq!(
            m.rust_name,
            m.ros_name.rsplit('/').next().expect("has a name"),
            "Rust struct vs RosMessageType::NAME"
        );
        assert!(
            names.insert(m.rust_name, m.ros_name.clone()).is_none(),
            "{} twice",
            m.rust_name
        );
    }
    names
}

fn ros_type(shape: &Shape, names: &BTreeMap<&'static str, String>) -> String {
    match shape {
        Shape::Primitive(p) => (*p).to_owned(),
        Shape::Array(element, n) => format!("{}[{n}]", ros_type(element, names)),
        Shape::Sequence(Some(element)) => format!("{}[]", ros_type(element, names)),
        Shape::Sequence(None) => panic!("cannot tell the element type of an empty sequence"),
        Shape::Struct(rust_name, _) => names
            .get(rust_name)
            .unwrap_or_else(|| panic!("nested struct {rust_name} has no RosMessageType impl"))
            .clone(),
    }
}

fn rust_fields(m: &Mirror, names: &BTreeMap<&'static str, String>) -> Vec<(String, String)> {
    let Shape::Struct(_, fields) = &m.shape else {
        unreachable!("checked in mirror()")
    };
    fields
        .iter()
        .map(|(name, shape)| (ros_type(shape, names), (*name).to_owned()))
        .collect()
}

// --- .msg files ------------------------------------------------------------------

/// The fields of a `.msg` text, as the library parses them for its schemas.
fn parse_msg(package: &str, text: &str) -> Vec<(String, String)> {
    quad_msgs::definitions::fields(package, text).unwrap_or_else(|e| panic!("{e}"))
}

fn quadrotor_msg_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../msgs/quadrotor_msgs/msg")
}

fn quadrotor_msg_files() -> BTreeMap<String, String> {
    let dir = quadrotor_msg_dir();
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("readable directory").path();
        if path.extension().is_some_and(|e| e == "msg") {
            let stem = path.file_stem().expect("a file name").to_string_lossy().into_owned();
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            files.insert(stem, text);
        }
    }
    files
}

// --- the tests --------------------------------------------------------------------

#[test]
fn every_quadrotor_msg_file_matches_its_rust_mirror_field_by_field() {
    let mirrors = all_mirrors();
    let names = ros_names(&mirrors);
    let files = quadrotor_msg_files();
    let rust_types: Vec<&Mirror> = mirrors
        .iter()
        .filter(|m| m.ros_name.starts_with("quadrotor_msgs/"))
        .collect();
    let rust_names: Vec<&str> = rust_types
        .iter()
        .map(|m| m.ros_name.trim_start_matches("quadrotor_msgs/"))
        .collect();
    let file_names: Vec<&str> = files.keys().map(String::as_str).collect();
    let mut sorted_rust = rust_names.clone();
    sorted_rust.sort_unstable();
    assert_eq!(file_names, sorted_rust, ".msg files vs Rust quadrotor_msgs types");

    for m in rust_types {
        let name = m.ros_name.trim_start_matches("quadrotor_msgs/");
        let expected = parse_msg("quadrotor_msgs", &files[name]);
        assert!(!expected.is_empty(), "{name}.msg has no fields");
        assert_eq!(rust_fields(m, &names), expected, "{name}: Rust fields vs {name}.msg");
    }
}

#[test]
fn the_standard_types_match_their_ros_definitions() {
    let mirrors = all_mirrors();
    let names = ros_names(&mirrors);
    let standard: Vec<&Mirror> = mirrors
        .iter()
        .filter(|m| !m.ros_name.starts_with("quadrotor_msgs/"))
        .collect();
    assert_eq!(standard.len(), STANDARD_DEFINITIONS.len());
    for (ros_name, text) in STANDARD_DEFINITIONS {
        let m = standard
            .iter()
            .find(|m| m.ros_name == ros_name)
            .unwrap_or_else(|| panic!("no Rust mirror of {ros_name}"));
        let package = ros_name.split('/').next().expect("pkg/Type");
        assert_eq!(rust_fields(m, &names), parse_msg(package, text), "{ros_name}");
    }
}

#[test]
fn the_reflection_sees_renames_reorders_and_retypes() {
    // The comparison above is only as good as the reflection: check that it tells
    // apart structs that differ in each of the three ways.
    #[derive(serde::Serialize, Default)]
    struct Original {
        a: f64,
        b: u64,
    }
    #[derive(serde::Serialize, Default)]
    struct Renamed {
        a: f64,
        c: u64,
    }
    #[derive(serde::Serialize, Default)]
    struct Reordered {
        b: u64,
        a: f64,
    }
    #[derive(serde::Serialize, Default)]
    struct Retyped {
        a: f64,
        b: u32,
    }
    #[derive(serde::Serialize, Default)]
    struct Resized {
        a: [f64; 3],
    }
    let names = BTreeMap::new();
    let fields = |shape: Shape| match shape {
        Shape::Struct(_, f) => f
            .iter()
            .map(|(n, s)| (ros_type(s, &names), (*n).to_owned()))
            .collect::<Vec<_>>(),
        other => panic!("{other:?}"),
    };
    let original = fields(Original::default().serialize(Reflect).expect("ok"));
    assert_eq!(original, parse_msg("p", "float64 a\nuint64 b # comment\nint32 K=3\n"));
    for other in [
        Renamed::default().serialize(Reflect),
        Reordered::default().serialize(Reflect),
        Retyped::default().serialize(Reflect),
    ] {
        assert_ne!(fields(other.expect("ok")), original);
    }
    assert_eq!(
        fields(Resized::default().serialize(Reflect).expect("ok")),
        parse_msg("p", "float64[3] a")
    );
    assert_ne!(
        fields(Resized::default().serialize(Reflect).expect("ok")),
        parse_msg("p", "float64[4] a")
    );
}

#[test]
fn the_quadrotor_definitions_of_the_schemas_are_the_msg_files() {
    let files = quadrotor_msg_files();
    let table: BTreeMap<String, String> = QUADROTOR_DEFINITIONS
        .iter()
        .map(|(name, text)| {
            (
                name.trim_start_matches("quadrotor_msgs/").to_owned(),
                (*text).to_owned(),
            )
        })
        .collect();
    assert_eq!(
        table, files,
        "definitions::QUADROTOR_DEFINITIONS vs msgs/quadrotor_msgs/msg/"
    );
}

#[test]
fn every_mirrored_type_has_a_schema_with_each_type_it_uses_once() {
    for m in all_mirrors() {
        let schema = quad_msgs::definitions::ros2msg_schema(&m.ros_name).unwrap_or_else(|e| panic!("{e}"));
        let sections: Vec<&str> = schema.split(&"=".repeat(80)).collect();
        let mut named: Vec<String> = vec![m.ros_name.clone()];
        for section in &sections[1..] {
            let name = section
                .strip_prefix("\nMSG: ")
                .and_then(|rest| rest.lines().next())
                .unwrap_or_else(|| panic!("{}: a section without `MSG: pkg/Type`: {section:?}", m.ros_name));
            assert!(!named.contains(&name.to_owned()), "{}: {name} twice", m.ros_name);
            named.push(name.to_owned());
        }
        // Every non-primitive field type of every section is one of the sections.
        for (i, section) in sections.iter().enumerate() {
            let text = if i == 0 {
                section.to_string()
            } else {
                section.lines().skip(2).collect::<Vec<_>>().join("\n")
            };
            let package = named[i].split('/').next().expect("pkg/Type");
            for (ty, _) in parse_msg(package, &text) {
                let base = ty.split('[').next().expect("a type");
                if base.contains('/') {
                    assert!(
                        named.iter().any(|n| n == base),
                        "{}: {base} used, not defined",
                        m.ros_name
                    );
                }
            }
        }
    }
    let odometry = quad_msgs::definitions::ros2msg_schema("nav_msgs/msg/Odometry").expect("known");
    assert!(odometry.starts_with("std_msgs/Header header\n"));
    assert!(odometry.contains("\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\n"));
    assert_eq!(
        quad_msgs::definitions::ros2msg_schema("sensor_msgs/msg/Imu"),
        Err(quad_msgs::definitions::DefinitionError::Unknown(
            "sensor_msgs/Imu".into()
        ))
    );
}
