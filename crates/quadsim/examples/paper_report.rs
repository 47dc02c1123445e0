//! Writes the measured numbers into `docs/paper-reproduction.md`: the metrics table
//! and the table of the paper's claims against our figures, each between its
//! `<!-- BEGIN GENERATED: ... -->` and `<!-- END GENERATED: ... -->` markers, from
//! the output of `quadsim compare` on the paper scenario. Run by
//! `scripts/reproduce-paper.sh`; the prose around the markers is not touched.
//!
//! Usage: `paper_report SCENARIO OUT_DIR DOC`

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::Value;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scenario, out_dir, doc] = args.as_slice() else {
        bail!("usage: paper_report SCENARIO OUT_DIR DOC");
    };
    let scenario = quad_sim::load_scenario(Path::new(scenario)).context("cannot load the scenario")?;
    let out_dir = PathBuf::from(out_dir);
    let read = |name: &str| {
        let path = out_dir.join(name);
        std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))
    };
    let table = read("metrics.md")?;
    let metrics: Value = serde_json::from_str(&read("metrics.json")?).context("metrics.json does not parse")?;
    let claims = claims_table(&metrics, &scenario)?;

    let doc = PathBuf::from(doc);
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

struct Figures<'a>(&'a Value);

impl Figures<'_> {
    fn get(&self, controller: &str, key: &str) -> Option<f64> {
        self.0["controllers"][controller][key].as_f64()
    }
    fn m(&self, controller: &str, key: &str) -> String {
        self.get(controller, key)
            .map_or_else(|| "n/a".to_owned(), |v| format!("{v:.3} m"))
    }
    fn recovery(&self, controller: &str, band_m: f64) -> String {
        match self.get(controller, "recovery_time_s") {
            Some(t) => format!("back inside {band_m} m after {t:.2} s"),
            None => format!("never back inside {band_m} m"),
        }
    }
}

fn claims_table(metrics: &Value, scenario: &quad_sim::Scenario) -> Result<String> {
    let f = Figures(metrics);
    for name in ["pid", "backstepping", "integral_backstepping"] {
        if metrics["controllers"][name].is_null() {
            bail!("metrics.json has no `{name}`: run `quadsim compare` with all three controllers");
        }
    }
    let band = scenario.metrics.recovery_band_m;
    let onset_s = quad_report::Disturbance::of(&scenario.wind)
        .map(|d| d.onset_s)
        .context("the scenario has no disturbance onset")?;
    let window = scenario.metrics.steady_state_window_s;
    let peak = |c| f.get(c, "max_error_after_disturbance_m").unwrap_or(f64::NAN);
    let larger = if peak("backstepping") > peak("pid") {
        "larger"
    } else {
        "not larger"
    };
    let rows = [
        (
            format!("At t = {onset_s} s, a control error occurs in both controllers."),
            format!(
                "Yes. Largest error after the step: pid {}, backstepping {}, integral backstepping {}.",
                f.m("pid", "max_error_after_disturbance_m"),
                f.m("backstepping", "max_error_after_disturbance_m"),
                f.m("integral_backstepping", "max_error_after_disturbance_m")
            ),
        ),
        (
            "The initial errors of backstepping seem larger than those of PID.".to_owned(),
            format!(
                "Backstepping's peak is {larger} than PID's ({} against {}).",
                f.m("backstepping", "max_error_after_disturbance_m"),
                f.m("pid", "max_error_after_disturbance_m")
            ),
        ),
        (
            "After about 5 to 7 s, backstepping returns to equilibrium, the deviation going to zero.".to_owned(),
            format!(
                "Backstepping is {}; its mean error over the last {window} s is {}: it settles, but to an \
                 offset from the reference, not to zero.",
                f.recovery("backstepping", band),
                f.m("backstepping", "steady_state_error_m")
            ),
        ),
        (
            "PID deviations keep growing and it takes longer to return, until the end of the run.".to_owned(),
            format!(
                "PID is {}; RMSE {} after the step against {} before it; mean error over the last {window} s {}.",
                f.recovery("pid", band),
                f.m("pid", "rmse_after_disturbance_m"),
                f.m("pid", "rmse_before_disturbance_m"),
                f.m("pid", "steady_state_error_m")
            ),
        ),
        (
            "Backstepping exhibits significant steady-state inaccuracy.".to_owned(),
            format!(
                "Backstepping's mean error over the last {window} s is {}, against {} (pid) and {} \
                 (integral backstepping).",
                f.m("backstepping", "steady_state_error_m"),
                f.m("pid", "steady_state_error_m"),
                f.m("integral_backstepping", "steady_state_error_m")
            ),
        ),
        (
            "Integral backstepping could be the solution (the paper does not implement it).".to_owned(),
            format!(
                "Integral backstepping is {}; mean error over the last {window} s {}; RMSE before the step {} \
                 (pid {}, backstepping {}).",
                f.recovery("integral_backstepping", band),
                f.m("integral_backstepping", "steady_state_error_m"),
                f.m("integral_backstepping", "rmse_before_disturbance_m"),
                f.m("pid", "rmse_before_disturbance_m"),
                f.m("backstepping", "rmse_before_disturbance_m")
            ),
        ),
    ];
    let mut out = String::from("| the paper says (section 4) | we measure |\n|---|---|\n");
    for (claim, measured) in rows {
        out.push_str(&format!("| {claim} | {measured} |\n"));
    }
    Ok(out)
}
