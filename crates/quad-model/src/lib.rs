//! # quad-model
//!
//! The quadrotor of Tran et al., "Design Optimal Backstepping Controller for
//! Quadrotor Based on Lyapunov Theory for Disturbances Environments", with its
//! equations corrected (each deviation is documented next to the code, with the
//! paper's equation number) and the parts it leaves out made explicit: rotors
//! with limits and lag, drag on the air-relative velocity, wind.
//!
//! Frames follow ROS REP-103/105: world `odom` is ENU (z up, gravity `-g e_z`, as
//! in the paper), body `base_link` is FLU. Everything is passed explicitly; there
//! is no clock, no global and no I/O here, so the same code runs in-process and
//! inside the ROS 2 nodes.

pub mod attitude;
pub mod dynamics;
pub mod mixer;
pub mod params;
pub mod rng;
pub mod validate;
pub mod wind;

pub use attitude::EulerAngles;
pub use dynamics::{Quadrotor, VehicleState};
pub use mixer::{Allocation, Mixer, Wrench};
pub use params::{DragParams, FrameConfig, QuadraticDrag, VehicleParams};
pub use validate::ParamError;
pub use wind::{Wind, WindModel, WindParams};
