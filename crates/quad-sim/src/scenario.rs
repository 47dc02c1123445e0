//! Scenarios and the YAML files they come from.
//!
//! Vehicle and gain files use the ROS 2 parameter layout
//! (`node_name: ros__parameters: {...}`, `/**` for any node), so the same files
//! configure `quadsim` and, later, the ROS 2 nodes. A scenario file is plain YAML
//! that names its vehicle and gains files by paths relative to itself.

use std::path::{Path, PathBuf};

use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

use quad_control::{ControllerGains, TrajectoryParams};
use quad_model::validate::{all_in_range, in_range, in_range_open_min, ParamError};
use quad_model::{VehicleParams, WindParams};
use ros2_common::ParamFileError;

/// Why a resolved scenario could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ResolvedScenarioError {
    /// Not a resolved scenario.
    #[error("{source_name}: not a resolved scenario: {message}")]
    Parse {
        /// Where the text came from.
        source_name: String,
        /// What serde said.
        message: String,
    },
    /// A scenario, but not a valid one.
    #[error("{source_name}: invalid scenario: {error}")]
    Invalid {
        /// Where the text came from.
        source_name: String,
        /// What is wrong.
        error: ParamError,
    },
}

/// How the metrics are computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsParams {
    /// Initial transient left out of every RMSE, s. Default 5.
    pub transient_s: f64,
    /// Band the position error must stay inside for the vehicle to count as
    /// recovered after the disturbance onset, m. Default 0.1.
    pub recovery_band_m: f64,
    /// Window at the end of the run over which the steady-state error is averaged, s. Default 5.
    pub steady_state_window_s: f64,
    /// Position error past which the run counts as diverged and stops, m. Default 10.
    pub divergence_error_m: f64,
    /// Position error above which, held for `lost_track_time_s` after the
    /// transient, the flight has lost the reference (`lost_track`), m. Default 1.
    pub lost_track_error_m: f64,
    /// How long the error must stay above `lost_track_error_m`, without a break,
    /// for the verdict, s. Default 5.
    pub lost_track_time_s: f64,
}

impl Default for MetricsParams {
    fn default() -> Self {
        Self {
            transient_s: 5.0,
            recovery_band_m: 0.1,
            steady_state_window_s: 5.0,
            divergence_error_m: 10.0,
            lost_track_error_m: 1.0,
            lost_track_time_s: 5.0,
        }
    }
}

impl MetricsParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("transient_s", self.transient_s, 0.0, 1.0e6)?;
        in_range_open_min("recovery_band_m", self.recovery_band_m, 0.0, 1.0e3)?;
        in_range_open_min("steady_state_window_s", self.steady_state_window_s, 0.0, 1.0e6)?;
        in_range_open_min("divergence_error_m", self.divergence_error_m, 0.0, 1.0e6)?;
        in_range_open_min("lost_track_error_m", self.lost_track_error_m, 0.0, 1.0e6)?;
        in_range_open_min("lost_track_time_s", self.lost_track_time_s, 0.0, 1.0e6)
    }
}

/// How the controllers' model of the vehicle differs from the simulated one:
/// relative errors, `controller value = base value * (1 + error)`, where the base
/// is the scenario's `controller_model.vehicle_file` if given, else the plant's
/// vehicle. Every error defaults to 0.
///
/// Drag is always unknown to the controllers: none of the laws has a drag
/// model (docs/controllers.md), so there is no drag field to get wrong.
/// Likewise the motor time constant, which no law uses.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelErrors {
    /// Relative error of the mass the controllers assume.
    pub mass_error_fraction: f64,
    /// Relative error of each principal moment of inertia.
    pub inertia_error_fraction: [f64; 3],
    /// Relative error of the arm length (the mixer's moment arms).
    pub arm_length_error_fraction: f64,
    /// Relative error of the rotor yaw moment per newton of thrust (the mixer's yaw row).
    pub yaw_moment_per_thrust_error_fraction: f64,
    /// Relative error of the rotor thrust limit (where the mixer believes the ceiling is).
    pub rotor_max_thrust_error_fraction: f64,
}

impl ModelErrors {
    /// Largest relative error in either direction: -0.9 keeps every value positive.
    pub const MAX_FRACTION: f64 = 0.9;

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        let m = Self::MAX_FRACTION;
        in_range("mass_error_fraction", self.mass_error_fraction, -m, m)?;
        all_in_range("inertia_error_fraction", &self.inertia_error_fraction, -m, m)?;
        in_range("arm_length_error_fraction", self.arm_length_error_fraction, -m, m)?;
        in_range(
            "yaw_moment_per_thrust_error_fraction",
            self.yaw_moment_per_thrust_error_fraction,
            -m,
            m,
        )?;
        in_range(
            "rotor_max_thrust_error_fraction",
            self.rotor_max_thrust_error_fraction,
            -m,
            m,
        )
    }

    /// True when every error is zero.
    pub fn is_zero(&self) -> bool {
        *self == Self::default()
    }

    /// `base` with these errors applied.
    pub fn apply(&self, base: &VehicleParams) -> VehicleParams {
        let scale = |v: f64, e: f64| v * (1.0 + e);
        let mut v = base.clone();
        v.mass_kg = scale(base.mass_kg, self.mass_error_fraction);
        for (i, e) in self.inertia_error_fraction.iter().enumerate() {
            v.inertia_kg_m2[i] = scale(base.inertia_kg_m2[i], *e);
        }
        v.arm_length_m = scale(base.arm_length_m, self.arm_length_error_fraction);
        v.yaw_moment_per_thrust_m = scale(base.yaw_moment_per_thrust_m, self.yaw_moment_per_thrust_error_fraction);
        v.rotor_max_thrust_n = scale(base.rotor_max_thrust_n, self.rotor_max_thrust_error_fraction);
        v
    }
}

/// The `controller_model` section of a scenario file: an optional vehicle file
/// for the controllers' nominal model and the [`ModelErrors`] on it.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ControllerModelFile {
    vehicle_file: Option<PathBuf>,
    mass_error_fraction: f64,
    inertia_error_fraction: [f64; 3],
    arm_length_error_fraction: f64,
    yaw_moment_per_thrust_error_fraction: f64,
    rotor_max_thrust_error_fraction: f64,
}

impl ControllerModelFile {
    fn errors(&self) -> ModelErrors {
        ModelErrors {
            mass_error_fraction: self.mass_error_fraction,
            inertia_error_fraction: self.inertia_error_fraction,
            arm_length_error_fraction: self.arm_length_error_fraction,
            yaw_moment_per_thrust_error_fraction: self.yaw_moment_per_thrust_error_fraction,
            rotor_max_thrust_error_fraction: self.rotor_max_thrust_error_fraction,
        }
    }
}

/// Everything a closed-loop run needs, fully resolved.
///
/// Serialisable as a whole (vehicle and gains included, not the files they came
/// from): the plant publishes the scenario it flies this way on `scenario`, and a
/// recording carries it, so a flight can be re-flown from its recording alone
/// (`quadsim replay`). Read back with [`Scenario::from_resolved_json`], which
/// validates it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. `paper`.
    pub name: String,
    /// One line saying what the scenario is.
    pub description: String,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Fixed step of the physics (and of the controller unless `control_rate_hz`), s.
    pub dt_s: f64,
    /// Rate of the controller, Hz, when it is slower than the physics: the
    /// controller runs every `1 / (control_rate_hz dt_s)` steps (a whole number)
    /// and its command is held in between (zero-order hold), as a flight stack's
    /// control loop drives real motors. `None`: every step.
    pub control_rate_hz: Option<f64>,
    /// The simulated vehicle.
    pub vehicle: VehicleParams,
    /// The vehicle the controllers believe they fly (their nominal model);
    /// `None`: exactly the simulated one. See [`Scenario::controller_vehicle`].
    pub controller_model: Option<VehicleParams>,
    /// Controller gains.
    pub gains: ControllerGains,
    /// The reference.
    pub trajectory: TrajectoryParams,
    /// The disturbance.
    pub wind: WindParams,
    /// Start position relative to the trajectory's start, m (world ENU).
    pub initial_offset_m: [f64; 3],
    /// Heading the vehicle starts at, rad (ENU, from east counter-clockwise);
    /// `None`: the trajectory's heading at t = 0.
    pub initial_yaw_rad: Option<f64>,
    /// Metric settings.
    pub metrics: MetricsParams,
}

impl Scenario {
    /// Reads a resolved scenario (as serialised with serde, e.g. JSON from the
    /// plant's `scenario` topic) and validates it; `source` names where it came
    /// from in the error.
    pub fn from_resolved_json(text: &str, source: &str) -> Result<Self, ResolvedScenarioError> {
        let scenario: Self = serde_json::from_str(text).map_err(|e| ResolvedScenarioError::Parse {
            source_name: source.to_owned(),
            message: e.to_string(),
        })?;
        scenario.validate().map_err(|error| ResolvedScenarioError::Invalid {
            source_name: source.to_owned(),
            error,
        })?;
        Ok(scenario)
    }

    /// The paper's experiment with the project's defaults: the F450 of Table 1, the
    /// spiral, wind stepping from 0 to 6 m/s along +x at 25 s, 60 s at 1 kHz.
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            description: "Spiral, wind step 0 -> 6 m/s along +x at 25 s, 60 s at 1 kHz".into(),
            duration_s: 60.0,
            dt_s: 0.001,
            control_rate_hz: None,
            vehicle: VehicleParams::default(),
            controller_model: None,
            gains: ControllerGains::default(),
            trajectory: TrajectoryParams::paper_spiral(),
            wind: WindParams::Step {
                onset_s: 25.0,
                initial_speed_mps: 0.0,
                final_speed_mps: 6.0,
                direction: [1.0, 0.0, 0.0],
            },
            initial_offset_m: [0.0; 3],
            initial_yaw_rad: None,
            metrics: MetricsParams::default(),
        }
    }

    /// The vehicle the controllers are built for: `controller_model`, or the
    /// simulated vehicle when the controllers know it exactly.
    pub fn controller_vehicle(&self) -> &VehicleParams {
        self.controller_model.as_ref().unwrap_or(&self.vehicle)
    }

    /// Physics steps per control update (1 without `control_rate_hz`;
    /// `validate` refuses a rate that is not a whole number of steps).
    pub fn control_hold_steps(&self) -> usize {
        self.control_rate_hz
            .map_or(1, |hz| (1.0 / (hz * self.dt_s)).round().max(1.0) as usize)
    }

    /// Checks every part, naming the field with its section.
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range_open_min("dt_s", self.dt_s, 0.0, 0.1)?;
        in_range_open_min("duration_s", self.duration_s, 0.0, 1.0e5)?;
        let steps = self.duration_s / self.dt_s;
        if steps > 1.0e8 {
            return Err(ParamError::new(
                "duration_s",
                self.duration_s,
                format!("at most {} s at dt_s = {} (10^8 steps)", 1.0e8 * self.dt_s, self.dt_s),
            ));
        }
        // The loop flies whole steps: a run shorter than one would fly none (and
        // "succeed" with no figures), one between two whole numbers would be
        // rounded without a word. The tolerance is rounding in the division
        // (60 s / 0.001 s is 60000.000000000004).
        let whole = steps.round();
        if whole < 1.0 {
            return Err(ParamError::new(
                "duration_s",
                self.duration_s,
                format!("at least one step of dt_s = {} s", self.dt_s),
            ));
        }
        if (steps - whole).abs() > 1e-6 {
            return Err(ParamError::new(
                "duration_s",
                self.duration_s,
                format!(
                    "a whole number of steps of dt_s = {} s (it is {} steps; {} or {} s would do)",
                    self.dt_s,
                    (steps * 1e6).round() / 1e6,
                    steps.floor().max(1.0) * self.dt_s,
                    steps.ceil() * self.dt_s
                ),
            ));
        }
        if let Some(hz) = self.control_rate_hz {
            let max_hz = 1.0 / self.dt_s;
            in_range_open_min("control_rate_hz", hz, 0.0, max_hz * (1.0 + 1e-9))?;
            let hold = 1.0 / (hz * self.dt_s);
            if (hold - hold.round()).abs() > 1e-6 * hold.round() {
                return Err(ParamError::new(
                    "control_rate_hz",
                    hz,
                    format!(
                        "a whole number of physics steps of dt_s = {} s per update (it is {} steps; {} or {} Hz would do)",
                        self.dt_s,
                        (hold * 1e6).round() / 1e6,
                        max_hz / hold.floor().max(1.0),
                        max_hz / hold.ceil()
                    ),
                ));
            }
        }
        self.vehicle.validate().map_err(|e| e.within("vehicle"))?;
        if let Some(model) = &self.controller_model {
            model.validate().map_err(|e| e.within("controller_model"))?;
        }
        self.gains.validate().map_err(|e| e.within("gains"))?;
        self.trajectory.validate().map_err(|e| e.within("trajectory"))?;
        self.wind.validate().map_err(|e| e.within("wind"))?;
        all_in_range("initial_offset_m", &self.initial_offset_m, -1.0e3, 1.0e3)?;
        if let Some(yaw) = self.initial_yaw_rad {
            in_range("initial_yaw_rad", yaw, -10.0, 10.0)?;
        }
        self.metrics.validate().map_err(|e| e.within("metrics"))
    }

    /// Number of fixed steps in the run (`validate` refuses a duration that is
    /// not a whole number of them).
    pub fn steps(&self) -> usize {
        (self.duration_s / self.dt_s).round() as usize
    }
}

/// A scenario file as written (paths not yet resolved).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    vehicle_file: PathBuf,
    gains_file: PathBuf,
    duration_s: f64,
    dt_s: f64,
    #[serde(default)]
    control_rate_hz: Option<f64>,
    #[serde(default)]
    controller_model: Option<ControllerModelFile>,
    trajectory: TrajectoryParams,
    #[serde(default)]
    wind: WindParams,
    #[serde(default)]
    initial_offset_m: [f64; 3],
    #[serde(default)]
    initial_yaw_rad: Option<f64>,
    #[serde(default)]
    metrics: MetricsParams,
}

/// Why a configuration file could not be used.
///
/// Each variant says its cause in its message and carries no `source()`, so that
/// a chain printed with anyhow's `{:#}` says it once (`File` is transparent: its
/// message is the reader's, whose error has no source either).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read (missing, a directory, not a regular file,
    /// unreadable), its YAML does not parse or does not have the expected shape
    /// (unknown key, wrong type; line and column when the parser knows them), or a
    /// parameter file has no parameters for us: the one reader's error, for the
    /// scenario and sweep files as for the parameter files.
    #[error(transparent)]
    File(#[from] ParamFileError),
    /// A value is out of range.
    #[error("{path}: {error}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Field, value and allowed range.
        error: ParamError,
    },
}

/// Reads a configuration file: only a regular file (a FIFO or a device would
/// block or never end), of at most `ros2_common::MAX_FILE_BYTES`, as the
/// parameter files are read.
pub(crate) fn read(path: &Path) -> Result<String, ConfigError> {
    ros2_common::read_text_file(path).map_err(|reason| {
        ConfigError::File(ParamFileError::Io {
            path: path.to_owned(),
            reason,
        })
    })
}

/// The sections of a scenario file that are tagged enums (`type:`, `model:`).
/// serde reads them through a buffer, so the parser's errors inside them carry
/// no place in the file (it reports 1:1); [`locate_nested_key`] finds it.
const TAGGED_SECTIONS: [&str; 3] = ["trajectory", "wind", "controller_model"];

pub(crate) fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    serde_yaml_ng::from_str(text).map_err(|e| {
        let mut location = e.location().map(|l| (l.line(), l.column()));
        let mut message = e.to_string();
        // serde_yaml_ng appends " at line L column C" to messages it has a place for.
        if let Some(at) = message.find(" at line ") {
            message.truncate(at);
        }
        if location.is_none_or(|l| l == (1, 1)) {
            if let Some(key) = unknown_field(&message) {
                if let Some((section, place)) = TAGGED_SECTIONS
                    .iter()
                    .find_map(|section| locate_nested_key(text, section, key).map(|p| (section, p)))
                {
                    location = Some(place);
                    message = format!("{section}: {message}");
                }
            }
        }
        ConfigError::File(ParamFileError::Parse {
            path: path.to_owned(),
            location,
            message,
        })
    })
}

/// The key of serde's "unknown field `key`, expected ..." message.
fn unknown_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("unknown field `")?;
    rest.split_once('`').map(|(key, _)| key)
}

/// Line and column (1-based) of `key` inside the top-level mapping `section` of
/// the YAML document `text`, found by walking the document with the parser (so
/// flow and block style, comments and quoting are the parser's business) and
/// stopping with an error at that key, which the parser locates.
fn locate_nested_key(text: &str, section: &str, key: &str) -> Option<(usize, usize)> {
    const FOUND: &str = "quad-sim: the key is here";

    /// The mapping at the end of `path` (top-level key first), walked to.
    struct Walk<'a> {
        path: &'a [&'a str],
    }
    impl<'de> DeserializeSeed<'de> for Walk<'_> {
        type Value = ();
        fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            deserializer.deserialize_map(self)
        }
    }
    impl<'de> Visitor<'de> for Walk<'_> {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a mapping")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            match self.path {
                // The error is raised while the parser stands on the key itself,
                // so that it is the key's place that the error carries.
                [key] => {
                    while map.next_key_seed(Key { key })?.is_some() {
                        map.next_value::<IgnoredAny>()?;
                    }
                }
                [section, rest @ ..] => {
                    while let Some(name) = map.next_key::<String>()? {
                        if name == *section {
                            map.next_value_seed(Walk { path: rest })?;
                        } else {
                            map.next_value::<IgnoredAny>()?;
                        }
                    }
                }
                [] => {}
            }
            Ok(())
        }
    }
    struct Key<'a> {
        key: &'a str,
    }
    impl<'de> DeserializeSeed<'de> for Key<'_> {
        type Value = ();
        fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
            deserializer.deserialize_str(self)
        }
    }
    impl<'de> Visitor<'de> for Key<'_> {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a key")
        }
        fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<(), E> {
            if name == self.key {
                Err(E::custom(FOUND))
            } else {
                Ok(())
            }
        }
    }

    let error = Walk { path: &[section, key] }
        .deserialize(serde_yaml_ng::Deserializer::from_str(text))
        .err()?;
    // serde_yaml_ng prefixes the path of the section ("trajectory: ").
    if !error.to_string().contains(FOUND) {
        return None;
    }
    error.location().map(|l| (l.line(), l.column()))
}

/// Reads a ROS 2 parameter file and returns the parameters of the node `node`
/// in the root namespace, read with the rules the ROS 2 nodes use for their
/// `--params-file`s (`ros2_common`: every entry that applies, `/**` included,
/// merged in file order).
pub fn load_ros_parameters<S: DeserializeOwned>(path: &Path, node: &str) -> Result<S, ConfigError> {
    let file = ros2_common::ParamFile::read(path)?;
    Ok(file.typed_for(&ros2_common::fully_qualified_name("/", node))?)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleSection {
    vehicle: VehicleParams,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainsSection {
    gains: ControllerGains,
}

/// Reads and validates a vehicle file (`/**: ros__parameters: vehicle: {...}`).
pub fn load_vehicle(path: &Path) -> Result<VehicleParams, ConfigError> {
    let section: VehicleSection = load_ros_parameters(path, "plant")?;
    section.vehicle.validate().map_err(|e| ConfigError::Invalid {
        path: path.to_owned(),
        error: e.within("vehicle"),
    })?;
    Ok(section.vehicle)
}

/// Reads and validates a gains file (`/**: ros__parameters: gains: {...}`).
pub fn load_gains(path: &Path) -> Result<ControllerGains, ConfigError> {
    let section: GainsSection = load_ros_parameters(path, "controller")?;
    section.gains.validate().map_err(|e| ConfigError::Invalid {
        path: path.to_owned(),
        error: e.within("gains"),
    })?;
    Ok(section.gains)
}

/// Reads a scenario file and the vehicle and gains files it names, and validates all.
pub fn load_scenario(path: &Path) -> Result<Scenario, ConfigError> {
    let text = read(path)?;
    let file: ScenarioFile = parse(path, &text)?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    let vehicle = load_vehicle(&base.join(&file.vehicle_file))?;
    let controller_model = match file.controller_model {
        None => None,
        Some(model) => {
            let errors = model.errors();
            errors.validate().map_err(|error| ConfigError::Invalid {
                path: path.to_owned(),
                error: error.within("controller_model"),
            })?;
            let nominal = match &model.vehicle_file {
                Some(file) => load_vehicle(&base.join(file))?,
                None => vehicle.clone(),
            };
            Some(errors.apply(&nominal))
        }
    };
    let scenario = Scenario {
        name: file.name,
        description: file.description,
        duration_s: file.duration_s,
        dt_s: file.dt_s,
        control_rate_hz: file.control_rate_hz,
        vehicle,
        controller_model,
        gains: load_gains(&base.join(&file.gains_file))?,
        trajectory: file.trajectory,
        wind: file.wind,
        initial_offset_m: file.initial_offset_m,
        initial_yaw_rad: file.initial_yaw_rad,
        metrics: file.metrics,
    };
    scenario.validate().map_err(|error| ConfigError::Invalid {
        path: path.to_owned(),
        error,
    })?;
    Ok(scenario)
}
