//! `quadsim`: the in-process quadrotor simulator on the command line.
//!
//! Loads a scenario file, flies one or more controllers through it with
//! `quad_sim::simulate`, prints a summary table and writes `metrics.json`,
//! `metrics.md`, one CSV time series per controller and PNG figures; or
//! (`report`) makes the same report from flights recorded elsewhere, one
//! directory per controller (the DDS plant's `output_dir`, or `quadsim run`).
//! The files are `quad_sim::record`'s, the figures and tables `quad_report`'s.
//!
//! Exit codes: 0 success; 1 an unexpected failure; 2 a bad command line (clap's
//! code: unknown option, unknown controller name, a value that is not a number);
//! 3 an unusable scenario (missing or unreadable file, YAML that does not parse,
//! unknown key, value out of range, also after the command-line overrides);
//! 4 output that cannot be written; 5 recorded flights that cannot be read
//! (`report`: missing directory or file, a CSV or metrics.json not in the format;
//! `replay`: a recording that is not MCAP or lacks what a replay needs); 6 a
//! replayed recording further from its in-process flight than `--max-difference`.

mod batch;
mod replay;
mod report;
mod tune;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use quad_control::{ControllerKind, TrajectoryParams};
use quad_model::{ParamError, WindParams};
use quad_report::{markdown_table, metrics_file, summary_table, write_figures, Disturbance, FlightRecord, ReportError};
use quad_sim::record::atomic::{AtomicError, StagingDir};
use quad_sim::record::{self, BoundedSeries, CsvSink, ReadError, WriteError};
use quad_sim::{load_scenario, simulate_into, ConfigError, Metrics, RecordOptions, Scenario, SimError, StreamError};

/// Exit code for an unusable scenario.
const EXIT_INVALID_SCENARIO: u8 = 3;
/// Exit code for output that cannot be written.
const EXIT_OUTPUT: u8 = 4;
/// Exit code for recorded flights that cannot be read.
const EXIT_FLIGHTS: u8 = 5;
/// Exit code for a replay further from the recording than allowed.
const EXIT_DIFFERENT: u8 = 6;

/// A replay further from its recording than `--max-difference` (exit 6).
#[derive(Debug, thiserror::Error)]
#[error("the recorded flight is {found:e} from the in-process one, more than --max-difference {allowed:e}")]
struct TooDifferent {
    found: f64,
    allowed: f64,
}

/// Samples the plots keep per controller, at the most: a long flight's figures
/// come from evenly spaced samples of the whole run (`BoundedSeries`), so memory
/// does not grow with the run. More than a figure's 1400 pixels can show, and
/// more than the paper scenario's 6,000 samples (its figures use every one).
const PLOT_SAMPLES: usize = 20_000;

/// Bytes of one CSV row, about (36 numbers in their shortest form; measured on
/// the paper scenario): for the note on how large the CSV files will be.
const CSV_ROW_BYTES: f64 = 580.0;

/// CSV files larger than this together are announced before the flight.
const LARGE_CSV_BYTES: f64 = 100.0e6;

/// An output directory or file that cannot be created or written (exit 4).
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {error}", .path.display())]
struct OutputError {
    path: PathBuf,
    error: std::io::Error,
}

#[derive(Debug, Parser)]
#[command(
    name = "quadsim",
    version,
    about = "Closed-loop quadrotor simulation in-process: scenario file in; metrics, CSV and plots out",
    long_about = "Closed-loop quadrotor simulation in-process (no ROS): a scenario file in; a summary \
table on stdout and metrics.json, metrics.md, one CSV time series per controller and PNG plots out. \
`report` makes the same report from flights recorded elsewhere (the ROS 2 plant node's output_dir).\n\n\
Controllers: pid, backstepping, integral_backstepping, se3.\n\n\
Exit codes: 0 ok; 1 unexpected failure; 2 bad command line; 3 unusable scenario \
(missing file, YAML syntax, unknown key, value out of range); 4 output cannot be written; \
5 recorded flights cannot be read (report).",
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
        /// Controller to fly: pid, backstepping, integral_backstepping or se3.
        #[arg(long, value_name = "NAME")]
        controller: ControllerKind,
        #[command(flatten)]
        output: OutputArgs,
        /// Also record the flight to this MCAP file, with the topics and messages
        /// of the ROS 2 nodes (/scenario, /odom, /tf, /tf_static, /command,
        /// /reference, /status; times are simulated time), as `ros2 bag record -s
        /// mcap` writes them: for Foxglove, `ros2 bag info`, `quadsim replay`.
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
    },
    /// Re-fly a recorded flight (MCAP) in-process; report how far the recording is
    /// from it.
    #[command(
        long_about = "Re-fly a recorded flight in-process and report how far the recording is from it. \
The recording is an MCAP file of the ROS 2 nodes' topics (the `recorder` node's, or `quadsim run --mcap`). \
It brings its own scenario (the plant's `scenario` topic) and its law (the `active_controller` of its \
first `status`); --scenario and --controller fly others instead. For every recorded odometry, the \
recorded state is compared with the in-process state at the same stamp: position (m), velocity in \
base_link (m/s), attitude (rad, the angle between the orientations), body rates (rad/s); recorded \
commands are compared rotor by rotor (N).\n\n\
A lock-step flight of the nodes is the in-process flight bit for bit: every difference is 0. A \
real-time flight differs, as does one whose law or gains were changed live or on the controller's \
command line (the recording holds the scenario, not the controller's parameters).\n\n\
Exit codes: 0 replayed (within --max-difference if given); 3 an unusable --scenario; 5 a file that \
is not MCAP, or a recording without odometry, scenario or status; 6 further than --max-difference.",
        after_help = "Example:\n  quadsim replay tests/golden/paper-0.2s-lockstep.mcap --max-difference 0"
    )]
    Replay {
        /// The recording (MCAP).
        #[arg(value_name = "FILE.mcap")]
        recording: PathBuf,
        /// Scenario file to fly instead of the one the recording carries.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Law to fly instead of the recorded status's: pid, backstepping,
        /// integral_backstepping or se3.
        #[arg(long, value_name = "NAME")]
        controller: Option<ControllerKind>,
        /// Odometry topic to compare (needed only when the recording has several).
        #[arg(long, value_name = "TOPIC")]
        odom_topic: Option<String>,
        /// Fail (exit 6) when the largest state difference is above this (0: the
        /// recording must be the in-process flight exactly).
        #[arg(long, value_name = "VALUE", value_parser = non_negative, allow_negative_numbers = true)]
        max_difference: Option<f64>,
        /// Print the report as JSON instead of text.
        #[arg(long)]
        json: bool,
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
        /// (pid, backstepping, integral_backstepping, se3) [default: the paper's three].
        #[arg(
            long,
            value_name = "NAMES",
            value_delimiter = ',',
            default_values_t = ControllerKind::PAPER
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
    /// Fly a sweep (cases x draws x controllers) in parallel; write runs.csv, the
    /// statistics (summary.json, report.md, box plots), or one slice of it (--shard).
    #[command(
        long_about = "Fly a sweep file's flights (cases x draws x controllers, each draw drawn from \
the sweep's seed and its number only) on all cores, and write into --out: sweep.json, runs.csv (one \
row per flight), summary.json (per case and controller: mean, std, p5/p50/p95 of every figure, the \
shares diverged and lost; paired differences between controllers on the same draws with bootstrap \
95 % intervals), report.md and box plots (box_*.png). The files do not depend on --threads.\n\n\
--shard I/N flies slice I of N only and writes sweep.json, runs.csv and shard.json; \
`quadsim batch merge --out DIR SHARD_DIR...` joins the slices into exactly the files one run writes.\n\n\
Exit codes: 3 an unusable sweep or scenario; 4 output that cannot be written; 5 shards that cannot be \
merged.",
        after_help = "Examples:\n  quadsim batch --sweep config/sweeps/paper_monte_carlo.yaml --out out/mc\n  \
quadsim batch --sweep config/sweeps/paper_monte_carlo.yaml --out out/s0 --shard 0/2\n  \
quadsim batch merge --out out/mc out/s0 out/s1"
    )]
    Batch(batch::BatchArgs),
    /// Choose a controller's gains by minimising a stated cost over a training
    /// sweep (Nelder-Mead within bounds that keep the law stable); report the
    /// cost before and after on a validation sweep; write gains.yaml and tune.json.
    #[command(after_help = "Example:\n  quadsim tune --sweep config/sweeps/tune_train.yaml \
--validate config/sweeps/tune_validate.yaml --controller integral_backstepping --out out/tune-ib")]
    Tune(tune::TuneArgs),
    /// Report on flights recorded one controller per directory (the DDS plant's
    /// output_dir, or `quadsim run`): metrics.json, metrics.md, table and plots.
    #[command(
        long_about = "Report on flights recorded elsewhere, one directory per controller: reads \
<FLIGHTS>/<controller>/metrics.json and <FLIGHTS>/<controller>/<controller>.csv (what the ROS 2 plant \
node writes with output_dir, and what `quadsim run --out <FLIGHTS>/<controller>` writes) and writes \
what `quadsim compare` writes, except the CSV files: metrics.json with every controller, metrics.md, \
the PNG plots with the controllers overlaid, and the summary table on stdout. Simulates nothing.\n\n\
The scenario must be the one the flights flew (its name is checked against their metrics.json); \
the plots take their time axis, disturbance marks and recovery band from it.\n\n\
Exit codes as for the other commands; 5 when a flight cannot be read (missing directory or file, \
a CSV or metrics.json not in the format, a flight of another scenario).",
        after_help = "Example (scripts/fly-dds.sh does this after its flights):\n  \
quadsim report --scenario config/scenarios/paper.yaml --out out/dds"
    )]
    Report {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Directory to write the report to (created if missing; files in it are
        /// overwritten). Also where the flights are read from, unless --flights.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Directory holding one subdirectory per controller, each with metrics.json
        /// and CONTROLLER.csv [default: the --out directory].
        #[arg(long, value_name = "DIR")]
        flights: Option<PathBuf>,
        /// Comma-separated controllers to report, in this order; each must have its
        /// directory [default: every controller that has one, in the order
        /// pid, backstepping, integral_backstepping].
        #[arg(long, value_name = "NAMES", value_delimiter = ',')]
        controllers: Vec<ControllerKind>,
        /// Write no PNG plots.
        #[arg(long)]
        no_plots: bool,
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

fn non_negative(text: &str) -> Result<f64, String> {
    let value: f64 = text.parse().map_err(|e| format!("`{text}` is not a number: {e}"))?;
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(format!("{value} is not a finite number >= 0"))
    }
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
    if chain().any(|e| e.is::<TooDifferent>()) {
        EXIT_DIFFERENT
    } else if chain().any(|e| e.is::<ConfigError>() || e.is::<ParamError>() || e.is::<SimError>()) {
        EXIT_INVALID_SCENARIO
    } else if chain().any(|e| e.is::<quad_mcap::replay::ReplayError>()) {
        EXIT_FLIGHTS
    } else if chain().any(|e| {
        e.is::<OutputError>()
            || e.is::<AtomicError>()
            || e.is::<quad_mcap::WriteError>()
            || e.is::<WriteError>()
            || e.is::<ReportError>()
            || e.is::<batch::BatchOutputError>()
            || e.is::<tune::TuneOutputError>()
    }) {
        EXIT_OUTPUT
    } else if chain().any(|e| e.is::<ReadError>() || e.is::<report::FlightsError>() || e.is::<batch::MergeError>()) {
        EXIT_FLIGHTS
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
            mcap,
        } => {
            fly(&scenario, &[controller], &output)?;
            match mcap {
                Some(path) => replay::record_mcap(&scenario, controller, &path),
                None => Ok(()),
            }
        }
        Command::Replay {
            recording,
            scenario,
            controller,
            odom_topic,
            max_difference,
            json,
        } => replay::replay(
            &recording,
            scenario.as_deref(),
            controller,
            odom_topic,
            max_difference,
            json,
        ),
        Command::Compare {
            scenario,
            controllers,
            output,
        } => fly(&scenario, &unique(controllers), &output),
        Command::Batch(args) => batch::execute(args),
        Command::Tune(args) => tune::execute(args),
        Command::Report {
            scenario,
            out,
            flights,
            controllers,
            no_plots,
        } => report::report(
            &scenario,
            flights.as_deref().unwrap_or(&out),
            &out,
            &unique(controllers),
            no_plots,
        ),
        Command::Check { scenario } => {
            let (scenario, _) = prepare(&scenario)?;
            let model = scenario.controller_model.as_ref().map_or_else(String::new, |m| {
                format!(
                    "\ncontrollers believe: {} kg, inertia {:?} kg m^2, arm {} m, rotors 0..{} N",
                    m.mass_kg, m.inertia_kg_m2, m.arm_length_m, m.rotor_max_thrust_n
                )
            });
            let rate = scenario.control_rate_hz.map_or_else(String::new, |hz| {
                format!(
                    "\ncontrol at {hz} Hz: every {} steps, held in between",
                    scenario.control_hold_steps()
                )
            });
            emit(&format!(
                "{}\nvehicle: {} kg, arm {} m, rotors 0..{} N; trajectory: {}; metrics after {} s, \
                 recovery band {} m{model}{rate}\nok\n",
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

/// The controllers in the order given, each once.
fn unique(kinds: Vec<ControllerKind>) -> Vec<ControllerKind> {
    let mut unique: Vec<ControllerKind> = Vec::with_capacity(kinds.len());
    for kind in kinds {
        if !unique.contains(&kind) {
            unique.push(kind);
        }
    }
    unique
}

fn create_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(OutputError {
            path: dir.to_owned(),
            error: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a directory"),
        })
        .context("cannot use the output directory");
    }
    std::fs::create_dir_all(dir)
        .map_err(|error| OutputError {
            path: dir.to_owned(),
            error,
        })
        .context("cannot create the output directory")
}

/// Runs the controllers through the scenario, prints the table, writes the files.
///
/// Each flight streams its CSV as it flies and keeps a bounded series for the
/// plots, so memory does not grow with the run. Every file is written into a
/// staging directory inside the output directory and moved into place only once
/// all are whole (metrics.json last): a failure leaves the files of any earlier
/// run as they were, and nothing that looks like a complete new one.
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
    if !output.no_csv {
        let rows = scenario.steps().div_ceil(record_every) as f64;
        let bytes = rows * CSV_ROW_BYTES * kinds.len() as f64;
        if bytes > LARGE_CSV_BYTES {
            let _ = writeln!(
                std::io::stderr(),
                "quadsim: note: the CSV files will take about {:.0} MB ({} rows each, one every {} s); \
                 a larger --sample-period-s or --no-csv makes them smaller",
                bytes / 1e6,
                rows,
                record_every as f64 * scenario.dt_s
            );
        }
    }
    let staging = StagingDir::create(&output.out, "quadsim")?;
    let mut runs: Vec<(ControllerKind, Metrics, BoundedSeries, f64)> = Vec::with_capacity(kinds.len());
    for &kind in kinds {
        let mut csv = if output.no_csv {
            None
        } else {
            let path = staging.file(&format!("{kind}.csv"));
            Some(CsvSink::create(&path)?)
        };
        let mut series = BoundedSeries::new(if output.no_plots { 2 } else { PLOT_SAMPLES });
        // The wall time is the flight's: the time spent writing its CSV is left out.
        let mut writing = std::time::Duration::ZERO;
        let start = Instant::now();
        let outcome = simulate_into(&scenario, kind, options, |sample| {
            let written = Instant::now();
            if let Some(csv) = csv.as_mut() {
                csv.write(sample)?;
            }
            if !output.no_plots {
                series.push(*sample);
            }
            writing += written.elapsed();
            Ok::<(), WriteError>(())
        });
        let wall_time_s = start.elapsed().saturating_sub(writing).as_secs_f64();
        let outcome = match outcome {
            Ok(outcome) => outcome,
            Err(StreamError::Invalid(e)) => return Err(e).with_context(|| format!("cannot simulate {kind}")),
            Err(StreamError::Sink(e)) => return Err(e.into()),
        };
        if let Some(csv) = csv {
            csv.finish()?;
        }
        runs.push((kind, outcome.metrics, series, wall_time_s));
    }
    let flights: Vec<FlightRecord> = runs
        .iter()
        .map(|(kind, metrics, series, wall_time_s)| FlightRecord {
            kind: *kind,
            samples: series.samples(),
            metrics: *metrics,
            wall_time_s: *wall_time_s,
        })
        .collect();
    let csv_files: Vec<String> = if output.no_csv {
        Vec::new()
    } else {
        kinds.iter().map(|k| format!("{k}.csv")).collect()
    };
    write_report(staging, &scenario, &flights, csv_files, !output.no_plots)
}

/// Writes metrics.json, metrics.md and, if asked, the figures of `flights` into
/// `staging` (beside the CSV files `csv_files` already there), commits them all
/// (metrics.json last), then prints the summary table and what was written.
fn write_report(
    staging: StagingDir,
    scenario: &Scenario,
    flights: &[FlightRecord],
    csv_files: Vec<String>,
    plots: bool,
) -> Result<()> {
    let mut names = csv_files;
    if plots {
        for path in write_figures(staging.path(), scenario, flights)? {
            names.push(file_name(&path));
        }
    }
    let table_path = staging.file("metrics.md");
    std::fs::write(&table_path, markdown_table(flights)).map_err(|error| OutputError {
        path: table_path.clone(),
        error,
    })?;
    names.push("metrics.md".to_owned());
    record::write_metrics(&staging.file("metrics.json"), &metrics_file(&scenario.name, flights))?;
    names.push("metrics.json".to_owned());
    let out = staging.out().to_owned();
    let written = staging.commit(&names, "metrics.json")?;
    // Listed as a user reads them: metrics.json, metrics.md, then the series and
    // the figures (committed in the opposite order).
    let mut listed: Vec<String> = written.iter().rev().take(2).map(|p| file_name(p)).collect();
    listed.extend(
        written
            .iter()
            .take(written.len().saturating_sub(2))
            .map(|p| file_name(p)),
    );
    emit(&format!(
        "{}\n\n{}\nwrote to {}: {}\n",
        describe(scenario),
        summary_table(flights),
        out.display(),
        listed.join(", ")
    ))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}
