//! # quad-control
//!
//! Controllers for the quadrotor of `quad-model`, behind one small trait
//! ([`Controller`]: state, reference and dt in; command out), and the reference
//! trajectories they track:
//!
//! - [`BacksteppingController`]: the paper's laws (20), corrected, with a position
//!   outer loop the paper omits; also its integral variant.
//! - [`PidController`]: a cascaded PID baseline, tuned to the same linearised poles.
//! - [`Se3Controller`]: the geometric controller of Lee, Leok & McClamroch (2010),
//!   the baseline RotorPy and RotorS fly, tuned to plain backstepping's poles.
//!
//! Nothing here reads a clock, a file or the network.

pub mod backstepping;
pub mod common;
pub mod pid;
pub mod se3;
pub mod trajectory;

pub use backstepping::{BacksteppingController, BacksteppingGains, IntegralBacksteppingGains};
pub use common::{
    BindingLimits, ControlError, ControlOutput, Controller, ControllerKind, ControllerStatus, DesiredAttitude,
    FlightState, Handover, UnknownController,
};
pub use pid::{PidController, PidGains};
pub use se3::{Se3Controller, Se3Gains};
pub use trajectory::{heading, Reference, Trajectory, TrajectoryParams, YawStep};

use quad_model::{ParamError, VehicleParams};
use serde::{Deserialize, Serialize};

/// Gains of every controller, as one configuration section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerGains {
    /// PID gains.
    pub pid: PidGains,
    /// Backstepping gains.
    pub backstepping: BacksteppingGains,
    /// Integral backstepping gains.
    pub integral_backstepping: IntegralBacksteppingGains,
    /// SE(3) gains.
    pub se3: Se3Gains,
}

impl ControllerGains {
    /// Checks every section, naming the section in the error.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.pid.validate().map_err(|e| e.within("pid"))?;
        self.backstepping.validate().map_err(|e| e.within("backstepping"))?;
        self.integral_backstepping
            .validate()
            .map_err(|e| e.within("integral_backstepping"))?;
        self.se3.validate().map_err(|e| e.within("se3"))
    }
}

/// Builds a boxed controller of `kind` for the nominal vehicle.
pub fn build_controller(
    kind: ControllerKind,
    gains: &ControllerGains,
    vehicle: &VehicleParams,
) -> Result<Box<dyn Controller + Send>, ParamError> {
    Ok(match kind {
        ControllerKind::Pid => Box::new(PidController::new(gains.pid.clone(), vehicle).map_err(|e| e.within("pid"))?),
        ControllerKind::Backstepping => Box::new(
            BacksteppingController::new(gains.backstepping.clone(), vehicle).map_err(|e| e.within("backstepping"))?,
        ),
        ControllerKind::IntegralBackstepping => Box::new(
            BacksteppingController::new_integral(gains.integral_backstepping.clone(), vehicle)
                .map_err(|e| e.within("integral_backstepping"))?,
        ),
        ControllerKind::Se3 => Box::new(Se3Controller::new(gains.se3.clone(), vehicle).map_err(|e| e.within("se3"))?),
    })
}
