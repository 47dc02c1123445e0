//! ROS 2 parameter files.
//!
//! The one reader of ROS 2 parameter files in this project: `quadsim` reads its
//! vehicle and gains files with it, the ROS 2 nodes their `--params-file`s, so
//! the same file means the same thing everywhere.
//!
//! ## Which entries a node takes, and in which order
//!
//! A parameter file is a YAML map from node names to `ros__parameters` maps:
//!
//! ```yaml
//! /**:                    # every node
//!   ros__parameters: {use_sim_time: true}
//! /**/controller:         # a node named `controller` in any namespace
//!   ros__parameters: {controller_type: pid}
//! /uav1/controller:       # exactly /uav1/controller
//!   ros__parameters: {gains: {pid: {position_kp: [9.0, 9.0, 13.0]}}}
//! ```
//!
//! As in rclcpp (`rclcpp::parameter_map_from`), a name without a leading `/` is
//! taken as absolute (`controller` is `/controller`, a node in the root
//! namespace), `*` stands for one name token and `**` for any number of them, and
//! **every** entry whose name matches the node's fully qualified name applies, in
//! the order the entries stand in the file: a parameter given by two entries takes
//! the value of the later one. With the usual layout (the wildcard entry first,
//! the node's own after it) the more specific entry wins. Nested maps are
//! parameter names with dots (`gains: {pid: {position_kp: ...}}` is
//! `gains.pid.position_kp`), so a later entry replaces single parameters, not a
//! whole group.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};
use serde::Deserialize;
use serde_yaml_ng::{Mapping, Value};

/// Why a parameter file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    /// The file could not be read (missing, a directory, not a regular file, unreadable).
    #[error("cannot read {path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Not YAML, or a value of the wrong shape; 1-based line and column when known.
    #[error("{path}{}: {message}", location.map(|(l, c)| format!(":{l}:{c}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line and column.
        location: Option<(usize, usize)>,
        /// What the parser said.
        message: String,
    },
    /// YAML, but not the `node: ros__parameters: {...}` layout, or nothing for this node.
    #[error("{path}: {message}")]
    Layout {
        /// The file.
        path: PathBuf,
        /// What is missing or misplaced.
        message: String,
    },
}

/// Files larger than this are refused before they are read: a parameter file is
/// a few kilobytes, and a mistaken path (a log, a device) must not be slurped.
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// Reads a configuration file as text: a regular file only (a FIFO or a device
/// would block or never end) of at most [`MAX_FILE_BYTES`]. The error is the
/// reason alone (the caller names the file).
pub fn read_text_file(path: &Path) -> Result<String, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if meta.is_dir() {
        return Err("it is a directory".into());
    }
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(format!("{} bytes, more than {MAX_FILE_BYTES}", meta.len()));
    }
    std::fs::read_to_string(path).map_err(|e| e.to_string())
}

/// A parameter file, read and parsed.
#[derive(Debug, Clone)]
pub struct ParamFile {
    path: PathBuf,
    text: String,
    entries: Vec<(String, Value)>,
}

/// The fully qualified name of `node` in `namespace` (`/` or `/uav1`).
pub fn fully_qualified_name(namespace: &str, node: &str) -> String {
    let namespace = namespace.trim_end_matches('/');
    if namespace.is_empty() {
        format!("/{node}")
    } else if namespace.starts_with('/') {
        format!("{namespace}/{node}")
    } else {
        format!("/{namespace}/{node}")
    }
}

/// Whether the entry name `pattern` of a parameter file applies to the node
/// `fqn` (rclcpp's rules: no leading `/` means absolute; `*` matches one name
/// token, `**` any number of tokens, none included).
pub fn entry_applies(pattern: &str, fqn: &str) -> bool {
    let pattern = pattern.strip_prefix('/').unwrap_or(pattern);
    let fqn = fqn.strip_prefix('/').unwrap_or(fqn);
    let pattern: Vec<&str> = pattern.split('/').collect();
    let name: Vec<&str> = fqn.split('/').collect();
    tokens_match(&pattern, &name)
}

fn tokens_match(pattern: &[&str], name: &[&str]) -> bool {
    match pattern.split_first() {
        None => name.is_empty(),
        Some((&"**", rest)) => (0..=name.len()).any(|skip| tokens_match(rest, &name[skip..])),
        Some((token, rest)) => match name.split_first() {
            Some((first, name_rest)) => token_matches(token, first) && tokens_match(rest, name_rest),
            None => false,
        },
    }
}

/// One name token against a pattern token in which `*` stands for any run of
/// characters (rclcpp turns `*` into `\w*` within a token).
fn token_matches(pattern: &str, token: &str) -> bool {
    match pattern.split_once('*') {
        None => pattern == token,
        Some((head, tail)) => {
            let Some(rest) = token.strip_prefix(head) else {
                return false;
            };
            (0..=rest.len())
                .filter(|&i| rest.is_char_boundary(i))
                .any(|i| token_matches(tail, &rest[i..]))
        }
    }
}

impl ParamFile {
    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self, ParamFileError> {
        let io = |reason: String| ParamFileError::Io {
            path: path.to_owned(),
            reason,
        };
        let text = read_text_file(path).map_err(io)?;
        Self::parse(path, text)
    }

    /// Parses `text` as the contents of the file `path` (for messages).
    pub fn parse(path: &Path, text: String) -> Result<Self, ParamFileError> {
        let doc: Value = serde_yaml_ng::from_str(&text).map_err(|e| parse_error(path, &e))?;
        let layout = |message: String| ParamFileError::Layout {
            path: path.to_owned(),
            message,
        };
        let Value::Mapping(top) = doc else {
            return Err(layout(
                "expected `node_name: {ros__parameters: {...}}` at the top".into(),
            ));
        };
        let mut entries = Vec::with_capacity(top.len());
        for (key, entry) in top {
            let Value::String(name) = key else {
                return Err(layout(format!("node name {key:?} is not a string")));
            };
            let params = match entry {
                Value::Mapping(mut m) => match m.remove("ros__parameters") {
                    Some(p @ Value::Mapping(_)) if m.is_empty() => p,
                    Some(Value::Null) if m.is_empty() => Value::Mapping(Mapping::new()),
                    Some(_) if m.is_empty() => return Err(layout(format!("`{name}.ros__parameters` is not a map"))),
                    _ => {
                        return Err(layout(format!(
                            "entry `{name}` must hold exactly `ros__parameters` (found {:?})",
                            m.keys().filter_map(Value::as_str).collect::<Vec<_>>()
                        )))
                    }
                },
                _ => return Err(layout(format!("entry `{name}` is not a map"))),
            };
            entries.push((name, params));
        }
        Ok(Self {
            path: path.to_owned(),
            text,
            entries,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The names of the file's entries, in file order.
    pub fn entry_names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// The entries that apply to the node `fqn`, in file order.
    pub fn entries_for<'a>(&'a self, fqn: &'a str) -> impl Iterator<Item = (&'a str, &'a Value)> + 'a {
        self.entries
            .iter()
            .filter(move |(name, _)| entry_applies(name, fqn))
            .map(|(n, v)| (n.as_str(), v))
    }

    /// The parameters of node `fqn`: every entry that applies, merged in file
    /// order (later wins, parameter by parameter), as one nested map. Empty when
    /// no entry applies.
    pub fn merged_for(&self, fqn: &str) -> Mapping {
        let mut merged = Mapping::new();
        for (_, params) in self.entries_for(fqn) {
            if let Value::Mapping(m) = params {
                merge_into(&mut merged, m);
            }
        }
        merged
    }

    /// The parameters of node `fqn` as dotted names (`gains.pid.position_kp`),
    /// merged as [`ParamFile::merged_for`] merges them. Leaves are YAML scalars or lists.
    pub fn dotted_for(&self, fqn: &str) -> BTreeMap<String, Value> {
        let mut out = BTreeMap::new();
        flatten("", &Value::Mapping(self.merged_for(fqn)), &mut out);
        out
    }

    /// The parameters of node `fqn` read into `S`. An error inside one entry
    /// (an unknown key, a wrong type) names its line and column in the file.
    pub fn typed_for<S: DeserializeOwned>(&self, fqn: &str) -> Result<S, ParamFileError> {
        if self.entries_for(fqn).next().is_none() {
            return Err(ParamFileError::Layout {
                path: self.path.clone(),
                message: format!(
                    "no entry applies to node `{fqn}` (entries: {:?}; `/**` applies to every node)",
                    self.entry_names().collect::<Vec<_>>()
                ),
            });
        }
        match serde_yaml_ng::from_value::<S>(Value::Mapping(self.merged_for(fqn))) {
            Ok(s) => Ok(s),
            Err(merged_error) => Err(self.locate::<S>(fqn).unwrap_or_else(|| ParamFileError::Parse {
                path: self.path.clone(),
                location: None,
                message: merged_error.to_string(),
            })),
        }
    }

    /// Finds where in the text an entry that applies to `fqn` fails to read as
    /// `S`, by reading each such entry from the text itself (so the parser knows
    /// lines and columns). A missing field is not a location: another entry may
    /// give it.
    fn locate<S: DeserializeOwned>(&self, fqn: &str) -> Option<ParamFileError> {
        for (name, _) in self.entries_for(fqn) {
            let seed = OneEntry::<S> {
                name,
                marker: std::marker::PhantomData,
            };
            let deserializer = serde_yaml_ng::Deserializer::from_str(&self.text);
            if let Err(e) = seed.deserialize(deserializer) {
                if !e.to_string().contains("missing field") {
                    return Some(parse_error(&self.path, &e));
                }
            }
        }
        None
    }
}

fn parse_error(path: &Path, e: &serde_yaml_ng::Error) -> ParamFileError {
    ParamFileError::Parse {
        path: path.to_owned(),
        location: e.location().map(|l| (l.line(), l.column())),
        message: e.to_string(),
    }
}

/// Reads the top-level map of a parameter file, deserialising only the entry
/// `name`'s `ros__parameters` as `S` and skipping the others.
struct OneEntry<'a, S> {
    name: &'a str,
    marker: std::marker::PhantomData<S>,
}

#[derive(Deserialize)]
struct Entry<S> {
    #[serde(rename = "ros__parameters")]
    _parameters: S,
}

impl<'de, S: DeserializeOwned> DeserializeSeed<'de> for OneEntry<'_, S> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de, S: DeserializeOwned> Visitor<'de> for OneEntry<'_, S> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a map of node names to ros__parameters")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        while let Some(key) = map.next_key::<String>()? {
            if key == self.name {
                map.next_value::<Entry<S>>()?;
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(())
    }
}

fn merge_into(into: &mut Mapping, from: &Mapping) {
    for (key, value) in from {
        match (into.get_mut(key), value) {
            (Some(Value::Mapping(existing)), Value::Mapping(more)) => merge_into(existing, more),
            _ => {
                into.insert(key.clone(), value.clone());
            }
        }
    }
}

fn flatten(prefix: &str, value: &Value, out: &mut BTreeMap<String, Value>) {
    match value {
        Value::Mapping(map) => {
            for (k, v) in map {
                let key = match k {
                    Value::String(s) => s.clone(),
                    other => serde_yaml_ng::to_string(other).unwrap_or_default().trim().to_owned(),
                };
                let name = if prefix.is_empty() {
                    key
                } else {
                    format!("{prefix}.{key}")
                };
                flatten(&name, v, out);
            }
        }
        leaf => {
            out.insert(prefix.to_owned(), leaf.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> ParamFile {
        ParamFile::parse(Path::new("test.yaml"), text.to_owned()).expect("parses")
    }

    #[test]
    fn entry_names_match_as_in_rclcpp() {
        for (pattern, fqn, applies) in [
            ("/**", "/controller", true),
            ("/**", "/uav1/controller", true),
            ("/**/controller", "/controller", true),
            ("/**/controller", "/a/b/controller", true),
            ("/**/controller", "/plant", false),
            ("controller", "/controller", true),
            // No leading slash means absolute, not "in any namespace".
            ("controller", "/uav1/controller", false),
            ("/uav1/controller", "/uav1/controller", true),
            ("uav1/controller", "/uav1/controller", true),
            ("/uav1/controller", "/uav2/controller", false),
            ("/*/controller", "/uav1/controller", true),
            ("/*/controller", "/controller", false),
            ("/uav*/controller", "/uav7/controller", true),
            ("/uav*/controller", "/ugv7/controller", false),
            ("/uav1/**", "/uav1/plant", true),
            ("/uav1/**", "/uav2/plant", false),
        ] {
            assert_eq!(entry_applies(pattern, fqn), applies, "{pattern} vs {fqn}");
        }
    }

    #[test]
    fn entries_merge_in_file_order_parameter_by_parameter() {
        let f = file(
            "/**:\n  ros__parameters:\n    a: 1\n    g: {b: 1.0, c: 2.0}\n\
             /**/controller:\n  ros__parameters:\n    a: 2\n\
             controller:\n  ros__parameters:\n    g: {c: 3.0}\n\
             /uav1/controller:\n  ros__parameters:\n    a: 4\n\
             plant:\n  ros__parameters:\n    a: 9\n",
        );
        let root = f.dotted_for("/controller");
        assert_eq!(root.get("a"), Some(&Value::from(2)));
        assert_eq!(root.get("g.b"), Some(&Value::from(1.0)));
        assert_eq!(root.get("g.c"), Some(&Value::from(3.0)));
        let uav1 = f.dotted_for("/uav1/controller");
        assert_eq!(uav1.get("a"), Some(&Value::from(4)));
        // `controller` is the root-namespace node only.
        assert_eq!(uav1.get("g.c"), Some(&Value::from(2.0)));
        assert_eq!(f.dotted_for("/plant").get("a"), Some(&Value::from(9)));
    }

    #[test]
    fn a_later_wildcard_entry_wins_as_in_rclcpp() {
        let f = file("controller:\n  ros__parameters:\n    a: 2\n/**:\n  ros__parameters:\n    a: 1\n");
        assert_eq!(f.dotted_for("/controller").get("a"), Some(&Value::from(1)));
    }

    #[derive(Debug, Deserialize, PartialEq, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Vehicle {
        mass_kg: f64,
        arm_m: f64,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Section {
        vehicle: Vehicle,
    }

    #[test]
    fn typed_reads_merge_and_errors_name_their_line() {
        let f = file(
            "/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 2.0\n\
             plant:\n  ros__parameters:\n    vehicle:\n      arm_m: 0.2\n",
        );
        let s: Section = f.typed_for("/plant").expect("reads");
        assert_eq!(
            s.vehicle,
            Vehicle {
                mass_kg: 2.0,
                arm_m: 0.2
            }
        );
        let typo = file("/**:\n  ros__parameters:\n    vehicle:\n      mass_kg: 2.0\n      mas_kg: 3.0\n");
        match typo.typed_for::<Section>("/plant") {
            Err(ParamFileError::Parse {
                location: Some((line, _)),
                message,
                ..
            }) => {
                assert_eq!(line, 5, "{message}");
                assert!(message.contains("mas_kg"), "{message}");
            }
            other => panic!("expected a located parse error, got {other:?}"),
        }
        let none = file("plant:\n  ros__parameters:\n    vehicle: {}\n");
        assert!(matches!(
            none.typed_for::<Section>("/controller"),
            Err(ParamFileError::Layout { .. })
        ));
    }

    #[test]
    fn odd_layouts_and_files_are_refused_with_a_reason() {
        for (text, needle) in [
            ("- a\n- b\n", "at the top"),
            ("plant: 3\n", "not a map"),
            ("plant:\n  parameters: {a: 1}\n", "ros__parameters"),
            ("plant:\n  ros__parameters: 3\n", "not a map"),
        ] {
            let err = ParamFile::parse(Path::new("x.yaml"), text.into()).expect_err(text);
            assert!(err.to_string().contains(needle), "{text}: {err}");
        }
        let err = ParamFile::parse(Path::new("x.yaml"), "a: [1\n".into()).expect_err("bad yaml");
        assert!(matches!(err, ParamFileError::Parse { location: Some(_), .. }), "{err}");
        let dir = std::env::temp_dir();
        assert!(ParamFile::read(&dir)
            .expect_err("a directory")
            .to_string()
            .contains("directory"));
        assert!(ParamFile::read(Path::new("/dev/null")).is_err(), "not a regular file");
    }
}
