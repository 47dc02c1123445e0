//! `metrics.json`: `{"scenario": "<name>", "controllers": {"<controller>": {...}}}`.

use std::fmt;
use std::path::Path;

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use quad_control::ControllerKind;

use super::{ReadError, WriteError};
use crate::metric::{self, Metric};
use crate::Metrics;

/// The keys of one controller's entry in `metrics.json`, in the order written:
/// the names of [`Metric::ALL`] then `wall_time_s`. The contract the `quadsim`
/// README documents, which the tests hold the serialised [`ControllerMetrics`]
/// to (a field added to [`Metrics`] must be added to [`Metric`], and to the
/// README, on purpose).
pub const METRICS_JSON_KEYS: [&str; Metric::ALL.len() + 1] = json_keys();

const fn json_keys() -> [&'static str; Metric::ALL.len() + 1] {
    let names = metric::names(Metric::ALL);
    let mut keys = [WALL_TIME_KEY; Metric::ALL.len() + 1];
    let mut i = 0;
    while i < names.len() {
        keys[i] = names[i];
        i += 1;
    }
    keys
}

/// The key of [`ControllerMetrics::wall_time_s`].
const WALL_TIME_KEY: &str = "wall_time_s";

/// One controller's entry in `metrics.json`: the core's [`Metrics`] (its keys, in
/// its order) followed by `wall_time_s`. Non-finite numbers (e.g. an RMSE with no
/// sample after the transient) are written as `null`, as are the `Option`s that
/// are `None`.
///
/// Read, every key is required (keys it does not know are ignored) and `null`
/// reads back as NaN, or `None` for the optional figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerMetrics {
    /// The tracking figures, as the core computed them.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Wall time of the flight, s (measured by the caller: the core reads no clock).
    #[serde(deserialize_with = "metric::number")]
    pub wall_time_s: f64,
}

impl ControllerMetrics {
    /// The core's metrics plus the wall time measured around the flight.
    pub fn new(metrics: Metrics, wall_time_s: f64) -> Self {
        Self { metrics, wall_time_s }
    }
}

/// The whole of `metrics.json`, the controllers in the order they flew.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsFile {
    /// Scenario name.
    pub scenario: String,
    /// Controller name and its metrics.
    pub controllers: Vec<(ControllerKind, ControllerMetrics)>,
}

impl MetricsFile {
    /// A file of one scenario with no controller yet.
    pub fn new(scenario: impl Into<String>) -> Self {
        Self {
            scenario: scenario.into(),
            controllers: Vec::new(),
        }
    }

    /// Adds (or replaces) the entry of `kind`, keeping the order of first insertion.
    pub fn insert(&mut self, kind: ControllerKind, entry: ControllerMetrics) {
        match self.controllers.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, e)) => *e = entry,
            None => self.controllers.push((kind, entry)),
        }
    }

    /// The entry of `kind`, if the file has one.
    pub fn get(&self, kind: ControllerKind) -> Option<&ControllerMetrics> {
        self.controllers.iter().find(|(k, _)| *k == kind).map(|(_, e)| e)
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, bools and strings into a String cannot fail.
        let mut text = serde_json::to_string_pretty(self).unwrap_or_default();
        text.push('\n');
        text
    }

    /// Parses the text of a `metrics.json`; `path` is the name errors give it.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, ReadError> {
        serde_json::from_str(text).map_err(|error| ReadError::Json {
            path: path.to_owned(),
            error,
        })
    }
}

/// Writes `file` as `metrics.json` at `path`, whole or not at all
/// ([`write_atomically`](super::atomic::write_atomically)): a `metrics.json`
/// vouches for its flight, so none is ever half written.
pub fn write_metrics(path: &Path, file: &MetricsFile) -> Result<(), WriteError> {
    super::atomic::write_atomically(path, file.to_json().as_bytes()).map_err(|e| WriteError {
        path: Some(e.path),
        error: e.error,
    })
}

/// Reads a `metrics.json`. Every documented key must be there (keys it does not
/// know are ignored); `null` reads back as NaN for the plain numbers and as `None`
/// for the optional ones.
pub fn read_metrics(path: &Path) -> Result<MetricsFile, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|error| ReadError::Io {
        path: path.to_owned(),
        error,
    })?;
    MetricsFile::from_json(&text, path)
}

struct Controllers<'a>(&'a [(ControllerKind, ControllerMetrics)]);

impl Serialize for Controllers<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (kind, metrics) in self.0 {
            map.serialize_entry(kind.as_str(), metrics)?;
        }
        map.end()
    }
}

impl Serialize for MetricsFile {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(2))?;
        map.serialize_entry("scenario", &self.scenario)?;
        map.serialize_entry("controllers", &Controllers(&self.controllers))?;
        map.end()
    }
}

impl<'de> Deserialize<'de> for MetricsFile {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Raw {
            scenario: String,
            controllers: OrderedControllers,
        }
        let raw = Raw::deserialize(deserializer)?;
        Ok(Self {
            scenario: raw.scenario,
            controllers: raw.controllers.0,
        })
    }
}

/// The `controllers` object in file order (a map type would sort it).
struct OrderedControllers(Vec<(ControllerKind, ControllerMetrics)>);

impl<'de> Deserialize<'de> for OrderedControllers {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct OrderedVisitor;
        impl<'de> Visitor<'de> for OrderedVisitor {
            type Value = OrderedControllers;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object of controller names and their metrics")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out: Vec<(ControllerKind, ControllerMetrics)> = Vec::new();
                while let Some(kind) = map.next_key::<ControllerKind>()? {
                    if out.iter().any(|(k, _)| *k == kind) {
                        return Err(serde::de::Error::custom(format!("controller `{kind}` twice")));
                    }
                    out.push((kind, map.next_value()?));
                }
                Ok(OrderedControllers(out))
            }
        }
        deserializer.deserialize_map(OrderedVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(rmse_m: f64) -> Metrics {
        Metrics {
            rmse_m,
            rmse_before_disturbance_m: Some(0.1),
            rmse_after_disturbance_m: Some(1.0 / 3.0),
            max_error_after_disturbance_m: Some(0.25),
            recovery_time_s: None,
            steady_state_error_m: 1e-17,
            max_tilt_rad: 0.2,
            saturation_fraction: 0.25,
            rotor_floor_fraction: 0.125,
            rotor_ceiling_fraction: 0.0,
            tilt_limit_fraction: 0.2,
            thrust_boost_cap_fraction: 1.0 / 3.0,
            diverged: false,
            lost_track: true,
            steps: 60_000,
        }
    }

    fn file() -> MetricsFile {
        let mut file = MetricsFile::new("paper");
        file.insert(
            ControllerKind::IntegralBackstepping,
            ControllerMetrics::new(metrics(0.0213), 5.3),
        );
        // 8.01217957360361e-219: serde_json's default float parser reads it one ulp
        // off; the `float_roundtrip` feature is what makes the round trip exact.
        file.insert(
            ControllerKind::Pid,
            ControllerMetrics::new(metrics(0.1 + 0.2), 8.01217957360361e-219),
        );
        file
    }

    #[test]
    fn metrics_json_has_exactly_the_documented_keys_and_nulls_for_missing_values() {
        let mut m = metrics(0.5);
        m.steady_state_error_m = f64::NAN;
        let mut file = MetricsFile::new("s");
        file.insert(ControllerKind::Pid, ControllerMetrics::new(m, 0.01));
        let value: serde_json::Value = serde_json::from_str(&file.to_json()).expect("valid JSON");
        let pid = &value["controllers"]["pid"];
        let keys: Vec<&str> = pid.as_object().expect("object").keys().map(String::as_str).collect();
        let mut expected = METRICS_JSON_KEYS.to_vec();
        expected.sort_unstable();
        assert_eq!(keys, expected);
        assert!(pid["recovery_time_s"].is_null());
        assert!(pid["steady_state_error_m"].is_null(), "NaN is written as null");
        assert_eq!(value["scenario"], "s");
    }

    #[test]
    fn the_keys_are_written_in_the_documented_order() {
        let text = file().to_json();
        let positions: Vec<usize> = METRICS_JSON_KEYS
            .iter()
            .map(|k| text.find(&format!("\"{k}\"")).expect("key written"))
            .collect();
        assert!(positions.windows(2).all(|w| w[0] < w[1]), "{text}");
    }

    #[test]
    fn metrics_json_reads_back_equal_and_in_order() {
        let file = file();
        let back = MetricsFile::from_json(&file.to_json(), Path::new("metrics.json")).expect("reads");
        assert_eq!(back, file);
        assert_eq!(
            back.controllers[0].0,
            ControllerKind::IntegralBackstepping,
            "file order kept"
        );
        assert_eq!(
            back.get(ControllerKind::Pid).map(|e| e.metrics.rmse_m.to_bits()),
            Some((0.1f64 + 0.2).to_bits())
        );
    }

    #[test]
    fn null_reads_back_as_nan_or_none() {
        let mut m = metrics(f64::NAN);
        m.max_tilt_rad = f64::INFINITY;
        m.rmse_after_disturbance_m = None;
        let mut file = MetricsFile::new("s");
        file.insert(ControllerKind::Backstepping, ControllerMetrics::new(m, f64::NAN));
        let back = MetricsFile::from_json(&file.to_json(), Path::new("m.json")).expect("reads");
        let e = back.get(ControllerKind::Backstepping).expect("entry");
        assert!(e.metrics.rmse_m.is_nan() && e.metrics.max_tilt_rad.is_nan() && e.wall_time_s.is_nan());
        assert_eq!(e.metrics.rmse_after_disturbance_m, None);
        assert_eq!(e.metrics.rmse_before_disturbance_m, Some(0.1));
    }

    #[test]
    fn a_missing_key_or_an_unknown_controller_is_an_error_with_its_place() {
        let text = file().to_json().replace("    \"recovery_time_s\": null,\n", "");
        let err = MetricsFile::from_json(&text, Path::new("out/metrics.json")).expect_err("key missing");
        let message = err.to_string();
        assert!(
            message.starts_with("out/metrics.json: missing field `recovery_time_s` at line "),
            "{message}"
        );

        let text = file().to_json().replace("\"pid\"", "\"lqr\"");
        let message = MetricsFile::from_json(&text, Path::new("m.json"))
            .expect_err("unknown controller")
            .to_string();
        assert!(
            message.contains("unknown variant `lqr`") && message.contains("line"),
            "{message}"
        );
    }

    #[test]
    fn write_and_read_a_file() {
        let dir = std::env::temp_dir().join(format!("quad-sim-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("metrics.json");
        write_metrics(&path, &file()).expect("writes");
        assert_eq!(read_metrics(&path).expect("reads"), file());
        let _ = std::fs::remove_dir_all(&dir);
        let err = read_metrics(&dir.join("metrics.json")).expect_err("gone");
        assert!(matches!(err, ReadError::Io { .. }), "{err}");
    }
}
