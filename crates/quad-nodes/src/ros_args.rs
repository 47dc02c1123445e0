//! The ROS 2 command line, parsed here because ros2-client does not:
//! `--ros-args -p name:=value --params-file FILE -r __ns:=/uav1 -r __node:=name`.
//! Arguments before `--ros-args` belong to the program (`--help`).

use std::path::PathBuf;

/// What the command line asked for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// Node name from `-r __node:=NAME`.
    pub node_name: Option<String>,
    /// Namespace from `-r __ns:=/NS`.
    pub namespace: Option<String>,
    /// `--params-file FILE`, in order (later files win).
    pub params_files: Vec<PathBuf>,
    /// `-p name:=value`, in order (later ones win), the value as written.
    pub overrides: Vec<(String, String)>,
    /// `--help` or `-h` before `--ros-args`.
    pub help: bool,
}

/// A command line we cannot honour.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArgsError {
    /// A flag needs a value and none came.
    #[error("`{0}` needs a value")]
    MissingValue(String),
    /// `name:=value` was malformed.
    #[error("`{0}` is not of the form name:=value")]
    NotAnAssignment(String),
    /// A remap other than `__ns` and `__node`.
    #[error("remapping `{0}` is not supported (only __ns:= and __node:=); use a namespace instead")]
    UnsupportedRemap(String),
    /// Something we do not know.
    #[error("unknown argument `{0}` (see --help)")]
    Unknown(String),
    /// A namespace that is not absolute.
    #[error("namespace `{0}` must start with `/`")]
    RelativeNamespace(String),
}

fn split_assignment(arg: &str) -> Result<(String, String), ArgsError> {
    arg.split_once(":=")
        .filter(|(name, _)| !name.is_empty())
        .map(|(n, v)| (n.to_owned(), v.to_owned()))
        .ok_or_else(|| ArgsError::NotAnAssignment(arg.to_owned()))
}

impl RosArgs {
    /// Parses the arguments after the program name.
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Self, ArgsError> {
        let mut out = Self::default();
        let mut args = args.into_iter();
        let mut in_ros_args = false;
        while let Some(arg) = args.next() {
            if !in_ros_args {
                match arg.as_str() {
                    "--ros-args" => in_ros_args = true,
                    "-h" | "--help" => out.help = true,
                    _ => return Err(ArgsError::Unknown(arg)),
                }
                continue;
            }
            match arg.as_str() {
                "--ros-args" => {}
                // `--` ends a ROS argument block; anything after it is the program's.
                "--" => in_ros_args = false,
                "-p" | "--param" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    out.overrides.push(split_assignment(&value)?);
                }
                "--params-file" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    out.params_files.push(PathBuf::from(value));
                }
                "-r" | "--remap" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    let (from, to) = split_assignment(&value)?;
                    match from.as_str() {
                        "__ns" => {
                            if !to.starts_with('/') {
                                return Err(ArgsError::RelativeNamespace(to));
                            }
                            out.namespace = Some(to);
                        }
                        "__node" | "__name" => out.node_name = Some(to),
                        _ => return Err(ArgsError::UnsupportedRemap(value)),
                    }
                }
                _ => return Err(ArgsError::Unknown(arg)),
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RosArgs, ArgsError> {
        RosArgs::parse(s.split_whitespace().map(str::to_owned))
    }

    #[test]
    fn parses_the_ros_2_forms() {
        let a = parse(
            "--ros-args -p controller_type:=pid --params-file a.yaml -r __ns:=/uav1 -r __node:=ctl -p x:=[1.0,2.0]",
        )
        .expect("valid");
        assert_eq!(a.namespace.as_deref(), Some("/uav1"));
        assert_eq!(a.node_name.as_deref(), Some("ctl"));
        assert_eq!(a.params_files, vec![PathBuf::from("a.yaml")]);
        assert_eq!(
            a.overrides,
            vec![
                ("controller_type".into(), "pid".into()),
                ("x".into(), "[1.0,2.0]".into())
            ]
        );
    }

    #[test]
    fn refuses_what_it_cannot_honour() {
        assert_eq!(parse("--ros-args -p"), Err(ArgsError::MissingValue("-p".into())));
        assert_eq!(
            parse("--ros-args -p foo"),
            Err(ArgsError::NotAnAssignment("foo".into()))
        );
        assert!(matches!(
            parse("--ros-args -r odom:=odom2"),
            Err(ArgsError::UnsupportedRemap(_))
        ));
        assert!(matches!(
            parse("--ros-args -r __ns:=uav1"),
            Err(ArgsError::RelativeNamespace(_))
        ));
        assert!(matches!(parse("--frobnicate"), Err(ArgsError::Unknown(_))));
        assert!(parse("--help").expect("help").help);
    }
}
