//! ROS 2 parameters: the YAML layout of `--params-file`, `-p` values, and the
//! bridge between the core's serde structs and flat, dotted parameter names
//! (`vehicle.mass_kg`, `gains.pid.position_kp`), which ros2-client lacks.

use std::collections::BTreeMap;
use std::path::Path;

use ros2_client::parameters::{NumericRange, ParameterDescriptor};
use ros2_client::ParameterValue;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Number, Value as Json};
use serde_yaml_ng::Value as Yaml;

mod typed;
pub use typed::{Declare, Group, Param};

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

/// The parameters the ROS 2 parameter file `path` gives the node `name` in
/// `namespace`, with dotted names, read by the project's one parameter-file
/// reader ([`ros2_common`]: every entry that applies, merged in file order, as
/// rclcpp does).
pub fn load_params_file(
    path: &Path,
    namespace: &str,
    node_name: &str,
) -> Result<BTreeMap<String, ParameterValue>, ParamsError> {
    let shown = path.display().to_string();
    let file = ros2_common::ParamFile::read(path).map_err(|e| match e {
        ros2_common::ParamFileError::Io { reason, .. } => ParamsError::Io {
            path: shown.clone(),
            reason,
        },
        other => ParamsError::Layout {
            path: shown.clone(),
            reason: other.to_string(),
        },
    })?;
    let fqn = ros2_common::fully_qualified_name(namespace, node_name);
    file.dotted_for(&fqn)
        .into_iter()
        .map(|(name, value)| {
            from_yaml(&value)
                .map(|v| (name.clone(), v))
                .map_err(|reason| ParamsError::Layout {
                    path: shown.clone(),
                    reason: format!("`{name}`: {reason}"),
                })
        })
        .collect()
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

/// When a parameter may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mutability {
    /// Read at start-up (`-p`, `--params-file`); a later set is refused.
    StartUp,
    /// May be set while the node runs (SetParameters, `ros2 param set`).
    Live,
}

/// What values a parameter accepts beyond its type.
#[derive(Debug, Clone, PartialEq)]
pub enum Constraint {
    /// Any value of the type (a group check may still refuse it).
    Any,
    /// A double in `[min, max]`, or `(min, max]` when `min_exclusive`.
    Range {
        /// Lower bound.
        min: f64,
        /// Upper bound (inclusive).
        max: f64,
        /// Whether `min` itself is refused.
        min_exclusive: bool,
    },
    /// An integer in `min..=max`.
    IntegerRange {
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
    },
    /// One of these strings.
    OneOf {
        /// What the value names, for refusals ("controller": "unknown controller `lqr`").
        what: String,
        /// The accepted strings.
        choices: Vec<String>,
    },
}

impl Constraint {
    /// A double in `(min, max]`.
    pub fn positive_up_to(max: f64) -> Self {
        Self::Range {
            min: 0.0,
            max,
            min_exclusive: true,
        }
    }

    /// One of `choices`, each naming a `what`.
    pub fn one_of(what: &str, choices: impl IntoIterator<Item = impl Into<String>>) -> Self {
        Self::OneOf {
            what: what.to_owned(),
            choices: choices.into_iter().map(Into::into).collect(),
        }
    }

    /// A double in `[min, max]`.
    pub fn range(min: f64, max: f64) -> Self {
        Self::Range {
            min,
            max,
            min_exclusive: false,
        }
    }

    fn check(&self, value: &ParameterValue) -> Result<(), String> {
        match (self, value) {
            (Self::Any, _) => Ok(()),
            (
                Self::Range {
                    min,
                    max,
                    min_exclusive,
                },
                ParameterValue::Double(v),
            ) => {
                let above_min = if *min_exclusive { *v > *min } else { *v >= *min };
                if v.is_finite() && above_min && *v <= *max {
                    Ok(())
                } else {
                    Err(format!("{v} is outside {}", self.describe()))
                }
            }
            (Self::IntegerRange { min, max }, ParameterValue::Integer(v)) => {
                if (*min..=*max).contains(v) {
                    Ok(())
                } else {
                    Err(format!("{v} is outside {}", self.describe()))
                }
            }
            (Self::OneOf { what, choices }, ParameterValue::String(v)) => {
                if choices.iter().any(|c| c == v) {
                    Ok(())
                } else {
                    Err(format!("unknown {what} `{v}` (expected {})", self.describe()))
                }
            }
            // The type was checked before; a constraint of another type is a
            // declaration mistake, caught by the tests of each node's declarations.
            _ => Err(format!("a {} value cannot meet {}", type_name(value), self.describe())),
        }
    }

    /// The constraint in words, for `--help` and refusals.
    pub fn describe(&self) -> String {
        match self {
            Self::Any => String::new(),
            Self::Range {
                min,
                max,
                min_exclusive,
            } => format!("{}{min}, {max}]", if *min_exclusive { "(" } else { "[" }),
            Self::IntegerRange { min, max } => format!("{min}..={max}"),
            Self::OneOf { choices, .. } => format!("one of {}", choices.join(" | ")),
        }
    }
}

/// One declared parameter: the single place its name, type (the default's),
/// range, description and mutability are written; `--help`, the start-up
/// overrides, run-time sets and their refusals all come from it.
#[derive(Debug, Clone, PartialEq)]
pub struct Declaration {
    /// Dotted name.
    pub name: String,
    /// Default value; its type is the parameter's type.
    pub default: ParameterValue,
    /// One line for `--help` and parameter descriptors.
    pub description: String,
    /// Accepted values.
    pub constraint: Constraint,
    /// Start-up only, or live.
    pub mutability: Mutability,
}

impl Declaration {
    /// `value` converted to the declared type (an integer for a double, ...),
    /// if it has the declared type, length and range.
    fn admit(&self, value: ParameterValue) -> Result<ParameterValue, Refusal> {
        let invalid = |reason: String| Refusal::Invalid {
            name: self.name.clone(),
            reason,
        };
        let value = coerce(&self.name, &self.default, value).map_err(|e| match e {
            ParamsError::WrongType { expected, got, .. } => invalid(format!("expected {expected}, got {got}")),
            other => invalid(other.to_string()),
        })?;
        if let (ParameterValue::DoubleArray(old), ParameterValue::DoubleArray(new)) = (&self.default, &value) {
            if old.len() != new.len() {
                return Err(invalid(format!("needs {} values, got {}", old.len(), new.len())));
            }
        }
        self.constraint.check(&value).map_err(invalid)?;
        Ok(value)
    }
}

/// A check over a group of parameters (`gains.*`) that single ranges cannot
/// express: the struct they make must be valid as a whole.
pub type GroupCheck = Box<dyn Fn(&BTreeMap<String, ParameterValue>) -> Result<(), String> + Send + Sync>;

/// A node's parameters: declared once, values typed, every change checked
/// against the declaration.
#[derive(Default)]
pub struct ParameterSet {
    declarations: BTreeMap<String, Declaration>,
    values: BTreeMap<String, ParameterValue>,
    group_checks: Vec<(String, GroupCheck)>,
    group_descriptions: BTreeMap<String, String>,
}

impl std::fmt::Debug for ParameterSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParameterSet")
            .field("declarations", &self.declarations)
            .field("values", &self.values)
            .finish_non_exhaustive()
    }
}

/// Why a parameter value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The node does not declare it.
    #[error("`{0}` is not a parameter of this node")]
    Unknown(String),
    /// Start-up only.
    #[error("`{0}` cannot change at run time: it is read at start-up")]
    ReadOnly(String),
    /// Wrong type, out of range, or the group it belongs to would be invalid.
    #[error("`{name}`: {reason}")]
    Invalid {
        /// The parameter.
        name: String,
        /// Why.
        reason: String,
    },
}

impl ParameterSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares a parameter.
    pub fn declare(
        &mut self,
        name: &str,
        default: ParameterValue,
        mutability: Mutability,
        constraint: Constraint,
        description: &str,
    ) -> &mut Self {
        self.values.insert(name.to_owned(), default.clone());
        self.declarations.insert(
            name.to_owned(),
            Declaration {
                name: name.to_owned(),
                default,
                description: description.to_owned(),
                constraint,
                mutability,
            },
        );
        self
    }

    /// Declares every field of `value` as a parameter under `prefix`
    /// (`vehicle.mass_kg`), described as `description` (field name appended), and
    /// checks the group as a whole with `check` on every change.
    pub fn declare_struct<T: Serialize + DeserializeOwned + 'static>(
        &mut self,
        prefix: &str,
        value: &T,
        mutability: Mutability,
        description: &str,
        check: impl Fn(&T) -> Result<(), String> + Send + Sync + 'static,
    ) -> &mut Self {
        for (name, default) in flatten(prefix, value) {
            let field = name.strip_prefix(&format!("{prefix}.")).unwrap_or(&name).to_owned();
            self.declare(
                &name,
                default,
                mutability,
                Constraint::Any,
                &format!("{description}: {field}"),
            );
        }
        self.group_descriptions
            .insert(prefix.to_owned(), description.to_owned());
        let group = prefix.to_owned();
        self.group_checks.push((
            prefix.to_owned(),
            Box::new(move |values| {
                let typed: T = unflatten(&group, values).map_err(|e| e.to_string())?;
                check(&typed)
            }),
        ));
        self
    }

    /// The declarations, by name.
    pub fn declarations(&self) -> impl Iterator<Item = &Declaration> {
        self.declarations.values()
    }

    /// The current values, by name.
    pub fn values(&self) -> &BTreeMap<String, ParameterValue> {
        &self.values
    }

    /// Checks `value` for `name` against its declaration and the group checks,
    /// as if set now (`at_start_up` lets start-up-only parameters through);
    /// returns the value converted to the declared type.
    pub fn check(&self, name: &str, value: ParameterValue, at_start_up: bool) -> Result<ParameterValue, Refusal> {
        let declaration = self
            .declarations
            .get(name)
            .ok_or_else(|| Refusal::Unknown(name.to_owned()))?;
        if !at_start_up && declaration.mutability == Mutability::StartUp {
            return Err(Refusal::ReadOnly(name.to_owned()));
        }
        let value = declaration.admit(value)?;
        let mut trial = self.values.clone();
        trial.insert(name.to_owned(), value.clone());
        for (prefix, check) in &self.group_checks {
            if name.starts_with(&format!("{prefix}.")) {
                check(&trial).map_err(|reason| Refusal::Invalid {
                    name: name.to_owned(),
                    reason,
                })?;
            }
        }
        Ok(value)
    }

    /// Checks and applies a run-time change; nothing changes on a refusal.
    pub fn set(&mut self, name: &str, value: ParameterValue) -> Result<ParameterValue, Refusal> {
        let value = self.check(name, value, false)?;
        self.values.insert(name.to_owned(), value.clone());
        Ok(value)
    }

    /// Applies the start-up overrides (`-p`, `--params-file`); returns the names
    /// this node does not declare (a `/**` file may hold other nodes' parameters),
    /// for the caller to warn about. A refused value is an error naming it.
    pub fn apply_overrides(&mut self, overrides: &BTreeMap<String, ParameterValue>) -> Result<Vec<String>, Refusal> {
        let mut unknown = Vec::new();
        for (name, value) in overrides {
            if !self.declarations.contains_key(name) {
                unknown.push(name.clone());
                continue;
            }
            let value = self.declarations[name].admit(value.clone())?;
            self.values.insert(name.clone(), value);
        }
        // Groups are checked once all their members are in: a file may change
        // several gains that are only consistent together.
        for (prefix, check) in &self.group_checks {
            check(&self.values).map_err(|reason| Refusal::Invalid {
                name: format!("{prefix}.*"),
                reason,
            })?;
        }
        Ok(unknown)
    }

    /// A double.
    pub fn f64(&self, name: &str) -> Result<f64, ParamsError> {
        match self.values.get(name) {
            Some(ParameterValue::Double(v)) => Ok(*v),
            other => Err(self.wrong(name, "double", other)),
        }
    }

    /// An integer.
    pub fn i64(&self, name: &str) -> Result<i64, ParamsError> {
        match self.values.get(name) {
            Some(ParameterValue::Integer(v)) => Ok(*v),
            other => Err(self.wrong(name, "integer", other)),
        }
    }

    /// A string.
    pub fn string(&self, name: &str) -> Result<String, ParamsError> {
        match self.values.get(name) {
            Some(ParameterValue::String(v)) => Ok(v.clone()),
            other => Err(self.wrong(name, "string", other)),
        }
    }

    /// A bool.
    pub fn bool(&self, name: &str) -> Result<bool, ParamsError> {
        match self.values.get(name) {
            Some(ParameterValue::Boolean(v)) => Ok(*v),
            other => Err(self.wrong(name, "bool", other)),
        }
    }

    /// The struct declared under `prefix`.
    pub fn group<T: DeserializeOwned>(&self, prefix: &str) -> Result<T, ParamsError> {
        unflatten(prefix, &self.values)
    }

    fn wrong(&self, name: &str, expected: &str, got: Option<&ParameterValue>) -> ParamsError {
        ParamsError::WrongType {
            name: name.to_owned(),
            expected: expected.to_owned(),
            got: got.map_or("nothing (not declared)", type_name).to_owned(),
        }
    }

    /// The descriptor `describe_parameters` answers for `name` (`ros2 param
    /// describe`), from its declaration: the description, `read_only` for a
    /// start-up parameter, a range as `floating_point_range` or `integer_range`,
    /// and in `additional_constraints` what a range cannot say (choices, an
    /// excluded lower bound, the group check). `None` for an undeclared name.
    pub fn descriptor(&self, name: &str) -> Option<ParameterDescriptor> {
        let d = self.declarations.get(name)?;
        let mut constraints = Vec::new();
        let range = match &d.constraint {
            Constraint::Any => NumericRange::NotSpecified,
            Constraint::Range {
                min,
                max,
                min_exclusive,
            } => {
                if *min_exclusive {
                    // rcl_interfaces ranges include both bounds.
                    constraints.push(format!("greater than {min}"));
                }
                NumericRange::FloatingPointRange {
                    from_value: *min,
                    to_value: *max,
                    step: 0.0,
                }
            }
            Constraint::IntegerRange { min, max } => NumericRange::IntegerRange {
                from_value: *min,
                to_value: *max,
                step: 1,
            },
            Constraint::OneOf { choices, .. } => {
                constraints.push(format!("one of: {}", choices.join(", ")));
                NumericRange::NotSpecified
            }
        };
        if let ParameterValue::DoubleArray(xs) = &d.default {
            constraints.push(format!("exactly {} values", xs.len()));
        }
        if let Some((prefix, _)) = self
            .group_checks
            .iter()
            .find(|(p, _)| name.starts_with(&format!("{p}.")))
        {
            constraints.push(format!("checked together with the rest of `{prefix}.*`"));
        }
        Some(ParameterDescriptor {
            name: name.to_owned(),
            param_type: d.default.to_parameter_type(),
            description: d.description.clone(),
            additional_constraints: constraints.join("; "),
            read_only: d.mutability == Mutability::StartUp,
            dynamic_typing: false,
            range,
        })
    }

    /// The parameter list of `--help`: one line a parameter (a declared struct's
    /// fields are summarised as one line per group).
    pub fn help(&self) -> String {
        let mut out = String::new();
        let mut groups_shown = std::collections::BTreeSet::new();
        for d in self.declarations.values() {
            let group = self
                .group_checks
                .iter()
                .map(|(p, _)| p)
                .find(|p| d.name.starts_with(&format!("{p}.")));
            let when = match d.mutability {
                Mutability::StartUp => "start-up",
                Mutability::Live => "live",
            };
            if let Some(prefix) = group {
                if groups_shown.insert(prefix.clone()) {
                    let n = self
                        .declarations
                        .keys()
                        .filter(|k| k.starts_with(&format!("{prefix}.")))
                        .count();
                    let what = self.group_descriptions.get(prefix).map_or("", String::as_str);
                    out.push_str(&format!(
                        "  {:<22} {:<8} {what} ({n} parameters, `{prefix}.NAME`; {when})\n",
                        format!("{prefix}.*"),
                        ""
                    ));
                }
                continue;
            }
            let constraint = d.constraint.describe();
            let default = match &d.default {
                ParameterValue::String(s) if s.is_empty() => "\"\"".to_owned(),
                ParameterValue::String(s) => s.clone(),
                ParameterValue::Double(v) => v.to_string(),
                ParameterValue::Integer(v) => v.to_string(),
                ParameterValue::Boolean(v) => v.to_string(),
                other => format!("{other:?}"),
            };
            let mut line = format!("  {:<22} {:<8} {}", d.name, type_name(&d.default), d.description);
            if !constraint.is_empty() {
                line.push_str(&format!("; {constraint}"));
            }
            line.push_str(&format!(" (default {default}; {when})\n"));
            out.push_str(&line);
        }
        out
    }
}

#[cfg(test)]
mod tests;
