//! The outputs of a flight over DDS, in the formats every flight of the project
//! shares (`quad_sim::record`): `metrics.json` and `<controller>.csv`. The plant
//! draws no figures; `quadsim report` makes them from these files.

use std::path::Path;

use anyhow::Context as _;
use quad_control::ControllerKind;
use quad_model::VehicleState;
use quad_sim::record::{write_metrics, write_samples, ControllerMetrics, MetricsFile};
use quad_sim::{Metrics, Sample, Scenario};

/// Writes the run of `kind` to `dir`. `_final_state` is not written (kept so that
/// the plant's call stays as it is while the node is rewritten).
pub fn write_run(
    dir: &Path,
    scenario: &Scenario,
    kind: ControllerKind,
    samples: &[Sample],
    metrics: &Metrics,
    _final_state: VehicleState,
    wall_time_s: f64,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut file = MetricsFile::new(scenario.name.clone());
    file.insert(kind, ControllerMetrics::new(*metrics, wall_time_s));
    write_metrics(&dir.join("metrics.json"), &file)?;
    write_samples(&dir.join(format!("{kind}.csv")), samples)?;
    Ok(())
}
