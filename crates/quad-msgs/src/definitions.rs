//! The ROS 2 definitions (`.msg` text) of every message this crate mirrors, and
//! the `ros2msg` schemas built from them.
//!
//! A schema is what rosbag2's MCAP storage and Foxglove keep for a channel: the
//! type's own definition, then the definition of every type it uses, each after a
//! line of 80 `=` and `MSG: pkg/Type`. The standard types are the ROS 2 Jazzy
//! definitions with their comments left out; `quadrotor_msgs` is read from
//! `msgs/quadrotor_msgs/msg/*.msg` at build time. `tests/msg_layout.rs` checks
//! every definition here against the Rust mirror, field by field, so a schema
//! written into a recording describes the bytes that follow it.

/// The ROS 2 Jazzy definitions of the standard types (fields only; the comments
/// of the originals are left out), by `pkg/Type`. Checked against the installed
/// wheels' `share/` `.msg` files when they were written.
pub const STANDARD_DEFINITIONS: [(&str, &str); 24] = [
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"),
    ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data\n"),
    ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n"),
    ("visualization_msgs/MeshFile", "string filename\nuint8[] data\n"),
    (
        "visualization_msgs/Marker",
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\n\
         int32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\n\
         int32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
         std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
         geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
         geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
         sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
         MeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    ),
    ("visualization_msgs/MarkerArray", "Marker[] markers\n"),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    ("std_msgs/String", "string data\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\nPose pose\n"),
    ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n"),
    ("geometry_msgs/Twist", "Vector3  linear\nVector3  angular\n"),
    ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance\n"),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    ),
    ("rosgraph_msgs/Clock", "builtin_interfaces/Time clock\n"),
    ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n"),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    ),
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"),
    ("nav_msgs/Path", "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n"),
];

/// This project's `quadrotor_msgs`, as in `msgs/quadrotor_msgs/msg/`.
pub const QUADROTOR_DEFINITIONS: [(&str, &str); 3] = [
    (
        "quadrotor_msgs/ControllerStatus",
        include_str!("../../../msgs/quadrotor_msgs/msg/ControllerStatus.msg"),
    ),
    (
        "quadrotor_msgs/RotorCommand",
        include_str!("../../../msgs/quadrotor_msgs/msg/RotorCommand.msg"),
    ),
    (
        "quadrotor_msgs/TrajectoryReference",
        include_str!("../../../msgs/quadrotor_msgs/msg/TrajectoryReference.msg"),
    ),
];

/// The primitive types of the ROS 2 `.msg` format.
pub const PRIMITIVES: [&str; 17] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string", "wstring", "octet", "duration",
];

/// The definition of `pkg/Type` (or `pkg/msg/Type`), if this crate mirrors it.
pub fn definition(ros_name: &str) -> Option<&'static str> {
    let name = short_name(ros_name);
    STANDARD_DEFINITIONS
        .iter()
        .chain(QUADROTOR_DEFINITIONS.iter())
        .find(|(n, _)| *n == name.as_str())
        .map(|(_, text)| *text)
}

/// The fields of a `.msg` text of `package` as `(type, name)`, types fully
/// qualified (`pkg/Type`, with any `[N]` or `[]` suffix); comments, blank lines,
/// constants and default values are dropped.
///
/// # Errors
/// A line that is not `TYPE NAME ...`.
pub fn fields(package: &str, text: &str) -> Result<Vec<(String, String)>, DefinitionError> {
    let mut fields = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut tokens = line.split_whitespace();
        let (Some(ty), Some(name)) = (tokens.next(), tokens.next()) else {
            return Err(DefinitionError::Malformed(line.to_owned()));
        };
        if name.contains('=') || tokens.clone().next().is_some_and(|t| t.starts_with('=')) {
            continue; // a constant: `TYPE NAME=VALUE`
        }
        let (base, suffix) = match ty.find('[') {
            Some(i) => ty.split_at(i),
            None => (ty, ""),
        };
        let base = if PRIMITIVES.contains(&base) || base.contains('/') {
            base.to_owned()
        } else if base == "Header" {
            "std_msgs/Header".to_owned()
        } else {
            format!("{package}/{base}")
        };
        fields.push((format!("{base}{suffix}"), name.to_owned()));
    }
    Ok(fields)
}

/// The `ros2msg` schema of `pkg/Type` (or `pkg/msg/Type`): its definition, then
/// each type it uses, depth first, each once, as rosbag2 writes them.
///
/// # Errors
/// A type (the given one or one it uses) this crate has no definition of.
pub fn ros2msg_schema(ros_name: &str) -> Result<String, DefinitionError> {
    let name = short_name(ros_name);
    let text = definition(&name).ok_or_else(|| DefinitionError::Unknown(name.clone()))?;
    let mut schema = text.to_owned();
    let mut seen = vec![name.clone()];
    append_dependencies(&name, text, &mut seen, &mut schema)?;
    Ok(schema)
}

fn append_dependencies(
    name: &str,
    text: &str,
    seen: &mut Vec<String>,
    schema: &mut String,
) -> Result<(), DefinitionError> {
    let package = name.split('/').next().unwrap_or(name);
    for (ty, _) in fields(package, text)? {
        let base = ty.split('[').next().unwrap_or(&ty).to_owned();
        if !base.contains('/') || seen.contains(&base) {
            continue;
        }
        let dependency = definition(&base).ok_or_else(|| DefinitionError::Unknown(base.clone()))?;
        seen.push(base.clone());
        if !schema.ends_with('\n') {
            schema.push('\n');
        }
        schema.push_str(&"=".repeat(80));
        schema.push_str("\nMSG: ");
        schema.push_str(&base);
        schema.push('\n');
        schema.push_str(dependency);
        append_dependencies(&base, dependency, seen, schema)?;
    }
    Ok(())
}

/// `pkg/Type` of `pkg/msg/Type` (and of `pkg/Type`).
fn short_name(ros_name: &str) -> String {
    ros_name.replacen("/msg/", "/", 1)
}

/// Why a definition or schema could not be given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DefinitionError {
    /// No definition of this type here.
    #[error("no message definition of {0}")]
    Unknown(String),
    /// A line of a definition that is not `TYPE NAME`.
    #[error("malformed .msg line {0:?}")]
    Malformed(String),
}
