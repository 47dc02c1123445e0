//! Replays a collective-thrust / body-moment sequence through the quadrotor model and
//! prints the state after every step: the Rust side of the plant cross-check in
//! `tests/crosscheck/` (see `docs/plant-crosscheck.md`).
//!
//! ```text
//! cargo run --release -q -p quad-model --example replay_wrench -- [OPTIONS] < commands.csv > states.csv
//! ```
//!
//! # Input (stdin)
//!
//! CSV with the header `t_s,thrust_n,moment_x_nm,moment_y_nm,moment_z_nm` and one row
//! per step: collective thrust along body +z (N) and moments about the body (FLU) axes
//! (N m). Each row is held constant (zero-order hold) from its `t_s` to `t_s + dt`;
//! the times must be evenly spaced by `dt`. Blank lines are ignored.
//!
//! # How a command reaches the model
//!
//! Each row is turned into four rotor thrust commands with the **exact inverse of the
//! mixer** ([`Mixer::rotor_thrusts_unlimited`]), which is then handed to
//! [`Quadrotor::step`]. The model clamps rotor commands to `[0, rotor_max]`, which
//! would silently change the wrench, so this program instead **refuses** (with an
//! error naming the row) any row whose rotor thrusts fall outside `[0, rotor_max]`:
//! every wrench that is replayed is applied exactly. Raise `--rotor-max` if needed.
//!
//! Drag is zero and there is no wind: the plant is the bare rigid body plus rotors.
//! With `--motor-tau 0` (the default) rotors are ideal; with a positive time constant
//! the rotors start at the thrusts of the first row (no start-up transient).
//!
//! # Output (stdout)
//!
//! CSV with the header
//! `t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,qx,qy,qz,qw,p_radps,q_radps,r_radps,rotor1_n,rotor2_n,rotor3_n,rotor4_n`:
//! the initial state at the first row's time, then the state at the end of each row's
//! step. Position and velocity are in the world frame (ENU), the quaternion
//! (x, y, z, w, scalar last) rotates body (FLU) vectors into the world, the rates are
//! body rates, and the rotor columns are the thrusts acting at that instant (PX4 rotor
//! numbering, see the mixer's documentation). Numbers are printed so that they parse
//! back to the same `f64` (shortest round-trip form, in
//! exponent notation).
//!
//! Errors (bad options, malformed CSV, saturating rows, non-finite states) are reported
//! on stderr with exit status 1 (2 for bad options).

use std::io::{self, BufRead, BufWriter, Write};
use std::process::ExitCode;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use quad_model::{FrameConfig, Mixer, Quadrotor, VehicleParams, VehicleState, Wrench};

const INPUT_HEADER: &str = "t_s,thrust_n,moment_x_nm,moment_y_nm,moment_z_nm";
const OUTPUT_HEADER: &str =
    "t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,qx,qy,qz,qw,p_radps,q_radps,r_radps,rotor1_n,rotor2_n,rotor3_n,rotor4_n";

const USAGE: &str = "\
usage: replay_wrench [OPTIONS] < commands.csv > states.csv

Reads `t_s,thrust_n,moment_x_nm,moment_y_nm,moment_z_nm` rows (zero-order hold, evenly
spaced) from stdin, integrates the quadrotor model (no drag, no wind) and writes the
state after each step as CSV to stdout.

options (defaults are the model's VehicleParams::default(), with drag zero):
  --dt S                 step length, s (default: spacing of the t_s column)
  --substeps N           RK4 steps per input row (default 1)
  --motor-tau S          motor time constant, s; 0 = ideal rotors (default 0)
  --mass KG              mass (default 2.0)
  --inertia IXX,IYY,IZZ  principal inertia, kg m^2 (default 0.0035,0.0035,0.005)
  --arm M                arm length (default 0.225)
  --yaw-coeff M          yaw moment per newton of rotor thrust (default 0.016)
  --frame x|plus         rotor layout (default x)
  --rotor-max N          largest rotor thrust; rows needing more are refused (default 10)
  --gravity MPS2         gravity (default 9.81)
  --position X,Y,Z       initial position, world ENU, m (default 0,0,0)
  --velocity X,Y,Z       initial velocity, world, m/s (default 0,0,0)
  --quaternion X,Y,Z,W   initial attitude, body FLU -> world, unit (default 0,0,0,1)
  --rates P,Q,R          initial body rates, rad/s (default 0,0,0)
  -h, --help             this text";

/// A failure, with the exit status it maps to.
enum Failure {
    Usage(String),
    Run(String),
}

struct Options {
    dt_s: Option<f64>,
    substeps: u32,
    params: VehicleParams,
    position_m: Vector3<f64>,
    velocity_mps: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
    body_rates_radps: Vector3<f64>,
}

struct Row {
    line: usize,
    t_s: f64,
    wrench: Wrench,
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(msg)) => {
            eprintln!("replay_wrench: {msg}\n\n{USAGE}");
            ExitCode::from(2)
        }
        Err(Failure::Run(msg)) => {
            eprintln!("replay_wrench: error: {msg}");
            ExitCode::from(1)
        }
    }
}

fn run() -> Result<(), Failure> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(options) = parse_options(&args)? else {
        println!("{USAGE}");
        return Ok(());
    };
    let model = Quadrotor::new(options.params.clone()).map_err(|e| Failure::Usage(e.to_string()))?;
    let rows = read_rows(io::stdin().lock()).map_err(Failure::Run)?;
    let dt_s = step_length(&rows, options.dt_s).map_err(Failure::Run)?;
    let commands = rotor_commands(&rows, model.mixer()).map_err(Failure::Run)?;
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    replay(&model, &options, &rows, &commands, dt_s, &mut out).map_err(Failure::Run)?;
    out.flush().map_err(|e| Failure::Run(format!("writing stdout: {e}")))
}

fn parse_options(args: &[String]) -> Result<Option<Options>, Failure> {
    let mut params = VehicleParams::nominal();
    let mut options = Options {
        dt_s: None,
        substeps: 1,
        params: params.clone(),
        position_m: Vector3::zeros(),
        velocity_mps: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates_radps: Vector3::zeros(),
    };
    let mut i = 0;
    while i < args.len() {
        let flag = args[i].as_str();
        if flag == "-h" || flag == "--help" {
            return Ok(None);
        }
        let value = args
            .get(i + 1)
            .map(String::as_str)
            .ok_or_else(|| Failure::Usage(format!("option `{flag}` needs a value")))?;
        match flag {
            "--dt" => {
                let dt = number(flag, value)?;
                if dt <= 0.0 {
                    return Err(Failure::Usage(format!("`--dt` must be positive, got {value}")));
                }
                options.dt_s = Some(dt);
            }
            "--substeps" => {
                options.substeps = value
                    .trim()
                    .parse::<u32>()
                    .ok()
                    .filter(|n| (1..=10_000).contains(n))
                    .ok_or_else(|| {
                        Failure::Usage(format!("`--substeps` must be an integer in [1, 10000], got `{value}`"))
                    })?;
            }
            "--motor-tau" => params.motor_time_constant_s = number(flag, value)?,
            "--mass" => params.mass_kg = number(flag, value)?,
            "--inertia" => params.inertia_kg_m2 = triple(flag, value)?,
            "--arm" => params.arm_length_m = number(flag, value)?,
            "--yaw-coeff" => params.yaw_moment_per_thrust_m = number(flag, value)?,
            "--rotor-max" => params.rotor_max_thrust_n = number(flag, value)?,
            "--gravity" => params.gravity_mps2 = number(flag, value)?,
            "--frame" => {
                params.frame = match value.trim().to_ascii_lowercase().as_str() {
                    "x" => FrameConfig::X,
                    "plus" | "+" => FrameConfig::Plus,
                    _ => {
                        return Err(Failure::Usage(format!(
                            "`--frame` must be `x` or `plus`, got `{value}`"
                        )))
                    }
                }
            }
            "--position" => options.position_m = Vector3::from(triple(flag, value)?),
            "--velocity" => options.velocity_mps = Vector3::from(triple(flag, value)?),
            "--rates" => options.body_rates_radps = Vector3::from(triple(flag, value)?),
            "--quaternion" => {
                let [x, y, z, w] = numbers::<4>(flag, value)?;
                let q = Quaternion::new(w, x, y, z);
                let norm = q.norm();
                if (norm - 1.0).abs() > 1e-6 {
                    return Err(Failure::Usage(format!(
                        "`--quaternion` must be a unit quaternion (x,y,z,w), got norm {norm}"
                    )));
                }
                options.attitude = UnitQuaternion::new_normalize(q);
            }
            _ => return Err(Failure::Usage(format!("unknown option `{flag}`"))),
        }
        i += 2;
    }
    options.params = params;
    Ok(Some(options))
}

fn number(flag: &str, value: &str) -> Result<f64, Failure> {
    let [v] = numbers::<1>(flag, value)?;
    Ok(v)
}

fn triple(flag: &str, value: &str) -> Result<[f64; 3], Failure> {
    numbers::<3>(flag, value)
}

/// Exactly `N` comma-separated finite numbers.
fn numbers<const N: usize>(flag: &str, value: &str) -> Result<[f64; N], Failure> {
    let parts: Vec<&str> = value.split(',').collect();
    if parts.len() != N {
        return Err(Failure::Usage(format!(
            "`{flag}` needs {N} comma-separated number(s), got `{value}`"
        )));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| Failure::Usage(format!("`{flag}`: `{}` is not a finite number", p.trim())))?;
    }
    Ok(out)
}

fn read_rows(input: impl BufRead) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (index, line) in input.lines().enumerate() {
        let line_no = index + 1;
        let line = line.map_err(|e| format!("reading stdin, line {line_no}: {e}"))?;
        let text = line.trim();
        if text.is_empty() {
            continue;
        }
        if !header_seen {
            let normalised: String = text.split(',').map(str::trim).collect::<Vec<_>>().join(",");
            if normalised != INPUT_HEADER {
                return Err(format!(
                    "line {line_no}: expected the header `{INPUT_HEADER}`, got `{text}`"
                ));
            }
            header_seen = true;
            continue;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if fields.len() != 5 {
            return Err(format!(
                "line {line_no}: expected 5 comma-separated fields ({INPUT_HEADER}), got {}",
                fields.len()
            ));
        }
        let mut v = [0.0; 5];
        for (k, (slot, field)) in v.iter_mut().zip(&fields).enumerate() {
            let name = INPUT_HEADER.split(',').nth(k).unwrap_or("field");
            *slot = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("line {line_no}: `{name}` = `{field}` is not a finite number"))?;
        }
        rows.push(Row {
            line: line_no,
            t_s: v[0],
            wrench: Wrench {
                thrust_n: v[1],
                moment_nm: Vector3::new(v[2], v[3], v[4]),
            },
        });
    }
    if !header_seen {
        return Err(format!(
            "empty input: expected the header `{INPUT_HEADER}` and at least one row"
        ));
    }
    if rows.is_empty() {
        return Err("no command rows after the header".to_owned());
    }
    Ok(rows)
}

/// The step length: `--dt` if given, else the spacing of the first two rows; every
/// row's time must then be `t_0 + k dt` (to a millionth of a step).
fn step_length(rows: &[Row], dt_option: Option<f64>) -> Result<f64, String> {
    let dt = match (dt_option, rows) {
        (Some(dt), _) => dt,
        (None, [first, second, ..]) => second.t_s - first.t_s,
        (None, _) => return Err("a single command row needs `--dt` to give its duration".to_owned()),
    };
    if dt <= 0.0 {
        return Err(format!(
            "line {}: times must increase (t_s goes from {} to {})",
            rows[1].line, rows[0].t_s, rows[1].t_s
        ));
    }
    let t0 = rows[0].t_s;
    for (k, row) in rows.iter().enumerate() {
        let expected = t0 + k as f64 * dt;
        if (row.t_s - expected).abs() > 1e-6 * dt {
            return Err(format!(
                "line {}: t_s = {} but rows must be evenly spaced by dt = {dt} s (expected {expected})",
                row.line, row.t_s
            ));
        }
    }
    Ok(dt)
}

/// The exact mixer inverse of each row, refusing rows that the rotors cannot give.
fn rotor_commands(rows: &[Row], mixer: &Mixer) -> Result<Vec<[f64; 4]>, String> {
    let max = mixer.max_thrust_n();
    rows.iter()
        .map(|row| {
            let thrusts = mixer.rotor_thrusts_unlimited(&row.wrench);
            match thrusts.iter().position(|t| !(0.0..=max).contains(t)) {
                None => Ok(thrusts),
                Some(i) => Err(format!(
                    "line {}: the wrench needs rotor {} thrust {} N, outside [0, {max}] N; the replay \
                     applies wrenches exactly and refuses to saturate (raise --rotor-max if intended)",
                    row.line,
                    i + 1,
                    thrusts[i]
                )),
            }
        })
        .collect()
}

fn replay(
    model: &Quadrotor,
    options: &Options,
    rows: &[Row],
    commands: &[[f64; 4]],
    dt_s: f64,
    out: &mut impl Write,
) -> Result<(), String> {
    let write_err = |e: io::Error| format!("writing stdout: {e}");
    let first_command = commands.first().copied().unwrap_or([0.0; 4]);
    let mut state = VehicleState {
        position_m: options.position_m,
        velocity_mps: options.velocity_mps,
        attitude: options.attitude,
        body_rates_radps: options.body_rates_radps,
        rotor_thrusts_n: first_command,
    };
    writeln!(out, "{OUTPUT_HEADER}").map_err(write_err)?;
    write_state(out, rows[0].t_s, &state).map_err(write_err)?;
    let h = dt_s / f64::from(options.substeps);
    let wind = Vector3::zeros();
    let t0 = rows[0].t_s;
    for (k, (row, command)) in rows.iter().zip(commands).enumerate() {
        for _ in 0..options.substeps {
            state = model.step(&state, command, &wind, h);
        }
        if !state.is_finite() {
            return Err(format!("line {}: the state became non-finite", row.line));
        }
        write_state(out, t0 + (k + 1) as f64 * dt_s, &state).map_err(write_err)?;
    }
    Ok(())
}

fn write_state(out: &mut impl Write, t_s: f64, s: &VehicleState) -> io::Result<()> {
    let p = s.position_m;
    let v = s.velocity_mps;
    let q = s.attitude.quaternion();
    let w = s.body_rates_radps;
    let r = s.rotor_thrusts_n;
    writeln!(
        out,
        "{t_s:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
        p.x, p.y, p.z, v.x, v.y, v.z, q.i, q.j, q.k, q.w, w.x, w.y, w.z, r[0], r[1], r[2], r[3]
    )
}
