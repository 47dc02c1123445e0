//! `dds_bench clock`: the nodes' period clock alone, the machine's floor for
//! period keeping.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};

/// A period is late when its loop took it later than this after its deadline
/// (the plant's `LATE_PERIOD` in quad-node-core); a missed one counts too.
const LATE_PERIOD: Duration = Duration::from_micros(100);

/// What one run of the bare period clock saw.
struct ClockRun {
    periods: u64,
    missed: u64,
    late: u64,
    late_us: hdrhistogram::Histogram<u64>,
    scheduling: Vec<String>,
}

/// `dds_bench clock`: the normal run, then (with `priority`) the SCHED_FIFO one.
pub fn clock(duration_s: f64, priority: u8) -> anyhow::Result<()> {
    let mut runs = vec![("normal scheduling".to_owned(), clock_run(duration_s, 0)?)];
    if priority > 0 {
        runs.push((format!("SCHED_FIFO {priority}"), clock_run(duration_s, priority)?));
    }
    println!(
        "
the period clock alone, 1 kHz, {duration_s} s per run:"
    );
    for (name, run) in &runs {
        for note in &run.scheduling {
            println!("  ({note})");
        }
        println!(
            "  {name}: taken late by p50 {} us, p99 {} us, max {} us; periods late by more than {} us: {} of {} \
             ({:.3} %); missed periods {}",
            run.late_us.value_at_quantile(0.5),
            run.late_us.value_at_quantile(0.99),
            run.late_us.max(),
            LATE_PERIOD.as_micros(),
            run.late,
            run.periods,
            100.0 * run.late as f64 / run.periods.max(1) as f64,
            run.missed
        );
    }
    if let [(_, normal), (_, fifo)] = &runs[..] {
        let fraction = |r: &ClockRun| r.late as f64 / r.periods.max(1) as f64;
        println!(
            "  ratio SCHED_FIFO / normal: late periods {:.2}, p99 {:.2}",
            fraction(fifo) / fraction(normal).max(f64::MIN_POSITIVE),
            run_p99(fifo) / run_p99(normal).max(1.0)
        );
    }
    Ok(())
}

fn run_p99(run: &ClockRun) -> f64 {
    run.late_us.value_at_quantile(0.99) as f64
}

/// One run on a thread of its own (so that its scheduling, inherited by the
/// clock's thread, leaves the caller's alone).
fn clock_run(duration_s: f64, priority: u8) -> anyhow::Result<ClockRun> {
    let worker = std::thread::Builder::new()
        .name("clock-bench".into())
        .spawn(move || -> anyhow::Result<ClockRun> {
            let scheduling = if priority > 0 {
                ros2_edge::realtime::apply_realtime_scheduling(priority, None).notes
            } else {
                Vec::new()
            };
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .context("tokio runtime")?;
            runtime.block_on(async move {
                let clock =
                    ros2_edge::realtime::PeriodClock::start(Duration::from_millis(1)).context("period clock")?;
                let mut late_us = hdrhistogram::Histogram::<u64>::new(3).context("histogram")?;
                let (mut periods, mut missed, mut late) = (0u64, 0u64, 0u64);
                let end = Instant::now() + Duration::from_secs_f64(duration_s);
                while Instant::now() < end {
                    let taken = clock.next().await;
                    periods += taken.count;
                    missed += taken.count - 1;
                    late += (taken.count - 1) + u64::from(taken.late_by > LATE_PERIOD);
                    late_us.saturating_record(u64::try_from(taken.late_by.as_micros()).unwrap_or(u64::MAX));
                }
                Ok(ClockRun {
                    periods,
                    missed,
                    late,
                    late_us,
                    scheduling,
                })
            })
        })
        .context("clock thread")?;
    worker.join().map_err(|_| anyhow!("the clock thread panicked"))?
}
