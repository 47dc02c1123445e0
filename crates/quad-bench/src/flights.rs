//! The flights of the nodes that `dds_bench` measures: lock-step and real
//! time, plain and secured, and what the plant reports of them.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};

use quad_launch::report::{FlightReport, LatencyFigures};

use crate::median;
use crate::nodes::{proc_usage, NodeSet};

/// The lock-step flight: closed-loop steps per second (the plant's own figure,
/// from its first applied command to its last step: discovery and the end-of-flight
/// drain are left out). `plant_params` are extra `-p` assignments for the plant.
pub fn lockstep(duration_s: f64, domain: u16, plant_params: &[&str]) -> anyhow::Result<f64> {
    let report = lockstep_report(&NodeSet::plain()?, duration_s, domain, plant_params)?;
    closed_loop_rate(&report)
}

/// The plant's closed-loop rate, steps/s: from its first applied command to its
/// last step, so discovery and the end-of-flight drain are left out.
pub fn closed_loop_rate(report: &FlightReport) -> anyhow::Result<f64> {
    let steps = report.summary.steps;
    if steps < 2 || report.flight_wall_time_s <= 0.0 {
        bail!("no closed-loop rate: {steps} steps in {} s", report.flight_wall_time_s);
    }
    Ok((steps - 1) as f64 / report.flight_wall_time_s)
}

/// The plant's flight report of a lock-step flight of the three nodes.
pub fn lockstep_report(
    nodes: &NodeSet,
    duration_s: f64,
    domain: u16,
    plant_params: &[&str],
) -> anyhow::Result<FlightReport> {
    let mut launcher = nodes.launcher(domain)?;
    let d = format!("duration_s:={duration_s}");
    nodes.spawn(&mut launcher, "reference", &[])?;
    nodes.spawn(&mut launcher, "controller", &[])?;
    let mut args = vec!["--ros-args", "-p", &d];
    for p in plant_params {
        args.extend(["-p", p]);
    }
    nodes.spawn(&mut launcher, "plant", &args)?;
    let plant = launcher.wait_for("plant", Duration::from_secs_f64(duration_s * 10.0 + 120.0))?;
    Ok(plant.report()?)
}

/// The plant's tracking figures, as JSON (a figure with no value is null, so
/// that two flights without it compare equal).
pub fn tracking_figures(report: &FlightReport) -> anyhow::Result<serde_json::Value> {
    Ok(serde_json::to_value(report.summary.metrics)?)
}

/// What a real-time flight measured: the plant's report and each node's CPU
/// and memory (in the order of [`RealtimeFlight::NODES`]).
struct RealtimeFlight {
    report: FlightReport,
    /// % of one core, from the first sample after discovery to the last.
    cpu_percent: [f64; 3],
    max_rss_kib: [u64; 3],
}

impl RealtimeFlight {
    const NODES: [&'static str; 3] = ["reference", "controller", "plant"];
    const CONTROLLER: usize = 1;
    const PLANT: usize = 2;

    /// The plant's odometry-to-command latency over the whole flight, or
    /// (`after_startup`) after its start-up.
    fn latency(&self, after_startup: bool) -> anyhow::Result<LatencyFigures> {
        let summary = &self.report.summary;
        let latency = if after_startup {
            summary.latency_after_startup
        } else {
            summary.latency
        };
        latency.ok_or_else(|| anyhow!("no latency in the plant's report: {:?}", self.report))
    }
}

/// The lines of `dds_bench realtime` from the plant's report.
fn print_realtime_report(report: &FlightReport) {
    let s = &report.summary;
    println!(
        "  plant: {} of {} steps in {:.2} s of wall time{}",
        s.steps,
        s.planned_steps,
        report.wall_time_s,
        if report.interrupted { ", interrupted" } else { "" }
    );
    for (what, latency) in [
        ("odometry-to-command latency", s.latency),
        ("after the start-up", s.latency_after_startup),
    ] {
        if let Some(l) = latency {
            println!(
                "  plant: {what} over {} answers: p50 {} us, p99 {} us, max {} us",
                l.answers, l.p50_us, l.p99_us, l.max_us
            );
        }
    }
    if let Some(from_s) = s.startup_end_s {
        println!("  plant: the start-up ended at t = {from_s:.3} s");
    }
    println!(
        "  plant: missed periods {}, periods late by more than 100 us {} of {}, failsafe steps {} \
         (stale-command steps {}), rejected commands {}",
        s.missed_periods, s.late_periods, s.periods, s.failsafe_steps, s.stale_command_steps, s.rejected_commands
    );
}

pub fn realtime(duration_s: f64, domain: u16, priority: u8) -> anyhow::Result<()> {
    let flight = realtime_flight(&NodeSet::plain()?, duration_s, domain, priority)?;
    println!("\nreal-time mode, {duration_s} s at 1 kHz:");
    print_realtime_report(&flight.report);
    println!("| node | CPU (% of one core) | max resident memory (MiB) |");
    println!("|---|---|---|");
    for (i, name) in RealtimeFlight::NODES.iter().enumerate() {
        println!(
            "| {name} | {:.1} | {:.1} |",
            flight.cpu_percent[i],
            flight.max_rss_kib[i] as f64 / 1024.0
        );
    }
    Ok(())
}

/// A real-time flight of the three nodes of `nodes`, sampled every 0.5 s.
fn realtime_flight(nodes: &NodeSet, duration_s: f64, domain: u16, priority: u8) -> anyhow::Result<RealtimeFlight> {
    let mut launcher = nodes.launcher(domain)?;
    let d = format!("duration_s:={duration_s}");
    let p = format!("realtime_priority:={priority}");
    let pids = [
        (
            "reference",
            nodes.spawn(&mut launcher, "reference", &["--ros-args", "-p", &p])?,
        ),
        (
            "controller",
            nodes.spawn(
                &mut launcher,
                "controller",
                &["--ros-args", "-p", "odom_timeout_s:=1.0", "-p", &p],
            )?,
        ),
        (
            "plant",
            nodes.spawn(
                &mut launcher,
                "plant",
                &["--ros-args", "-p", "timing_mode:=realtime", "-p", &d, "-p", &p],
            )?,
        ),
    ];
    let start = Instant::now();
    let mut first: Vec<Option<(f64, u64)>> = vec![None; 3];
    let mut last: Vec<(f64, u64)> = vec![(0.0, 0); 3];
    let mut max_rss = [0u64; 3];
    let mut t_first = start;
    // Sample every 0.5 s while the plant runs; CPU is measured from the first
    // sample after 2 s (discovery done) to the last.
    while start.elapsed().as_secs_f64() < duration_s + 30.0 {
        std::thread::sleep(Duration::from_millis(500));
        if proc_usage(pids[2].1).is_none() {
            break;
        }
        for (i, (_, pid)) in pids.iter().enumerate() {
            if let Some(u) = proc_usage(*pid) {
                if first[i].is_none() && start.elapsed().as_secs_f64() > 2.0 {
                    first[i] = Some(u);
                    t_first = Instant::now();
                }
                last[i] = u;
                max_rss[i] = max_rss[i].max(u.1);
            }
        }
    }
    let window = t_first.elapsed().as_secs_f64();
    let report = launcher.wait_for("plant", Duration::from_secs(30))?.report()?;
    let cpu_percent = std::array::from_fn(|i| {
        first[i]
            .map(|f| (last[i].0 - f.0) / window.max(1e-9) * 100.0)
            .unwrap_or(f64::NAN)
    });
    Ok(RealtimeFlight {
        report,
        cpu_percent,
        max_rss_kib: max_rss,
    })
}

/// Security off against on, interleaved: per repeat a lock-step flight and a
/// real-time flight of each, on four domains of their own.
pub fn security(duration_s: f64, domain_base: u16, repeats: usize, keystore: &Path) -> anyhow::Result<()> {
    let plain = NodeSet::plain()?;
    let secured = plain.secured(keystore)?;
    println!(
        "| repeat | lock-step off (steps/s) | on | ratio | real-time latency p50 off / on (us) | p99 off / on (us) | max off / on (us) | start-up ends off / on (s) | p99 after it off / on (us) | max after it off / on (us) | missed periods off / on | plant's failsafe steps off / on | controller CPU off / on (% of a core) | plant CPU off / on |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut rate_ratios, mut p99_ratios, mut loop_p99_ratios) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..repeats {
        let base = domain_base + 4 * i as u16;
        let lockstep_off = lockstep_report(&plain, duration_s, base, &[])?;
        let lockstep_on = lockstep_report(&secured, duration_s, base + 1, &[])?;
        // Security must not change a single figure: what is flown is the same.
        if tracking_figures(&lockstep_off)? != tracking_figures(&lockstep_on)? {
            bail!("the secured lock-step flight's figures differ:\noff: {lockstep_off:?}\non: {lockstep_on:?}");
        }
        let (rate_off, rate_on) = (closed_loop_rate(&lockstep_off)?, closed_loop_rate(&lockstep_on)?);
        let realtime_off = realtime_flight(&plain, duration_s, base + 2, 0)?;
        let realtime_on = realtime_flight(&secured, duration_s, base + 3, 0)?;
        let both = |figure: &dyn Fn(&RealtimeFlight) -> anyhow::Result<f64>| -> anyhow::Result<(f64, f64)> {
            Ok((figure(&realtime_off)?, figure(&realtime_on)?))
        };
        let p50 = both(&|f| Ok(f.latency(false)?.p50_us as f64))?;
        let p99 = both(&|f| Ok(f.latency(false)?.p99_us as f64))?;
        let max = both(&|f| Ok(f.latency(false)?.max_us as f64))?;
        let missed = both(&|f| Ok(f.report.summary.missed_periods as f64))?;
        let failsafe = both(&|f| Ok(f.report.summary.failsafe_steps as f64))?;
        // The answers after the start-up (when it ended, s).
        let startup_end = both(&|f| {
            f.report
                .summary
                .startup_end_s
                .ok_or_else(|| anyhow!("no end of the start-up in {:?}", f.report))
        })?;
        let loop_p99 = both(&|f| Ok(f.latency(true)?.p99_us as f64))?;
        let loop_max = both(&|f| Ok(f.latency(true)?.max_us as f64))?;
        rate_ratios.push(rate_on / rate_off);
        p99_ratios.push(p99.1 / p99.0);
        loop_p99_ratios.push(loop_p99.1 / loop_p99.0);
        let (controller, plant) = (RealtimeFlight::CONTROLLER, RealtimeFlight::PLANT);
        println!(
            "| {} | {rate_off:.0} | {rate_on:.0} | {:.2} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.3} / {:.3} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.1} / {:.1} | {:.1} / {:.1} |",
            i + 1,
            rate_on / rate_off,
            p50.0,
            p50.1,
            p99.0,
            p99.1,
            max.0,
            max.1,
            startup_end.0,
            startup_end.1,
            loop_p99.0,
            loop_p99.1,
            loop_max.0,
            loop_max.1,
            missed.0,
            missed.1,
            failsafe.0,
            failsafe.1,
            realtime_off.cpu_percent[controller],
            realtime_on.cpu_percent[controller],
            realtime_off.cpu_percent[plant],
            realtime_on.cpu_percent[plant],
        );
    }
    println!(
        "\n{duration_s} s of simulated flight per run; median ratio on/off: lock-step rate {:.2}, real-time p99 latency {:.2}, after the start-up {:.2}; \
         the binaries of {}, secured with the keystore {}; lock-step figures identical in every repeat",
        median(&rate_ratios),
        median(&p99_ratios),
        median(&loop_p99_ratios),
        plain.bin_dir.display(),
        keystore.display()
    );
    Ok(())
}
