//! The figures of [`Metrics`] by name. [`Metric::ALL`] is the one list of their
//! names and order: `metrics.json`'s keys (`record::METRICS_JSON_KEYS`), the
//! Markdown table of the reports, and the figure columns and statistics of
//! `quadsim batch` are made from it, and a test holds it to the fields of
//! [`Metrics`] as serde writes them.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Metrics;

/// One figure of [`Metrics`]; its [`name`](Metric::name) is the field's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    /// [`Metrics::rmse_m`].
    RmseM,
    /// [`Metrics::rmse_before_disturbance_m`].
    RmseBeforeDisturbanceM,
    /// [`Metrics::rmse_after_disturbance_m`].
    RmseAfterDisturbanceM,
    /// [`Metrics::max_error_after_disturbance_m`].
    MaxErrorAfterDisturbanceM,
    /// [`Metrics::recovery_time_s`].
    RecoveryTimeS,
    /// [`Metrics::steady_state_error_m`].
    SteadyStateErrorM,
    /// [`Metrics::max_tilt_rad`].
    MaxTiltRad,
    /// [`Metrics::saturation_fraction`].
    SaturationFraction,
    /// [`Metrics::rotor_floor_fraction`].
    RotorFloorFraction,
    /// [`Metrics::rotor_ceiling_fraction`].
    RotorCeilingFraction,
    /// [`Metrics::tilt_limit_fraction`].
    TiltLimitFraction,
    /// [`Metrics::thrust_boost_cap_fraction`].
    ThrustBoostCapFraction,
    /// [`Metrics::diverged`].
    Diverged,
    /// [`Metrics::lost_track`].
    LostTrack,
    /// [`Metrics::steps`].
    Steps,
}

/// The value of one figure of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue {
    /// A number (NaN where the run had no sample to compute it from).
    Number(f64),
    /// A number that is not defined for every run (`None`: no disturbance onset,
    /// never recovered).
    Optional(Option<f64>),
    /// Yes or no.
    Flag(bool),
    /// A count.
    Count(usize),
}

impl MetricValue {
    /// The value as a number where it is one (`None` for a figure that is not
    /// defined, a flag or a count).
    pub fn number(self) -> Option<f64> {
        match self {
            Self::Number(v) => Some(v),
            Self::Optional(v) => v,
            Self::Flag(_) | Self::Count(_) => None,
        }
    }
}

impl Metric {
    /// Every figure, in the order of [`Metrics`]' fields (the order written).
    pub const ALL: [Self; 15] = [
        Self::RmseM,
        Self::RmseBeforeDisturbanceM,
        Self::RmseAfterDisturbanceM,
        Self::MaxErrorAfterDisturbanceM,
        Self::RecoveryTimeS,
        Self::SteadyStateErrorM,
        Self::MaxTiltRad,
        Self::SaturationFraction,
        Self::RotorFloorFraction,
        Self::RotorCeilingFraction,
        Self::TiltLimitFraction,
        Self::ThrustBoostCapFraction,
        Self::Diverged,
        Self::LostTrack,
        Self::Steps,
    ];

    /// The field's name, as in `metrics.json` and the column headers.
    pub const fn name(self) -> &'static str {
        match self {
            Self::RmseM => "rmse_m",
            Self::RmseBeforeDisturbanceM => "rmse_before_disturbance_m",
            Self::RmseAfterDisturbanceM => "rmse_after_disturbance_m",
            Self::MaxErrorAfterDisturbanceM => "max_error_after_disturbance_m",
            Self::RecoveryTimeS => "recovery_time_s",
            Self::SteadyStateErrorM => "steady_state_error_m",
            Self::MaxTiltRad => "max_tilt_rad",
            Self::SaturationFraction => "saturation_fraction",
            Self::RotorFloorFraction => "rotor_floor_fraction",
            Self::RotorCeilingFraction => "rotor_ceiling_fraction",
            Self::TiltLimitFraction => "tilt_limit_fraction",
            Self::ThrustBoostCapFraction => "thrust_boost_cap_fraction",
            Self::Diverged => "diverged",
            Self::LostTrack => "lost_track",
            Self::Steps => "steps",
        }
    }

    /// The figure of `m`.
    pub fn of(self, m: &Metrics) -> MetricValue {
        use MetricValue::{Count, Flag, Number, Optional};
        match self {
            Self::RmseM => Number(m.rmse_m),
            Self::RmseBeforeDisturbanceM => Optional(m.rmse_before_disturbance_m),
            Self::RmseAfterDisturbanceM => Optional(m.rmse_after_disturbance_m),
            Self::MaxErrorAfterDisturbanceM => Optional(m.max_error_after_disturbance_m),
            Self::RecoveryTimeS => Optional(m.recovery_time_s),
            Self::SteadyStateErrorM => Number(m.steady_state_error_m),
            Self::MaxTiltRad => Number(m.max_tilt_rad),
            Self::SaturationFraction => Number(m.saturation_fraction),
            Self::RotorFloorFraction => Number(m.rotor_floor_fraction),
            Self::RotorCeilingFraction => Number(m.rotor_ceiling_fraction),
            Self::TiltLimitFraction => Number(m.tilt_limit_fraction),
            Self::ThrustBoostCapFraction => Number(m.thrust_boost_cap_fraction),
            Self::Diverged => Flag(m.diverged),
            Self::LostTrack => Flag(m.lost_track),
            Self::Steps => Count(m.steps),
        }
    }
}

impl fmt::Display for Metric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for Metric {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// A number, or `null` for the NaN (or infinity) that JSON cannot hold.
pub(crate) fn number<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// An optional figure, required all the same: `deserialize_with` keeps serde from
/// taking a missing key for `None`.
pub(crate) fn optional<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<f64>, D::Error> {
    Option::<f64>::deserialize(deserializer)
}

/// The names of `metrics`, in their order (for the `const` lists of names).
pub const fn names<const N: usize>(metrics: [Metric; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = metrics[i].name();
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics() -> Metrics {
        Metrics {
            rmse_m: 1.0,
            rmse_before_disturbance_m: Some(2.0),
            rmse_after_disturbance_m: Some(3.0),
            max_error_after_disturbance_m: None,
            recovery_time_s: Some(5.0),
            steady_state_error_m: 6.0,
            max_tilt_rad: 7.0,
            saturation_fraction: 8.0,
            rotor_floor_fraction: 9.0,
            rotor_ceiling_fraction: 10.0,
            tilt_limit_fraction: 11.0,
            thrust_boost_cap_fraction: 12.0,
            diverged: true,
            lost_track: false,
            steps: 15,
        }
    }

    #[test]
    fn the_list_is_the_fields_of_metrics_in_their_order_with_their_values() {
        let m = metrics();
        let json = serde_json::to_value(m).expect("serialises");
        let fields = json.as_object().expect("an object");
        // serde_json's map is sorted; the order is checked on the text.
        let mut names: Vec<&str> = Metric::ALL.iter().map(|k| k.name()).collect();
        names.sort_unstable();
        assert_eq!(fields.keys().map(String::as_str).collect::<Vec<_>>(), names);
        let text = serde_json::to_string(&m).expect("serialises");
        let positions: Vec<usize> = Metric::ALL
            .iter()
            .map(|k| text.find(&format!("\"{k}\"")).expect("a field"))
            .collect();
        assert!(positions.windows(2).all(|w| w[0] < w[1]), "{text}");
        for metric in Metric::ALL {
            let value = match metric.of(&m) {
                MetricValue::Number(v) => serde_json::json!(v),
                MetricValue::Optional(v) => serde_json::json!(v),
                MetricValue::Flag(v) => serde_json::json!(v),
                MetricValue::Count(v) => serde_json::json!(v),
            };
            assert_eq!(fields[metric.name()], value, "{metric}");
        }
        assert_eq!(Metric::MaxErrorAfterDisturbanceM.of(&m).number(), None);
        assert_eq!(Metric::RecoveryTimeS.of(&m).number(), Some(5.0));
        assert_eq!(Metric::Steps.of(&m).number(), None);
        assert_eq!(names_of_all(), Metric::ALL.map(Metric::name));
    }

    fn names_of_all() -> [&'static str; 15] {
        const NAMES: [&str; 15] = names(Metric::ALL);
        NAMES
    }
}
