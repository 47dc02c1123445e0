//! The SE(3) law on given states and references: the Rust side of the SE(3)
//! cross-check against RotorPy's `SE3Control` (tests/crosscheck/test_se3_agreement.py).
//!
//! ```text
//! cargo run --release -q -p quad-control --example se3_command < cases.csv > commands.csv
//! ```
//!
//! Input (stdin): CSV with the header of [`INPUT_HEADER`], one case per row: the
//! state (world ENU position and velocity, the attitude quaternion x, y, z, w
//! rotating body FLU vectors into the world, body rates), the reference
//! (position, velocity, acceleration, yaw, yaw rate) and the gains (k_x, k_v
//! per axis; k_R, k_W per axis, per unit inertia). The vehicle is the paper's
//! (`VehicleParams::default()`); the tilt limit is set to 1.4 rad and reported,
//! so a case where it would act is seen, not silently compared.
//!
//! Output (stdout): `thrust_n,moment_x_nm,moment_y_nm,moment_z_nm,tilt_limited`,
//! numbers in their shortest round-trip form. Errors: a message on stderr and
//! exit status 1.

use std::io::{self, BufRead, BufWriter, Write};
use std::process::ExitCode;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use quad_control::se3::se3_command;
use quad_control::{FlightState, Reference, Se3Gains};
use quad_model::VehicleParams;

const INPUT_HEADER: &str = "x,y,z,vx,vy,vz,qx,qy,qz,qw,p,q,r,\
xd,yd,zd,vxd,vyd,vzd,axd,ayd,azd,yaw_d,yaw_rate_d,\
kx_x,kx_y,kx_z,kv_x,kv_y,kv_z,kr_x,kr_y,kr_z,kw_x,kw_y,kw_z";

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            let _ = writeln!(io::stderr(), "se3_command: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let vehicle = VehicleParams::default();
    let stdin = io::stdin().lock();
    let mut out = BufWriter::new(io::stdout().lock());
    let mut lines = stdin.lines();
    let header = lines.next().transpose().map_err(|e| e.to_string())?.unwrap_or_default();
    if header.trim() != INPUT_HEADER {
        return Err(format!("expected the header {INPUT_HEADER}"));
    }
    writeln!(out, "thrust_n,moment_x_nm,moment_y_nm,moment_z_nm,tilt_limited").map_err(|e| e.to_string())?;
    for (n, line) in lines.enumerate() {
        let line = line.map_err(|e| e.to_string())?;
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|f| f.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("row {}: {e}", n + 2))?;
        if v.len() != 36 {
            return Err(format!("row {}: {} fields, expected 36", n + 2, v.len()));
        }
        let v3 = |i: usize| Vector3::new(v[i], v[i + 1], v[i + 2]);
        let a3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
        let state = FlightState {
            position_m: v3(0),
            velocity_mps: v3(3),
            attitude: UnitQuaternion::from_quaternion(Quaternion::new(v[9], v[6], v[7], v[8])),
            body_rates_radps: v3(10),
        };
        let reference = Reference {
            position_m: v3(13),
            velocity_mps: v3(16),
            acceleration_mps2: v3(19),
            yaw_rad: v[22],
            yaw_rate_radps: v[23],
            ..Reference::default()
        };
        let gains = Se3Gains {
            position_kp: a3(24),
            position_kd: a3(27),
            attitude_kp: a3(30),
            attitude_kd: a3(33),
            max_tilt_rad: 1.4,
        };
        gains.validate().map_err(|e| format!("row {}: {e}", n + 2))?;
        let c = se3_command(&gains, &vehicle, &state, &reference);
        writeln!(
            out,
            "{:e},{:e},{:e},{:e},{}",
            c.thrust_n, c.moment_nm.x, c.moment_nm.y, c.moment_nm.z, c.tilt_limited
        )
        .map_err(|e| e.to_string())?;
    }
    out.flush().map_err(|e| e.to_string())
}
