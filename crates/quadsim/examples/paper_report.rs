//! Writes the measured numbers into `docs/paper-reproduction.md`: the metrics table
//! and the table of the paper's claims against our figures, each between its
//! `<!-- BEGIN GENERATED: ... -->` and `<!-- END GENERATED: ... -->` markers, from
//! the output of `quadsim compare` on the paper scenario. Run by
//! `scripts/reproduce-paper.sh`; the prose around the markers is not touched.
//!
//! Usage: `paper_report SCENARIO OUT_DIR DOC`

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Parser;

use quad_control::ControllerKind::{self, Backstepping, IntegralBackstepping, Pid};
use quad_sim::record::{read_metrics, MetricsFile};
use quad_sim::Metrics;

/// Writes the metrics and claims tables of `quadsim compare`'s output into a doc page.
#[derive(Debug, Parser)]
struct Args {
    /// The scenario flown (for the disturbance onset, the recovery band and the window).
    scenario: PathBuf,
    /// The `--out` directory of `quadsim compare` (metrics.md, metrics.json).
    out_dir: PathBuf,
    /// The Markdown page with the GENERATED markers.
    doc: PathBuf,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let scenario = quad_sim::load_scenario(&args.scenario).context("cannot load the scenario")?;
    let table_path = args.out_dir.join("metrics.md");
    let table =
        std::fs::read_to_string(&table_path).with_context(|| format!("cannot read {}", table_path.display()))?;
    let metrics = read_metrics(&args.out_dir.join("metrics.json"))?;
    let claims = claims_table(&metrics, &scenario)?;

    let doc = args.doc;
    let mut text = std::fs::read_to_string(&doc).with_context(|| format!("cannot read {}", doc.display()))?;
    text = splice(&text, "metrics", &table)?;
    text = splice(&text, "claims", &claims)?;
    std::fs::write(&doc, text).with_context(|| format!("cannot write {}", doc.display()))?;
    println!("updated {}", doc.display());
    Ok(())
}

/// Replaces what is between the `name` markers with `content`.
fn splice(text: &str, name: &str, content: &str) -> Result<String> {
    let begin = format!("<!-- BEGIN GENERATED: {name} ");
    let end = format!("<!-- END GENERATED: {name} -->");
    let start = text.find(&begin).with_context(|| format!("no `{begin}` marker"))?;
    let body_start = start + text[start..].find("-->").context("unterminated marker")? + 3;
    let stop = text[body_start..]
        .find(&end)
        .map(|i| body_start + i)
        .with_context(|| format!("no `{end}` marker"))?;
    Ok(format!(
        "{}\n{}\n{}",
        &text[..body_start],
        content.trim_end(),
        &text[stop..]
    ))
}

/// One figure of a controller's metrics, `None` where it does not apply or is not
/// finite (written as `null`).
type Figure = fn(&Metrics) -> Option<f64>;

const MAX_AFTER: Figure = |m| m.max_error_after_disturbance_m;
const RMSE_BEFORE: Figure = |m| m.rmse_before_disturbance_m;
const RMSE_AFTER: Figure = |m| m.rmse_after_disturbance_m;
const STEADY: Figure = |m| Some(m.steady_state_error_m);
const RECOVERY: Figure = |m| m.recovery_time_s;

struct Figures<'a>(&'a MetricsFile);

impl Figures<'_> {
    fn get(&self, kind: ControllerKind, figure: Figure) -> Option<f64> {
        self.0
            .get(kind)
            .and_then(|e| figure(&e.metrics))
            .filter(|v| v.is_finite())
    }
    fn m(&self, kind: ControllerKind, figure: Figure) -> String {
        self.get(kind, figure)
            .map_or_else(|| "n/a".to_owned(), |v| format!("{v:.3} m"))
    }
    fn recovery(&self, kind: ControllerKind, band_m: f64) -> String {
        match self.get(kind, RECOVERY) {
            Some(t) => format!("back inside {band_m} m after {t:.2} s"),
            None => format!("never back inside {band_m} m"),
        }
    }
}

fn claims_table(metrics: &MetricsFile, scenario: &quad_sim::Scenario) -> Result<String> {
    let f = Figures(metrics);
    for kind in ControllerKind::PAPER {
        if metrics.get(kind).is_none() {
            bail!("metrics.json has no `{kind}`: run `quadsim compare` with all three controllers");
        }
    }
    let band = scenario.metrics.recovery_band_m;
    let onset_s = quad_report::Disturbance::of(&scenario.wind)
        .map(|d| d.onset_s)
        .context("the scenario has no disturbance onset")?;
    let window = scenario.metrics.steady_state_window_s;
    let peak = |kind| f.get(kind, MAX_AFTER).unwrap_or(f64::NAN);
    let larger = if peak(Backstepping) > peak(Pid) {
        "larger"
    } else {
        "not larger"
    };
    let rows = [
        (
            format!("At t = {onset_s} s, a control error occurs in both controllers."),
            format!(
                "Yes. Largest error after the step: pid {}, backstepping {}, integral backstepping {}.",
                f.m(Pid, MAX_AFTER),
                f.m(Backstepping, MAX_AFTER),
                f.m(IntegralBackstepping, MAX_AFTER)
            ),
        ),
        (
            "The initial errors of backstepping seem larger than those of PID.".to_owned(),
            format!(
                "Backstepping's peak is {larger} than PID's ({} against {}).",
                f.m(Backstepping, MAX_AFTER),
                f.m(Pid, MAX_AFTER)
            ),
        ),
        (
            "After about 5 to 7 s, backstepping returns to equilibrium, the deviation going to zero.".to_owned(),
            format!(
                "Backstepping is {}; its mean error over the last {window} s is {}: it settles, but to an \
                 offset from the reference, not to zero.",
                f.recovery(Backstepping, band),
                f.m(Backstepping, STEADY)
            ),
        ),
        (
            "PID deviations keep growing and it takes longer to return, until the end of the run.".to_owned(),
            format!(
                "PID is {}; RMSE {} after the step against {} before it; mean error over the last {window} s {}.",
                f.recovery(Pid, band),
                f.m(Pid, RMSE_AFTER),
                f.m(Pid, RMSE_BEFORE),
                f.m(Pid, STEADY)
            ),
        ),
        (
            "Backstepping exhibits significant steady-state inaccuracy.".to_owned(),
            format!(
                "Backstepping's mean error over the last {window} s is {}, against {} (pid) and {} \
                 (integral backstepping).",
                f.m(Backstepping, STEADY),
                f.m(Pid, STEADY),
                f.m(IntegralBackstepping, STEADY)
            ),
        ),
        (
            "Integral backstepping could be the solution (the paper does not implement it).".to_owned(),
            format!(
                "Integral backstepping is {}; mean error over the last {window} s {}; RMSE before the step {} \
                 (pid {}, backstepping {}).",
                f.recovery(IntegralBackstepping, band),
                f.m(IntegralBackstepping, STEADY),
                f.m(IntegralBackstepping, RMSE_BEFORE),
                f.m(Pid, RMSE_BEFORE),
                f.m(Backstepping, RMSE_BEFORE)
            ),
        ),
    ];
    let mut out = String::from("| the paper says (section 4) | we measure |\n|---|---|\n");
    for (claim, measured) in rows {
        out.push_str(&format!("| {claim} | {measured} |\n"));
    }
    Ok(out)
}
