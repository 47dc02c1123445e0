//! `quadsim replay`, and the recording of `quadsim run --mcap`.

use std::path::Path;

use anyhow::{Context, Result};

use quad_control::ControllerKind;
use quad_sim::load_scenario;

use crate::{emit, prepare, ScenarioArgs, TooDifferent};

/// `quadsim run --mcap`: the flight again (in-process flights are
/// deterministic), recorded with the nodes' topics.
pub(crate) fn record_mcap(args: &ScenarioArgs, kind: ControllerKind, path: &Path) -> Result<()> {
    let (scenario, _) = prepare(args)?;
    let (_, summary) = quad_mcap::in_process::record_flight(&scenario, kind, path).map_err(|e| match e {
        quad_mcap::in_process::RecordError::Write(e) => anyhow::Error::new(e),
        other => anyhow::Error::new(other),
    })?;
    let counts: Vec<String> = summary.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
    emit(&format!("recorded {}: {}\n", summary.path.display(), counts.join(", ")))
}

/// `quadsim replay`.
pub(crate) fn replay(
    recording: &Path,
    scenario: Option<&Path>,
    controller: Option<ControllerKind>,
    odometry_topic: Option<String>,
    max_difference: Option<f64>,
    json: bool,
) -> Result<()> {
    let scenario = match scenario {
        Some(path) => Some(load_scenario(path).with_context(|| format!("cannot load scenario {}", path.display()))?),
        None => None,
    };
    let options = quad_mcap::replay::ReplayOptions {
        scenario,
        controller,
        odometry_topic,
    };
    let report = quad_mcap::replay::replay(recording, &options)
        .with_context(|| format!("cannot replay {}", recording.display()))?;
    let largest = report.largest_state_difference();
    let text = if json {
        let at = |d: &quad_mcap::replay::LargestDifference| serde_json::json!({"value": d.value, "t_s": d.t_s});
        serde_json::to_string_pretty(&serde_json::json!({
            "recording": recording.display().to_string(),
            "scenario": report.scenario_name,
            "scenario_from": report.scenario_from,
            "flown_by": report.flown_by.as_str(),
            "controller": report.controller.as_str(),
            "odometry_topic": report.odometry_topic,
            "recorded_odometries": report.recorded_odometries,
            "compared_odometries": report.compared_odometries,
            "unmatched_odometries": report.unmatched_odometries,
            "missing_odometries": report.missing_odometries,
            "compared_commands": report.compared_commands,
            "largest_state_difference": largest,
            "position_m": at(&report.position_m),
            "velocity_mps": at(&report.velocity_mps),
            "attitude_rad": at(&report.attitude_rad),
            "body_rates_radps": at(&report.body_rates_radps),
            "rotor_thrust_n": at(&report.rotor_thrust_n),
        }))? + "\n"
    } else {
        let line = |name: &str, d: &quad_mcap::replay::LargestDifference| {
            format!("  {name:<18} {:.3e} (at t = {:.3} s)\n", d.value, d.t_s)
        };
        format!(
            "replayed {}: scenario `{}` (from the {}), {}, flown by the {}\n\
             odometry {}: {} recorded, {} compared, {} beyond the in-process flight, {} control updates not \
             recorded; {} commands compared\n\
             largest difference from the in-process flight:\n{}{}{}{}{}\
             largest state difference: {:e}\n",
            recording.display(),
            report.scenario_name,
            if report.scenario_from == "given" {
                "command line"
            } else {
                "recording"
            },
            report.controller,
            match report.flown_by {
                quad_mcap::replay::FlownBy::InProcess => "in-process loop",
                quad_mcap::replay::FlownBy::Nodes => "nodes (the law sees the odometry message)",
            },
            report.odometry_topic,
            report.recorded_odometries,
            report.compared_odometries,
            report.unmatched_odometries,
            report.missing_odometries,
            report.compared_commands,
            line("position_m", &report.position_m),
            line("velocity_mps", &report.velocity_mps),
            line("attitude_rad", &report.attitude_rad),
            line("body_rates_radps", &report.body_rates_radps),
            line("rotor_thrust_n", &report.rotor_thrust_n),
            largest
        )
    };
    emit(&text)?;
    match max_difference {
        // NaN (a recorded non-finite state) is never within.
        Some(allowed) if largest.is_nan() || largest > allowed => Err(TooDifferent {
            found: largest,
            allowed,
        }
        .into()),
        _ => Ok(()),
    }
}
