//! The outputs of a flight over DDS, written exactly as `quadsim` writes its own:
//! `metrics.json`, `<controller>.csv`, and the PNG figures.

use std::path::Path;

use anyhow::Context as _;
use quad_control::ControllerKind;
use quad_model::VehicleState;
use quad_sim::{Metrics, Sample, Scenario, SimResult};
use quadsim::report::{write_csv, write_text};
use quadsim::{ControllerRun, MetricsFile};

/// Writes the run of `kind` to `dir`.
pub fn write_run(
    dir: &Path,
    scenario: &Scenario,
    kind: ControllerKind,
    samples: &[Sample],
    metrics: &Metrics,
    final_state: VehicleState,
    wall_time_s: f64,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let runs = [ControllerRun {
        kind,
        result: SimResult {
            controller: kind,
            samples: samples.to_vec(),
            metrics: *metrics,
            final_state,
        },
        wall_time_s,
    }];
    write_text(
        &dir.join("metrics.json"),
        &MetricsFile::new(&scenario.name, &runs).to_json(),
    )?;
    write_csv(&dir.join(format!("{kind}.csv")), samples)?;
    quadsim::plot::write_figures(dir, scenario, &runs)?;
    Ok(())
}
