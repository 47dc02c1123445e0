//! `flight_report`: merges the outputs of several DDS flights (one directory per
//! controller, as the plant writes them with `output_dir`) into the outputs
//! `quadsim compare` writes: one `metrics.json` for all controllers, the PNG
//! figures with the controllers overlaid, and the summary table on stdout.
//!
//! `flight_report --scenario FILE --out DIR` reads `DIR/<controller>/metrics.json`
//! and `DIR/<controller>/<controller>.csv` for every controller present.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _};
use quad_control::ControllerKind;
use quad_model::{EulerAngles, VehicleState};
use quad_sim::{load_scenario, Metrics, Sample, SimResult};
use quadsim::report::{summary_table, write_text, CSV_COLUMNS};
use quadsim::{ControllerRun, MetricsFile};

fn read_samples(path: &Path) -> anyhow::Result<Vec<Sample>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| anyhow!("{} is empty", path.display()))?
        .split(',')
        .collect();
    if header != CSV_COLUMNS {
        bail!("{}: unexpected columns {header:?}", path.display());
    }
    let mut samples = Vec::new();
    for (n, line) in lines.enumerate() {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}: line {}", path.display(), n + 2))?;
        if v.len() != CSV_COLUMNS.len() {
            bail!("{}: line {} has {} fields", path.display(), n + 2, v.len());
        }
        let three = |i: usize| [v[i], v[i + 1], v[i + 2]];
        samples.push(Sample {
            t_s: v[0],
            reference_position_m: three(1),
            position_m: three(4),
            velocity_mps: three(7),
            attitude_rad: three(10),
            body_rates_radps: three(13),
            thrust_n: v[16],
            moment_nm: three(17),
            rotor_thrusts_n: [v[20], v[21], v[22], v[23]],
            wind_mps: three(24),
            error_m: v[30],
            saturated: v[31] != 0.0,
            lyapunov: None,
        });
    }
    Ok(samples)
}

fn main() {
    if let Err(e) = run() {
        eprintln!("flight_report: error: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut scenario_path: Option<PathBuf> = None;
    let mut out: Option<PathBuf> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--scenario" => scenario_path = it.next().map(PathBuf::from),
            "--out" => out = it.next().map(PathBuf::from),
            "-h" | "--help" => {
                println!("flight_report --scenario FILE --out DIR: merge DIR/<controller>/ flight outputs");
                return Ok(());
            }
            other => bail!("unknown argument {other} (see --help)"),
        }
    }
    let scenario_path = scenario_path.ok_or_else(|| anyhow!("--scenario FILE is required"))?;
    let out = out.ok_or_else(|| anyhow!("--out DIR is required"))?;
    let scenario = load_scenario(&scenario_path)?;
    let mut runs = Vec::new();
    for kind in ControllerKind::ALL {
        let dir = out.join(kind.as_str());
        let metrics_path = dir.join("metrics.json");
        if !metrics_path.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&metrics_path)?;
        let json: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}", metrics_path.display()))?;
        let entry = &json["controllers"][kind.as_str()];
        let metrics: Metrics =
            serde_json::from_value(entry.clone()).with_context(|| format!("{}", metrics_path.display()))?;
        let wall_time_s = entry["wall_time_s"].as_f64().unwrap_or(f64::NAN);
        let samples = read_samples(&dir.join(format!("{kind}.csv")))?;
        let last = samples.last().ok_or_else(|| anyhow!("{kind}: no samples"))?;
        let mut final_state = VehicleState::hover(&scenario.vehicle, last.position_m.into(), 0.0);
        final_state.attitude = EulerAngles {
            roll_rad: last.attitude_rad[0],
            pitch_rad: last.attitude_rad[1],
            yaw_rad: last.attitude_rad[2],
        }
        .to_quaternion();
        runs.push(ControllerRun {
            kind,
            result: SimResult {
                controller: kind,
                samples,
                metrics,
                final_state,
            },
            wall_time_s,
        });
    }
    if runs.is_empty() {
        bail!("no flight outputs under {}", out.display());
    }
    write_text(
        &out.join("metrics.json"),
        &MetricsFile::new(&scenario.name, &runs).to_json(),
    )?;
    quadsim::plot::write_figures(&out, &scenario, &runs)?;
    print!("{}", summary_table(&runs));
    println!("flight_report: wrote {}/metrics.json and the figures", out.display());
    Ok(())
}
