//! Each node's parameters, declared once.

use quad_control::ControllerKind;
use quad_model::VehicleParams;
use quad_sim::Scenario;
use ros2_edge::params::{Constraint, Mutability, ParameterSet};
use ros2_edge::ros2_client::ParameterValue;

use ParameterValue::{Boolean, Double, Integer, String as Text};

fn controller_kinds() -> Constraint {
    Constraint::one_of("controller", ControllerKind::ALL.iter().map(ToString::to_string))
}

fn scenario_file(set: &mut ParameterSet, path: &str) {
    set.declare(
        "scenario_file",
        Text(path.to_owned()),
        Mutability::StartUp,
        Constraint::Any,
        "scenario YAML, relative to the working directory; sets the other defaults",
    );
}

fn vehicle(set: &mut ParameterSet, vehicle: &VehicleParams, what: &str) {
    set.declare_struct("vehicle", vehicle, Mutability::StartUp, what, |v: &VehicleParams| {
        v.validate().map_err(|e| e.within("vehicle").to_string())
    });
}

/// Opt-in real-time scheduling (plant, controller and reference node):
/// ros2_edge::realtime.
fn realtime_scheduling(set: &mut ParameterSet) {
    set.declare(
        "realtime_priority",
        Integer(0),
        Mutability::StartUp,
        Constraint::IntegerRange { min: 0, max: 99 },
        "SCHED_FIFO priority of the node and its DDS threads, with mlockall (0: normal scheduling); \
         needs CAP_SYS_NICE or an rtprio limit, else a warning and normal scheduling",
    )
    .declare(
        "cpu_affinity",
        Integer(-1),
        Mutability::StartUp,
        Constraint::IntegerRange { min: -1, max: 1023 },
        "pin the node and its DDS threads to this CPU (-1: any)",
    );
}

/// The plant's parameters (all start-up only).
pub fn plant(scenario_path: &str, scenario: &Scenario) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    vehicle(
        &mut set,
        &scenario.vehicle,
        "the simulated vehicle (default: the scenario's vehicle file)",
    );
    set.declare(
        "timing_mode",
        Text("lockstep".into()),
        Mutability::StartUp,
        Constraint::one_of("timing mode", ["lockstep", "realtime"]),
        "lockstep: one step per answered odometry (deterministic); realtime: 1/dt steps per wall second",
    )
    .declare(
        "duration_s",
        Double(scenario.duration_s),
        Mutability::StartUp,
        Constraint::positive_up_to(1.0e5),
        "length of the flight in simulated seconds (default: the scenario's)",
    )
    .declare(
        "command_timeout_s",
        Double(0.05),
        Mutability::StartUp,
        Constraint::positive_up_to(10.0),
        "realtime: simulated s without a new command that starts the position-hold failsafe",
    )
    .declare(
        "max_command_age_s",
        Double(0.02),
        Mutability::StartUp,
        Constraint::positive_up_to(10.0),
        "realtime: a command answering odometry older than this (by its stamp, simulated s) is not flown; \
         the plant holds position",
    )
    .declare(
        "overrun_policy",
        Text("stretch".into()),
        Mutability::StartUp,
        Constraint::one_of("overrun policy", ["stretch", "skip"]),
        "realtime: periods the loop missed: stretch (one step per period taken: simulated time falls behind) \
         or skip (the missed steps flown at once on the held command: simulated time stays on wall time)",
    )
    .declare(
        "command_steady_s",
        Double(0.1),
        Mutability::StartUp,
        Constraint::Range {
            min: 0.0,
            max: 10.0,
            min_exclusive: false,
        },
        "realtime: commands must be fresh on every period for this long (simulated s) before the plant hands \
         them the vehicle, at the start and after a failsafe",
    )
    .declare(
        "republish_period_s",
        Double(0.2),
        Mutability::StartUp,
        Constraint::positive_up_to(10.0),
        "lockstep: while waiting for a step's command, re-send odometry and /clock after 0.02 s, then at \
         doubling intervals up to this one, wall s",
    )
    .declare(
        "output_dir",
        Text(String::new()),
        Mutability::StartUp,
        Constraint::Any,
        "write metrics.json, the CSV time series and report.json here (plots: quadsim report; empty: none)",
    )
    .declare(
        "report_file",
        Text(String::new()),
        Mutability::StartUp,
        Constraint::Any,
        "write the flight report (JSON, docs/nodes.md) to this file at the end of the flight, before lingering \
         (written whole: a temporary file renamed; empty: none)",
    )
    .declare(
        "run_label",
        Text(ControllerKind::Backstepping.to_string()),
        Mutability::StartUp,
        controller_kinds(),
        "the controller name to file the outputs under",
    )
    .declare(
        "clock_every_steps",
        Integer(10),
        Mutability::StartUp,
        Constraint::IntegerRange { min: 1, max: 1000 },
        "publish /clock every this many steps (10: 100 Hz at dt 1 ms)",
    )
    .declare(
        "record_reference",
        Boolean(true),
        Mutability::StartUp,
        Constraint::Any,
        "subscribe `reference` to compute the tracking figures",
    )
    .declare(
        "publish_clock",
        Boolean(true),
        Mutability::StartUp,
        Constraint::Any,
        "publish /clock (one clock authority: with several vehicles on one domain, false on all plants but one)",
    )
    .declare(
        "publish_tf",
        Boolean(true),
        Mutability::StartUp,
        Constraint::Any,
        "publish /tf (odom -> base_link at the odometry rate) and /tf_static (base_link -> rotor_1..4)",
    )
    .declare(
        "frame_prefix",
        Text(String::new()),
        Mutability::StartUp,
        Constraint::Any,
        "tf2 prefix of the vehicle's frames (uav1: uav1/odom, uav1/base_link) on odom, /tf and /tf_static",
    )
    .declare(
        "path_every_steps",
        Integer(100),
        Mutability::StartUp,
        Constraint::IntegerRange { min: 1, max: 100_000 },
        "flown_path and reference_path (nav_msgs/Path) keep a pose every this many steps (100: 10 Hz at dt 1 ms)",
    )
    .declare(
        "path_max_poses",
        Integer(500),
        Mutability::StartUp,
        Constraint::IntegerRange { min: 0, max: 10_000 },
        "the longest flown_path and reference_path, poses (the oldest go first; 0: no paths)",
    )
    .declare(
        "publish_markers",
        Boolean(true),
        Mutability::StartUp,
        Constraint::Any,
        "publish markers (visualization_msgs/MarkerArray: arms, rotors, rotor thrusts, wind) every path_every_steps",
    )
    .declare(
        "linger_s",
        Double(2.0),
        Mutability::StartUp,
        Constraint::range(0.0, 3600.0),
        "after the report, keep the writers this long (wall s) so slow reliable readers get the tail; Ctrl-C ends it",
    );
    realtime_scheduling(&mut set);
    set
}

/// The controller's parameters: `controller_type` and `gains.*` live.
pub fn controller(scenario_path: &str, scenario: &Scenario) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    // The scenario's `controller_model` when it has one (a model mismatch), as
    // quadsim builds the laws: the lock-step flight stays the in-process one.
    vehicle(
        &mut set,
        scenario.controller_vehicle(),
        "the nominal vehicle model of the laws (default: the scenario's controller_model, else its vehicle file)",
    );
    set.declare_struct(
        "gains",
        &scenario.gains,
        Mutability::Live,
        "the gains of every law (default: the scenario's gains file)",
        |g: &quad_control::ControllerGains| g.validate().map_err(|e| format!("gains.{e}")),
    )
    .declare(
        "controller_type",
        Text(ControllerKind::Backstepping.to_string()),
        Mutability::Live,
        controller_kinds(),
        "the law that flies; a swap hands the integrators over (bumpless)",
    )
    .declare(
        "odom_timeout_s",
        Double(0.5),
        Mutability::StartUp,
        Constraint::positive_up_to(60.0),
        "odometry age (wall s) that starts the failsafe (level, hover thrust)",
    )
    .declare(
        "reference_wait_s",
        Double(0.5),
        Mutability::StartUp,
        Constraint::positive_up_to(10.0),
        "how long (wall s) to wait for the reference of an odometry's stamp before using the newest earlier one",
    )
    .declare(
        "reference_mode",
        Text("auto".into()),
        Mutability::StartUp,
        Constraint::one_of("reference mode", ["auto", "stamped", "latest"]),
        "stamped: the reference of each odometry's stamp (deterministic lock-step); latest: the newest \
         reference or set-point, held; auto: stamped while a reference stream runs ahead of the odometry",
    )
    .declare(
        "setpoint_timeout_s",
        Double(1.0),
        Mutability::StartUp,
        Constraint::positive_up_to(3600.0),
        "a held set-point older than this (wall s) is stale: hold its position and yaw, no feed-forward",
    )
    .declare(
        "status_period_s",
        Double(0.02),
        Mutability::StartUp,
        Constraint::positive_up_to(60.0),
        "simulated seconds between status messages",
    )
    .declare(
        "reconnect_after_s",
        Double(4.0),
        Mutability::StartUp,
        Constraint::range(0.0, 3600.0),
        "once flown: odometry age (wall s) after which the DDS participant is re-created, doubling up to 60 s (0: never)",
    );
    realtime_scheduling(&mut set);
    set
}

/// The reference node's parameters (start-up only).
pub fn reference(scenario_path: &str) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    set.declare(
        "lookahead_steps",
        Integer(100),
        Mutability::StartUp,
        Constraint::IntegerRange { min: 0, max: 1000 },
        "publish this many steps ahead of /clock (keep it above the plant's clock_every_steps)",
    );
    // A reference node at normal scheduling beside a plant and controller at
    // SCHED_FIFO was late for 110 steps of a real-time flight (docs/benchmarks.md).
    realtime_scheduling(&mut set);
    set
}

/// The recorder's parameters.
pub fn recorder() -> ParameterSet {
    let mut set = ParameterSet::new();
    set.declare(
        "output",
        Text(String::new()),
        Mutability::StartUp,
        Constraint::Any,
        "MCAP file to write (required); .NAME.partial beside it until the recorder stops, then renamed",
    );
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_meets_its_own_declaration() {
        let scenario = Scenario::paper();
        for set in [
            plant("p.yaml", &scenario),
            controller("p.yaml", &scenario),
            reference("p.yaml"),
            recorder(),
        ] {
            for d in set.declarations() {
                set.check(&d.name, d.default.clone(), true)
                    .unwrap_or_else(|e| panic!("default of {}: {e}", d.name));
            }
        }
    }

    #[test]
    fn only_the_law_and_its_gains_change_live() {
        let scenario = Scenario::paper();
        let set = controller("p.yaml", &scenario);
        let live: Vec<&str> = set
            .declarations()
            .filter(|d| d.mutability == Mutability::Live)
            .map(|d| d.name.as_str())
            .collect();
        assert!(live.contains(&"controller_type"));
        assert!(
            live.iter().all(|n| *n == "controller_type" || n.starts_with("gains.")),
            "{live:?}"
        );
        assert!(plant("p.yaml", &scenario)
            .declarations()
            .all(|d| d.mutability == Mutability::StartUp));
    }
}
