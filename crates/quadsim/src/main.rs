//! `quadsim`: the in-process quadrotor simulator on the command line.
//!
//! Loads a scenario file, flies one or more controllers through it with
//! `quad_sim::simulate`, prints a summary table and writes `metrics.json`,
//! `metrics.md`, one CSV time series per controller and PNG figures.
//!
//! Exit codes: 0 success; 1 an unexpected failure; 2 a bad command line (clap's
//! code: unknown option, unknown controller name, a value that is not a number);
//! 3 an unusable scenario (missing or unreadable file, YAML that does not parse,
//! unknown key, value out of range, also after the command-line overrides);
//! 4 output that cannot be written.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use quad_control::{ControllerKind, TrajectoryParams};
use quad_model::{ParamError, WindParams};
use quad_sim::{load_scenario, simulate, ConfigError, RecordOptions, Scenario, SimError};
use quadsim::report::{markdown_table, summary_table, write_csv, write_text};
use quadsim::{plot, ControllerRun, Disturbance, MetricsFile, OutputError};

/// Exit code for an unusable scenario.
const EXIT_INVALID_SCENARIO: u8 = 3;
/// Exit code for output that cannot be written.
const EXIT_OUTPUT: u8 = 4;

#[derive(Debug, Parser)]
#[command(
    name = "quadsim",
    version,
    about = "Closed-loop quadrotor simulation in-process: scenario file in; metrics, CSV and plots out",
    long_about = "Closed-loop quadrotor simulation in-process (no ROS): a scenario file in; a summary \
table on stdout and metrics.json, metrics.md, one CSV time series per controller and PNG plots out.\n\n\
Controllers: pid, backstepping, integral_backstepping.\n\n\
Exit codes: 0 ok; 1 unexpected failure; 2 bad command line; 3 unusable scenario \
(missing file, YAML syntax, unknown key, value out of range); 4 output cannot be written.",
    after_help = "Example:\n  quadsim compare --scenario config/scenarios/paper.yaml --out out/paper"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fly one controller through a scenario; write its metrics, time series and plots.
    #[command(after_help = "Example:\n  quadsim run --scenario config/scenarios/paper.yaml \
--controller integral_backstepping --out out/ib")]
    Run {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Controller to fly: pid, backstepping or integral_backstepping.
        #[arg(long, value_name = "NAME")]
        controller: ControllerKind,
        #[command(flatten)]
        output: OutputArgs,
    },
    /// Fly several controllers through the same scenario; overlay them in the plots.
    #[command(
        after_help = "Example:\n  quadsim compare --scenario config/scenarios/hover_gust.yaml \
--controllers pid,integral_backstepping --out out/gust"
    )]
    Compare {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Comma-separated controllers, in the order to run and list them
        /// (pid, backstepping, integral_backstepping).
        #[arg(
            long,
            value_name = "NAMES",
            value_delimiter = ',',
            default_values_t = ControllerKind::ALL
        )]
        controllers: Vec<ControllerKind>,
        #[command(flatten)]
        output: OutputArgs,
    },
    /// Load and validate a scenario (and its vehicle and gains files); print what it
    /// resolves to. Simulates nothing, writes nothing.
    Check {
        #[command(flatten)]
        scenario: ScenarioArgs,
    },
}

#[derive(Debug, Args)]
struct ScenarioArgs {
    /// Scenario file (YAML). Its `vehicle_file` and `gains_file` are resolved
    /// relative to it.
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// Override the scenario's run length, s.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    duration_s: Option<f64>,
    /// Override the fixed step of plant and controller, s (the scenario's range
    /// applies: 0 < dt <= 0.1).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    dt_s: Option<f64>,
    /// Override the seed of a turbulence wind model (other wind models draw no
    /// random numbers; for them it is noted and ignored).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
}

#[derive(Debug, Args)]
struct OutputArgs {
    /// Output directory (created if missing; files in it are overwritten).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Time between recorded samples in the CSV files and plots, s, rounded to a
    /// whole number of steps (the metrics always use every step).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.01, value_parser = positive_seconds)]
    sample_period_s: f64,
    /// Write no PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// Write no CSV time series.
    #[arg(long)]
    no_csv: bool,
}

fn positive_seconds(text: &str) -> Result<f64, String> {
    let value: f64 = text.parse().map_err(|e| format!("`{text}` is not a number: {e}"))?;
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!("{value} is not a positive number of seconds"))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            // Not eprintln!: it panics when stderr is closed.
            let _ = writeln!(std::io::stderr(), "quadsim: error: {error:#}");
            ExitCode::from(exit_code(&error))
        }
    }
}

/// The exit code a failure maps to (see the crate documentation).
fn exit_code(error: &anyhow::Error) -> u8 {
    let chain = || error.chain();
    if chain().any(|e| e.is::<ConfigError>() || e.is::<ParamError>() || e.is::<SimError>()) {
        EXIT_INVALID_SCENARIO
    } else if chain().any(|e| e.is::<OutputError>()) {
        EXIT_OUTPUT
    } else {
        1
    }
}

fn execute(command: Command) -> Result<()> {
    match command {
        Command::Run {
            scenario,
            controller,
            output,
        } => fly(&scenario, &[controller], &output),
        Command::Compare {
            scenario,
            controllers,
            output,
        } => {
            let mut unique: Vec<ControllerKind> = Vec::with_capacity(controllers.len());
            for kind in controllers {
                if !unique.contains(&kind) {
                    unique.push(kind);
                }
            }
            fly(&scenario, &unique, &output)
        }
        Command::Check { scenario } => {
            let (scenario, _) = prepare(&scenario)?;
            emit(&format!(
                "{}\nvehicle: {} kg, arm {} m, rotors 0..{} N; trajectory: {}; metrics after {} s, \
                 recovery band {} m\nok\n",
                describe(&scenario),
                scenario.vehicle.mass_kg,
                scenario.vehicle.arm_length_m,
                scenario.vehicle.rotor_max_thrust_n,
                trajectory_name(&scenario.trajectory),
                scenario.metrics.transient_s,
                scenario.metrics.recovery_band_m
            ))
        }
    }
}

/// Loads the scenario, applies the overrides and validates the result. Also returns
/// a note for the user when an override does not apply.
fn prepare(args: &ScenarioArgs) -> Result<(Scenario, Option<String>)> {
    let mut scenario =
        load_scenario(&args.scenario).with_context(|| format!("cannot load scenario {}", args.scenario.display()))?;
    if let Some(duration_s) = args.duration_s {
        scenario.duration_s = duration_s;
    }
    if let Some(dt_s) = args.dt_s {
        scenario.dt_s = dt_s;
    }
    let mut note = None;
    if let Some(new_seed) = args.seed {
        match &mut scenario.wind {
            WindParams::Turbulence { seed, .. } => *seed = new_seed,
            other => {
                note = Some(format!(
                    "--seed {new_seed} has no effect: the scenario's wind model `{}` draws no random numbers",
                    wind_name(other)
                ));
            }
        }
    }
    if args.duration_s.is_some() || args.dt_s.is_some() {
        scenario.validate().with_context(|| {
            format!(
                "scenario {} with the command-line overrides is invalid",
                args.scenario.display()
            )
        })?;
    }
    Ok((scenario, note))
}

fn wind_name(wind: &WindParams) -> &'static str {
    match wind {
        WindParams::None => "none",
        WindParams::Constant { .. } => "constant",
        WindParams::Step { .. } => "step",
        WindParams::Gust { .. } => "gust",
        WindParams::Turbulence { .. } => "turbulence",
    }
}

fn trajectory_name(trajectory: &TrajectoryParams) -> &'static str {
    match trajectory {
        TrajectoryParams::Hover { .. } => "hover",
        TrajectoryParams::Step { .. } => "step",
        TrajectoryParams::Spiral { .. } => "spiral",
    }
}

fn describe(scenario: &Scenario) -> String {
    let disturbance = Disturbance::of(&scenario.wind).map_or_else(|| "still air".to_owned(), |d| d.label);
    format!(
        "scenario `{}`: {}\n{} s at dt {} s ({} steps); {}",
        scenario.name,
        scenario.description,
        scenario.duration_s,
        scenario.dt_s,
        scenario.steps(),
        disturbance
    )
}

/// Writes `text` to stdout. A closed pipe (`quadsim ... | head`) is not an error:
/// the files are written by then.
fn emit(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("cannot write to stdout"),
        _ => Ok(()),
    }
}

fn create_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(OutputError::Io {
            path: dir.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a directory"),
        })
        .context("cannot use the output directory");
    }
    std::fs::create_dir_all(dir)
        .map_err(|source| OutputError::Io {
            path: dir.to_owned(),
            source,
        })
        .context("cannot create the output directory")
}

/// Runs the controllers through the scenario, prints the table, writes the files.
fn fly(args: &ScenarioArgs, kinds: &[ControllerKind], output: &OutputArgs) -> Result<()> {
    let (scenario, note) = prepare(args)?;
    if let Some(note) = note {
        let _ = writeln!(std::io::stderr(), "quadsim: note: {note}");
    }
    create_dir(&output.out)?;
    let record_every = ((output.sample_period_s / scenario.dt_s).round() as usize).max(1);
    let options = RecordOptions {
        record_every: if output.no_plots && output.no_csv {
            0
        } else {
            record_every
        },
    };
    let mut runs = Vec::with_capacity(kinds.len());
    for &kind in kinds {
        let start = Instant::now();
        let result = simulate(&scenario, kind, options).with_context(|| format!("cannot simulate {kind}"))?;
        let wall_time_s = start.elapsed().as_secs_f64();
        runs.push(ControllerRun {
            kind,
            result,
            wall_time_s,
        });
    }

    let mut written: Vec<PathBuf> = Vec::new();
    let metrics_path = output.out.join("metrics.json");
    write_text(&metrics_path, &MetricsFile::new(&scenario.name, &runs).to_json())?;
    written.push(metrics_path);
    let table_path = output.out.join("metrics.md");
    write_text(&table_path, &markdown_table(&runs))?;
    written.push(table_path);
    if !output.no_csv {
        for run in &runs {
            let path = output.out.join(format!("{}.csv", run.kind));
            write_csv(&path, &run.result.samples)?;
            written.push(path);
        }
    }
    if !output.no_plots {
        written.extend(plot::write_figures(&output.out, &scenario, &runs)?);
    }
    let names: Vec<String> = written
        .iter()
        .map(|p| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
        })
        .collect();
    emit(&format!(
        "{}\n\n{}\nwrote to {}: {}\n",
        describe(&scenario),
        summary_table(&runs),
        output.out.display(),
        names.join(", ")
    ))?;
    Ok(())
}
