//! ROS 2 parameters: the YAML layout of `--params-file`, `-p` values, and the
//! bridge between the core's serde structs and flat, dotted parameter names
//! (`vehicle.mass_kg`, `gains.pid.position_kp`), which ros2-client lacks.

use std::collections::BTreeMap;
use std::path::Path;

use ros2_client::ParameterValue;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Number, Value as Json};
use serde_yaml_ng::Value as Yaml;

/// A parameter problem, with the parameter's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("cannot read parameter file {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        reason: String,
    },
    /// The file is not YAML, or not the ROS 2 layout.
    #[error("parameter file {path}: {reason}")]
    Layout {
        /// The file.
        path: String,
        /// What is wrong, with line and column when known.
        reason: String,
    },
    /// A value of the wrong type for a declared parameter.
    #[error("parameter `{name}`: expected {expected}, got {got}")]
    WrongType {
        /// Parameter name.
        name: String,
        /// The declared type.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A value that does not fit the structure (for example a wrong array length).
    #[error("parameters `{prefix}.*`: {reason}")]
    Invalid {
        /// The parameter group.
        prefix: String,
        /// Why.
        reason: String,
    },
}

/// Name of a parameter type, for messages.
pub fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "bool",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "bool array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

/// A YAML value as a parameter value (the rules of `ros2 param` / rcl: integers
/// stay integers, a list takes the type of its elements, ints and floats mixed
/// become doubles).
pub fn from_yaml(value: &Yaml) -> Result<ParameterValue, String> {
    Ok(match value {
        Yaml::Bool(b) => ParameterValue::Boolean(*b),
        Yaml::Number(n) => {
            if let Some(i) = n.as_i64() {
                ParameterValue::Integer(i)
            } else {
                ParameterValue::Double(n.as_f64().ok_or("number out of range")?)
            }
        }
        Yaml::String(s) => ParameterValue::String(s.clone()),
        Yaml::Sequence(items) => {
            if items.iter().all(|v| matches!(v, Yaml::Bool(_))) && !items.is_empty() {
                ParameterValue::BooleanArray(items.iter().filter_map(Yaml::as_bool).collect())
            } else if items.iter().all(|v| v.as_i64().is_some()) && !items.is_empty() {
                ParameterValue::IntegerArray(items.iter().filter_map(Yaml::as_i64).collect())
            } else if items.iter().all(|v| v.as_f64().is_some()) {
                ParameterValue::DoubleArray(items.iter().filter_map(Yaml::as_f64).collect())
            } else if items.iter().all(|v| v.as_str().is_some()) {
                ParameterValue::StringArray(items.iter().filter_map(|v| v.as_str().map(str::to_owned)).collect())
            } else {
                return Err("a list must hold values of one type".into());
            }
        }
        Yaml::Null => return Err("empty value".into()),
        Yaml::Mapping(_) | Yaml::Tagged(_) => return Err("a map is not a parameter value".into()),
    })
}

/// A `-p name:=value` value, read as YAML like `ros2 run` does.
pub fn from_cli(text: &str) -> Result<ParameterValue, String> {
    let yaml: Yaml = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    from_yaml(&yaml)
}

fn flatten_yaml(prefix: &str, value: &Yaml, out: &mut BTreeMap<String, ParameterValue>) -> Result<(), String> {
    if let Yaml::Mapping(map) = value {
        for (k, v) in map {
            let key = k.as_str().ok_or_else(|| format!("non-string key under `{prefix}`"))?;
            let name = if prefix.is_empty() {
                key.to_owned()
            } else {
                format!("{prefix}.{key}")
            };
            flatten_yaml(&name, v, out)?;
        }
        Ok(())
    } else {
        let parsed = from_yaml(value).map_err(|e| format!("`{prefix}`: {e}"))?;
        out.insert(prefix.to_owned(), parsed);
        Ok(())
    }
}

/// The parameters a ROS 2 parameter file gives the node `namespace/node_name`,
/// from the entries `/**`, `/**/node`, `node`, `/node` and `/ns/node`, in that
/// order (the more specific entry wins), flattened to dotted names.
pub fn load_params_file(
    path: &Path,
    namespace: &str,
    node_name: &str,
) -> Result<BTreeMap<String, ParameterValue>, ParamsError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ParamsError::Io {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    let doc: Yaml = serde_yaml_ng::from_str(&text).map_err(|e| ParamsError::Layout {
        path: shown.clone(),
        reason: match e.location() {
            Some(l) => format!("line {} column {}: {e}", l.line(), l.column()),
            None => e.to_string(),
        },
    })?;
    let entries = doc.as_mapping().ok_or_else(|| ParamsError::Layout {
        path: shown.clone(),
        reason: "expected `node_name: {ros__parameters: {...}}` at the top".into(),
    })?;
    let fqn = if namespace == "/" || namespace.is_empty() {
        format!("/{node_name}")
    } else {
        format!("{namespace}/{node_name}")
    };
    let candidates = [
        "/**".to_owned(),
        format!("/**/{node_name}"),
        node_name.to_owned(),
        format!("/{node_name}"),
        fqn,
    ];
    let mut out = BTreeMap::new();
    for candidate in candidates.iter() {
        let Some(entry) = entries.get(Yaml::String(candidate.clone())) else {
            continue;
        };
        let params = entry.get("ros__parameters").ok_or_else(|| ParamsError::Layout {
            path: shown.clone(),
            reason: format!("entry `{candidate}` has no `ros__parameters`"),
        })?;
        flatten_yaml("", params, &mut out).map_err(|reason| ParamsError::Layout {
            path: shown.clone(),
            reason,
        })?;
    }
    Ok(out)
}

fn json_to_param(name: &str, v: &Json) -> Option<ParameterValue> {
    Some(match v {
        Json::Bool(b) => ParameterValue::Boolean(*b),
        Json::Number(n) if n.is_f64() => ParameterValue::Double(n.as_f64()?),
        Json::Number(n) => ParameterValue::Integer(n.as_i64()?),
        Json::String(s) => ParameterValue::String(s.clone()),
        Json::Array(items) if items.iter().all(Json::is_number) => {
            ParameterValue::DoubleArray(items.iter().filter_map(Json::as_f64).collect())
        }
        _ => {
            debug_assert!(false, "{name}: no parameter type for {v}");
            return None;
        }
    })
}

fn flatten_json(prefix: &str, v: &Json, out: &mut BTreeMap<String, ParameterValue>) {
    match v {
        Json::Object(map) => {
            for (k, child) in map {
                flatten_json(&format!("{prefix}.{k}"), child, out);
            }
        }
        Json::Null => {}
        _ => {
            if let Some(p) = json_to_param(prefix, v) {
                out.insert(prefix.to_owned(), p);
            }
        }
    }
}

/// A serde struct as dotted parameters under `prefix` (numbers in the struct are
/// f64 or integers; fixed arrays become double arrays).
pub fn flatten<T: Serialize>(prefix: &str, value: &T) -> BTreeMap<String, ParameterValue> {
    let mut out = BTreeMap::new();
    if let Ok(json) = serde_json::to_value(value) {
        flatten_json(prefix, &json, &mut out);
    }
    out
}

fn param_to_json(v: &ParameterValue) -> Json {
    match v {
        ParameterValue::Boolean(b) => Json::Bool(*b),
        ParameterValue::Integer(i) => Json::Number((*i).into()),
        ParameterValue::Double(d) => Number::from_f64(*d).map_or(Json::Null, Json::Number),
        ParameterValue::String(s) => Json::String(s.clone()),
        ParameterValue::DoubleArray(xs) => Json::Array(
            xs.iter()
                .map(|d| Number::from_f64(*d).map_or(Json::Null, Json::Number))
                .collect(),
        ),
        ParameterValue::IntegerArray(xs) => Json::Array(xs.iter().map(|i| Json::Number((*i).into())).collect()),
        ParameterValue::BooleanArray(xs) => Json::Array(xs.iter().map(|b| Json::Bool(*b)).collect()),
        ParameterValue::StringArray(xs) => Json::Array(xs.iter().map(|s| Json::String(s.clone())).collect()),
        ParameterValue::ByteArray(xs) => Json::Array(xs.iter().map(|b| Json::Number((*b).into())).collect()),
        ParameterValue::NotSet => Json::Null,
    }
}

/// Rebuilds the serde struct under `prefix` from dotted parameters (the inverse of
/// [`flatten`]); unknown or ill-typed fields are errors that name the group.
pub fn unflatten<T: DeserializeOwned>(
    prefix: &str,
    params: &BTreeMap<String, ParameterValue>,
) -> Result<T, ParamsError> {
    let mut root = Map::new();
    let dotted = format!("{prefix}.");
    for (name, value) in params {
        let Some(rest) = name.strip_prefix(&dotted) else {
            continue;
        };
        let mut node = &mut root;
        let mut parts = rest.split('.').peekable();
        while let Some(part) = parts.next() {
            if parts.peek().is_none() {
                node.insert(part.to_owned(), param_to_json(value));
            } else {
                let child = node.entry(part.to_owned()).or_insert_with(|| Json::Object(Map::new()));
                if !child.is_object() {
                    *child = Json::Object(Map::new());
                }
                match child {
                    Json::Object(m) => node = m,
                    _ => unreachable!("just made an object"),
                }
            }
        }
    }
    serde_json::from_value(Json::Object(root)).map_err(|e| ParamsError::Invalid {
        prefix: prefix.to_owned(),
        reason: e.to_string(),
    })
}

/// Converts `value` to the type of the declared parameter `declared` where ROS 2
/// users expect it (an integer for a double, an integer list for a double list);
/// any other type change is an error.
pub fn coerce(name: &str, declared: &ParameterValue, value: ParameterValue) -> Result<ParameterValue, ParamsError> {
    let wrong = |value: &ParameterValue| ParamsError::WrongType {
        name: name.to_owned(),
        expected: type_name(declared).to_owned(),
        got: type_name(value).to_owned(),
    };
    match (declared, value) {
        (ParameterValue::Double(_), ParameterValue::Integer(i)) => Ok(ParameterValue::Double(i as f64)),
        (ParameterValue::DoubleArray(_), ParameterValue::IntegerArray(xs)) => {
            Ok(ParameterValue::DoubleArray(xs.into_iter().map(|i| i as f64).collect()))
        }
        (d, v) if std::mem::discriminant(d) == std::mem::discriminant(&v) => Ok(v),
        (_, v) => Err(wrong(&v)),
    }
}

#[cfg(test)]
mod tests {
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
        let dir = std::env::temp_dir().join(format!("quad-nodes-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("p.yaml");
        std::fs::write(
            &path,
            "/**:\n  ros__parameters:\n    a: 1\n    g:\n      b: [1.0, 2.0]\ncontroller:\n  ros__parameters:\n    a: 2\n/uav1/controller:\n  ros__parameters:\n    c: x\nplant:\n  ros__parameters:\n    a: 9\n",
        )
        .expect("write");
        let p = load_params_file(&path, "/uav1", "controller").expect("loads");
        assert_eq!(p.get("a"), Some(&ParameterValue::Integer(2)));
        assert_eq!(p.get("g.b"), Some(&ParameterValue::DoubleArray(vec![1.0, 2.0])));
        assert_eq!(p.get("c"), Some(&ParameterValue::String("x".into())));
        let bad = dir.join("bad.yaml");
        std::fs::write(&bad, "controller:\n  ros__parameters:\n    a: [1\n").expect("write");
        let err = load_params_file(&bad, "", "controller").expect_err("bad yaml");
        assert!(err.to_string().contains("line"), "{err}");
    }
}
