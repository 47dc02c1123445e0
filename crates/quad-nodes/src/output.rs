//! What a plant writes for a flight, in the formats every flight of the project
//! shares (`quad_sim::record`): `<controller>.csv`, streamed as the flight goes
//! (memory does not grow with the flight), `metrics.json` and the flight
//! report `report.json` (`quad_node_core::report`) at the end. The plant draws
//! no figures; `quadsim report` makes them from these files.
//!
//! Each file is written under a staging name and renamed into place whole
//! (`quad_sim::record::atomic`), `metrics.json` last, so a directory that holds a `metrics.json`
//! holds a whole flight; a flight that fails to write leaves no file that looks
//! complete.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use quad_control::ControllerKind;
use quad_node_core::report::FlightReport;
use quad_sim::record::atomic::{write_atomically, AtomicFile};
use quad_sim::record::{write_metrics, ControllerMetrics, CsvSink, MetricsFile};
use quad_sim::Sample;

/// An open flight output directory.
pub struct FlightOutput {
    dir: PathBuf,
    kind: ControllerKind,
    /// Under its staging name until [`FlightOutput::finish`] (quad_sim::record::atomic).
    csv: CsvSink<AtomicFile>,
}

impl FlightOutput {
    /// Creates `dir` if needed and starts the CSV of `kind`: called at start-up,
    /// so an unwritable directory is refused before the flight, not after it.
    pub fn create(dir: &Path, kind: ControllerKind) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create output_dir {}", dir.display()))?;
        let file = AtomicFile::create(&dir.join(format!("{kind}.csv"))).context("output_dir")?;
        let csv = CsvSink::new(file).with_context(|| format!("output_dir {}", dir.display()))?;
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
        self.csv.finish()?.commit()?;
        write_atomically(&self.dir.join("report.json"), report.to_json().as_bytes())?;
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
        // Dropped uncommitted, the staging file goes.
        drop(self.csv);
    }
}
