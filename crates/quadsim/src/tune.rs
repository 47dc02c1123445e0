//! `quadsim tune`: gains chosen by minimising a stated cost over a training
//! sweep, reported on a separate validation sweep: the paper's "optimal" made
//! concrete.
//!
//! **The cost** of a gain set on a sweep is the mean over its draws (each flown
//! by the controller being tuned) of
//!
//! ```text
//! J = rmse_m^2 + 1e-3 max_tilt_rad^2 + 1e-2 saturation_fraction + 1 [lost_track] + 10 [diverged]
//! ```
//!
//! the integrated squared position error after the transient (its mean, the
//! square of the RMSE), a small weight on the largest tilt (the effort the
//! vehicle is put to), a penalty for steps a limit cut, and large penalties for
//! losing the reference or diverging (a flight that diverges before its
//! transient ends has no RMSE and counts as diverged).
//!
//! **The search** is Nelder-Mead (argmin) over the same coordinates for every
//! law, the backstepping gains of the outer and attitude loops and the
//! integral gains (docs/controllers.md): `c, c'` on x and y, on z, on roll and
//! pitch, and `lambda` on x, y and on z for the laws with integral action. Each
//! coordinate is kept in a box where each law's stability condition holds:
//! `c, c' > 0`, `lambda >= 0` make the backstepping Lyapunov function decrease;
//! the PID is built from them by the pole-matching rule, whose cubic
//! `s^3 + (c + c') s^2 + (1 + lambda + c c') s + c' lambda` is Hurwitz for any
//! such values; the SE(3) gains `1 + c c'`, `c + c'` are positive. The upper
//! bounds keep the attitude loop below the 50 rad/s motor and command-filter
//! poles. Yaw gains are not tuned. Every law gets the same budget (iterations).
//! A point outside the box is clamped into it and pays a penalty, so the simplex
//! walks back.
//!
//! The search is deterministic: the sweeps are (their seeds), the simplex
//! starts from the scenario's gains, and the costs are summed in draw order.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use quad_control::{BacksteppingGains, ControllerGains, ControllerKind, IntegralBacksteppingGains, PidGains, Se3Gains};
use quad_sim::{load_sweep, simulate, Metrics, RecordOptions, Sweep};

/// `quadsim tune`.
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// Training sweep: the cost is minimised over its draws.
    #[arg(long, value_name = "FILE")]
    sweep: PathBuf,
    /// Validation sweep: the cost before and after is reported on it.
    #[arg(long, value_name = "FILE")]
    validate: PathBuf,
    /// The controller to tune.
    #[arg(long, value_name = "NAME")]
    controller: ControllerKind,
    /// Output directory: gains.yaml and tune.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Nelder-Mead iterations (the budget: give every controller the same).
    #[arg(long, value_name = "N", default_value_t = 40)]
    iterations: u64,
    /// Threads to fly on [default: one per core]. The result does not depend on it.
    #[arg(long, value_name = "N", default_value_t = 0)]
    threads: usize,
}

/// An output file that cannot be written (exit 4).
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {error}", .path.display())]
pub struct TuneOutputError {
    path: PathBuf,
    error: std::io::Error,
}

/// One tuned coordinate: its name and its box.
struct Coordinate {
    name: &'static str,
    min: f64,
    max: f64,
}

const fn coordinate(name: &'static str, min: f64, max: f64) -> Coordinate {
    Coordinate { name, min, max }
}

/// The coordinates of every law; the last two only for laws with integral action.
const COORDINATES: [Coordinate; 8] = [
    coordinate("c_xy", 0.5, 6.0),
    coordinate("c_prime_xy", 0.5, 6.0),
    coordinate("c_z", 0.5, 8.0),
    coordinate("c_prime_z", 0.5, 8.0),
    coordinate("c_roll_pitch", 4.0, 24.0),
    coordinate("c_prime_roll_pitch", 4.0, 24.0),
    coordinate("lambda_xy", 0.0, 5.0),
    coordinate("lambda_z", 0.0, 6.0),
];

fn dimensions(kind: ControllerKind) -> usize {
    match kind {
        ControllerKind::Pid | ControllerKind::IntegralBackstepping => 8,
        ControllerKind::Backstepping | ControllerKind::Se3 => 6,
    }
}

/// The starting point: the scenario's (integral) backstepping gains.
fn start(kind: ControllerKind, gains: &ControllerGains) -> Vec<f64> {
    let ib = &gains.integral_backstepping;
    let b = match kind {
        ControllerKind::Pid | ControllerKind::IntegralBackstepping => ib.backstepping.clone(),
        ControllerKind::Backstepping | ControllerKind::Se3 => gains.backstepping.clone(),
    };
    let mut p = vec![
        b.position[0],
        b.velocity[0],
        b.position[2],
        b.velocity[2],
        b.attitude[0],
        b.rate[0],
        ib.integral_position[0],
        ib.integral_position[2],
    ];
    p.truncate(dimensions(kind));
    clamp(&p).0
}

/// `p` clamped into the box, and how far outside it was (squared).
fn clamp(p: &[f64]) -> (Vec<f64>, f64) {
    let mut outside = 0.0;
    let clamped = p
        .iter()
        .zip(&COORDINATES)
        .map(|(v, c)| {
            let k = v.clamp(c.min, c.max);
            outside += (v - k) * (v - k);
            k
        })
        .collect();
    (clamped, outside)
}

/// The gains of `kind` at point `p` (in the box), the other laws' as in `base`.
fn gains_at(kind: ControllerKind, p: &[f64], base: &ControllerGains) -> ControllerGains {
    let mut b = match kind {
        ControllerKind::Pid | ControllerKind::IntegralBackstepping => base.integral_backstepping.backstepping.clone(),
        ControllerKind::Backstepping | ControllerKind::Se3 => base.backstepping.clone(),
    };
    b.position = [p[0], p[0], p[2]];
    b.velocity = [p[1], p[1], p[3]];
    b.attitude = [p[4], p[4], b.attitude[2]];
    b.rate = [p[5], p[5], b.rate[2]];
    let ib = |b: &BacksteppingGains| IntegralBacksteppingGains {
        backstepping: b.clone(),
        integral_position: [p[6], p[6], p[7]],
        ..base.integral_backstepping.clone()
    };
    let mut gains = base.clone();
    match kind {
        ControllerKind::Backstepping => gains.backstepping = b,
        ControllerKind::IntegralBackstepping => gains.integral_backstepping = ib(&b),
        // The pole-matching rule (docs/controllers.md); the yaw loop and the
        // clamps come from the integral backstepping gains as in `base`.
        ControllerKind::Pid => gains.pid = PidGains::matching(&ib(&b)),
        ControllerKind::Se3 => {
            gains.se3 = Se3Gains {
                max_tilt_rad: base.se3.max_tilt_rad,
                ..Se3Gains::matching(&b)
            }
        }
    }
    gains
}

/// The cost of one flight (see the module documentation).
pub fn flight_cost(m: &Metrics) -> f64 {
    if m.diverged || !m.rmse_m.is_finite() {
        return 10.0;
    }
    m.rmse_m * m.rmse_m
        + 1e-3 * m.max_tilt_rad * m.max_tilt_rad
        + 1e-2 * m.saturation_fraction
        + if m.lost_track { 1.0 } else { 0.0 }
}

/// A sweep's draws, each flown by one controller.
struct Problem<'a> {
    sweep: &'a Sweep,
    kind: ControllerKind,
    base: ControllerGains,
    pool: &'a rayon::ThreadPool,
}

impl Problem<'_> {
    /// The mean cost of the gains at `p` (clamped into the box) over the sweep's draws.
    fn mean_cost(&self, p: &[f64]) -> Result<f64> {
        let (p, _) = clamp(p);
        self.cost_of(&gains_at(self.kind, &p, &self.base))
    }

    fn cost_of(&self, gains: &ControllerGains) -> Result<f64> {
        let draws: usize = self.sweep.cases.iter().map(|c| c.draws).sum();
        let per_draw = self.sweep.controllers.len();
        let costs: Vec<Result<f64>> = self.pool.install(|| {
            (0..draws)
                .into_par_iter()
                .map(|g| {
                    // The first flight of draw g has its case and draw.
                    let (_, _, mut scenario) = self.sweep.flight(g * per_draw)?;
                    scenario.gains = gains.clone();
                    let m = simulate(&scenario, self.kind, RecordOptions { record_every: 0 })?.metrics;
                    Ok(flight_cost(&m))
                })
                .collect()
        });
        let mut sum = 0.0;
        for c in costs {
            sum += c?;
        }
        Ok(sum / draws.max(1) as f64)
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let (_, outside) = clamp(p);
        let cost = self
            .mean_cost(p)
            .map_err(|e| argmin::core::Error::msg(format!("{e:#}")))?;
        Ok(cost + 1e3 * outside)
    }
}

#[derive(Debug, Serialize)]
struct TuneReport {
    controller: ControllerKind,
    train_sweep: String,
    validation_sweep: String,
    cost: &'static str,
    iterations: u64,
    train_cost_before: f64,
    train_cost_after: f64,
    cost_before: f64,
    cost_after: f64,
    coordinates: Vec<CoordinateReport>,
}

#[derive(Debug, Serialize)]
struct CoordinateReport {
    name: &'static str,
    before: f64,
    after: f64,
    bounds: [f64; 2],
}

/// Runs `quadsim tune`.
pub fn execute(args: TuneArgs) -> Result<()> {
    let train = load_sweep(&args.sweep).with_context(|| format!("cannot load sweep {}", args.sweep.display()))?;
    let valid = load_sweep(&args.validate).with_context(|| format!("cannot load sweep {}", args.validate.display()))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("cannot start the thread pool")?;
    let kind = args.controller;
    let base = train.cases[0].scenario.gains.clone();
    let problem = |sweep| Problem {
        sweep,
        kind,
        base: base.clone(),
        pool: &pool,
    };
    let p0 = start(kind, &base);
    // The initial simplex: the start and one step of a tenth of each box along each axis.
    let mut simplex = vec![p0.clone()];
    for (i, c) in COORDINATES.iter().take(p0.len()).enumerate() {
        let mut p = p0.clone();
        let step = 0.1 * (c.max - c.min);
        p[i] = if p[i] + step <= c.max { p[i] + step } else { p[i] - step };
        simplex.push(p);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-9)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let training = problem(&train);
    let train_before = training.mean_cost(&p0)?;
    let result = Executor::new(training, solver)
        .configure(|state| state.max_iters(args.iterations))
        .run()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("the search failed")?;
    let best = result
        .state()
        .best_param
        .as_ref()
        .map_or_else(|| p0.clone(), |p| clamp(p).0);
    let train_after = problem(&train).mean_cost(&best)?;
    let validation = problem(&valid);
    let cost_before = validation.cost_of(&base)?;
    let tuned = gains_at(kind, &best, &base);
    let cost_after = validation.cost_of(&tuned)?;
    std::fs::create_dir_all(&args.out).map_err(|error| TuneOutputError {
        path: args.out.clone(),
        error,
    })?;
    write_gains(&args.out.join("gains.yaml"), &tuned, kind, &args)?;
    let report = TuneReport {
        controller: kind,
        train_sweep: train.name.clone(),
        validation_sweep: valid.name.clone(),
        cost:
            "mean over draws of rmse_m^2 + 1e-3 max_tilt_rad^2 + 1e-2 saturation_fraction + 1 lost_track + 10 diverged",
        iterations: args.iterations,
        train_cost_before: train_before,
        train_cost_after: train_after,
        cost_before,
        cost_after,
        coordinates: COORDINATES
            .iter()
            .zip(p0.iter().zip(&best))
            .map(|(c, (a, b))| CoordinateReport {
                name: c.name,
                before: *a,
                after: *b,
                bounds: [c.min, c.max],
            })
            .collect(),
    };
    let path = args.out.join("tune.json");
    let mut text = serde_json::to_string_pretty(&report).context("cannot serialise tune.json")?;
    text.push('\n');
    std::fs::write(&path, text).map_err(|error| TuneOutputError { path, error })?;
    let _ = std::io::Write::write_all(
        &mut std::io::stdout(),
        format!(
            "{kind}: training cost {train_before:.6} -> {train_after:.6}, validation cost {cost_before:.6} -> \
             {cost_after:.6}\nwrote {}/gains.yaml and tune.json\n",
            args.out.display()
        )
        .as_bytes(),
    );
    Ok(())
}

/// Writes every law's gains (the tuned one replaced) in the ROS 2 parameter
/// layout that quadsim's scenarios and the controller node read.
fn write_gains(path: &Path, gains: &ControllerGains, kind: ControllerKind, args: &TuneArgs) -> Result<()> {
    #[derive(Serialize)]
    struct Section<'a> {
        gains: &'a ControllerGains,
    }
    #[derive(Serialize)]
    struct Node<'a> {
        #[serde(rename = "ros__parameters")]
        parameters: Section<'a>,
    }
    let mut file = std::collections::BTreeMap::new();
    file.insert(
        "/**",
        Node {
            parameters: Section { gains },
        },
    );
    let body = serde_yaml_ng::to_string(&file).context("cannot serialise the gains")?;
    let text = format!(
        "# Gains tuned by `quadsim tune --controller {kind} --sweep {} --validate {} --iterations {}`\n\
         # (tune.json beside this file has the cost before and after). Only `{kind}` was tuned;\n\
         # the other laws' gains are the scenario's.\n{body}",
        args.sweep.display(),
        args.validate.display(),
        args.iterations
    );
    std::fs::write(path, text).map_err(|error| TuneOutputError {
        path: path.to_owned(),
        error,
    })?;
    Ok(())
}
