//! `plant`: simulates the scenario's quadrotor under its wind, over DDS.
//!
//! Publishes `odom` (nav_msgs/Odometry, frame `odom`, child `base_link`) and
//! `/clock` (rosgraph_msgs/Clock: the plant is the time source); subscribes
//! `command` (quadrotor_msgs/RotorCommand) and `reference` (for the tracking
//! figures). The flight itself, lock-step or real time, failsafe included, is
//! `quad_node_core::plant`; this binary paces it, moves messages between DDS and
//! it, and writes the report.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context as _;

use quad_control::ControllerKind;
use quad_msgs::StringMessage;
use quad_node_core::plant::{PlantConfig, PlantCore};
use quad_nodes::declarations::{self, PlantParameters};
use quad_nodes::output::FlightOutput;
use quad_nodes::plant_flight::{fly, report, Inlets};
use quad_nodes::plant_outlets::{OutletConfig, Outlets, ACKNOWLEDGMENT_WAIT};
use quad_nodes::{scenario_from_setup, usage, REFERENCE_DEPTH};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::Publisher;
use ros2_edge::session::{Session, SharedParameters};
use ros2_edge::{log, qos, ShutdownSignal};

const ABOUT: &str = "plant: simulates the scenario's quadrotor over DDS";
const TOPICS: &str = "publishes odom (nav_msgs/Odometry), /clock (rosgraph_msgs/Clock), /tf and /tf_static\n        \
                      (tf2_msgs/TFMessage), flown_path and reference_path (nav_msgs/Path), scenario\n        \
                      (std_msgs/String: the resolved scenario as JSON, latched), markers\n        \
                      (visualization_msgs/MarkerArray: arms, rotors, rotor thrusts, wind);\n        \
                      subscribes command (quadrotor_msgs/RotorCommand), reference (quadrotor_msgs/TrajectoryReference).";

/// The node's own settings, beside the core's and its writers'.
struct NodeConfig {
    republish_period: Duration,
    output_dir: Option<std::path::PathBuf>,
    report_file: Option<std::path::PathBuf>,
    run_label: ControllerKind,
    linger_s: f64,
    outlets: OutletConfig,
}

const EXIT_STATUS: &str = "Exit status: 0 the flight was flown (or interrupted by SIGINT/SIGTERM) and reported; \
                           1 an error (bad parameters, output_dir, DDS);\n        2 the vehicle was lost \
                           (diverged: the report and outputs are still written).";

/// Exit status of a flight whose vehicle was lost.
const EXIT_VEHICLE_LOST: i32 = 2;

#[tokio::main(flavor = "current_thread")]
async fn main() {
    match run().await {
        Ok(Flight::Flown) => {}
        Ok(Flight::VehicleLost { t_s }) => {
            eprintln!("plant: the vehicle was lost at t = {t_s:.3} s (exit status {EXIT_VEHICLE_LOST})");
            std::process::exit(EXIT_VEHICLE_LOST);
        }
        Err(e) => {
            eprintln!("plant: error: {e:#}");
            std::process::exit(1);
        }
    }
}

/// How a flight that was reported ended.
enum Flight {
    Flown,
    VehicleLost { t_s: f64 },
}

async fn run() -> anyhow::Result<Flight> {
    let mut shutdown = ShutdownSignal::listen()?;
    let Some(setup) = quad_nodes::setup_or_help("plant", || {
        let help = usage(
            ABOUT,
            &declarations::plant(quad_nodes::DEFAULT_SCENARIO, &quad_sim::Scenario::paper()),
            TOPICS,
        );
        format!("{help}\n{EXIT_STATUS}")
    })?
    else {
        return Ok(Flight::Flown);
    };
    let (scenario_path, mut scenario) = scenario_from_setup(&setup)?;
    let mut parameters = declarations::plant(&scenario_path, &scenario);
    setup.apply_overrides(&mut parameters)?;
    let settings = PlantParameters::read(&parameters)?;
    scenario.vehicle = settings.vehicle;
    scenario.duration_s = settings.duration_s;
    let control_rate = scenario.control_rate_hz.map(|hz| (hz, 1.0 / scenario.dt_s));
    let timing = settings.timing_mode;
    let config = PlantConfig {
        scenario,
        timing,
        command_timeout_s: settings.command_timeout_s,
        max_command_age_s: settings.max_command_age_s,
        command_steady_s: settings.command_steady_s,
        record_reference: settings.record_reference,
        overrun_policy: settings.overrun_policy,
    };
    let node_config = NodeConfig {
        republish_period: Duration::from_secs_f64(settings.republish_period_s),
        output_dir: Some(settings.output_dir).filter(|s| !s.is_empty()).map(Into::into),
        report_file: Some(settings.report_file).filter(|s| !s.is_empty()).map(Into::into),
        run_label: settings.run_label,
        linger_s: settings.linger_s,
        outlets: OutletConfig {
            clock_every_steps: settings.clock_every_steps,
            publish_clock: settings.publish_clock,
            publish_tf: settings.publish_tf,
            frame_prefix: quad_msgs::tf::frame_prefix(&settings.frame_prefix)?,
            path_every_steps: settings.path_every_steps,
            path_max_poses: settings.path_max_poses,
            publish_markers: settings.publish_markers,
        },
    };
    let mut core = PlantCore::new(config).context("invalid plant parameters")?;
    let mut output = match &node_config.output_dir {
        Some(dir) => Some(FlightOutput::create(dir, node_config.run_label)?),
        None => None,
    };

    // Before the participant exists, so that its threads inherit the policy.
    let scheduling = quad_nodes::realtime_scheduling(&parameters)?;
    let parameters: SharedParameters = Arc::new(Mutex::new(parameters));
    let mut session = Session::open(&setup, &parameters, None)?;
    let participant = session.participant();
    let node = &mut session.node;
    for (level, note) in scheduling {
        log(node, level, &note);
        // Also in the report on stdout (dds_bench prints the plant's report).
        println!("plant: {note}");
    }
    if let Some((control_hz, step_hz)) = control_rate {
        let text = format!(
            "control at {control_hz} Hz (the scenario's control_rate_hz): odometry every control update, each \
             command held over the physics steps at {step_hz} Hz in between"
        );
        log!(node, LogLevel::Info, &text);
    }
    let mut outlets = Outlets::open(&setup, node, participant, &core, &node_config.outlets)?;
    // The scenario flown, resolved (vehicle and gains included, the parameters'
    // overrides applied), latched: a recording carries it, so `quadsim replay`
    // re-flies the flight from the file alone.
    let scenario_pub: Publisher<StringMessage> = setup.publisher(node, quad_mcap::SCENARIO_TOPIC, qos::latched())?;
    scenario_pub
        .publish(quad_mcap::in_process::scenario_message(core.scenario())?)
        .map_err(|e| anyhow::anyhow!("publish {}: {e:?}", quad_mcap::SCENARIO_TOPIC))?;
    let inlets = Inlets {
        commands: setup.subscription(node, "command", qos::reliable())?,
        references: setup.subscription(node, "reference", qos::reliable_with_depth(REFERENCE_DEPTH))?,
    };

    let flown = fly(
        &mut session.node,
        &mut core,
        &mut output,
        &mut outlets,
        node_config.republish_period,
        &inlets,
        &mut shutdown,
    )
    .await;
    let flown = match flown {
        Ok(f) => f,
        Err(e) => {
            if let Some(o) = output {
                o.abandon();
            }
            return Err(e);
        }
    };
    let summary = core.finish();
    let tail = core.take_recorded();
    let reported = match &mut output {
        Some(o) => o.write(&tail),
        None => Ok(()),
    }
    .and_then(|()| {
        report(
            &core,
            &flown,
            &summary,
            output,
            &outlets,
            node_config.report_file.as_deref(),
        )
    });
    if reported.is_ok() && !flown.figures.interrupted && node_config.linger_s > 0.0 {
        // A reliable reader that fell behind (a Python recorder on a busy
        // machine) may not have the tail of the flight yet, and dropping the
        // writer would lose it. The report is out, so whoever reads it can stop
        // the plant as soon as it has what it needs (signals are listened for
        // since start-up).
        println!(
            "plant: flight over; keeping the writers for {} s (Ctrl-C ends this)",
            node_config.linger_s
        );
        let _ = tokio::time::timeout(Duration::from_secs_f64(node_config.linger_s), shutdown.recv()).await;
    }
    // Reliable delivery ends with the writer: a reader that is behind (the
    // rust recorder on a loaded machine, stopped right after rclpy had the
    // tail, missed the last 190 odometries in CI on 2026-12-21) gets the rest
    // only while the writer lives.
    match outlets.wait_for_readers(ACKNOWLEDGMENT_WAIT, &mut shutdown).await {
        Ok(behind) if behind.is_empty() => {}
        Ok(behind) => log!(
            &session.node,
            LogLevel::Warn,
            &format!(
                "a reader of {} has not acknowledged the end of the flight (waited up to {} s): it misses the rest",
                behind.join(", "),
                ACKNOWLEDGMENT_WAIT.as_secs_f64()
            )
        ),
        Err(e) => log!(&session.node, LogLevel::Warn, &format!("{e:#}")),
    }
    drop((outlets, inlets, scenario_pub));
    session.close().await;
    if let Some(e) = flown.dds_stopped {
        return reported.and(Err(e.into()));
    }
    reported?;
    Ok(if summary.diverged {
        Flight::VehicleLost { t_s: core.t_s() }
    } else {
        Flight::Flown
    })
}
