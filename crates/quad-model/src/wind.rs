//! Wind models. Wind is an air velocity in the world frame (ENU); it reaches the
//! vehicle only through drag on the air-relative velocity ([`crate::params::DragParams`]),
//! as it does in reality.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::validate::{all_in_range, all_in_range_open_min, in_range, in_range_open_min, ParamError};

/// Anything that gives the wind velocity over a simulation step.
pub trait WindModel {
    /// Wind velocity (world ENU, m/s) held over the step `[t_s, t_s + dt_s)`.
    /// Called once per step, in time order; stochastic models advance their state here.
    fn velocity_mps(&mut self, t_s: f64, dt_s: f64) -> Vector3<f64>;
    /// When the disturbance starts, s, if it has a start (metrics split there).
    fn onset_s(&self) -> Option<f64>;
    /// Back to the initial state (same seed, same sequence again).
    fn reset(&mut self);
}

/// Wind configuration, tagged by `model` in YAML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum WindParams {
    /// Still air.
    #[default]
    None,
    /// The same velocity at all times.
    Constant {
        /// Wind velocity, world ENU, m/s.
        velocity_mps: [f64; 3],
    },
    /// The paper's disturbance: a Simulink Step block on wind speed, from
    /// `initial_speed_mps` to `final_speed_mps` at `onset_s` (paper: 0 to 6 m/s at 25 s).
    Step {
        /// Time of the step, s.
        onset_s: f64,
        /// Speed before the step, m/s.
        initial_speed_mps: f64,
        /// Speed after the step, m/s.
        final_speed_mps: f64,
        /// Direction the air moves toward, world ENU (normalised here). The paper
        /// gives none; the scenario files choose +x (east).
        direction: [f64; 3],
    },
    /// A "1 - cosine" discrete gust (MIL-F-8785C shape) on top of a steady wind.
    Gust {
        /// Steady wind, world ENU, m/s.
        base_velocity_mps: [f64; 3],
        /// Start of the gust, s.
        onset_s: f64,
        /// Length of the gust, s.
        duration_s: f64,
        /// Gust velocity at its peak (half-way), world ENU, m/s.
        peak_velocity_mps: [f64; 3],
    },
    /// Steady wind plus seeded turbulence, starting at `onset_s`. Each axis is a
    /// first-order Gauss-Markov process: the Dryden longitudinal spectrum
    /// `sigma^2 * 2L/(pi V) / (1 + (L w / V)^2)`, used for all three axes, with the
    /// correlation time `L / V` and V the mean wind speed (at least 1 m/s, Taylor's
    /// frozen turbulence). Discretised exactly, so its statistics do not depend on dt.
    Turbulence {
        /// Mean wind, world ENU, m/s.
        mean_velocity_mps: [f64; 3],
        /// Standard deviation of the turbulence per axis, m/s.
        sigma_mps: [f64; 3],
        /// Turbulence length scale per axis, m (MIL-F-8785C at low altitude: tens of metres).
        length_scale_m: [f64; 3],
        /// Time at which mean wind and turbulence start, s.
        onset_s: f64,
        /// Seed: the same seed gives the same wind, bit for bit.
        seed: u64,
    },
}

impl WindParams {
    /// Checks ranges; `field` paths are relative to the wind section.
    pub fn validate(&self) -> Result<(), ParamError> {
        const MAX_WIND: f64 = 100.0;
        match self {
            Self::None => Ok(()),
            Self::Constant { velocity_mps } => all_in_range("velocity_mps", velocity_mps, -MAX_WIND, MAX_WIND),
            Self::Step {
                onset_s,
                initial_speed_mps,
                final_speed_mps,
                direction,
            } => {
                in_range("onset_s", *onset_s, 0.0, 1.0e6)?;
                in_range("initial_speed_mps", *initial_speed_mps, 0.0, MAX_WIND)?;
                in_range("final_speed_mps", *final_speed_mps, 0.0, MAX_WIND)?;
                all_in_range("direction", direction, -1.0e3, 1.0e3)?;
                let norm = Vector3::from(*direction).norm();
                if norm < 1e-9 {
                    return Err(ParamError::new(
                        "direction",
                        format!("{direction:?}"),
                        "a non-zero vector",
                    ));
                }
                Ok(())
            }
            Self::Gust {
                base_velocity_mps,
                onset_s,
                duration_s,
                peak_velocity_mps,
            } => {
                all_in_range("base_velocity_mps", base_velocity_mps, -MAX_WIND, MAX_WIND)?;
                in_range("onset_s", *onset_s, 0.0, 1.0e6)?;
                in_range_open_min("duration_s", *duration_s, 0.0, 1.0e6)?;
                all_in_range("peak_velocity_mps", peak_velocity_mps, -MAX_WIND, MAX_WIND)
            }
            Self::Turbulence {
                mean_velocity_mps,
                sigma_mps,
                length_scale_m,
                onset_s,
                seed: _,
            } => {
                all_in_range("mean_velocity_mps", mean_velocity_mps, -MAX_WIND, MAX_WIND)?;
                all_in_range("sigma_mps", sigma_mps, 0.0, 20.0)?;
                all_in_range_open_min("length_scale_m", length_scale_m, 0.0, 1.0e4)?;
                in_range("onset_s", *onset_s, 0.0, 1.0e6)
            }
        }
    }
}

/// A wind model built from [`WindParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct Wind {
    params: WindParams,
    /// Turbulence only: generator and the current Gauss-Markov state per axis.
    rng: Option<Rng>,
    turbulence_mps: Vector3<f64>,
}

impl Wind {
    /// Builds the model; call [`WindParams::validate`] first for user input.
    pub fn new(params: WindParams) -> Self {
        let rng = match &params {
            WindParams::Turbulence { seed, .. } => Some(Rng::from_seed(*seed)),
            _ => None,
        };
        let mut wind = Self {
            params,
            rng,
            turbulence_mps: Vector3::zeros(),
        };
        wind.reset();
        wind
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &WindParams {
        &self.params
    }
}

/// A borrowed wind model is a wind model: loops that are handed one
/// (`quad_sim::run_loop`) step it in place.
impl<W: WindModel + ?Sized> WindModel for &mut W {
    fn velocity_mps(&mut self, t_s: f64, dt_s: f64) -> Vector3<f64> {
        (**self).velocity_mps(t_s, dt_s)
    }
    fn onset_s(&self) -> Option<f64> {
        (**self).onset_s()
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}

impl WindModel for Wind {
    fn velocity_mps(&mut self, t_s: f64, dt_s: f64) -> Vector3<f64> {
        match &self.params {
            WindParams::None => Vector3::zeros(),
            WindParams::Constant { velocity_mps } => Vector3::from(*velocity_mps),
            WindParams::Step {
                onset_s,
                initial_speed_mps,
                final_speed_mps,
                direction,
            } => {
                let speed = if t_s >= *onset_s {
                    *final_speed_mps
                } else {
                    *initial_speed_mps
                };
                Vector3::from(*direction).normalize() * speed
            }
            WindParams::Gust {
                base_velocity_mps,
                onset_s,
                duration_s,
                peak_velocity_mps,
            } => {
                let base = Vector3::from(*base_velocity_mps);
                let elapsed = t_s - onset_s;
                if (0.0..=*duration_s).contains(&elapsed) {
                    let shape = 0.5 * (1.0 - (std::f64::consts::TAU * elapsed / duration_s).cos());
                    base + Vector3::from(*peak_velocity_mps) * shape
                } else {
                    base
                }
            }
            WindParams::Turbulence {
                mean_velocity_mps,
                sigma_mps,
                length_scale_m,
                onset_s,
                ..
            } => {
                if t_s < *onset_s {
                    return Vector3::zeros();
                }
                let mean = Vector3::from(*mean_velocity_mps);
                let airspeed = mean.norm().max(1.0);
                if let Some(rng) = self.rng.as_mut() {
                    for axis in 0..3 {
                        // Exact discretisation of dx = -x/T dt + sigma sqrt(2/T) dW.
                        let decay = (-dt_s * airspeed / length_scale_m[axis]).exp();
                        let kick = sigma_mps[axis] * (1.0 - decay * decay).sqrt();
                        self.turbulence_mps[axis] = decay * self.turbulence_mps[axis] + kick * rng.standard_normal();
                    }
                }
                mean + self.turbulence_mps
            }
        }
    }

    fn onset_s(&self) -> Option<f64> {
        match &self.params {
            WindParams::None => None,
            WindParams::Constant { .. } => Some(0.0),
            WindParams::Step { onset_s, .. }
            | WindParams::Gust { onset_s, .. }
            | WindParams::Turbulence { onset_s, .. } => Some(*onset_s),
        }
    }

    fn reset(&mut self) {
        if let WindParams::Turbulence { seed, sigma_mps, .. } = &self.params {
            let mut rng = Rng::from_seed(*seed);
            // Start in the stationary distribution, so there is no warm-up transient.
            self.turbulence_mps = Vector3::new(
                sigma_mps[0] * rng.standard_normal(),
                sigma_mps[1] * rng.standard_normal(),
                sigma_mps[2] * rng.standard_normal(),
            );
            self.rng = Some(rng);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turbulence(seed: u64) -> Wind {
        Wind::new(WindParams::Turbulence {
            mean_velocity_mps: [3.0, 0.0, 0.0],
            sigma_mps: [1.0, 1.0, 0.5],
            length_scale_m: [30.0, 30.0, 10.0],
            onset_s: 0.0,
            seed,
        })
    }

    #[test]
    fn step_wind_switches_at_onset_in_the_given_direction() {
        let mut wind = Wind::new(WindParams::Step {
            onset_s: 25.0,
            initial_speed_mps: 0.0,
            final_speed_mps: 6.0,
            direction: [0.0, 2.0, 0.0],
        });
        assert_eq!(wind.velocity_mps(24.999, 0.001), Vector3::zeros());
        assert_eq!(wind.velocity_mps(25.0, 0.001), Vector3::new(0.0, 6.0, 0.0));
        assert_eq!(wind.onset_s(), Some(25.0));
    }

    #[test]
    fn gust_peaks_half_way_and_vanishes_after() {
        let mut wind = Wind::new(WindParams::Gust {
            base_velocity_mps: [0.0; 3],
            onset_s: 10.0,
            duration_s: 2.0,
            peak_velocity_mps: [4.0, 0.0, 0.0],
        });
        assert!((wind.velocity_mps(11.0, 0.01).x - 4.0).abs() < 1e-12);
        assert_eq!(wind.velocity_mps(12.5, 0.01), Vector3::zeros());
    }

    #[test]
    fn turbulence_is_bit_identical_for_a_seed_and_reset() {
        let mut a = turbulence(3);
        let mut b = turbulence(3);
        let xs: Vec<_> = (0..1000).map(|k| a.velocity_mps(k as f64 * 1e-3, 1e-3)).collect();
        let ys: Vec<_> = (0..1000).map(|k| b.velocity_mps(k as f64 * 1e-3, 1e-3)).collect();
        assert_eq!(xs, ys);
        a.reset();
        let zs: Vec<_> = (0..1000).map(|k| a.velocity_mps(k as f64 * 1e-3, 1e-3)).collect();
        assert_eq!(xs, zs);
        let mut c = turbulence(4);
        assert_ne!(c.velocity_mps(0.0, 1e-3), xs[0]);
    }

    #[test]
    fn turbulence_has_the_stated_mean_and_sigma() {
        let mut wind = turbulence(11);
        let dt = 0.01;
        let n = 400_000;
        let samples: Vec<f64> = (0..n).map(|k| wind.velocity_mps(k as f64 * dt, dt).x).collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let sd = (samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        // The correlation time is 10 s, so 4000 s holds about 400 independent samples.
        assert!((mean - 3.0).abs() < 0.2, "mean {mean}");
        assert!((sd - 1.0).abs() < 0.15, "sigma {sd}");
    }

    #[test]
    fn zero_direction_is_refused() {
        let params = WindParams::Step {
            onset_s: 1.0,
            initial_speed_mps: 0.0,
            final_speed_mps: 6.0,
            direction: [0.0; 3],
        };
        assert_eq!(params.validate().expect_err("zero direction").field, "direction");
    }
}
