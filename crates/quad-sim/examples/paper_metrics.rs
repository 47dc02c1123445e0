//! Prints the paper scenario's metrics for every controller as a Markdown table
//! (the figures in `docs/flight-core-results.md`). The `quadsim` CLI is the full tool.
//!
//! `cargo run --release -p quad-sim --example paper_metrics`

use quad_control::ControllerKind;
use quad_sim::{simulate, RecordOptions, Scenario};

fn show(v: Option<f64>) -> String {
    v.map_or_else(|| "never".to_owned(), |x| format!("{x:.4}"))
}

fn main() {
    let scenario = Scenario::paper();
    println!("| controller | RMSE (m) | RMSE 5-25 s (m) | RMSE 25-60 s (m) | max error after (m) | recovery to 0.1 m (s) | steady-state (m) | max tilt (rad) | saturated | diverged |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for kind in ControllerKind::PAPER {
        match simulate(&scenario, kind, RecordOptions { record_every: 0 }) {
            Ok(r) => {
                let m = r.metrics;
                println!(
                    "| {kind} | {:.4} | {} | {} | {} | {} | {:.4} | {:.3} | {:.3} | {} |",
                    m.rmse_m,
                    show(m.rmse_before_disturbance_m),
                    show(m.rmse_after_disturbance_m),
                    show(m.max_error_after_disturbance_m),
                    show(m.recovery_time_s),
                    m.steady_state_error_m,
                    m.max_tilt_rad,
                    m.saturation_fraction,
                    m.diverged
                );
            }
            Err(e) => {
                eprintln!("{kind}: {e}");
                std::process::exit(1);
            }
        }
    }
}
