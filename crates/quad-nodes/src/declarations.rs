//! Each node's parameters, declared once: a settings struct per node
//! ([`ros2_edge::node_parameters!`]) whose fields are the parameters (name,
//! type, default, mutability, range, description), read back whole and typed.
//! `--help`, `ros2 param describe` and every refusal come from these.

use quad_control::{ControllerGains, ControllerKind};
use quad_model::VehicleParams;
use quad_node_core::controller::ReferenceMode;
use quad_node_core::plant::{OverrunPolicy, Timing};
use quad_sim::Scenario;
use ros2_edge::params::{Constraint, Mutability, ParameterSet};
use ros2_edge::ros2_client::ParameterValue;

/// The parameter naming the scenario: read before the others (it sets their
/// defaults), so it is not a field of the settings structs.
pub const SCENARIO_FILE: &str = "scenario_file";

fn controller_kinds() -> Constraint {
    Constraint::one_of("controller", ControllerKind::ALL.iter().map(ToString::to_string))
}

fn scenario_file(set: &mut ParameterSet, path: &str) {
    set.declare(
        SCENARIO_FILE,
        ParameterValue::String(path.to_owned()),
        Mutability::StartUp,
        Constraint::Any,
        "scenario YAML, relative to the working directory; sets the other defaults",
    );
}

fn valid_vehicle(vehicle: &VehicleParams) -> Result<(), String> {
    vehicle.validate().map_err(|e| e.within("vehicle").to_string())
}

fn valid_gains(gains: &ControllerGains) -> Result<(), String> {
    gains.validate().map_err(|e| format!("gains.{e}"))
}

ros2_edge::node_parameters! {
    /// Opt-in real-time scheduling (plant, controller and reference node):
    /// `ros2_edge::realtime`.
    pub struct Scheduling() {
        realtime_priority: u8 = 0,
            Param(StartUp, Constraint::IntegerRange { min: 0, max: 99 }),
            "SCHED_FIFO priority of the node and its DDS threads, with mlockall (0: normal scheduling); \
             needs CAP_SYS_NICE or an rtprio limit, else a warning and normal scheduling";
        cpu_affinity: i64 = -1,
            Param(StartUp, Constraint::IntegerRange { min: -1, max: 1023 }),
            "pin the node and its DDS threads to this CPU (-1: any)";
    }
}

ros2_edge::node_parameters! {
    /// The plant's settings (all start-up only).
    pub struct PlantParameters(scenario: &Scenario) {
        vehicle: VehicleParams = scenario.vehicle.clone(),
            Group(StartUp, valid_vehicle),
            "the simulated vehicle (default: the scenario's vehicle file)";
        timing_mode: Timing = Timing::LockStep,
            Param(StartUp, Constraint::one_of("timing mode", ["lockstep", "realtime"])),
            "lockstep: one step per answered odometry (deterministic); realtime: 1/dt steps per wall second";
        duration_s: f64 = scenario.duration_s,
            Param(StartUp, Constraint::positive_up_to(1.0e5)),
            "length of the flight in simulated seconds (default: the scenario's)";
        command_timeout_s: f64 = 0.05,
            Param(StartUp, Constraint::positive_up_to(10.0)),
            "realtime: simulated s without a new command that starts the position-hold failsafe";
        max_command_age_s: f64 = 0.02,
            Param(StartUp, Constraint::positive_up_to(10.0)),
            "realtime: a command answering odometry older than this (by its stamp, simulated s) is not flown; \
             the plant holds position";
        overrun_policy: OverrunPolicy = OverrunPolicy::Stretch,
            Param(StartUp, Constraint::one_of("overrun policy", ["stretch", "skip"])),
            "realtime: periods the loop missed: stretch (one step per period taken: simulated time falls behind) \
             or skip (the missed steps flown at once on the held command: simulated time stays on wall time)";
        command_steady_s: f64 = 0.1,
            Param(StartUp, Constraint::range(0.0, 10.0)),
            "realtime: commands must be fresh on every period for this long (simulated s) before the plant hands \
             them the vehicle, at the start and after a failsafe";
        republish_period_s: f64 = 0.2,
            Param(StartUp, Constraint::positive_up_to(10.0)),
            "lockstep: while waiting for a step's command, re-send odometry and /clock after 0.02 s, then at \
             doubling intervals up to this one, wall s";
        output_dir: String = String::new(),
            Param(StartUp, Constraint::Any),
            "write metrics.json, the CSV time series and report.json here (plots: quadsim report; empty: none)";
        report_file: String = String::new(),
            Param(StartUp, Constraint::Any),
            "write the flight report (JSON, docs/nodes.md) to this file at the end of the flight, before lingering \
             (written whole: a temporary file renamed; empty: none)";
        run_label: ControllerKind = ControllerKind::Backstepping,
            Param(StartUp, controller_kinds()),
            "the controller name to file the outputs under";
        clock_every_steps: usize = 10,
            Param(StartUp, Constraint::IntegerRange { min: 1, max: 1000 }),
            "publish /clock every this many steps (10: 100 Hz at dt 1 ms)";
        record_reference: bool = true,
            Param(StartUp, Constraint::Any),
            "subscribe `reference` to compute the tracking figures";
        publish_clock: bool = true,
            Param(StartUp, Constraint::Any),
            "publish /clock (one clock authority: with several vehicles on one domain, false on all plants but one)";
        publish_tf: bool = true,
            Param(StartUp, Constraint::Any),
            "publish /tf (odom -> base_link at the odometry rate) and /tf_static (base_link -> rotor_1..4)";
        frame_prefix: String = String::new(),
            Param(StartUp, Constraint::Any),
            "tf2 prefix of the vehicle's frames (uav1: uav1/odom, uav1/base_link) on odom, /tf and /tf_static";
        path_every_steps: usize = 100,
            Param(StartUp, Constraint::IntegerRange { min: 1, max: 100_000 }),
            "flown_path and reference_path (nav_msgs/Path) keep a pose every this many steps (100: 10 Hz at dt 1 ms)";
        path_max_poses: usize = 500,
            Param(StartUp, Constraint::IntegerRange { min: 0, max: 10_000 }),
            "the longest flown_path and reference_path, poses (the oldest go first; 0: no paths)";
        publish_markers: bool = true,
            Param(StartUp, Constraint::Any),
            "publish markers (visualization_msgs/MarkerArray: arms, rotors, rotor thrusts, wind) every path_every_steps";
        linger_s: f64 = 2.0,
            Param(StartUp, Constraint::range(0.0, 3600.0)),
            "after the report, keep the writers this long (wall s) so slow reliable readers get the tail; Ctrl-C ends it";
    }
}

ros2_edge::node_parameters! {
    /// The controller's settings: `controller_type` and `gains.*` live.
    pub struct ControllerParameters(scenario: &Scenario) {
        // The scenario's `controller_model` when it has one (a model mismatch),
        // as quadsim builds the laws: the lock-step flight stays the in-process one.
        vehicle: VehicleParams = scenario.controller_vehicle().clone(),
            Group(StartUp, valid_vehicle),
            "the nominal vehicle model of the laws (default: the scenario's controller_model, else its vehicle file)";
        gains: ControllerGains = scenario.gains.clone(),
            Group(Live, valid_gains),
            "the gains of every law (default: the scenario's gains file)";
        controller_type: ControllerKind = ControllerKind::Backstepping,
            Param(Live, controller_kinds()),
            "the law that flies; a swap hands the integrators over (bumpless)";
        odom_timeout_s: f64 = 0.5,
            Param(StartUp, Constraint::positive_up_to(60.0)),
            "odometry age (wall s) that starts the failsafe (level, hover thrust)";
        reference_wait_s: f64 = 0.5,
            Param(StartUp, Constraint::positive_up_to(10.0)),
            "how long (wall s) to wait for the reference of an odometry's stamp before using the newest earlier one";
        reference_mode: ReferenceMode = ReferenceMode::Auto,
            Param(StartUp, Constraint::one_of("reference mode", ["auto", "stamped", "latest"])),
            "stamped: the reference of each odometry's stamp (deterministic lock-step); latest: the newest \
             reference or set-point, held; auto: stamped while a reference stream runs ahead of the odometry";
        setpoint_timeout_s: f64 = 1.0,
            Param(StartUp, Constraint::positive_up_to(3600.0)),
            "a held set-point older than this (wall s) is stale: hold its position and yaw, no feed-forward";
        status_period_s: f64 = 0.02,
            Param(StartUp, Constraint::positive_up_to(60.0)),
            "simulated seconds between status messages";
        reconnect_after_s: f64 = 4.0,
            Param(StartUp, Constraint::range(0.0, 3600.0)),
            "once flown: odometry age (wall s) after which the DDS participant is re-created, doubling up to 60 s (0: never)";
    }
}

ros2_edge::node_parameters! {
    /// The reference node's settings (start-up only).
    pub struct ReferenceParameters() {
        lookahead_steps: usize = 100,
            Param(StartUp, Constraint::IntegerRange { min: 0, max: 1000 }),
            "publish this many steps ahead of /clock (keep it above the plant's clock_every_steps)";
    }
}

ros2_edge::node_parameters! {
    /// The recorder's settings.
    pub struct RecorderParameters() {
        output: String = String::new(),
            Param(StartUp, Constraint::Any),
            "MCAP file to write (required); .NAME.partial beside it until the recorder stops, then renamed";
    }
}

/// The plant's parameters: `scenario_file`, [`PlantParameters`], [`Scheduling`].
pub fn plant(scenario_path: &str, scenario: &Scenario) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    PlantParameters::declare(&mut set, scenario);
    Scheduling::declare(&mut set);
    set
}

/// The controller's parameters: `scenario_file`, [`ControllerParameters`],
/// [`Scheduling`].
pub fn controller(scenario_path: &str, scenario: &Scenario) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    ControllerParameters::declare(&mut set, scenario);
    Scheduling::declare(&mut set);
    set
}

/// The reference node's parameters: `scenario_file`, [`ReferenceParameters`],
/// [`Scheduling`] (a reference node at normal scheduling beside a plant and
/// controller at SCHED_FIFO was late for 110 steps of a real-time flight,
/// docs/benchmarks.md).
pub fn reference(scenario_path: &str) -> ParameterSet {
    let mut set = ParameterSet::new();
    scenario_file(&mut set, scenario_path);
    ReferenceParameters::declare(&mut set);
    Scheduling::declare(&mut set);
    set
}

/// The recorder's parameters: [`RecorderParameters`].
pub fn recorder() -> ParameterSet {
    let mut set = ParameterSet::new();
    RecorderParameters::declare(&mut set);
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
    fn the_settings_read_back_typed_with_the_overrides() {
        use ParameterValue::{Double, Integer, String as Text};
        let scenario = Scenario::paper();
        let defaults = PlantParameters::read(&plant("p.yaml", &scenario)).expect("typed");
        assert_eq!(defaults.duration_s, scenario.duration_s);
        assert_eq!(defaults.vehicle, scenario.vehicle);
        assert_eq!(defaults.timing_mode, Timing::LockStep);
        let mut set = plant("p.yaml", &scenario);
        let overrides = [
            ("timing_mode", Text("realtime".into())),
            ("overrun_policy", Text("skip".into())),
            ("run_label", Text("pid".into())),
            ("duration_s", Integer(3)),
            ("clock_every_steps", Integer(5)),
            ("vehicle.mass_kg", Double(2.5)),
        ];
        set.apply_overrides(&overrides.into_iter().map(|(n, v)| (n.to_owned(), v)).collect())
            .expect("valid");
        let flown = PlantParameters::read(&set).expect("typed");
        assert_eq!(flown.timing_mode, Timing::RealTime);
        assert_eq!(flown.overrun_policy, OverrunPolicy::Skip);
        assert_eq!(flown.run_label, ControllerKind::Pid);
        assert_eq!((flown.duration_s, flown.clock_every_steps), (3.0, 5));
        assert_eq!(flown.vehicle.mass_kg, 2.5);

        let mut set = controller("p.yaml", &scenario);
        set.set("controller_type", Text("se3".into())).expect("live");
        set.set(
            "gains.pid.position_kp",
            ParameterValue::DoubleArray(vec![1.5, 1.5, 2.0]),
        )
        .expect("live");
        let live = ControllerParameters::read(&set).expect("typed");
        assert_eq!(live.controller_type, ControllerKind::Se3);
        assert_eq!(live.gains.pid.position_kp, [1.5, 1.5, 2.0]);
        assert_eq!(live.reference_mode, ReferenceMode::Auto);
        let scheduling = Scheduling::read(&set).expect("typed");
        assert_eq!((scheduling.realtime_priority, scheduling.cpu_affinity), (0, -1));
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
