//! What a sweep's statistics are written as: summary.json, report.md and the
//! box plots.

use std::path::Path;

use anyhow::Result;

use quad_control::ControllerKind;
use quad_report::plot::controller_color;
use quad_report::{write_box_plot, BoxGroup, BoxPanel};
use quad_sim::Metric;

use super::statistics::{read_figures, summarise_group, CaseSummary, Summary, BOOTSTRAP_RESAMPLES, PAIRED_METRICS};
use super::{output_error, write_json, SweepInfo};

/// Reads `dir`/runs.csv and writes summary.json, report.md and the box plots
/// into `dir`; returns their names.
pub(super) fn summarise(dir: &Path, info: &SweepInfo) -> Result<Vec<String>> {
    let table = read_figures(&dir.join("runs.csv"), info)?;
    let cases: Vec<CaseSummary> = info
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| summarise_group(&c.name, &c.scenario, &[i], &table, info, i as u64))
        .collect();
    let all: Vec<usize> = (0..info.cases.len()).collect();
    let all_cases = summarise_group("all cases", "", &all, &table, info, info.cases.len() as u64);
    let summary = Summary {
        sweep: info.sweep.clone(),
        fingerprint: info.fingerprint.clone(),
        flights: info.flights,
        bootstrap_resamples: BOOTSTRAP_RESAMPLES,
        cases,
        all_cases,
    };
    let mut names = Vec::new();
    for metric in PAIRED_METRICS {
        let name = format!("box_{metric}.png");
        let panels: Vec<BoxPanel> = info
            .cases
            .iter()
            .enumerate()
            .map(|(case, c)| BoxPanel {
                title: c.name.clone(),
                groups: info
                    .controllers
                    .iter()
                    .enumerate()
                    .map(|(k, kind)| {
                        let color = controller_color(*kind);
                        BoxGroup {
                            label: short_name(*kind).to_owned(),
                            color: (color.0, color.1, color.2),
                            values: table[case][k].iter().flatten().filter_map(|f| f.get(metric)).collect(),
                        }
                    })
                    .collect(),
            })
            .collect();
        write_box_plot(
            &dir.join(&name),
            &format!(
                "{}: {metric}, per case and controller ({} flights)",
                info.sweep, info.flights
            ),
            metric.name(),
            &panels,
        )?;
        names.push(name);
    }
    let report = dir.join("report.md");
    std::fs::write(&report, report_markdown(info, &summary)).map_err(output_error(&report))?;
    names.push("report.md".to_owned());
    write_json(&dir.join("summary.json"), &summary)?;
    names.push("summary.json".to_owned());
    Ok(names)
}

/// Under a box: short enough for a narrow panel.
pub(super) fn short_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Pid => "PID",
        ControllerKind::Backstepping => "BS",
        ControllerKind::IntegralBackstepping => "IBS",
        ControllerKind::Se3 => "SE3",
    }
}

pub(super) fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.decimals$}"))
}

pub(super) fn report_markdown(info: &SweepInfo, summary: &Summary) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep `{}`: {} flights\n", info.sweep, info.flights);
    if !info.description.is_empty() {
        let _ = writeln!(md, "{}\n", info.description);
    }
    let _ = writeln!(
        md,
        "Seed {}, fingerprint `{}`. Every draw is flown by every controller ({}); the paired \
         differences are over the same draws, with bootstrap 95 % intervals ({} resamples, percentile \
         method). Percentiles interpolate between order statistics. A figure is left out of a \
         statistic where it is not defined (no disturbance onset, never recovered).\n",
        info.seed,
        info.fingerprint,
        info.controllers
            .iter()
            .map(|k| k.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        BOOTSTRAP_RESAMPLES
    );
    for metric in PAIRED_METRICS {
        let _ = writeln!(md, "![{metric}](box_{metric}.png)\n");
    }
    for case in summary.cases.iter().chain(std::iter::once(&summary.all_cases)) {
        let _ = writeln!(
            md,
            "## {} ({} draws{})\n",
            case.case,
            case.draws,
            if case.scenario.is_empty() {
                String::new()
            } else {
                format!(", scenario `{}`", case.scenario)
            }
        );
        let _ = writeln!(
            md,
            "| controller | flights | rmse_m mean (std) | rmse_m p50 [p5, p95] | max_error_after_m p50 [p95] | steady_state_m p50 [p95] | max_tilt_deg p95 | diverged | lost |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        for c in &case.controllers {
            let get = |m: Metric| c.metrics.0.iter().find(|(n, _)| *n == m).and_then(|(_, s)| *s);
            let rmse = get(Metric::RmseM);
            let after = get(Metric::MaxErrorAfterDisturbanceM);
            let steady = get(Metric::SteadyStateErrorM);
            let tilt = get(Metric::MaxTiltRad);
            let _ = writeln!(
                md,
                "| {} | {} | {} ({}) | {} [{}, {}] | {} [{}] | {} [{}] | {} | {:.1} % | {:.1} % |",
                c.controller,
                c.flights,
                fmt_opt(rmse.map(|s| s.mean), 4),
                fmt_opt(rmse.map(|s| s.std), 4),
                fmt_opt(rmse.map(|s| s.p50), 4),
                fmt_opt(rmse.map(|s| s.p5), 4),
                fmt_opt(rmse.map(|s| s.p95), 4),
                fmt_opt(after.map(|s| s.p50), 4),
                fmt_opt(after.map(|s| s.p95), 4),
                fmt_opt(steady.map(|s| s.p50), 4),
                fmt_opt(steady.map(|s| s.p95), 4),
                fmt_opt(tilt.map(|s| s.p95.to_degrees()), 1),
                100.0 * c.diverged_share,
                100.0 * c.lost_track_share
            );
        }
        let _ = writeln!(
            md,
            "\n| a - b | figure | draws | mean difference | 95 % interval | reading |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for p in &case.paired {
            let reading = match p.ci95 {
                Some([lo, _]) if lo > 0.0 => format!("{} smaller", p.b),
                Some([_, hi]) if hi < 0.0 => format!("{} smaller", p.a),
                Some(_) => "no difference at 95 %".to_owned(),
                None => "-".to_owned(),
            };
            let _ = writeln!(
                md,
                "| {} - {} | {} | {} | {} | {} | {} |",
                p.a,
                p.b,
                p.metric,
                p.n,
                fmt_opt(p.mean_difference, 5),
                p.ci95
                    .map_or_else(|| "-".to_owned(), |[lo, hi]| format!("[{lo:.5}, {hi:.5}]")),
                reading
            );
        }
        md.push('\n');
    }
    md
}
