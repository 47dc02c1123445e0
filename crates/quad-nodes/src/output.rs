//! What a plant writes for a flight, in the formats every flight of the project
//! shares (`quad_sim::record`): `<controller>.csv`, streamed as the flight goes
//! (memory does not grow with the flight), `metrics.json` and the flight
//! report `report.json` (`quad_node_core::report`) at the end. The plant draws
//! no figures; `quadsim report` makes them from these files.
//!
//! The CSV is written under a temporary name and renamed when the flight is
//! over, and `metrics.json` last, so a directory that holds a `metrics.json`
//! holds a whole flight; a flight that fails to write leaves no file that looks
//! complete.

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use quad_control::ControllerKind;
use quad_node_core::report::FlightReport;
use quad_sim::record::{write_metrics, ControllerMetrics, CsvSink, MetricsFile};
use quad_sim::Sample;

/// Writes `text` to `path` whole or not at all: into a temporary file beside
/// it (`.NAME.partial`, same directory, so the rename stays on one file
/// system), then renamed over `path`. A reader that sees `path` sees all of it.
pub fn write_atomically(path: &Path, text: &str) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("{} names no file", path.display()))?;
    let partial = path.with_file_name(format!(".{}.partial", name.to_string_lossy()));
    std::fs::write(&partial, text).with_context(|| format!("cannot write {}", partial.display()))?;
    if let Err(e) = std::fs::rename(&partial, path) {
        let _ = std::fs::remove_file(&partial);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    Ok(())
}

/// An open flight output directory.
pub struct FlightOutput {
    dir: PathBuf,
    kind: ControllerKind,
    partial_csv: PathBuf,
    csv: CsvSink<File>,
}

impl FlightOutput {
    /// Creates `dir` if needed and starts the CSV of `kind`: called at start-up,
    /// so an unwritable directory is refused before the flight, not after it.
    pub fn create(dir: &Path, kind: ControllerKind) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create output_dir {}", dir.display()))?;
        let partial_csv = dir.join(format!(".{kind}.csv.partial"));
        let csv = CsvSink::create(&partial_csv).with_context(|| format!("output_dir {}", dir.display()))?;
        // An earlier flight's results in the same place would look like this one's.
        for stale in [
            dir.join("metrics.json"),
            dir.join("report.json"),
            dir.join(format!("{kind}.csv")),
        ] {
            if stale.exists() {
                std::fs::remove_file(&stale).with_context(|| format!("cannot replace {}", stale.display()))?;
            }
        }
        Ok(Self {
            dir: dir.to_owned(),
            kind,
            partial_csv,
            csv,
        })
    }

    /// Appends recorded steps to the CSV.
    pub fn write(&mut self, samples: &[Sample]) -> anyhow::Result<()> {
        for s in samples {
            self.csv.write(s)?;
        }
        Ok(())
    }

    /// Ends the flight's files: the CSV under its name, the flight report, then
    /// `metrics.json`.
    pub fn finish(self, report: &FlightReport) -> anyhow::Result<PathBuf> {
        self.csv.finish()?;
        let csv = self.dir.join(format!("{}.csv", self.kind));
        std::fs::rename(&self.partial_csv, &csv).with_context(|| format!("cannot write {}", csv.display()))?;
        write_atomically(&self.dir.join("report.json"), &report.to_json())?;
        let mut file = MetricsFile::new(&report.scenario);
        file.insert(
            self.kind,
            ControllerMetrics::new(report.summary.metrics, report.wall_time_s),
        );
        write_metrics(&self.dir.join("metrics.json"), &file)?;
        Ok(self.dir)
    }

    /// Removes the unfinished CSV (the flight failed).
    pub fn abandon(self) {
        drop(self.csv);
        let _ = std::fs::remove_file(&self.partial_csv);
    }
}
