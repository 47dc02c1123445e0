//! The plant's flight over DDS: its loop (commands, references, the period
//! clock or the lock-step re-sends, the health watch) around `PlantCore`, and
//! its report at the end. The `plant` binary wires the node and calls these.

use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures::StreamExt;

use quad_msgs::{RotorCommand, TrajectoryReference};
use quad_node_core::plant::{FlightSummary, PlantCore, RepeatDelay, Timing};
use quad_node_core::report::{FlightReport, RunFigures};
use quad_node_core::Notice;
use quad_sim::record::atomic::write_atomically;
use ros2_edge::health::{DdsThreadsStopped, Watch};
use ros2_edge::realtime::{PeriodClock, Periods};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::{Node, Subscription};
use ros2_edge::{log, ShutdownSignal};

use crate::log_notice;
use crate::output::FlightOutput;
use crate::plant_outlets::Outlets;

/// What the plant reads.
pub struct Inlets {
    /// `command`.
    pub commands: Subscription<RotorCommand>,
    /// `reference`.
    pub references: Subscription<TrajectoryReference>,
}

/// How the flight went, beyond the core's figures.
#[derive(Default)]
pub struct Flown {
    /// Wall times, and whether the flight was interrupted.
    pub figures: RunFigures,
    /// The DDS threads stopped during the flight (the flight stopped with them).
    pub dds_stopped: Option<DdsThreadsStopped>,
}

fn say(node: &Node, notices: impl IntoIterator<Item = Notice>) {
    for n in notices {
        log_notice(node, &n);
    }
}

/// Flies the core's scenario to its end (or a signal, or the DDS threads
/// stopping): lock-step on the controller's answers, or real time on the period
/// clock; then drains the references of the last steps. Writes what the core
/// recorded to `output` as it goes. `republish_period`: how often, at most, a
/// lock-step plant that waits re-sends its odometry.
pub async fn fly(
    node: &mut Node,
    core: &mut PlantCore,
    output: &mut Option<FlightOutput>,
    outlets: &mut Outlets,
    republish_period: Duration,
    inlets: &Inlets,
    shutdown: &mut ShutdownSignal,
) -> anyhow::Result<Flown> {
    let scenario = core.scenario().clone();
    let dt = scenario.dt_s;
    let realtime = core.timing() == Timing::RealTime;
    let record_reference = core.records_reference();
    log!(
        node,
        LogLevel::Info,
        &format!(
            "flying scenario `{}` for {} s at dt {} s in {} mode",
            scenario.name,
            scenario.duration_s,
            dt,
            if realtime { "RealTime" } else { "LockStep" }
        ),
    );
    let mut run = Flown::default();
    let commands = inlets.commands.async_stream();
    tokio::pin!(commands);
    let references = inlets.references.async_stream();
    tokio::pin!(references);
    let wall_start = Instant::now();
    let mut first_step_wall: Option<Instant> = None;
    outlets.publish(node, core, false)?;
    let mut last_publish = Instant::now();
    let mut repeat = RepeatDelay::new(republish_period);
    // Real time: absolute deadlines on a thread of its own (ros2_edge::realtime).
    let clock = if realtime {
        Some(PeriodClock::start(Duration::from_secs_f64(dt)).context("cannot start the period clock")?)
    } else {
        None
    };
    let mut health = Watch::new();
    let mut odometry_readers = 0;
    while !core.is_over() {
        let steps_before = core.steps();
        tokio::select! {
            biased;
            () = shutdown.recv() => {
                run.figures.interrupted = true;
                break;
            }
            _ = health.due() => {
                // A participant without its event loop would leave a lock-step
                // flight waiting for ever, and a real-time one on its failsafe,
                // unseen: stop with the report of what was flown, and an error.
                if let Err(e) = health.check(node, "flying on with the peers matched so far") {
                    log!(node, LogLevel::Error, &format!("{e}: stopping the flight at t = {:.3} s", core.t_s()));
                    run.dds_stopped = Some(e);
                    run.figures.interrupted = true;
                    break;
                }
                // Said on every change, as the recorder says its writers: a
                // reader that must hold the plant up (a test's stopped
                // recorder) does so only once the writer knows it.
                let readers = outlets.odometry_readers(node);
                if readers != odometry_readers {
                    odometry_readers = readers;
                    log!(node, LogLevel::Info, &format!("odom matched {readers} reader(s)"));
                }
            }
            Some(received) = commands.next() => {
                if let Ok((command, info)) = received {
                    let source = publisher_id(info.publisher_gid().as_bytes());
                    // A refusal is in the notices, throttled by the core.
                    let (_, notices) = core.on_command_from(&command, source, Instant::now());
                    say(node, notices);
                }
            }
            // Not read at all when the figures are off: decoding 1,000
            // references a second costs the lock-step loop a tenth of its rate.
            Some(received) = references.next(), if record_reference => {
                if let Ok((reference, _)) = received {
                    say(node, core.on_reference(&reference));
                    outlets.reference(node, &reference)?;
                }
            }
            _ = tokio::time::sleep_until((last_publish + repeat.delay()).into()), if !realtime => {
                outlets.publish(node, core, true)?;
                last_publish = Instant::now();
                repeat.repeated();
            }
            periods = next_periods(clock.as_ref()), if realtime => {
                say(node, core.on_periods(periods.count, periods.late_by));
            }
        }
        // Taken every time, written when there is an output: the core keeps
        // nothing it has handed over.
        let recorded = core.take_recorded();
        if let Some(o) = output {
            o.write(&recorded)?;
        }
        if core.steps() > steps_before {
            first_step_wall.get_or_insert_with(Instant::now);
            // The state after each step (each control update, with the
            // scenario's control_rate_hz), the last one's included (readers see
            // where the flight ended); not the state of a lost vehicle.
            if !core.diverged() && (core.at_control_tick() || core.is_over()) {
                outlets.publish(node, core, false)?;
                last_publish = Instant::now();
                repeat.stepped();
            }
        }
    }
    // The flight's own figures end here: the drain below is not flying.
    run.figures.wall_time_s = wall_start.elapsed().as_secs_f64();
    run.figures.flight_wall_time_s = first_step_wall.map_or(0.0, |t| t.elapsed().as_secs_f64());
    if let Some(drain_until) = core.reference_drain_until(Instant::now(), run.figures.interrupted) {
        while !core.all_recorded() {
            match tokio::time::timeout_at(drain_until.into(), references.next()).await {
                Ok(Some(Ok((r, _)))) => say(node, core.on_reference(&r)),
                _ => break,
            }
        }
    }
    let recorded = core.take_recorded();
    if let Some(o) = output {
        o.write(&recorded)?;
    }
    Ok(run)
}

/// A stable id of the DDS writer a sample came from.
fn publisher_id(gid: &[u8]) -> u64 {
    use std::hash::{Hash as _, Hasher as _};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    gid.hash(&mut h);
    h.finish()
}

/// The next periods of the real-time clock (never, without one).
async fn next_periods(clock: Option<&PeriodClock>) -> Periods {
    match clock {
        Some(c) => c.next().await,
        None => std::future::pending().await,
    }
}

/// Prints the report for people, writes the output directory, then the
/// report file (last: a reader that sees it finds the directory whole).
pub fn report(
    core: &PlantCore,
    run: &Flown,
    summary: &FlightSummary,
    output: Option<FlightOutput>,
    outlets: &Outlets,
    report_file: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let delivery = outlets.delivery();
    let report = FlightReport::new(
        &core.scenario().name,
        core.timing(),
        summary.clone(),
        run.figures,
        delivery,
    );
    for line in report.lines() {
        println!("{line}");
    }
    if let Some(output) = output {
        let dir = output.finish(&report)?;
        println!("plant: wrote {}", dir.display());
    }
    // Last: a reader that sees the report file finds the output directory whole.
    if let Some(path) = report_file {
        write_atomically(path, report.to_json().as_bytes())?;
        println!("plant: wrote the flight report {}", path.display());
    }
    Ok(())
}
