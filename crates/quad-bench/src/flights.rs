//! The flights of the nodes that `dds_bench` measures: lock-step and real
//! time, plain and secured, and what the plant reports of them.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};

use crate::median;
use crate::nodes::{proc_usage, NodeSet};

pub fn field_after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.split(key).nth(1).map(|rest| {
        rest.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .find(|s| !s.is_empty())
            .unwrap_or("")
    })
}

/// The lock-step flight: closed-loop steps per second (the plant's own figure,
/// from its first applied command to its last step: discovery and the end-of-flight
/// drain are left out). `plant_params` are extra `-p` assignments for the plant.
pub fn lockstep(duration_s: f64, domain: u16, plant_params: &[&str]) -> anyhow::Result<f64> {
    let out = lockstep_report(&NodeSet::plain()?, duration_s, domain, plant_params)?;
    closed_loop_rate(&out)
}

/// The plant's closed-loop rate, steps/s: from its first applied command to its
/// last step, so discovery and the end-of-flight drain are left out.
pub fn closed_loop_rate(plant_report: &str) -> anyhow::Result<f64> {
    field_after(plant_report, "rate after the first step: ")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("no closed-loop rate in {plant_report}"))
}

/// The plant's report (stdout) of a lock-step flight of the three nodes.
pub fn lockstep_report(nodes: &NodeSet, duration_s: f64, domain: u16, plant_params: &[&str]) -> anyhow::Result<String> {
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
    Ok(plant.stdout)
}

/// The plant's tracking figures, as it printed them (JSON).
pub fn tracking_figures(plant_report: &str) -> Option<&str> {
    plant_report
        .lines()
        .find_map(|l| l.strip_prefix("plant: tracking figures: "))
}

/// What a real-time flight measured: the plant's report and each node's CPU
/// and memory (in the order of [`RealtimeFlight::NODES`]).
struct RealtimeFlight {
    plant_report: String,
    /// % of one core, from the first sample after discovery to the last.
    cpu_percent: [f64; 3],
    max_rss_kib: [u64; 3],
}

impl RealtimeFlight {
    const NODES: [&'static str; 3] = ["reference", "controller", "plant"];
    const CONTROLLER: usize = 1;
    const PLANT: usize = 2;

    /// A figure of the plant's report that follows `key` (e.g. `"p99 "`): its
    /// first, or with `line` its first in the first line containing `line`.
    fn figure_in(&self, line: Option<&str>, key: &str) -> anyhow::Result<f64> {
        let text = match line {
            Some(marker) => self.plant_report.lines().find(|l| l.contains(marker)),
            None => Some(self.plant_report.as_str()),
        };
        text.and_then(|t| field_after(t, key))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| anyhow!("no '{key}' in the plant's report:\n{}", self.plant_report))
    }
}

pub fn realtime(duration_s: f64, domain: u16, priority: u8) -> anyhow::Result<()> {
    let flight = realtime_flight(&NodeSet::plain()?, duration_s, domain, priority)?;
    println!("\nreal-time mode, {duration_s} s at 1 kHz:");
    for line in flight
        .plant_report
        .lines()
        .filter(|l| l.starts_with("plant:") && !l.contains("tracking figures"))
    {
        println!("  {line}");
    }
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
    let plant_report = launcher.wait_for("plant", Duration::from_secs(30))?.stdout;
    let cpu_percent = std::array::from_fn(|i| {
        first[i]
            .map(|f| (last[i].0 - f.0) / window.max(1e-9) * 100.0)
            .unwrap_or(f64::NAN)
    });
    Ok(RealtimeFlight {
        plant_report,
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
        if tracking_figures(&lockstep_off).is_none()
            || tracking_figures(&lockstep_off) != tracking_figures(&lockstep_on)
        {
            bail!("the secured lock-step flight's figures differ:\noff: {lockstep_off}\non: {lockstep_on}");
        }
        let (rate_off, rate_on) = (closed_loop_rate(&lockstep_off)?, closed_loop_rate(&lockstep_on)?);
        let realtime_off = realtime_flight(&plain, duration_s, base + 2, 0)?;
        let realtime_on = realtime_flight(&secured, duration_s, base + 3, 0)?;
        let figures = |line: Option<&str>, key: &str| -> anyhow::Result<(f64, f64)> {
            Ok((realtime_off.figure_in(line, key)?, realtime_on.figure_in(line, key)?))
        };
        let both = |key: &str| figures(None, key);
        let (p50, p99, max, missed) = (both("p50 ")?, both("p99 ")?, both("max ")?, both("missed periods ")?);
        let failsafe = both("failsafe steps ")?;
        // The plant's line for the answers after the start-up (`from t = `: when it ended, s).
        let after = |key: &str| figures(Some("latency after the start-up"), key);
        let (startup_end, loop_p99, loop_max) = (after("from t = ")?, after("p99 ")?, after("max ")?);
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
