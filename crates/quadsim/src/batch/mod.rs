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
//!
//! By job: `run` flies, `runs` is the runs.csv format, `merge` joins slices,
//! `statistics` computes from runs.csv, `report` writes what it computed.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};

use quad_control::ControllerKind;
use quad_sim::Sweep;

mod merge;
mod report;
mod run;
mod runs;
mod statistics;
#[cfg(test)]
mod tests;

use merge::merge;
use run::run;
use statistics::SUMMARY_METRICS;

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
