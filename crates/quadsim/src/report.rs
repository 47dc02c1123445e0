//! `quadsim report`: the report of flights recorded elsewhere, one controller
//! per directory.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use quad_control::ControllerKind;
use quad_report::FlightRecord;
use quad_sim::record::atomic::StagingDir;
use quad_sim::record::{self, BoundedSeries};

use crate::{create_dir, prepare, write_report, ScenarioArgs, PLOT_SAMPLES};

/// Recorded flights that are missing or do not belong together (exit 5, with
/// `ReadError` for the files themselves).
#[derive(Debug, thiserror::Error)]
pub(crate) enum FlightsError {
    #[error("{} is not a directory", .0.display())]
    NoDirectory(PathBuf),
    #[error(
        "no recorded flight under {}: expected {}/<controller>/metrics.json for one of \
         pid, backstepping, integral_backstepping",
        .0.display(),
        .0.display()
    )]
    NoFlights(PathBuf),
    #[error("{} has no entry for `{kind}`", .path.display())]
    NoEntry { path: PathBuf, kind: ControllerKind },
    #[error("{} is a flight of scenario `{found}`, not of `{expected}` (--scenario)", .path.display())]
    OtherScenario {
        path: PathBuf,
        found: String,
        expected: String,
    },
}

/// Reads the flights recorded under `flights_dir`, one directory per controller,
/// and writes their report to `out`.
pub(crate) fn report(
    args: &ScenarioArgs,
    flights_dir: &Path,
    out: &Path,
    kinds: &[ControllerKind],
    no_plots: bool,
) -> Result<()> {
    let (scenario, note) = prepare(args)?;
    if let Some(note) = note {
        let _ = writeln!(std::io::stderr(), "quadsim: note: {note}");
    }
    if !flights_dir.is_dir() {
        return Err(FlightsError::NoDirectory(flights_dir.to_owned())).context("cannot read the recorded flights");
    }
    let kinds: Vec<ControllerKind> = if kinds.is_empty() {
        ControllerKind::ALL
            .into_iter()
            .filter(|k| flights_dir.join(k.as_str()).join("metrics.json").is_file())
            .collect()
    } else {
        kinds.to_vec()
    };
    if kinds.is_empty() {
        return Err(FlightsError::NoFlights(flights_dir.to_owned()).into());
    }
    let mut recorded: Vec<(ControllerKind, record::ControllerMetrics, BoundedSeries)> = Vec::with_capacity(kinds.len());
    for kind in kinds {
        let dir = flights_dir.join(kind.as_str());
        let metrics_path = dir.join("metrics.json");
        let file = record::read_metrics(&metrics_path).with_context(|| format!("cannot read the flight of {kind}"))?;
        if file.scenario != scenario.name {
            return Err(FlightsError::OtherScenario {
                path: metrics_path,
                found: file.scenario,
                expected: scenario.name.clone(),
            }
            .into());
        }
        let entry = *file.get(kind).ok_or_else(|| FlightsError::NoEntry {
            path: metrics_path.clone(),
            kind,
        })?;
        // Read one row at a time into a bounded series: a long flight's CSV is
        // never held whole.
        let mut series = BoundedSeries::new(if no_plots { 2 } else { PLOT_SAMPLES });
        record::read_samples_with(&dir.join(format!("{kind}.csv")), |s| series.push(s))
            .with_context(|| format!("cannot read the flight of {kind}"))?;
        recorded.push((kind, entry, series));
    }
    create_dir(out)?;
    let flights: Vec<FlightRecord> = recorded
        .iter()
        .map(|(kind, entry, series)| FlightRecord {
            kind: *kind,
            samples: series.samples(),
            metrics: entry.metrics,
            wall_time_s: entry.wall_time_s,
        })
        .collect();
    write_report(
        StagingDir::create(out, "quadsim")?,
        &scenario,
        &flights,
        Vec::new(),
        !no_plots,
    )
}
