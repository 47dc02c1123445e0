//! What a plant writes for a flight, in the formats every flight of the project
//! shares (`quad_sim::record`): `<controller>.csv`, streamed as the flight goes
//! (memory does not grow with the flight), `metrics.json` and the plant's own
//! counters `plant.json` at the end. The plant draws no figures; `quadsim
//! report` makes them from these files.
//!
//! The CSV is written under a temporary name and renamed when the flight is
//! over, and `metrics.json` last, so a directory that holds a `metrics.json`
//! holds a whole flight; a flight that fails to write leaves no file that looks
//! complete.

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use quad_control::ControllerKind;
use quad_sim::record::{write_metrics, ControllerMetrics, CsvSink, MetricsFile};
use quad_sim::{Metrics, Sample};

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
            dir.join("plant.json"),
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

    /// Ends the flight's files: the CSV under its name, the plant's counters,
    /// then `metrics.json`.
    pub fn finish(
        self,
        scenario_name: &str,
        metrics: &Metrics,
        wall_time_s: f64,
        plant_counters: &serde_json::Value,
    ) -> anyhow::Result<PathBuf> {
        self.csv.finish()?;
        let csv = self.dir.join(format!("{}.csv", self.kind));
        std::fs::rename(&self.partial_csv, &csv).with_context(|| format!("cannot write {}", csv.display()))?;
        let counters = self.dir.join("plant.json");
        std::fs::write(&counters, serde_json::to_string_pretty(plant_counters)? + "\n")
            .with_context(|| format!("cannot write {}", counters.display()))?;
        let mut file = MetricsFile::new(scenario_name);
        file.insert(self.kind, ControllerMetrics::new(*metrics, wall_time_s));
        write_metrics(&self.dir.join("metrics.json"), &file)?;
        Ok(self.dir)
    }

    /// Removes the unfinished CSV (the flight failed).
    pub fn abandon(self) {
        drop(self.csv);
        let _ = std::fs::remove_file(&self.partial_csv);
    }
}
