//! A node's settings as a Rust struct whose fields are its parameters, declared
//! once with [`node_parameters!`](crate::node_parameters): each field's name is
//! the parameter's name, its type the parameter's (through serde: `f64` a
//! double, integers an integer, `String` and string-named enums a string, a
//! struct a group of dotted parameters declared with
//! [`ParameterSet::declare_struct`]), and its default, mutability, range and
//! description stand beside it. The node reads the struct back whole, typed;
//! no parameter name is written a second time.

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::{json_to_param, param_to_json, Constraint, Mutability, ParameterSet, ParamsError};
use ros2_client::ParameterValue;

/// How one field of a [`node_parameters!`](crate::node_parameters) struct is
/// declared: [`Param`] (one parameter) or [`Group`] (a struct of them).
pub trait Declare<T> {
    /// Declares the field `name` with `default` into `set`.
    fn declare(self, set: &mut ParameterSet, name: &str, default: &T);
}

/// One parameter: its mutability, constraint and description.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    mutability: Mutability,
    constraint: Constraint,
    description: &'static str,
}

impl Param {
    /// A parameter of this mutability, accepting what `constraint` accepts.
    pub fn new(mutability: Mutability, constraint: Constraint, description: &'static str) -> Self {
        Self {
            mutability,
            constraint,
            description,
        }
    }
}

impl<T: Serialize> Declare<T> for Param {
    fn declare(self, set: &mut ParameterSet, name: &str, default: &T) {
        set.declare(
            name,
            to_parameter(name, default),
            self.mutability,
            self.constraint,
            self.description,
        );
    }
}

/// A struct of parameters under the field's name (`vehicle.mass_kg`), checked
/// as a whole on every change ([`ParameterSet::declare_struct`]).
pub struct Group<F> {
    mutability: Mutability,
    description: &'static str,
    check: F,
}

impl<F> Group<F> {
    /// A group of this mutability, which `check` must accept as a whole.
    pub fn new(mutability: Mutability, check: F, description: &'static str) -> Self {
        Self {
            mutability,
            description,
            check,
        }
    }
}

impl<T, F> Declare<T> for Group<F>
where
    T: Serialize + DeserializeOwned + 'static,
    F: Fn(&T) -> Result<(), String> + Send + Sync + 'static,
{
    fn declare(self, set: &mut ParameterSet, name: &str, default: &T) {
        set.declare_struct(name, default, self.mutability, self.description, self.check);
    }
}

/// `value` as a parameter value (a double, an integer, a string, a bool, or a
/// double array); a type without one is a declaration mistake, caught by each
/// node's test that every default meets its declaration.
fn to_parameter<T: Serialize>(name: &str, value: &T) -> ParameterValue {
    serde_json::to_value(value)
        .ok()
        .and_then(|json| json_to_param(name, &json))
        .unwrap_or(ParameterValue::NotSet)
}

impl ParameterSet {
    /// The current value of the parameter `name`, or of the struct declared
    /// under `name`, as a `T` (the field type of a
    /// [`node_parameters!`](crate::node_parameters) struct).
    pub fn get<T: DeserializeOwned>(&self, name: &str) -> Result<T, ParamsError> {
        match self.values.get(name) {
            Some(value) => serde_json::from_value(param_to_json(value)).map_err(|e| ParamsError::WrongType {
                name: name.to_owned(),
                expected: format!("{} ({e})", std::any::type_name::<T>()),
                got: super::type_name(value).to_owned(),
            }),
            None => self.group(name),
        }
    }
}

/// Defines a node's settings struct and declares its fields as the node's
/// parameters, each written once: name, type, default, mutability, what it
/// accepts (a [`Constraint`] for a [`Param`], the check of the whole struct for
/// a [`Group`]) and description (also the field's documentation).
///
/// ```
/// use ros2_edge::params::Constraint;
///
/// ros2_edge::node_parameters! {
///     /// The example node's settings.
///     pub struct Example(default_rate_hz: f64) {
///         rate_hz: f64 = default_rate_hz,
///             Param(StartUp, Constraint::positive_up_to(1000.0)), "publishing rate, Hz";
///         label: String = String::new(), Param(Live, Constraint::Any), "the label";
///     }
/// }
///
/// let mut set = ros2_edge::ParameterSet::new();
/// Example::declare(&mut set, 50.0);
/// assert_eq!(Example::read(&set).expect("declared").rate_hz, 50.0);
/// assert!(set.descriptor("label").is_some_and(|d| !d.read_only));
/// ```
///
/// The arguments after the struct's name are what the defaults are made from
/// (a scenario, a path); `declare` takes them. `read` gives the values as they
/// are in the set (defaults, then `-p` and parameter files, then live sets).
#[macro_export]
macro_rules! node_parameters {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident ( $($arg:ident : $arg_ty:ty),* $(,)? ) {
            $(
                $field:ident : $ty:ty = $default:expr,
                    $kind:ident ( $mutability:ident, $rule:expr ), $description:literal;
            )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone)]
        $vis struct $name {
            $( #[doc = $description] pub $field: $ty, )*
        }

        impl $name {
            /// Declares every field as a parameter of `set`, with its default.
            pub fn declare(set: &mut $crate::params::ParameterSet, $($arg: $arg_ty),*) {
                $(
                    let default: $ty = $default;
                    $crate::params::Declare::<$ty>::declare(
                        $crate::params::$kind::new($crate::params::Mutability::$mutability, $rule, $description),
                        set,
                        ::std::stringify!($field),
                        &default,
                    );
                )*
            }

            /// The fields' current values in `set`.
            pub fn read(set: &$crate::params::ParameterSet) -> ::std::result::Result<Self, $crate::params::ParamsError> {
                Ok(Self {
                    $( $field: set.get(::std::stringify!($field))?, )*
                })
            }
        }
    };
}
