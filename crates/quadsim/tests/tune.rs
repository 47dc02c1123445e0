//! `quadsim tune` on small sweeps: it lowers the cost on the validation sweep,
//! writes a gains file the scenarios read unchanged, and gives the same result
//! twice.

use std::path::Path;

mod common;
use common::{quadsim, temp_dir, workspace};

/// Steady wind from any direction on the paper's spiral, 8 s flights (3 s
/// after the transient), `draws` draws.
fn sweep(dir: &Path, name: &str, seed: u64, draws: usize) -> String {
    let text = format!(
        "name: {name}\nseed: {seed}\ncontrollers: [backstepping]\ncases:\n\
         - name: wind\n  scenario: {}\n  duration_s: 8.0\n  draws: {draws}\n  wind:\n    model: step\n    \
         speed_mps: {{uniform: [3.0, 6.0]}}\n    azimuth_rad: {{uniform: [0.0, 6.28]}}\n    onset_s: 5.0\n",
        workspace().join("config/scenarios/paper.yaml").display()
    );
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, text).expect("write sweep");
    path.display().to_string()
}

#[test]
fn tuning_lowers_the_validation_cost_and_writes_gains_the_scenarios_read() {
    let dir = temp_dir("improves");
    let train = sweep(&dir, "train", 1, 3);
    let valid = sweep(&dir, "valid", 2, 3);
    let tune = |out: &Path| {
        let out = out.display().to_string();
        let args = [
            "tune",
            "--sweep",
            &train,
            "--validate",
            &valid,
            "--controller",
            "backstepping",
            "--iterations",
            "8",
            "--out",
            &out,
        ];
        let done = quadsim(&args);
        assert_eq!(done.status.code(), Some(0), "{}", String::from_utf8_lossy(&done.stderr));
    };
    let first = dir.join("first");
    tune(&first);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(first.join("tune.json")).expect("tune.json")).expect("json");
    let before = report["cost_before"].as_f64().expect("cost_before");
    let after = report["cost_after"].as_f64().expect("cost_after");
    assert!(after < before, "validation cost {before} -> {after}");
    assert!(report["train_cost_after"].as_f64() < report["train_cost_before"].as_f64());

    // The gains file is one the scenarios and the controller node read, with the
    // tuned law changed and the others as in config/controllers/gains.yaml.
    let tuned = quad_sim::load_gains(&first.join("gains.yaml")).expect("the tuned gains load");
    let original = quad_sim::load_gains(&workspace().join("config/controllers/gains.yaml")).expect("gains.yaml");
    assert_ne!(tuned.backstepping, original.backstepping);
    assert_eq!(tuned.pid, original.pid);
    assert_eq!(tuned.integral_backstepping, original.integral_backstepping);

    // The same sweeps and budget give the same result.
    let second = dir.join("second");
    tune(&second);
    for name in ["gains.yaml", "tune.json"] {
        assert_eq!(
            std::fs::read(first.join(name)).expect("first"),
            std::fs::read(second.join(name)).expect("second"),
            "{name}"
        );
    }
}
