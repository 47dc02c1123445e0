//! Parameter validation shared by every crate: an error names the field, the
//! value and the allowed range, so a user can fix a YAML file without reading code.

use std::fmt;

/// A parameter outside its allowed range (or otherwise invalid).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid parameter `{field}` = {value}: allowed {allowed}")]
pub struct ParamError {
    /// Dotted path of the field, e.g. `vehicle.mass_kg`.
    pub field: String,
    /// The offending value, as the user wrote it (formatted).
    pub value: String,
    /// The allowed range or set, in words.
    pub allowed: String,
}

impl ParamError {
    /// Builds an error for `field` holding `value`.
    pub fn new(field: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// Prefixes the field path, so nested structs report `parent.child.field`.
    #[must_use]
    pub fn within(mut self, parent: &str) -> Self {
        self.field = format!("{parent}.{}", self.field);
        self
    }
}

/// Checks `min <= value <= max` (and finiteness).
pub fn in_range(field: &str, value: f64, min: f64, max: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(ParamError::new(field, value, format!("[{min}, {max}]")))
    }
}

/// Checks `min < value <= max` (and finiteness): for quantities that must be strictly positive.
pub fn in_range_open_min(field: &str, value: f64, min: f64, max: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > min && value <= max {
        Ok(())
    } else {
        Err(ParamError::new(field, value, format!("({min}, {max}]")))
    }
}

/// Checks every component of a vector with [`in_range`], naming the index.
pub fn all_in_range(field: &str, values: &[f64], min: f64, max: f64) -> Result<(), ParamError> {
    for (i, v) in values.iter().enumerate() {
        in_range(&format!("{field}[{i}]"), *v, min, max)?;
    }
    Ok(())
}

/// Checks every component of a vector with [`in_range_open_min`], naming the index.
pub fn all_in_range_open_min(field: &str, values: &[f64], min: f64, max: f64) -> Result<(), ParamError> {
    for (i, v) in values.iter().enumerate() {
        in_range_open_min(&format!("{field}[{i}]"), *v, min, max)?;
    }
    Ok(())
}
