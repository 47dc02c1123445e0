//! # quad-nodes
//!
//! The ROS 2 nodes `plant`, `controller` and `reference` as thin binaries: each
//! subscribes, converts at the boundary (`quad-msgs`), calls its core
//! (`quad-node-core`, pure) and publishes, over the ROS 2 edge (`ros2-edge`).
//! What the binaries share lives here: each node's parameter declarations (the
//! one place a parameter's name, type, range, description and mutability are
//! written; `--help` comes from them) and the scenario the nodes fly.

pub mod controller_endpoints;
pub mod declarations;
pub mod frames;
pub mod output;
pub mod plant_flight;
pub mod plant_outlets;
pub mod recording;
pub mod reference_window;

use anyhow::Context as _;
use quad_node_core::{Level, Notice};
use quad_sim::{load_scenario, Scenario};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::Node;
use ros2_edge::NodeSetup;

/// Default scenario, relative to the working directory (the repository root, or
/// `/app` in the container images).
pub const DEFAULT_SCENARIO: &str = "config/scenarios/paper.yaml";

/// History depth of the `reference` topic: above any lookahead burst of the
/// reference node (it publishes up to `lookahead_steps` ahead at once).
pub const REFERENCE_DEPTH: usize = 2000;

/// The reference writer's window: how many references a matched reader may
/// leave unacknowledged before the writer refuses more (ResourceLimits
/// max_samples). Four times the odometry writer's
/// ([`ros2_edge::writer::DEFAULT_WINDOW`]), because a reader slow on both
/// streams (a recorder) must fill the odometry window first: the lock-step plant
/// then waits for it, the clock stops, and no reference is held back or lost.
/// With equal windows the reference one always filled first, as the reference
/// stream runs `lookahead_steps` (100) ahead of odometry, plus the windows that
/// repeated ticks re-send (up to 4 a second of 101 references each): the
/// reference node then replaced its writer mid-flight and the slow reader lost
/// every reference the old writer still held (the rclpy harness on a slow
/// machine: 6,400 to 7,800 reference steps missing of a 60 s flight).
pub const REFERENCE_WINDOW: usize = 4 * ros2_edge::writer::DEFAULT_WINDOW;

/// How long a reader of a lock-step stream (the plant's odometry, the
/// reference node's references) may let nothing through before it is taken for
/// dead and the writer replaced (the plant's `when_refused` says why 20 s).
pub const LOCKSTEP_DEAD_READER: std::time::Duration = std::time::Duration::from_secs(20);

/// The scenario named by the `scenario_file` parameter (start-up only): it sets
/// the defaults of the other parameters, so it is read first.
pub fn scenario_from_setup(setup: &NodeSetup) -> anyhow::Result<(String, Scenario)> {
    let path = setup.string_override(declarations::SCENARIO_FILE, DEFAULT_SCENARIO)?;
    let scenario =
        load_scenario(std::path::Path::new(&path)).with_context(|| format!("cannot load scenario_file {path:?}"))?;
    Ok((path, scenario))
}

/// Applies the node's `realtime_priority` and `cpu_affinity` to the calling
/// thread; call it before the DDS session opens, so that the participant's
/// threads inherit them. Returns the lines to log once the node exists.
pub fn realtime_scheduling(parameters: &ros2_edge::ParameterSet) -> anyhow::Result<Vec<(LogLevel, String)>> {
    let scheduling = declarations::Scheduling::read(parameters)?;
    let cpu = usize::try_from(scheduling.cpu_affinity).ok();
    let outcome = ros2_edge::realtime::apply_realtime_scheduling(scheduling.realtime_priority, cpu);
    Ok(outcome
        .notes
        .into_iter()
        .map(|note| {
            let level = if note.contains("refused") {
                LogLevel::Warn
            } else {
                LogLevel::Info
            };
            (level, note)
        })
        .collect())
}

/// A node's end when its `run` failed: `NODE: error: ...` on stderr, the error
/// with its causes, and exit status 1. Nothing when `outcome` is `Ok`.
pub fn exit_on_error(node: &str, outcome: anyhow::Result<()>) {
    if let Err(e) = outcome {
        eprintln!("{node}: error: {e:#}");
        std::process::exit(1);
    }
}

/// The node's setup from its command line, or `None` when `--help` was asked
/// for: the help is printed, and the node ends with exit status 0.
pub fn setup_or_help(default_name: &str, help: impl FnOnce() -> String) -> anyhow::Result<Option<NodeSetup>> {
    Ok(match NodeSetup::from_command_line(default_name, help)? {
        ros2_edge::CommandLine::Run(setup) => Some(setup),
        ros2_edge::CommandLine::HelpRequested(help) => {
            println!("{help}");
            None
        }
    })
}

/// Logs a core's notice to `/rosout` and stderr, from where the core said it.
pub fn log_notice(node: &Node, notice: &Notice) {
    let level = match notice.level {
        Level::Info => LogLevel::Info,
        Level::Warn => LogLevel::Warn,
        Level::Error => LogLevel::Error,
    };
    ros2_edge::log_at(node, level, &notice.text, &notice.site);
}

/// A node's `--help`: what it does, then its parameters from the declarations
/// (defaults of the built-in paper scenario), then its topics.
pub fn usage(about: &str, parameters: &ros2_edge::ParameterSet, topics: &str) -> String {
    format!(
        "{about}\n\nUSAGE: {name} [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r __ns:=/NS] \
         [-r __node:=NAME] [-r FROM:=TO]...]\n\nParameters:\n{params}\nTopics: {topics}\n        \
         Relative names follow the namespace (-r __ns:=/uav1); -r odom:=/uav1/state renames one\n        \
         (rcl's rules: first match wins, an optional `node:` prefix limits a rule to one node).\n\
         Parameter files: every entry that applies (`/**`, `/**/NAME`, `/NS/NAME`, `NAME` in the root \
         namespace) in file order, later wins.\nEnvironment: ROS_DOMAIN_ID selects the DDS domain.",
        name = about.split(':').next().unwrap_or_default(),
        params = parameters.help(),
    )
}
