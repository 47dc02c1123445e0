//! The statistics of a sweep, from runs.csv as read back: per controller and
//! case, and the paired differences with their bootstrap intervals.

use std::path::Path;

use anyhow::Result;
use serde::Serialize;

use quad_control::ControllerKind;
use quad_model::rng::Rng;
use quad_report::boxplot::quantile_sorted;
use quad_sim::sweep::stream_seed;
use quad_sim::Metric;

use super::runs::for_each_run;
use super::{MergeError, SweepInfo};

/// Bootstrap resamples behind each 95 % interval.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The figures summarised for every controller (the numbers of runs.csv).
pub const SUMMARY_METRICS: [Metric; 8] = [
    Metric::RmseM,
    Metric::RmseBeforeDisturbanceM,
    Metric::RmseAfterDisturbanceM,
    Metric::MaxErrorAfterDisturbanceM,
    Metric::RecoveryTimeS,
    Metric::SteadyStateErrorM,
    Metric::MaxTiltRad,
    Metric::SaturationFraction,
];

/// The figures compared pair by pair, and drawn as box plots.
pub const PAIRED_METRICS: [Metric; 4] = [
    Metric::RmseM,
    Metric::MaxErrorAfterDisturbanceM,
    Metric::SteadyStateErrorM,
    Metric::MaxTiltRad,
];

/// One flight's figures, as read back from runs.csv.
#[derive(Debug, Clone, Copy)]
pub(super) struct Figures {
    pub(super) values: [Option<f64>; SUMMARY_METRICS.len()],
    pub(super) diverged: bool,
    pub(super) lost_track: bool,
}

impl Figures {
    /// The figure `metric` (`None` where it is not defined, or not one of
    /// [`SUMMARY_METRICS`]).
    pub(super) fn get(&self, metric: Metric) -> Option<f64> {
        let i = SUMMARY_METRICS.iter().position(|m| *m == metric)?;
        self.values[i]
    }
}

/// Statistics of one figure over some flights (the flights where it is defined).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Flights where the figure is defined (not null, not NaN).
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1).
    pub std: f64,
    /// 5th percentile (linear interpolation between order statistics).
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl Stats {
    /// The statistics of `values` (null for an empty set).
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Some(Self {
            n,
            mean,
            std,
            p5: quantile_sorted(&sorted, 0.05),
            p50: quantile_sorted(&sorted, 0.5),
            p95: quantile_sorted(&sorted, 0.95),
        })
    }
}

/// One controller's statistics in a case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(super) struct ControllerSummary {
    pub(super) controller: ControllerKind,
    pub(super) flights: usize,
    pub(super) diverged_share: f64,
    pub(super) lost_track_share: f64,
    pub(super) metrics: OrderedMetrics,
}

/// Statistics by figure name, serialised as a JSON object in the order of
/// [`SUMMARY_METRICS`].
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OrderedMetrics(pub(super) Vec<(Metric, Option<Stats>)>);

impl Serialize for OrderedMetrics {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, stats) in &self.0 {
            map.serialize_entry(name, stats)?;
        }
        map.end()
    }
}

/// The difference `a - b` of one figure over the draws both flew.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedDifference {
    /// First controller.
    pub a: ControllerKind,
    /// Second controller.
    pub b: ControllerKind,
    /// The figure.
    pub metric: Metric,
    /// Draws where both have it.
    pub n: usize,
    /// Mean of `a - b` (negative: `a` has the smaller figure).
    pub mean_difference: Option<f64>,
    /// Bootstrap 95 % interval of the mean (percentile method).
    pub ci95: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub(super) struct CaseSummary {
    pub(super) case: String,
    pub(super) scenario: String,
    pub(super) draws: usize,
    pub(super) controllers: Vec<ControllerSummary>,
    pub(super) paired: Vec<PairedDifference>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub(super) struct Summary {
    pub(super) sweep: String,
    pub(super) fingerprint: String,
    pub(super) flights: usize,
    pub(super) bootstrap_resamples: usize,
    pub(super) cases: Vec<CaseSummary>,
    pub(super) all_cases: CaseSummary,
}

/// Parses runs.csv into `figures[case][controller][draw]`.
pub(super) fn read_figures(path: &Path, info: &SweepInfo) -> Result<Vec<Vec<Vec<Option<Figures>>>>, MergeError> {
    let mut table: Vec<Vec<Vec<Option<Figures>>>> = info
        .cases
        .iter()
        .map(|c| vec![vec![None; c.draws]; info.controllers.len()])
        .collect();
    let mut rows = 0usize;
    for_each_run(path, |row| {
        let case = info
            .cases
            .iter()
            .position(|c| c.name == row.case)
            .ok_or_else(|| format!("unknown case `{}`", row.case))?;
        let kind = row.controller;
        let controller = info
            .controllers
            .iter()
            .position(|k| *k == kind)
            .ok_or_else(|| format!("controller `{kind}` is not in the sweep"))?;
        let draw = row.draw;
        let slot = table[case][controller]
            .get_mut(draw)
            .ok_or_else(|| format!("draw {draw} past the case's {}", info.cases[case].draws))?;
        if slot.is_some() {
            return Err(format!("case `{}` draw {draw} {kind} twice", row.case));
        }
        *slot = Some(Figures {
            values: SUMMARY_METRICS.map(|m| row.figure(m)),
            diverged: row.diverged,
            lost_track: row.lost_track,
        });
        rows += 1;
        Ok(())
    })?;
    if rows != info.flights {
        return Err(MergeError::Mismatch(format!(
            "{} holds {rows} of {} flights",
            path.display(),
            info.flights
        )));
    }
    Ok(table)
}

/// The mean of `d` and its bootstrap 95 % interval (resamples from `rng`).
pub fn bootstrap_mean(d: &[f64], rng: &mut Rng) -> Option<(f64, [f64; 2])> {
    let n = d.len();
    if n == 0 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let mut means = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    for _ in 0..BOOTSTRAP_RESAMPLES {
        let mut sum = 0.0;
        for _ in 0..n {
            // Multiply-shift: an index in 0..n from 64 random bits.
            let k = ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize;
            sum += d[k];
        }
        means.push(sum / n as f64);
    }
    means.sort_by(f64::total_cmp);
    Some((mean, [quantile_sorted(&means, 0.025), quantile_sorted(&means, 0.975)]))
}

/// Summarises draws `cases` (indices into `table`) as one group.
pub(super) fn summarise_group(
    name: &str,
    scenario: &str,
    cases: &[usize],
    table: &[Vec<Vec<Option<Figures>>>],
    info: &SweepInfo,
    stream: u64,
) -> CaseSummary {
    let flights_of = |c: usize| -> Vec<Figures> {
        cases
            .iter()
            .flat_map(|&case| table[case][c].iter().flatten().copied())
            .collect()
    };
    let controllers = info
        .controllers
        .iter()
        .enumerate()
        .map(|(c, &kind)| {
            let flights = flights_of(c);
            let share =
                |f: fn(&Figures) -> bool| flights.iter().filter(|x| f(x)).count() as f64 / flights.len().max(1) as f64;
            ControllerSummary {
                controller: kind,
                flights: flights.len(),
                diverged_share: share(|f| f.diverged),
                lost_track_share: share(|f| f.lost_track),
                metrics: OrderedMetrics(
                    SUMMARY_METRICS
                        .iter()
                        .map(|&m| {
                            let values: Vec<f64> = flights
                                .iter()
                                .filter_map(|f| f.get(m))
                                .filter(|v| v.is_finite())
                                .collect();
                            (m, Stats::of(&values))
                        })
                        .collect(),
                ),
            }
        })
        .collect();
    let mut paired = Vec::new();
    let mut pair_number = 0u64;
    for a in 0..info.controllers.len() {
        for b in (a + 1)..info.controllers.len() {
            for metric in PAIRED_METRICS {
                let d: Vec<f64> = cases
                    .iter()
                    .flat_map(|&case| table[case][a].iter().zip(&table[case][b]))
                    .filter_map(
                        |(x, y)| match (x.and_then(|x| x.get(metric)), y.and_then(|y| y.get(metric))) {
                            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(x - y),
                            _ => None,
                        },
                    )
                    .collect();
                // Each interval has its own stream, a function of the sweep's
                // seed, the group and the pair and figure only.
                let mut rng = Rng::from_seed(stream_seed(info.seed ^ 0xB007_5743, (stream << 32) | pair_number));
                pair_number += 1;
                let result = bootstrap_mean(&d, &mut rng);
                paired.push(PairedDifference {
                    a: info.controllers[a],
                    b: info.controllers[b],
                    metric,
                    n: d.len(),
                    mean_difference: result.map(|r| r.0),
                    ci95: result.map(|r| r.1),
                });
            }
        }
    }
    CaseSummary {
        case: name.to_owned(),
        scenario: scenario.to_owned(),
        draws: cases.iter().map(|&c| info.cases[c].draws).sum(),
        controllers,
        paired,
    }
}
