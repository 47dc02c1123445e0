//! Sweeps: many flights drawn from distributions, for statistics.
//!
//! A sweep file lists *cases* (a scenario file, a wind family with the
//! distributions of its parameters, the distributions of the controllers'
//! model errors, a number of draws) and the controllers to fly. Every draw is
//! flown by every controller (so the controllers can be compared pair by pair
//! on the same draws). Flights are numbered case by case, draw by draw,
//! controller by controller; draw `g` (counted over all cases) takes its random
//! numbers from a generator seeded by the sweep's seed and `g` only, so a
//! flight is the same whatever order, thread or machine flies it.
//!
//! Nothing here runs flights in parallel or writes files: `quadsim batch` does.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use quad_control::ControllerKind;
use quad_model::rng::Rng;
use quad_model::validate::{in_range, ParamError};
use quad_model::WindParams;

use crate::scenario::{load_gains, load_scenario, parse, read, ConfigError, ModelErrors, Scenario};

/// Most flights one sweep may have (a sweep that large is meant to be sharded).
pub const MAX_FLIGHTS: usize = 100_000_000;

/// A value to draw: a fixed number or a uniform distribution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Distribution {
    /// Always this value.
    Fixed(f64),
    /// `{uniform: [min, max]}`: uniform between the two (min <= max).
    Uniform {
        /// Bounds, in the unit of the field.
        uniform: [f64; 2],
    },
}

impl Default for Distribution {
    fn default() -> Self {
        Self::Fixed(0.0)
    }
}

impl Distribution {
    /// Draws one value. A uniform distribution takes one number from `rng`; a
    /// fixed value takes one too, so that what follows in the draw does not
    /// move when a field changes from fixed to uniform.
    pub fn draw(&self, rng: &mut Rng) -> f64 {
        let u = rng.uniform_open01();
        match *self {
            Self::Fixed(v) => v,
            Self::Uniform { uniform: [lo, hi] } => lo + (hi - lo) * u,
        }
    }

    /// The bounds of the values it gives.
    pub fn bounds(&self) -> [f64; 2] {
        match *self {
            Self::Fixed(v) => [v, v],
            Self::Uniform { uniform } => uniform,
        }
    }

    /// Checks that every value it gives is in `[min, max]`.
    pub fn validate(&self, field: &str, min: f64, max: f64) -> Result<(), ParamError> {
        let [lo, hi] = self.bounds();
        in_range(field, lo, min, max)?;
        in_range(field, hi, min, max)?;
        if lo > hi {
            return Err(ParamError::new(
                field,
                format!("[{lo}, {hi}]"),
                "uniform: [min, max] with min <= max",
            ));
        }
        Ok(())
    }
}

/// The wind model of a case and the distributions of its parameters. The wind
/// velocity is `speed (cos azimuth, sin azimuth, 0) + (0, 0, vertical)`, world
/// ENU, the direction the air moves toward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WindModelKind {
    /// Still air (the case's other distributions still apply).
    #[default]
    None,
    /// The paper's step: still air, then the velocity from `onset_s` on.
    Step,
    /// A "1 - cosine" gust of the velocity at its peak, `gust_length_s` long, from `onset_s`.
    Gust,
    /// A mean wind of the velocity plus Dryden turbulence of `intensity_mps`
    /// (horizontal; half of it vertical) from `onset_s`, its seed drawn.
    Turbulence,
}

/// A case's wind family.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct WindFamily {
    /// Which model.
    pub model: WindModelKind,
    /// Horizontal speed, m/s (step, turbulence: the lasting wind; gust: its peak).
    pub speed_mps: Distribution,
    /// Direction of the horizontal part, rad from east, counter-clockwise (ENU).
    pub azimuth_rad: Distribution,
    /// Vertical part, m/s (positive: an updraft).
    pub vertical_mps: Distribution,
    /// When the wind starts, s.
    pub onset_s: Distribution,
    /// Length of a gust, s (gust only).
    pub gust_length_s: Distribution,
    /// Standard deviation of the horizontal turbulence, m/s (turbulence only).
    pub intensity_mps: Distribution,
    /// Turbulence length scales, m (horizontal, horizontal, vertical; default
    /// the low-altitude MIL-F-8785C values of config/scenarios/turbulence.yaml).
    pub length_scale_m: Option<[f64; 3]>,
}

/// One case of a sweep, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    name: String,
    scenario: PathBuf,
    draws: usize,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    wind: WindFamily,
    #[serde(default)]
    mass_error_fraction: Distribution,
    #[serde(default)]
    inertia_error_fraction: Distribution,
}

/// A sweep file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    name: String,
    #[serde(default)]
    description: String,
    seed: u64,
    controllers: Vec<ControllerKind>,
    /// A gains file for every case instead of each scenario's own.
    #[serde(default)]
    gains_file: Option<PathBuf>,
    cases: Vec<CaseFile>,
}

/// One case, resolved: its scenario loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// Short name (a column of runs.csv).
    pub name: String,
    /// The scenario every draw starts from (its wind is replaced by the draw's).
    pub scenario: Scenario,
    /// Number of draws.
    pub draws: usize,
    /// The wind family.
    pub wind: WindFamily,
    /// Relative error of the mass the controllers assume.
    pub mass_error_fraction: Distribution,
    /// Relative error of the moments of inertia the controllers assume (one
    /// draw for all three axes, so that the triangle inequality still holds).
    pub inertia_error_fraction: Distribution,
}

/// A sweep, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Short name.
    pub name: String,
    /// One line saying what it is.
    pub description: String,
    /// Seed of every draw.
    pub seed: u64,
    /// Controllers, in the order flown and listed.
    pub controllers: Vec<ControllerKind>,
    /// Cases, in order.
    pub cases: Vec<Case>,
}

/// What one draw drew (the columns of runs.csv after the flight's place).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Draw {
    /// Horizontal wind speed, m/s.
    pub wind_speed_mps: f64,
    /// Wind azimuth, rad.
    pub wind_azimuth_rad: f64,
    /// Vertical wind, m/s.
    pub wind_vertical_mps: f64,
    /// Wind onset, s.
    pub wind_onset_s: f64,
    /// Gust length, s.
    pub gust_length_s: f64,
    /// Turbulence intensity, m/s.
    pub turbulence_intensity_mps: f64,
    /// Turbulence seed.
    pub turbulence_seed: u64,
    /// Mass error of the controllers' model.
    pub mass_error_fraction: f64,
    /// Inertia error of the controllers' model.
    pub inertia_error_fraction: f64,
}

/// Where a flight stands in its sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlightIndex {
    /// Flight number, 0-based, over the whole sweep.
    pub flight: usize,
    /// Case number.
    pub case: usize,
    /// Draw number within the case.
    pub draw: usize,
    /// Draw number over the whole sweep (the seed's input).
    pub global_draw: usize,
    /// Which controller flies it.
    pub controller: ControllerKind,
}

/// SplitMix64's output function: spreads a counter over all 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of stream `index` of a sweep seeded with `seed` (draws, bootstrap
/// resamples): a function of the two numbers only.
pub fn stream_seed(seed: u64, index: u64) -> u64 {
    mix64(mix64(seed).wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15)))
}

impl Sweep {
    /// Number of flights.
    pub fn flights(&self) -> usize {
        self.cases.iter().map(|c| c.draws).sum::<usize>() * self.controllers.len()
    }

    /// Checks the sweep: its size, each case's distributions against the
    /// ranges of the fields they feed, and that the extreme draws make valid
    /// scenarios.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.controllers.is_empty() {
            return Err(ParamError::new("controllers", "[]", "at least one controller"));
        }
        for (i, k) in self.controllers.iter().enumerate() {
            if self.controllers[..i].contains(k) {
                return Err(ParamError::new("controllers", k, "each controller once"));
            }
        }
        if self.cases.is_empty() {
            return Err(ParamError::new("cases", "[]", "at least one case"));
        }
        let flights = self.flights();
        if flights == 0 || flights > MAX_FLIGHTS {
            return Err(ParamError::new(
                "cases",
                format!("{flights} flights"),
                format!("1 to {MAX_FLIGHTS} flights"),
            ));
        }
        for (i, case) in self.cases.iter().enumerate() {
            // A column of runs.csv and a file name's part: letters, digits, `_`, `-`.
            if case.name.is_empty()
                || !case
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(ParamError::new(
                    format!("cases[{i}].name"),
                    &case.name,
                    "letters, digits, `_` and `-`",
                ));
            }
            case.validate().map_err(|e| e.within(&format!("cases[{i}]")))?;
            if self.cases[..i].iter().any(|c| c.name == case.name) {
                return Err(ParamError::new(
                    format!("cases[{i}].name"),
                    &case.name,
                    "a name no other case has",
                ));
            }
        }
        Ok(())
    }

    /// Where flight `flight` stands (`flight < self.flights()`).
    pub fn index(&self, flight: usize) -> FlightIndex {
        let per_draw = self.controllers.len();
        let global_draw = flight / per_draw;
        let mut first = 0;
        let mut case = 0;
        for (i, c) in self.cases.iter().enumerate() {
            if global_draw < first + c.draws {
                case = i;
                break;
            }
            first += c.draws;
        }
        FlightIndex {
            flight,
            case,
            draw: global_draw - first,
            global_draw,
            controller: self.controllers[flight % per_draw],
        }
    }

    /// The draw of global draw number `global_draw` of case `case`.
    pub fn draw(&self, case: usize, global_draw: usize) -> Draw {
        self.cases[case].draw(&mut Rng::from_seed(stream_seed(self.seed, global_draw as u64)))
    }

    /// The scenario flight `flight` flies, and its draw.
    pub fn flight(&self, flight: usize) -> Result<(FlightIndex, Draw, Scenario), ParamError> {
        let index = self.index(flight);
        let draw = self.draw(index.case, index.global_draw);
        let scenario = self.cases[index.case].scenario_of(&draw)?;
        Ok((index, draw, scenario))
    }

    /// A stable fingerprint of the resolved sweep (FNV-1a of its debug form):
    /// shards of one sweep carry the same one, so that merging slices of two
    /// different sweeps is refused.
    pub fn fingerprint(&self) -> String {
        let text = format!("{self:?}");
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

impl Case {
    fn validate(&self) -> Result<(), ParamError> {
        let w = &self.wind;
        w.speed_mps.validate("wind.speed_mps", 0.0, 50.0)?;
        w.azimuth_rad.validate("wind.azimuth_rad", -10.0, 10.0)?;
        w.vertical_mps.validate("wind.vertical_mps", -20.0, 20.0)?;
        w.onset_s.validate("wind.onset_s", 0.0, 1.0e6)?;
        if w.model == WindModelKind::Gust {
            w.gust_length_s.validate("wind.gust_length_s", 1e-3, 1.0e3)?;
        } else {
            w.gust_length_s.validate("wind.gust_length_s", 0.0, 1.0e3)?;
        }
        w.intensity_mps.validate("wind.intensity_mps", 0.0, 20.0)?;
        let m = ModelErrors::MAX_FRACTION;
        self.mass_error_fraction.validate("mass_error_fraction", -m, m)?;
        self.inertia_error_fraction.validate("inertia_error_fraction", -m, m)?;
        // The corners of the distributions make valid scenarios (each field is
        // checked on its own range, so the corners stand for every draw).
        let corner = |i: usize| Draw {
            wind_speed_mps: w.speed_mps.bounds()[i],
            wind_azimuth_rad: w.azimuth_rad.bounds()[i],
            wind_vertical_mps: w.vertical_mps.bounds()[i],
            wind_onset_s: w.onset_s.bounds()[i],
            gust_length_s: w.gust_length_s.bounds()[i],
            turbulence_intensity_mps: w.intensity_mps.bounds()[i],
            turbulence_seed: 0,
            mass_error_fraction: self.mass_error_fraction.bounds()[i],
            inertia_error_fraction: self.inertia_error_fraction.bounds()[i],
        };
        for i in 0..2 {
            self.scenario_of(&corner(i))?;
        }
        Ok(())
    }

    /// Draws one: the same number of random numbers whatever the model, in a
    /// fixed order.
    fn draw(&self, rng: &mut Rng) -> Draw {
        let w = &self.wind;
        Draw {
            wind_speed_mps: w.speed_mps.draw(rng),
            wind_azimuth_rad: w.azimuth_rad.draw(rng),
            wind_vertical_mps: w.vertical_mps.draw(rng),
            wind_onset_s: w.onset_s.draw(rng),
            gust_length_s: w.gust_length_s.draw(rng),
            turbulence_intensity_mps: w.intensity_mps.draw(rng),
            turbulence_seed: rng.next_u64(),
            mass_error_fraction: self.mass_error_fraction.draw(rng),
            inertia_error_fraction: self.inertia_error_fraction.draw(rng),
        }
    }

    /// The case's scenario with the draw's wind and model errors, validated.
    pub fn scenario_of(&self, draw: &Draw) -> Result<Scenario, ParamError> {
        let (s, c) = draw.wind_azimuth_rad.sin_cos();
        let velocity = [draw.wind_speed_mps * c, draw.wind_speed_mps * s, draw.wind_vertical_mps];
        let speed = velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut scenario = self.scenario.clone();
        scenario.wind = match self.wind.model {
            WindModelKind::None => WindParams::None,
            WindModelKind::Step => WindParams::Step {
                onset_s: draw.wind_onset_s,
                initial_speed_mps: 0.0,
                final_speed_mps: speed,
                // A still draw has no direction; any will do for a speed of 0.
                direction: if speed > 0.0 { velocity } else { [1.0, 0.0, 0.0] },
            },
            WindModelKind::Gust => WindParams::Gust {
                base_velocity_mps: [0.0; 3],
                onset_s: draw.wind_onset_s,
                duration_s: draw.gust_length_s,
                peak_velocity_mps: velocity,
            },
            WindModelKind::Turbulence => {
                let i = draw.turbulence_intensity_mps;
                WindParams::Turbulence {
                    mean_velocity_mps: velocity,
                    sigma_mps: [i, i, 0.5 * i],
                    length_scale_m: self.wind.length_scale_m.unwrap_or([30.0, 30.0, 10.0]),
                    onset_s: draw.wind_onset_s,
                    seed: draw.turbulence_seed,
                }
            }
        };
        let errors = ModelErrors {
            mass_error_fraction: draw.mass_error_fraction,
            inertia_error_fraction: [draw.inertia_error_fraction; 3],
            ..ModelErrors::default()
        };
        if !errors.is_zero() {
            scenario.controller_model = Some(errors.apply(scenario.controller_vehicle()));
        }
        scenario.validate()?;
        Ok(scenario)
    }
}

/// Reads a sweep file and the scenario files it names (relative to it), and
/// validates all.
pub fn load_sweep(path: &Path) -> Result<Sweep, ConfigError> {
    let text = read(path)?;
    let file: SweepFile = parse(path, &text)?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    let invalid = |error: ParamError| ConfigError::Invalid {
        path: path.to_owned(),
        error,
    };
    let gains = match &file.gains_file {
        Some(gains_file) => Some(load_gains(&base.join(gains_file))?),
        None => None,
    };
    let mut cases = Vec::with_capacity(file.cases.len());
    for (i, case) in file.cases.into_iter().enumerate() {
        let mut scenario = load_scenario(&base.join(&case.scenario))?;
        if let Some(gains) = &gains {
            scenario.gains = gains.clone();
        }
        if let Some(duration_s) = case.duration_s {
            scenario.duration_s = duration_s;
            scenario
                .validate()
                .map_err(|e| invalid(e.within(&format!("cases[{i}]"))))?;
        }
        cases.push(Case {
            name: case.name,
            scenario,
            draws: case.draws,
            wind: case.wind,
            mass_error_fraction: case.mass_error_fraction,
            inertia_error_fraction: case.inertia_error_fraction,
        });
    }
    let sweep = Sweep {
        name: file.name,
        description: file.description,
        seed: file.seed,
        controllers: file.controllers,
        cases,
    };
    sweep.validate().map_err(invalid)?;
    Ok(sweep)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(draws: [usize; 2]) -> Sweep {
        let case = |name: &str, draws| Case {
            name: name.into(),
            scenario: Scenario::paper(),
            draws,
            wind: WindFamily {
                model: WindModelKind::Turbulence,
                speed_mps: Distribution::Uniform { uniform: [0.0, 8.0] },
                azimuth_rad: Distribution::Uniform {
                    uniform: [0.0, std::f64::consts::TAU],
                },
                intensity_mps: Distribution::Fixed(1.0),
                onset_s: Distribution::Fixed(10.0),
                ..WindFamily::default()
            },
            mass_error_fraction: Distribution::Uniform { uniform: [-0.2, 0.2] },
            inertia_error_fraction: Distribution::Fixed(0.0),
        };
        Sweep {
            name: "t".into(),
            description: String::new(),
            seed: 7,
            controllers: vec![ControllerKind::Pid, ControllerKind::Backstepping],
            cases: vec![case("a", draws[0]), case("b", draws[1])],
        }
    }

    #[test]
    fn flights_are_numbered_case_draw_controller() {
        let s = sweep([2, 3]);
        assert_eq!(s.flights(), 10);
        let at = |f| {
            let i = s.index(f);
            (i.case, i.draw, i.global_draw, i.controller)
        };
        assert_eq!(at(0), (0, 0, 0, ControllerKind::Pid));
        assert_eq!(at(1), (0, 0, 0, ControllerKind::Backstepping));
        assert_eq!(at(3), (0, 1, 1, ControllerKind::Backstepping));
        assert_eq!(at(4), (1, 0, 2, ControllerKind::Pid));
        assert_eq!(at(9), (1, 2, 4, ControllerKind::Backstepping));
    }

    #[test]
    fn every_controller_of_a_draw_flies_the_same_draw_and_draws_differ() {
        let s = sweep([4, 4]);
        let (_, a, sa) = s.flight(6).expect("valid");
        let (_, b, sb) = s.flight(7).expect("valid");
        assert_eq!(a, b);
        assert_eq!(sa, sb);
        let (_, c, _) = s.flight(8).expect("valid");
        assert_ne!(a, c);
        assert!(a.mass_error_fraction.abs() <= 0.2);
        assert_eq!(sa.controller_vehicle().mass_kg, 2.0 * (1.0 + a.mass_error_fraction));
    }

    #[test]
    fn a_draw_depends_on_the_seed_and_its_number_only() {
        let s = sweep([4, 4]);
        let mut other = sweep([10, 1]);
        // Draw 5 is in case b of the first sweep, in case a of the other: the
        // same random numbers (the two cases' families are equal here).
        assert_eq!(s.draw(1, 5), other.draw(0, 5));
        other.seed = 8;
        assert_ne!(s.draw(1, 5), other.draw(0, 5));
    }

    #[test]
    fn distributions_out_of_the_fields_range_are_refused_naming_the_field() {
        let mut s = sweep([1, 1]);
        s.cases[1].mass_error_fraction = Distribution::Uniform { uniform: [-0.2, 1.5] };
        let e = s.validate().expect_err("mass error too large");
        assert_eq!(e.field, "cases[1].mass_error_fraction");
        let mut s = sweep([1, 1]);
        s.cases[0].wind.speed_mps = Distribution::Uniform { uniform: [5.0, 1.0] };
        assert_eq!(s.validate().expect_err("reversed").field, "cases[0].wind.speed_mps");
        let mut s = sweep([1, 1]);
        s.controllers.push(ControllerKind::Pid);
        assert_eq!(s.validate().expect_err("twice").field, "controllers");
        let mut s = sweep([1, 1]);
        s.cases[0].name = "a,b".into();
        assert_eq!(s.validate().expect_err("comma").field, "cases[0].name");
        assert!(sweep([1, 1]).validate().is_ok());
    }
}
