//! The ROS 2 command line, parsed here because ros2-client does not:
//! `--ros-args -p name:=value --params-file FILE -r __ns:=/uav1 -r __node:=name
//! -r [node:]from:=to --enclave /NAME`.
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
    /// `-r [node:]from:=to` topic remap rules, in order (the first that matches
    /// a topic wins, as in rcl).
    pub remaps: Vec<RemapRule>,
    /// `--help` or `-h` before `--ros-args`.
    pub help: bool,
    /// `-e` / `--enclave /NAME`: the DDS Security enclave (crate::security).
    pub enclave: Option<String>,
}

/// A topic remap rule `-r [node:]from:=to`, the names as written (resolved
/// against the node's namespace by [`crate::NodeSetup`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemapRule {
    /// The node the rule is for (`node:` prefix, matched against the node's
    /// name before `__node` remapping, as rcl does), or every node.
    pub node: Option<String>,
    /// The topic name to replace: relative (to the namespace) or absolute.
    pub from: String,
    /// Its new name: relative or absolute.
    pub to: String,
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
    /// A remap form this parser does not implement.
    #[error(
        "remapping `{0}` is not supported: use topic rules `[node:]from:=to`, `__ns:=/NS` or `__node:=NAME` \
         (no `~` private names, no `{{}}` substitutions, no node prefix on __ns or __node)"
    )]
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
                "-e" | "--enclave" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    out.enclave = Some(value);
                }
                "--params-file" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    out.params_files.push(PathBuf::from(value));
                }
                "-r" | "--remap" => {
                    let value = args.next().ok_or_else(|| ArgsError::MissingValue(arg.clone()))?;
                    let (from, to) = split_assignment(&value)?;
                    let (node, from) = match from.split_once(':') {
                        Some((node, from)) => (Some(node.to_owned()), from.to_owned()),
                        None => (None, from),
                    };
                    match from.as_str() {
                        "__ns" if node.is_none() => {
                            if !to.starts_with('/') {
                                return Err(ArgsError::RelativeNamespace(to));
                            }
                            out.namespace = Some(to);
                        }
                        "__node" | "__name" if node.is_none() => out.node_name = Some(to),
                        _ if from.starts_with("__")
                            || [&from, &to].iter().any(|n| n.contains(['~', '{', '}']))
                            || node.as_ref().is_some_and(String::is_empty) =>
                        {
                            return Err(ArgsError::UnsupportedRemap(value))
                        }
                        _ => out.remaps.push(RemapRule { node, from, to }),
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
    fn parses_the_security_enclave_in_both_spellings() {
        assert_eq!(
            parse("--ros-args --enclave /plant").expect("valid").enclave.as_deref(),
            Some("/plant")
        );
        assert_eq!(
            parse("--ros-args -e /uav1/plant").expect("valid").enclave.as_deref(),
            Some("/uav1/plant")
        );
        assert_eq!(parse("--ros-args").expect("valid").enclave, None);
        assert_eq!(
            parse("--ros-args --enclave"),
            Err(ArgsError::MissingValue("--enclave".into()))
        );
    }

    #[test]
    fn collects_topic_remap_rules_in_order() {
        let a = parse("--ros-args -r odom:=/uav1/state -r controller:command:=cmd -r __ns:=/x").expect("valid");
        assert_eq!(
            a.remaps,
            vec![
                RemapRule {
                    node: None,
                    from: "odom".into(),
                    to: "/uav1/state".into()
                },
                RemapRule {
                    node: Some("controller".into()),
                    from: "command".into(),
                    to: "cmd".into()
                },
            ]
        );
        assert_eq!(a.namespace.as_deref(), Some("/x"));
    }

    #[test]
    fn refuses_what_it_cannot_honour() {
        assert_eq!(parse("--ros-args -p"), Err(ArgsError::MissingValue("-p".into())));
        assert_eq!(
            parse("--ros-args -p foo"),
            Err(ArgsError::NotAnAssignment("foo".into()))
        );
        for unsupported in [
            "~/odom:=odom2",
            "odom:={node}/odom",
            "plant:__ns:=/uav1",
            "__log_level:=debug",
            ":odom:=a",
        ] {
            assert!(
                matches!(
                    parse(&format!("--ros-args -r {unsupported}")),
                    Err(ArgsError::UnsupportedRemap(_))
                ),
                "{unsupported}"
            );
        }
        assert!(matches!(
            parse("--ros-args -r __ns:=uav1"),
            Err(ArgsError::RelativeNamespace(_))
        ));
        assert!(matches!(parse("--frobnicate"), Err(ArgsError::Unknown(_))));
        assert!(parse("--help").expect("help").help);
    }
}
