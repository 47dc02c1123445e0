//! `quadsim batch` (a run): the flights in parallel, their rows written in
//! flight order, and the progress on stderr.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use rayon::prelude::*;

use quad_sim::record::atomic::StagingDir;
use quad_sim::record::CsvSink;
use quad_sim::{load_sweep, simulate, simulate_into, RecordOptions, StreamError, Sweep};

use super::report::summarise;
use super::runs::{RunRow, RunsWriter};
use super::{emit, output_error, write_json, Shard, ShardInfo, SweepInfo};

/// Flights handed to the thread pool at a time: the rows of one chunk are
/// written before the next is flown, so memory does not grow with the sweep.
pub(super) const CHUNK_FLIGHTS: usize = 512;

/// `--keep-series`: one sample every this many seconds.
pub(super) const SERIES_PERIOD_S: f64 = 0.01;

pub(super) fn run(
    sweep_path: &Path,
    out: &Path,
    threads: usize,
    shard: Option<Shard>,
    keep_series: bool,
) -> Result<()> {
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
pub(super) fn fly(sweep: &Sweep, flight: usize, series_dir: Option<PathBuf>) -> Result<RunRow> {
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
pub(super) struct Progress {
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
