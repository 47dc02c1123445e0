//! `quadsim batch`: a sweep's flights in parallel, their statistics, and the
//! slices of a sweep run apart and merged.
//!
//! A run writes into a staging directory inside `--out` and moves the files
//! into place only once all are whole. The files:
//!
//! - `sweep.json`: what the sweep is (name, seed, fingerprint, cases, controllers);
//! - `runs.csv`: one row per flight, in flight order (its place, its draw, its
//!   figures), numbers in their shortest round-trip form;
//! - `summary.json`, `report.md` and `box_*.png`, computed from `runs.csv` as
//!   read back from the file, by the same function whether the file was flown
//!   here or merged from shards: so a merge is bit-identical to a single run;
//! - with `--shard i/n`, `shard.json` instead of the statistics.
//!
//! Each flight is a function of the sweep and its number only
//! (`quad_sim::sweep`), and the rows are written in flight order whatever
//! thread flew them, so the files do not depend on `--threads`.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use quad_control::ControllerKind;
use quad_model::rng::Rng;
use quad_report::boxplot::quantile_sorted;
use quad_report::plot::controller_color;
use quad_report::{write_box_plot, BoxGroup, BoxPanel};
use quad_sim::record::atomic::StagingDir;
use quad_sim::record::CsvSink;
use quad_sim::sweep::stream_seed;
use quad_sim::{load_sweep, simulate, simulate_into, Metric, RecordOptions, StreamError, Sweep};

mod runs;

use runs::{for_each_run, RunRow, RunsWriter};

/// Bootstrap resamples behind each 95 % interval.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// Flights handed to the thread pool at a time: the rows of one chunk are
/// written before the next is flown, so memory does not grow with the sweep.
const CHUNK_FLIGHTS: usize = 512;

/// `--keep-series`: one sample every this many seconds.
const SERIES_PERIOD_S: f64 = 0.01;

/// The figures summarised for every controller (the numbers of runs.csv).
pub const SUMMARY_METRICS: [Metric; 8] = [
    Metric::RmseM,
    Metric::RmseBeforeDisturbanceM,
    Metric::RmseAfterDisturbanceM,
    Metric::MaxErrorAfterDisturbanceM,
    Metric::RecoveryTimeS,
    Metric::SteadyStateErrorM,
    Metric::MaxTiltRad,
    Metric::SaturationFraction,
];

/// The figures compared pair by pair, and drawn as box plots.
pub const PAIRED_METRICS: [Metric; 4] = [
    Metric::RmseM,
    Metric::MaxErrorAfterDisturbanceM,
    Metric::SteadyStateErrorM,
    Metric::MaxTiltRad,
];

/// `quadsim batch`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BatchArgs {
    #[command(subcommand)]
    command: Option<BatchCommand>,
    /// Sweep file (YAML): cases, draws, distributions, controllers, seed.
    #[arg(long, value_name = "FILE", required = true)]
    sweep: Option<PathBuf>,
    /// Output directory (created if missing; its files are replaced).
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Threads to fly on [default: one per core]. The files do not depend on it.
    #[arg(long, value_name = "N", default_value_t = 0)]
    threads: usize,
    /// Fly only slice I of N (0-based) of the sweep's flights, for a job array;
    /// `quadsim batch merge` joins the slices.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Also write each flight's time series, series/FLIGHT.csv, one sample
    /// every 0.01 s (large: about 3.5 MB per 60 s flight).
    #[arg(long)]
    keep_series: bool,
}

#[derive(Debug, Subcommand)]
enum BatchCommand {
    /// Join the outputs of `--shard i/n` runs into what one run writes.
    Merge {
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The shards' output directories, in any order (each of 0..n once).
        #[arg(value_name = "SHARD_DIR", required = true)]
        shards: Vec<PathBuf>,
    },
}

/// A slice `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based.
    pub index: usize,
    /// Number of slices.
    pub count: usize,
}

fn parse_shard(text: &str) -> Result<Shard, String> {
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| format!("`{text}` is not I/N (for example 0/4)"))?;
    let index: usize = i
        .trim()
        .parse()
        .map_err(|e| format!("`{i}` is not a slice number: {e}"))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|e| format!("`{n}` is not a slice count: {e}"))?;
    if count == 0 || index >= count {
        return Err(format!("slice {index} of {count}: expected 0 <= I < N"));
    }
    Ok(Shard { index, count })
}

impl Shard {
    /// The flights of this slice of `flights`: contiguous, the slices together
    /// cover each flight once.
    pub fn range(&self, flights: usize) -> std::ops::Range<usize> {
        (self.index * flights / self.count)..((self.index + 1) * flights / self.count)
    }
}

/// Shards that cannot be merged, or a runs.csv not in the format (exit 5).
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A shard directory lacks a file, or a file does not read.
    #[error("{}: {reason}", .path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The shards do not make one whole sweep.
    #[error("{0}")]
    Mismatch(String),
}

/// An output file that cannot be written (exit 4).
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {error}", .path.display())]
pub struct BatchOutputError {
    path: PathBuf,
    error: std::io::Error,
}

fn output_error(path: &Path) -> impl FnOnce(std::io::Error) -> BatchOutputError + '_ {
    move |error| BatchOutputError {
        path: path.to_owned(),
        error,
    }
}

/// What sweep.json holds: enough to summarise runs.csv and to check that
/// shards belong together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepInfo {
    /// The sweep's name.
    pub sweep: String,
    /// Its description.
    pub description: String,
    /// Its seed (also the bootstrap's).
    pub seed: u64,
    /// Fingerprint of the resolved sweep (`quad_sim::Sweep::fingerprint`).
    pub fingerprint: String,
    /// Number of flights.
    pub flights: usize,
    /// Controllers, in order.
    pub controllers: Vec<ControllerKind>,
    /// Cases, in order, with their draws.
    pub cases: Vec<CaseInfo>,
}

/// A case of [`SweepInfo`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseInfo {
    /// Its name.
    pub name: String,
    /// Its scenario's name.
    pub scenario: String,
    /// Its number of draws.
    pub draws: usize,
}

impl SweepInfo {
    fn of(sweep: &Sweep) -> Self {
        Self {
            sweep: sweep.name.clone(),
            description: sweep.description.clone(),
            seed: sweep.seed,
            fingerprint: sweep.fingerprint(),
            flights: sweep.flights(),
            controllers: sweep.controllers.clone(),
            cases: sweep
                .cases
                .iter()
                .map(|c| CaseInfo {
                    name: c.name.clone(),
                    scenario: c.scenario.name.clone(),
                    draws: c.draws,
                })
                .collect(),
        }
    }
}

/// What shard.json holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShardInfo {
    shard: Shard,
    first_flight: usize,
    flights: usize,
}

/// Runs `quadsim batch`.
pub fn execute(args: BatchArgs) -> Result<()> {
    match args.command {
        Some(BatchCommand::Merge { out, shards }) => merge(&out, &shards),
        None => {
            let (Some(sweep), Some(out)) = (args.sweep, args.out) else {
                // clap requires both without a subcommand.
                anyhow::bail!("--sweep and --out are required");
            };
            run(&sweep, &out, args.threads, args.shard, args.keep_series)
        }
    }
}

fn run(sweep_path: &Path, out: &Path, threads: usize, shard: Option<Shard>, keep_series: bool) -> Result<()> {
    let sweep = load_sweep(sweep_path).with_context(|| format!("cannot load sweep {}", sweep_path.display()))?;
    let total = sweep.flights();
    let range = shard.map_or(0..total, |s| s.range(total));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the thread pool")?;
    let staging = StagingDir::create(out, "quadsim-batch")?;
    let info = SweepInfo::of(&sweep);
    write_json(&staging.file("sweep.json"), &info)?;
    if keep_series {
        let dir = staging.file("series");
        std::fs::create_dir(&dir).map_err(output_error(&dir))?;
    }
    let mut runs = RunsWriter::create(&staging.file("runs.csv"))?;
    let progress = Progress::new(range.len(), pool.current_num_threads());
    let start = Instant::now();
    let mut next = range.start;
    while next < range.end {
        let chunk = next..(next + CHUNK_FLIGHTS).min(range.end);
        next = chunk.end;
        let rows: Vec<Result<RunRow>> = pool.install(|| {
            chunk
                .into_par_iter()
                .map(|flight| {
                    let row = fly(&sweep, flight, keep_series.then(|| staging.file("series")));
                    progress.tick();
                    row
                })
                .collect()
        });
        for row in rows {
            runs.write(&row?)?;
        }
    }
    runs.finish()?;
    progress.finish();
    let wall_s = start.elapsed().as_secs_f64();
    let mut names = vec!["sweep.json".to_owned(), "runs.csv".to_owned()];
    if keep_series {
        names.push("series".to_owned());
    }
    if let Some(shard) = shard {
        write_json(
            &staging.file("shard.json"),
            &ShardInfo {
                shard,
                first_flight: range.start,
                flights: range.len(),
            },
        )?;
        names.push("shard.json".to_owned());
    } else {
        names.extend(summarise(staging.path(), &info)?);
    }
    staging.commit(&names, "sweep.json")?;
    let _ = writeln!(
        std::io::stderr(),
        "quadsim: batch: {} flights in {:.1} s on {} thread{} ({:.1} ms of wall time per flight)",
        range.len(),
        wall_s,
        pool.current_num_threads(),
        if pool.current_num_threads() == 1 { "" } else { "s" },
        1e3 * wall_s / range.len().max(1) as f64
    );
    emit(&format!(
        "sweep `{}`: flights {}..{} of {}\nwrote to {}: {}\n",
        info.sweep,
        range.start,
        range.end,
        total,
        out.display(),
        names.join(", ")
    ))
}

/// Flies flight `flight` and returns its runs.csv row.
fn fly(sweep: &Sweep, flight: usize, series_dir: Option<PathBuf>) -> Result<RunRow> {
    let (index, draw, scenario) = sweep
        .flight(flight)
        .with_context(|| format!("flight {flight} of the sweep is invalid"))?;
    let metrics = match series_dir {
        None => {
            simulate(&scenario, index.controller, RecordOptions { record_every: 0 })
                .with_context(|| format!("cannot fly flight {flight}"))?
                .metrics
        }
        Some(dir) => {
            let path = dir.join(format!("{flight}.csv"));
            let mut csv = CsvSink::create(&path)?;
            let every = ((SERIES_PERIOD_S / scenario.dt_s).round() as usize).max(1);
            let outcome = simulate_into(
                &scenario,
                index.controller,
                RecordOptions { record_every: every },
                |s| csv.write(s),
            );
            let outcome = match outcome {
                Ok(o) => o,
                Err(StreamError::Invalid(e)) => return Err(e).with_context(|| format!("cannot fly flight {flight}")),
                Err(StreamError::Sink(e)) => return Err(e.into()),
            };
            csv.finish()?;
            outcome.metrics
        }
    };
    Ok(RunRow::new(sweep, &index, &draw, &metrics))
}

/// Progress on stderr: a bar with an ETA on a terminal, a plain line every
/// tenth of the flights otherwise (a log file, a job array's output).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: usize,
    done: AtomicUsize,
    start: Instant,
}

impl Progress {
    fn new(total: usize, threads: usize) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            let style = indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} flights, {per_sec}, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar
        });
        if bar.is_none() {
            let _ = writeln!(
                std::io::stderr(),
                "quadsim: batch: {total} flights on {threads} threads"
            );
        }
        Self {
            bar,
            total,
            done: AtomicUsize::new(0),
            start: Instant::now(),
        }
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        match &self.bar {
            Some(bar) => bar.inc(1),
            None => {
                let step = self.total.div_ceil(10).max(1);
                if done.is_multiple_of(step) || done == self.total {
                    let elapsed = self.start.elapsed().as_secs_f64();
                    let eta = elapsed / done as f64 * (self.total - done) as f64;
                    let _ = writeln!(
                        std::io::stderr(),
                        "quadsim: batch: {done}/{} flights ({:.0} %), {elapsed:.1} s, ETA {eta:.0} s",
                        self.total,
                        100.0 * done as f64 / self.total.max(1) as f64
                    );
                }
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

/// Writes `text` to stdout; a closed pipe is not an error.
fn emit(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("cannot write to stdout"),
        _ => Ok(()),
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).context("cannot serialise")?;
    text.push('\n');
    std::fs::write(path, text).map_err(output_error(path))?;
    Ok(())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, MergeError> {
    let unreadable = |reason: String| MergeError::Unreadable {
        path: path.to_owned(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| unreadable(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| unreadable(e.to_string()))
}

/// Joins the shards' outputs into `out`.
fn merge(out: &Path, dirs: &[PathBuf]) -> Result<()> {
    let mut shards: Vec<(ShardInfo, SweepInfo, &PathBuf)> = Vec::with_capacity(dirs.len());
    for dir in dirs {
        let shard: ShardInfo = read_json(&dir.join("shard.json"))?;
        let info: SweepInfo = read_json(&dir.join("sweep.json"))?;
        shards.push((shard, info, dir));
    }
    shards.sort_by_key(|(s, _, _)| s.shard.index);
    let info = shards[0].1.clone();
    let count = shards[0].0.shard.count;
    for (i, (shard, other, dir)) in shards.iter().enumerate() {
        if *other != info {
            return Err(MergeError::Mismatch(format!(
                "{} is a slice of another sweep (fingerprint {}, not {})",
                dir.display(),
                other.fingerprint,
                info.fingerprint
            ))
            .into());
        }
        if shard.shard.count != count || shard.shard.index != i {
            return Err(MergeError::Mismatch(format!(
                "expected slices 0..{count} of {count} once each; slice {} is {} of {} ({})",
                i,
                shard.shard.index,
                shard.shard.count,
                dir.display()
            ))
            .into());
        }
        if shard.shard.range(info.flights) != (shard.first_flight..shard.first_flight + shard.flights) {
            return Err(MergeError::Mismatch(format!("{}: shard.json does not match its slice", dir.display())).into());
        }
    }
    if shards.len() != count {
        return Err(MergeError::Mismatch(format!("{} of {count} slices given", shards.len())).into());
    }
    let staging = StagingDir::create(out, "quadsim-batch")?;
    write_json(&staging.file("sweep.json"), &info)?;
    let mut runs = RunsWriter::create(&staging.file("runs.csv"))?;
    let mut expected = 0usize;
    for (_, _, dir) in &shards {
        let mut written = Ok(());
        for_each_run(&dir.join("runs.csv"), |row| {
            if row.flight != expected {
                return Err(format!("flight {} where flight {expected} was expected", row.flight));
            }
            expected += 1;
            // A write error is an output error (exit 4), not the shard's.
            written = runs.write(&row);
            written.as_ref().map_err(ToString::to_string).copied()
        })?;
        written?;
    }
    if expected != info.flights {
        return Err(MergeError::Mismatch(format!("the slices hold {expected} of {} flights", info.flights)).into());
    }
    runs.finish()?;
    let mut names = vec!["sweep.json".to_owned(), "runs.csv".to_owned()];
    names.extend(summarise(staging.path(), &info)?);
    staging.commit(&names, "sweep.json")?;
    emit(&format!(
        "sweep `{}`: {} flights from {count} slices\nwrote to {}: {}\n",
        info.sweep,
        info.flights,
        out.display(),
        names.join(", ")
    ))
}

/// One flight's figures, as read back from runs.csv.
#[derive(Debug, Clone, Copy)]
struct Figures {
    values: [Option<f64>; SUMMARY_METRICS.len()],
    diverged: bool,
    lost_track: bool,
}

impl Figures {
    /// The figure `metric` (`None` where it is not defined, or not one of
    /// [`SUMMARY_METRICS`]).
    fn get(&self, metric: Metric) -> Option<f64> {
        let i = SUMMARY_METRICS.iter().position(|m| *m == metric)?;
        self.values[i]
    }
}

/// Statistics of one figure over some flights (the flights where it is defined).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Flights where the figure is defined (not null, not NaN).
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1).
    pub std: f64,
    /// 5th percentile (linear interpolation between order statistics).
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl Stats {
    /// The statistics of `values` (null for an empty set).
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Some(Self {
            n,
            mean,
            std,
            p5: quantile_sorted(&sorted, 0.05),
            p50: quantile_sorted(&sorted, 0.5),
            p95: quantile_sorted(&sorted, 0.95),
        })
    }
}

/// One controller's statistics in a case.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct ControllerSummary {
    controller: ControllerKind,
    flights: usize,
    diverged_share: f64,
    lost_track_share: f64,
    metrics: OrderedMetrics,
}

/// Statistics by figure name, serialised as a JSON object in the order of
/// [`SUMMARY_METRICS`].
#[derive(Debug, Clone, PartialEq)]
struct OrderedMetrics(Vec<(Metric, Option<Stats>)>);

impl Serialize for OrderedMetrics {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, stats) in &self.0 {
            map.serialize_entry(name, stats)?;
        }
        map.end()
    }
}

/// The difference `a - b` of one figure over the draws both flew.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedDifference {
    /// First controller.
    pub a: ControllerKind,
    /// Second controller.
    pub b: ControllerKind,
    /// The figure.
    pub metric: Metric,
    /// Draws where both have it.
    pub n: usize,
    /// Mean of `a - b` (negative: `a` has the smaller figure).
    pub mean_difference: Option<f64>,
    /// Bootstrap 95 % interval of the mean (percentile method).
    pub ci95: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
struct CaseSummary {
    case: String,
    scenario: String,
    draws: usize,
    controllers: Vec<ControllerSummary>,
    paired: Vec<PairedDifference>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
struct Summary {
    sweep: String,
    fingerprint: String,
    flights: usize,
    bootstrap_resamples: usize,
    cases: Vec<CaseSummary>,
    all_cases: CaseSummary,
}

/// Parses runs.csv into `figures[case][controller][draw]`.
fn read_figures(path: &Path, info: &SweepInfo) -> Result<Vec<Vec<Vec<Option<Figures>>>>, MergeError> {
    let mut table: Vec<Vec<Vec<Option<Figures>>>> = info
        .cases
        .iter()
        .map(|c| vec![vec![None; c.draws]; info.controllers.len()])
        .collect();
    let mut rows = 0usize;
    for_each_run(path, |row| {
        let case = info
            .cases
            .iter()
            .position(|c| c.name == row.case)
            .ok_or_else(|| format!("unknown case `{}`", row.case))?;
        let kind = row.controller;
        let controller = info
            .controllers
            .iter()
            .position(|k| *k == kind)
            .ok_or_else(|| format!("controller `{kind}` is not in the sweep"))?;
        let draw = row.draw;
        let slot = table[case][controller]
            .get_mut(draw)
            .ok_or_else(|| format!("draw {draw} past the case's {}", info.cases[case].draws))?;
        if slot.is_some() {
            return Err(format!("case `{}` draw {draw} {kind} twice", row.case));
        }
        *slot = Some(Figures {
            values: SUMMARY_METRICS.map(|m| row.figure(m)),
            diverged: row.diverged,
            lost_track: row.lost_track,
        });
        rows += 1;
        Ok(())
    })?;
    if rows != info.flights {
        return Err(MergeError::Mismatch(format!(
            "{} holds {rows} of {} flights",
            path.display(),
            info.flights
        )));
    }
    Ok(table)
}

/// The mean of `d` and its bootstrap 95 % interval (resamples from `rng`).
pub fn bootstrap_mean(d: &[f64], rng: &mut Rng) -> Option<(f64, [f64; 2])> {
    let n = d.len();
    if n == 0 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let mut means = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    for _ in 0..BOOTSTRAP_RESAMPLES {
        let mut sum = 0.0;
        for _ in 0..n {
            // Multiply-shift: an index in 0..n from 64 random bits.
            let k = ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize;
            sum += d[k];
        }
        means.push(sum / n as f64);
    }
    means.sort_by(f64::total_cmp);
    Some((mean, [quantile_sorted(&means, 0.025), quantile_sorted(&means, 0.975)]))
}

/// Summarises draws `cases` (indices into `table`) as one group.
fn summarise_group(
    name: &str,
    scenario: &str,
    cases: &[usize],
    table: &[Vec<Vec<Option<Figures>>>],
    info: &SweepInfo,
    stream: u64,
) -> CaseSummary {
    let flights_of = |c: usize| -> Vec<Figures> {
        cases
            .iter()
            .flat_map(|&case| table[case][c].iter().flatten().copied())
            .collect()
    };
    let controllers = info
        .controllers
        .iter()
        .enumerate()
        .map(|(c, &kind)| {
            let flights = flights_of(c);
            let share =
                |f: fn(&Figures) -> bool| flights.iter().filter(|x| f(x)).count() as f64 / flights.len().max(1) as f64;
            ControllerSummary {
                controller: kind,
                flights: flights.len(),
                diverged_share: share(|f| f.diverged),
                lost_track_share: share(|f| f.lost_track),
                metrics: OrderedMetrics(
                    SUMMARY_METRICS
                        .iter()
                        .map(|&m| {
                            let values: Vec<f64> = flights
                                .iter()
                                .filter_map(|f| f.get(m))
                                .filter(|v| v.is_finite())
                                .collect();
                            (m, Stats::of(&values))
                        })
                        .collect(),
                ),
            }
        })
        .collect();
    let mut paired = Vec::new();
    let mut pair_number = 0u64;
    for a in 0..info.controllers.len() {
        for b in (a + 1)..info.controllers.len() {
            for metric in PAIRED_METRICS {
                let d: Vec<f64> = cases
                    .iter()
                    .flat_map(|&case| table[case][a].iter().zip(&table[case][b]))
                    .filter_map(
                        |(x, y)| match (x.and_then(|x| x.get(metric)), y.and_then(|y| y.get(metric))) {
                            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(x - y),
                            _ => None,
                        },
                    )
                    .collect();
                // Each interval has its own stream, a function of the sweep's
                // seed, the group and the pair and figure only.
                let mut rng = Rng::from_seed(stream_seed(info.seed ^ 0xB007_5743, (stream << 32) | pair_number));
                pair_number += 1;
                let result = bootstrap_mean(&d, &mut rng);
                paired.push(PairedDifference {
                    a: info.controllers[a],
                    b: info.controllers[b],
                    metric,
                    n: d.len(),
                    mean_difference: result.map(|r| r.0),
                    ci95: result.map(|r| r.1),
                });
            }
        }
    }
    CaseSummary {
        case: name.to_owned(),
        scenario: scenario.to_owned(),
        draws: cases.iter().map(|&c| info.cases[c].draws).sum(),
        controllers,
        paired,
    }
}

/// Reads `dir`/runs.csv and writes summary.json, report.md and the box plots
/// into `dir`; returns their names.
fn summarise(dir: &Path, info: &SweepInfo) -> Result<Vec<String>> {
    let table = read_figures(&dir.join("runs.csv"), info)?;
    let cases: Vec<CaseSummary> = info
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| summarise_group(&c.name, &c.scenario, &[i], &table, info, i as u64))
        .collect();
    let all: Vec<usize> = (0..info.cases.len()).collect();
    let all_cases = summarise_group("all cases", "", &all, &table, info, info.cases.len() as u64);
    let summary = Summary {
        sweep: info.sweep.clone(),
        fingerprint: info.fingerprint.clone(),
        flights: info.flights,
        bootstrap_resamples: BOOTSTRAP_RESAMPLES,
        cases,
        all_cases,
    };
    let mut names = Vec::new();
    for metric in PAIRED_METRICS {
        let name = format!("box_{metric}.png");
        let panels: Vec<BoxPanel> = info
            .cases
            .iter()
            .enumerate()
            .map(|(case, c)| BoxPanel {
                title: c.name.clone(),
                groups: info
                    .controllers
                    .iter()
                    .enumerate()
                    .map(|(k, kind)| {
                        let color = controller_color(*kind);
                        BoxGroup {
                            label: short_name(*kind).to_owned(),
                            color: (color.0, color.1, color.2),
                            values: table[case][k].iter().flatten().filter_map(|f| f.get(metric)).collect(),
                        }
                    })
                    .collect(),
            })
            .collect();
        write_box_plot(
            &dir.join(&name),
            &format!(
                "{}: {metric}, per case and controller ({} flights)",
                info.sweep, info.flights
            ),
            metric.name(),
            &panels,
        )?;
        names.push(name);
    }
    let report = dir.join("report.md");
    std::fs::write(&report, report_markdown(info, &summary)).map_err(output_error(&report))?;
    names.push("report.md".to_owned());
    write_json(&dir.join("summary.json"), &summary)?;
    names.push("summary.json".to_owned());
    Ok(names)
}

/// Under a box: short enough for a narrow panel.
fn short_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Pid => "PID",
        ControllerKind::Backstepping => "BS",
        ControllerKind::IntegralBackstepping => "IBS",
        ControllerKind::Se3 => "SE3",
    }
}

fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.decimals$}"))
}

fn report_markdown(info: &SweepInfo, summary: &Summary) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep `{}`: {} flights\n", info.sweep, info.flights);
    if !info.description.is_empty() {
        let _ = writeln!(md, "{}\n", info.description);
    }
    let _ = writeln!(
        md,
        "Seed {}, fingerprint `{}`. Every draw is flown by every controller ({}); the paired \
         differences are over the same draws, with bootstrap 95 % intervals ({} resamples, percentile \
         method). Percentiles interpolate between order statistics. A figure is left out of a \
         statistic where it is not defined (no disturbance onset, never recovered).\n",
        info.seed,
        info.fingerprint,
        info.controllers
            .iter()
            .map(|k| k.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        BOOTSTRAP_RESAMPLES
    );
    for metric in PAIRED_METRICS {
        let _ = writeln!(md, "![{metric}](box_{metric}.png)\n");
    }
    for case in summary.cases.iter().chain(std::iter::once(&summary.all_cases)) {
        let _ = writeln!(
            md,
            "## {} ({} draws{})\n",
            case.case,
            case.draws,
            if case.scenario.is_empty() {
                String::new()
            } else {
                format!(", scenario `{}`", case.scenario)
            }
        );
        let _ = writeln!(
            md,
            "| controller | flights | rmse_m mean (std) | rmse_m p50 [p5, p95] | max_error_after_m p50 [p95] | steady_state_m p50 [p95] | max_tilt_deg p95 | diverged | lost |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        for c in &case.controllers {
            let get = |m: Metric| c.metrics.0.iter().find(|(n, _)| *n == m).and_then(|(_, s)| *s);
            let rmse = get(Metric::RmseM);
            let after = get(Metric::MaxErrorAfterDisturbanceM);
            let steady = get(Metric::SteadyStateErrorM);
            let tilt = get(Metric::MaxTiltRad);
            let _ = writeln!(
                md,
                "| {} | {} | {} ({}) | {} [{}, {}] | {} [{}] | {} [{}] | {} | {:.1} % | {:.1} % |",
                c.controller,
                c.flights,
                fmt_opt(rmse.map(|s| s.mean), 4),
                fmt_opt(rmse.map(|s| s.std), 4),
                fmt_opt(rmse.map(|s| s.p50), 4),
                fmt_opt(rmse.map(|s| s.p5), 4),
                fmt_opt(rmse.map(|s| s.p95), 4),
                fmt_opt(after.map(|s| s.p50), 4),
                fmt_opt(after.map(|s| s.p95), 4),
                fmt_opt(steady.map(|s| s.p50), 4),
                fmt_opt(steady.map(|s| s.p95), 4),
                fmt_opt(tilt.map(|s| s.p95.to_degrees()), 1),
                100.0 * c.diverged_share,
                100.0 * c.lost_track_share
            );
        }
        let _ = writeln!(
            md,
            "\n| a - b | figure | draws | mean difference | 95 % interval | reading |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for p in &case.paired {
            let reading = match p.ci95 {
                Some([lo, _]) if lo > 0.0 => format!("{} smaller", p.b),
                Some([_, hi]) if hi < 0.0 => format!("{} smaller", p.a),
                Some(_) => "no difference at 95 %".to_owned(),
                None => "-".to_owned(),
            };
            let _ = writeln!(
                md,
                "| {} - {} | {} | {} | {} | {} | {} |",
                p.a,
                p.b,
                p.metric,
                p.n,
                fmt_opt(p.mean_difference, 5),
                p.ci95
                    .map_or_else(|| "-".to_owned(), |[lo, hi]| format!("[{lo:.5}, {hi:.5}]")),
                reading
            );
        }
        md.push('\n');
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_flight_once() {
        for flights in [1usize, 7, 100, 1001] {
            for count in 1..=8usize {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.range(flights);
                    assert_eq!(r.start, next);
                    next = r.end;
                }
                assert_eq!(next, flights);
            }
        }
        assert!(parse_shard("3/3").is_err());
        assert!(parse_shard("0/0").is_err());
        assert_eq!(parse_shard("2/5"), Ok(Shard { index: 2, count: 5 }));
    }

    #[test]
    fn statistics_are_those_of_the_values() {
        let s = Stats::of(&[1.0, 2.0, 3.0, 4.0]).expect("values");
        assert_eq!(s.mean, 2.5);
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(s.p50, 2.5);
        assert!((s.p5 - 1.15).abs() < 1e-12);
        assert!(Stats::of(&[]).is_none());
    }

    #[test]
    fn the_bootstrap_interval_holds_the_mean_and_narrows_with_more_draws() {
        let mut rng = Rng::from_seed(1);
        let noisy = |n: usize, rng: &mut Rng| -> Vec<f64> { (0..n).map(|_| 1.0 + rng.standard_normal()).collect() };
        let small = noisy(20, &mut rng);
        let large = noisy(2000, &mut rng);
        let (m_small, ci_small) = bootstrap_mean(&small, &mut rng).expect("values");
        let (m_large, ci_large) = bootstrap_mean(&large, &mut rng).expect("values");
        assert!(ci_small[0] < m_small && m_small < ci_small[1]);
        assert!(ci_large[0] < 1.0 && 1.0 < ci_large[1], "{ci_large:?}");
        assert!((ci_large[1] - ci_large[0]) < 0.25 * (ci_small[1] - ci_small[0]));
        assert!((m_large - 1.0).abs() < 0.1);
        // The same stream gives the same interval.
        let again = bootstrap_mean(&small, &mut Rng::from_seed(5));
        assert_eq!(again, bootstrap_mean(&small, &mut Rng::from_seed(5)));
    }
}
