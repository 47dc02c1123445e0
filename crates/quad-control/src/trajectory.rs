//! Reference trajectories with analytic derivatives. A controller's feed-forward
//! terms (velocity, acceleration, yaw rate and acceleration) come from here, never
//! from numerical differencing.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use quad_model::validate::{all_in_range, in_range, in_range_open_min, ParamError};

/// The desired flight state at one instant (world ENU, `odom` frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Acceleration, m/s^2.
    pub acceleration_mps2: Vector3<f64>,
    /// Jerk, m/s^3 (telemetry and future use; no controller here needs it).
    pub jerk_mps3: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
    /// Yaw acceleration, rad/s^2.
    pub yaw_acceleration_radps2: f64,
}

impl Reference {
    /// A still reference at `position_m` with yaw `yaw_rad`.
    pub fn hold(position_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            position_m,
            yaw_rad,
            ..Self::default()
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.position_m,
            self.velocity_mps,
            self.acceleration_mps2,
            self.jerk_mps3,
        ]
        .iter()
        .all(|v| v.iter().all(|c| c.is_finite()))
            && self.yaw_rad.is_finite()
            && self.yaw_rate_radps.is_finite()
            && self.yaw_acceleration_radps2.is_finite()
    }
}

/// Anything that gives a reference at a time.
pub trait Trajectory {
    /// The reference at time `t_s` (s since the start of the run).
    fn reference(&self, t_s: f64) -> Reference;
}

/// Declares [`TrajectoryParams`] from each kind's own fields, adding to every
/// kind the heading fields they all have (`yaw_rad`, `yaw_rate_radps`,
/// `yaw_steps`: see [`heading`]), a constructor of the kind with a level heading
/// (yaw 0, no turn, no steps), and `heading_params`, which reads the heading of
/// any kind.
///
/// Not a heading struct of their own under `#[serde(flatten)]`: serde's
/// `deny_unknown_fields` does not reach through a flattened field, and a
/// flattened one is read through a buffer that loses the line and column of
/// what it refuses.
macro_rules! trajectory_kinds {
    ($(
        $(#[$kind_meta:meta])*
        $kind:ident, $constructor:ident {
            $($(#[$field_meta:meta])* $field:ident: $field_type:ty,)*
        }
    )*) => {
        /// Trajectory configuration, tagged by `type` in YAML.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
        pub enum TrajectoryParams {
            $(
                $(#[$kind_meta])*
                $kind {
                    $($(#[$field_meta])* $field: $field_type,)*
                    /// Heading at t = 0, rad.
                    #[serde(default)]
                    yaw_rad: f64,
                    /// Constant turn of the heading, rad/s (default 0): see [`heading`].
                    #[serde(default)]
                    yaw_rate_radps: f64,
                    /// Steps of the heading (default none): see [`heading`].
                    #[serde(default)]
                    yaw_steps: Vec<YawStep>,
                },
            )*
        }

        impl TrajectoryParams {
            $(
                #[doc = concat!("A `", stringify!($kind), "` with a level heading: yaw 0, no turn, no steps.")]
                pub fn $constructor($($field: $field_type),*) -> Self {
                    Self::$kind {
                        $($field,)*
                        yaw_rad: 0.0,
                        yaw_rate_radps: 0.0,
                        yaw_steps: Vec::new(),
                    }
                }
            )*

            /// The heading every kind of trajectory has: the yaw, its rate and the steps.
            fn heading_params(&self) -> (f64, f64, &[YawStep]) {
                match self {
                    $(Self::$kind {
                        yaw_rad,
                        yaw_rate_radps,
                        yaw_steps,
                        ..
                    })|* => (*yaw_rad, *yaw_rate_radps, yaw_steps),
                }
            }
        }
    };
}

trajectory_kinds! {
    /// Hold one point.
    Hover, hover {
        /// Position to hold, m.
        position_m: [f64; 3],
    }
    /// Jump from one point to another at `step_time_s` (a setpoint step: its
    /// derivatives are zero except at the jump, where they are not defined).
    Step, step {
        /// Position before the step, m.
        initial_position_m: [f64; 3],
        /// Position after the step, m.
        final_position_m: [f64; 3],
        /// Time of the step, s.
        step_time_s: f64,
    }
    /// The paper's spiral (a helix about the vertical), whose parameters the paper
    /// does not give: `x = cx + r cos(w t)`, `y = cy + r sin(w t)`,
    /// `z = z0 + climb_rate t`. At t = 0 it is at `(cx + r, cy, z0)` moving at `r w`
    /// along +y, so a vehicle starting at rest there has a short initial transient.
    Spiral, spiral {
        /// Centre of the circle at t = 0, m.
        center_m: [f64; 3],
        /// Radius, m.
        radius_m: f64,
        /// Angular rate about the vertical, rad/s (positive: counter-clockwise from above).
        angular_rate_radps: f64,
        /// Vertical speed, m/s.
        climb_rate_mps: f64,
    }
}

/// A step of the reference heading: from `time_s` on, the heading is
/// `change_rad` further round (positive: counter-clockwise from above, ENU).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YawStep {
    /// When the heading steps, s.
    pub time_s: f64,
    /// How far it steps, rad.
    pub change_rad: f64,
}

/// Largest heading rate a trajectory may ask for, rad/s: one turn in 2 s, about
/// what the yaw loop of this vehicle can follow (its yaw authority is small).
pub const MAX_YAW_RATE_RADPS: f64 = std::f64::consts::PI;

/// Most heading steps one trajectory may have.
pub const MAX_YAW_STEPS: usize = 1000;

/// The reference heading at `t_s` and its rate:
/// `yaw_rad + yaw_rate_radps t + sum of change_rad of the steps with time_s <= t`.
///
/// The heading is not wrapped: it turns on continuously (every controller wraps
/// its yaw error to [-pi, pi], so the vehicle turns the short way). At a step the
/// heading's derivatives are not defined (as at a set-point step): the reference
/// carries the constant rate and no yaw acceleration, so a step is met by the
/// yaw loop's feedback alone.
pub fn heading(yaw_rad: f64, yaw_rate_radps: f64, yaw_steps: &[YawStep], t_s: f64) -> (f64, f64) {
    let stepped: f64 = yaw_steps.iter().filter(|s| s.time_s <= t_s).map(|s| s.change_rad).sum();
    (yaw_rad + yaw_rate_radps * t_s + stepped, yaw_rate_radps)
}

fn validate_heading(yaw_rad: f64, yaw_rate_radps: f64, yaw_steps: &[YawStep]) -> Result<(), ParamError> {
    in_range("yaw_rad", yaw_rad, -10.0, 10.0)?;
    in_range(
        "yaw_rate_radps",
        yaw_rate_radps,
        -MAX_YAW_RATE_RADPS,
        MAX_YAW_RATE_RADPS,
    )?;
    if yaw_steps.len() > MAX_YAW_STEPS {
        return Err(ParamError::new(
            "yaw_steps",
            format!("{} steps", yaw_steps.len()),
            format!("at most {MAX_YAW_STEPS} steps"),
        ));
    }
    for (i, step) in yaw_steps.iter().enumerate() {
        in_range(&format!("yaw_steps[{i}].time_s"), step.time_s, 0.0, 1.0e6)?;
        in_range(&format!("yaw_steps[{i}].change_rad"), step.change_rad, -10.0, 10.0)?;
    }
    Ok(())
}

impl TrajectoryParams {
    /// The paper-scenario default: radius 2 m, one turn every 20 s (0.63 m/s),
    /// climbing 0.1 m/s from 1 m, centred on the origin.
    pub fn paper_spiral() -> Self {
        Self::spiral([0.0, 0.0, 1.0], 2.0, std::f64::consts::TAU / 20.0, 0.1)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        const FAR: f64 = 1.0e4;
        match self {
            Self::Hover { position_m, .. } => all_in_range("position_m", position_m, -FAR, FAR)?,
            Self::Step {
                initial_position_m,
                final_position_m,
                step_time_s,
                ..
            } => {
                all_in_range("initial_position_m", initial_position_m, -FAR, FAR)?;
                all_in_range("final_position_m", final_position_m, -FAR, FAR)?;
                in_range("step_time_s", *step_time_s, 0.0, 1.0e6)?;
            }
            Self::Spiral {
                center_m,
                radius_m,
                angular_rate_radps,
                climb_rate_mps,
                ..
            } => {
                all_in_range("center_m", center_m, -FAR, FAR)?;
                in_range_open_min("radius_m", *radius_m, 0.0, 1.0e3)?;
                in_range("angular_rate_radps", *angular_rate_radps, -10.0, 10.0)?;
                in_range("climb_rate_mps", *climb_rate_mps, -20.0, 20.0)?;
            }
        }
        let (yaw_rad, yaw_rate_radps, yaw_steps) = self.heading_params();
        validate_heading(yaw_rad, yaw_rate_radps, yaw_steps)
    }

    /// Where the trajectory starts (the natural initial position of the vehicle).
    pub fn start(&self) -> Reference {
        self.reference(0.0)
    }
}

impl Trajectory for TrajectoryParams {
    fn reference(&self, t_s: f64) -> Reference {
        let (yaw_rad, yaw_rate_radps, yaw_steps) = self.heading_params();
        let (yaw_rad, yaw_rate_radps) = heading(yaw_rad, yaw_rate_radps, yaw_steps, t_s);
        let hold = |p: &[f64; 3]| Reference {
            yaw_rate_radps,
            ..Reference::hold(Vector3::from(*p), yaw_rad)
        };
        match self {
            Self::Hover { position_m, .. } => hold(position_m),
            Self::Step {
                initial_position_m,
                final_position_m,
                step_time_s,
                ..
            } => hold(if t_s < *step_time_s {
                initial_position_m
            } else {
                final_position_m
            }),
            Self::Spiral {
                center_m,
                radius_m: r,
                angular_rate_radps: w,
                climb_rate_mps,
                ..
            } => {
                let (s, c) = (w * t_s).sin_cos();
                let center = Vector3::from(*center_m);
                Reference {
                    position_m: center + Vector3::new(r * c, r * s, climb_rate_mps * t_s),
                    velocity_mps: Vector3::new(-r * w * s, r * w * c, *climb_rate_mps),
                    acceleration_mps2: Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
                    jerk_mps3: Vector3::new(r * w.powi(3) * s, -r * w.powi(3) * c, 0.0),
                    yaw_rad,
                    yaw_rate_radps,
                    yaw_acceleration_radps2: 0.0,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic derivatives agree with central differences of the level below.
    #[test]
    fn spiral_derivatives_match_central_differences() {
        let spiral = TrajectoryParams::paper_spiral();
        let h = 1e-5;
        for k in 0..50 {
            let t = 0.37 * k as f64;
            let (a, b, mid) = (spiral.reference(t - h), spiral.reference(t + h), spiral.reference(t));
            let check = |name: &str, num: Vector3<f64>, ana: Vector3<f64>| {
                assert!(
                    (num - ana).norm() < 1e-6,
                    "{name} at t={t}: numeric {num:?} analytic {ana:?}"
                );
            };
            check("velocity", (b.position_m - a.position_m) / (2.0 * h), mid.velocity_mps);
            check(
                "acceleration",
                (b.velocity_mps - a.velocity_mps) / (2.0 * h),
                mid.acceleration_mps2,
            );
            check(
                "jerk",
                (b.acceleration_mps2 - a.acceleration_mps2) / (2.0 * h),
                mid.jerk_mps3,
            );
        }
    }

    #[test]
    fn step_switches_at_its_time() {
        let step = TrajectoryParams::step([0.0, 0.0, 1.0], [1.0, 0.0, 1.0], 2.0);
        assert_eq!(step.reference(1.999).position_m.x, 0.0);
        assert_eq!(step.reference(2.0).position_m.x, 1.0);
    }

    #[test]
    fn zero_radius_is_refused() {
        let mut spiral = TrajectoryParams::paper_spiral();
        if let TrajectoryParams::Spiral { radius_m, .. } = &mut spiral {
            *radius_m = 0.0;
        }
        assert_eq!(spiral.validate().expect_err("zero radius").field, "radius_m");
    }

    #[test]
    fn the_heading_turns_at_its_rate_and_steps_at_its_times() {
        let hover = TrajectoryParams::Hover {
            position_m: [0.0, 0.0, 1.0],
            yaw_rad: 0.5,
            yaw_rate_radps: 0.2,
            yaw_steps: vec![
                YawStep {
                    time_s: 3.0,
                    change_rad: 1.0,
                },
                YawStep {
                    time_s: 5.0,
                    change_rad: -2.0,
                },
            ],
        };
        let at = |t: f64| hover.reference(t);
        assert_eq!(at(0.0).yaw_rad, 0.5);
        assert_eq!(at(2.0).yaw_rad, 0.5 + 0.2 * 2.0);
        assert_eq!(at(3.0).yaw_rad, 0.5 + 0.2 * 3.0 + 1.0);
        assert_eq!(at(6.0).yaw_rad, 0.5 + 0.2 * 6.0 + 1.0 - 2.0);
        assert_eq!(at(6.0).yaw_rate_radps, 0.2);
        // The yaw derivative is the rate between the steps.
        let h = 1e-6;
        assert!(((at(4.0 + h).yaw_rad - at(4.0 - h).yaw_rad) / (2.0 * h) - 0.2).abs() < 1e-6);
    }

    #[test]
    fn a_spiral_carries_its_heading_rate() {
        let mut spiral = TrajectoryParams::paper_spiral();
        if let TrajectoryParams::Spiral { yaw_rate_radps, .. } = &mut spiral {
            *yaw_rate_radps = -0.3;
        }
        let r = spiral.reference(10.0);
        assert_eq!(r.yaw_rad, -3.0);
        assert_eq!(r.yaw_rate_radps, -0.3);
    }

    #[test]
    fn odd_heading_values_are_refused_naming_the_field() {
        let hover = |rate: f64, steps: Vec<YawStep>| TrajectoryParams::Hover {
            position_m: [0.0, 0.0, 1.0],
            yaw_rad: 0.0,
            yaw_rate_radps: rate,
            yaw_steps: steps,
        };
        assert_eq!(
            hover(4.0, vec![]).validate().expect_err("too fast").field,
            "yaw_rate_radps"
        );
        assert_eq!(
            hover(f64::NAN, vec![]).validate().expect_err("NaN").field,
            "yaw_rate_radps"
        );
        let late = YawStep {
            time_s: -1.0,
            change_rad: 0.1,
        };
        assert_eq!(
            hover(0.0, vec![late]).validate().expect_err("negative time").field,
            "yaw_steps[0].time_s"
        );
        assert!(hover(0.3, vec![]).validate().is_ok());
    }
}
