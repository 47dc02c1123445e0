//! The summary tables of a set of flights: plain text for stdout, Markdown for docs.

use quad_sim::record::ControllerMetrics;
use quad_sim::{Metric, MetricValue, Metrics};

use crate::FlightRecord;

/// A figure, or `-` where it has no value: `None`, or a number that is not
/// finite (an RMSE with no step after the transient), which metrics.json writes
/// as `null`. Never `NaN`, which would read as a computed result.
fn opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => "-".to_owned(),
    }
}

fn percent(fraction: f64) -> String {
    if fraction.is_finite() {
        format!("{:.1}%", 100.0 * fraction)
    } else {
        "-".to_owned()
    }
}

fn yes_no(v: bool) -> &'static str {
    if v {
        "yes"
    } else {
        "no"
    }
}

/// The stdout summary: one row per controller (`-` where a figure does not apply
/// or has no value, `never` for a recovery that did not happen). `saturated` is
/// the share of steps on which any limit cut the command, then the share of each:
/// rotor floor, rotor ceiling, tilt limit, thrust boost cap.
pub fn summary_table(flights: &[FlightRecord<'_>]) -> String {
    let mut out = format!(
        "{:<22} {:>8} {:>9} {:>9} {:>12} {:>11} {:>9} {:>13} {:>10} {:>7} {:>7} {:>7} {:>7} {:>9} {:>5} {:>8} {:>8}\n",
        "controller",
        "rmse_m",
        "before_m",
        "after_m",
        "max_after_m",
        "recovery_s",
        "steady_m",
        "max_tilt_deg",
        "saturated",
        "floor",
        "ceiling",
        "tilt",
        "boost",
        "diverged",
        "lost",
        "steps",
        "wall_ms"
    );
    for flight in flights {
        let m = &flight.metrics;
        let recovery = match (m.recovery_time_s, m.rmse_after_disturbance_m) {
            (Some(t), _) => format!("{t:.3}"),
            (None, Some(_)) => "never".to_owned(),
            (None, None) => "-".to_owned(),
        };
        out.push_str(&format!(
            "{:<22} {:>8} {:>9} {:>9} {:>12} {:>11} {:>9} {:>13} {:>10} {:>7} {:>7} {:>7} {:>7} {:>9} {:>5} {:>8} {:>8}\n",
            flight.kind.as_str(),
            opt(Some(m.rmse_m), 4),
            opt(m.rmse_before_disturbance_m, 4),
            opt(m.rmse_after_disturbance_m, 4),
            opt(m.max_error_after_disturbance_m, 4),
            recovery,
            opt(Some(m.steady_state_error_m), 4),
            opt(Some(m.max_tilt_rad.to_degrees()), 2),
            percent(m.saturation_fraction),
            percent(m.rotor_floor_fraction),
            percent(m.rotor_ceiling_fraction),
            percent(m.tilt_limit_fraction),
            percent(m.thrust_boost_cap_fraction),
            yes_no(m.diverged),
            yes_no(m.lost_track),
            m.steps,
            opt(Some(1e3 * flight.wall_time_s), 1),
        ));
    }
    out
}

/// A figure's cell in the Markdown table.
fn markdown_cell(metric: Metric, m: &Metrics) -> String {
    match (metric, metric.of(m)) {
        (Metric::RecoveryTimeS, MetricValue::Optional(t)) => {
            t.map_or_else(|| "never (null)".to_owned(), |t| format!("{t:.3}"))
        }
        (Metric::MaxTiltRad, MetricValue::Number(t)) if t.is_finite() => format!("{t:.4} ({:.1} deg)", t.to_degrees()),
        (_, MetricValue::Number(v)) => opt(Some(v), 4),
        (_, MetricValue::Optional(v)) => opt(v, 4),
        (_, MetricValue::Flag(v)) => v.to_string(),
        (_, MetricValue::Count(n)) => n.to_string(),
    }
}

/// The metrics as a Markdown table, one column per controller and one row per
/// `metrics.json` key (the doc pages embed it): the figures of [`Metric::ALL`],
/// then the wall time.
pub fn markdown_table(flights: &[FlightRecord<'_>]) -> String {
    let entries: Vec<ControllerMetrics> = flights.iter().map(FlightRecord::entry).collect();
    let mut out = String::from("| metric |");
    for flight in flights {
        out.push_str(&format!(" `{}` |", flight.kind));
    }
    out.push_str("\n|---|");
    out.push_str(&"---:|".repeat(flights.len()));
    out.push('\n');
    for metric in Metric::ALL {
        out.push_str(&format!("| `{metric}` |"));
        for e in &entries {
            out.push_str(&format!(" {} |", markdown_cell(metric, &e.metrics)));
        }
        out.push('\n');
    }
    out.push_str("| `wall_time_s` |");
    for e in &entries {
        out.push_str(&format!(" {} |", opt(Some(e.wall_time_s), 3)));
    }
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_control::ControllerKind;
    use quad_sim::Metrics;

    fn metrics(recovery_time_s: Option<f64>, after: Option<f64>) -> Metrics {
        Metrics {
            rmse_m: 0.0224,
            rmse_before_disturbance_m: Some(0.0127),
            rmse_after_disturbance_m: after,
            max_error_after_disturbance_m: after.map(|a| 4.0 * a),
            recovery_time_s,
            steady_state_error_m: f64::NAN,
            max_tilt_rad: 0.25,
            saturation_fraction: 0.125,
            rotor_floor_fraction: 0.0,
            rotor_ceiling_fraction: 0.025,
            tilt_limit_fraction: 0.1,
            thrust_boost_cap_fraction: 0.0,
            diverged: false,
            lost_track: recovery_time_s.is_none() && after.is_some(),
            steps: 60_000,
        }
    }

    fn flights() -> [FlightRecord<'static>; 3] {
        let flight = |kind, metrics| FlightRecord {
            kind,
            samples: &[],
            metrics,
            wall_time_s: 3.7301,
        };
        [
            flight(ControllerKind::Pid, metrics(Some(1.37), Some(0.0264))),
            flight(ControllerKind::Backstepping, metrics(None, Some(0.1719))),
            flight(ControllerKind::IntegralBackstepping, metrics(None, None)),
        ]
    }

    #[test]
    fn the_summary_has_a_row_per_flight_and_says_never_or_dash() {
        let text = summary_table(&flights());
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        let cells = |l: &str| l.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
        assert_eq!(
            cells(lines[1]),
            [
                "pid", "0.0224", "0.0127", "0.0264", "0.1056", "1.370", "-", "14.32", "12.5%", "0.0%", "2.5%", "10.0%",
                "0.0%", "no", "no", "60000", "3730.1"
            ]
        );
        assert_eq!(cells(lines[2])[14], "yes", "lost track");
        assert!(
            !text.contains("NaN"),
            "a value that is null in metrics.json is `-`: {text}"
        );
        assert_eq!(cells(lines[2])[5], "never", "an onset and no recovery");
        assert_eq!(cells(lines[3])[5], "-", "no onset");
        assert_eq!(cells(lines[3])[3], "-");
    }

    #[test]
    fn the_markdown_table_has_a_column_per_flight_and_a_row_per_key() {
        let text = markdown_table(&flights());
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "| metric | `pid` | `backstepping` | `integral_backstepping` |"
        );
        assert_eq!(lines[1], "|---|---:|---:|---:|");
        assert_eq!(lines.len(), 2 + quad_sim::record::METRICS_JSON_KEYS.len());
        for (line, key) in lines[2..].iter().zip(quad_sim::record::METRICS_JSON_KEYS) {
            assert!(line.starts_with(&format!("| `{key}` |")), "{line}");
        }
        assert!(
            text.contains("| `recovery_time_s` | 1.370 | never (null) | never (null) |"),
            "{text}"
        );
        assert!(text.contains("| `wall_time_s` | 3.730 | 3.730 | 3.730 |"), "{text}");
        assert!(text.contains("| `steady_state_error_m` | - | - | - |"), "{text}");
        assert!(
            text.contains("| `tilt_limit_fraction` | 0.1000 | 0.1000 | 0.1000 |"),
            "{text}"
        );
        assert!(text.contains("| `lost_track` | false | true | false |"), "{text}");
        assert!(!text.contains("NaN"), "{text}");
    }
}
