//! Prints the paper scenario's metrics for every controller (a quick look; the
//! `quadsim` CLI is the full tool).
use quad_control::ControllerKind;
use quad_sim::{simulate, RecordOptions, Scenario};

fn main() {
    let scenario = Scenario::paper();
    for kind in ControllerKind::ALL {
        match simulate(&scenario, kind, RecordOptions { record_every: 0 }) {
            Ok(r) => println!("{kind:>22}: {:?}", r.metrics),
            Err(e) => println!("{kind}: {e}"),
        }
    }
}
