//! `dds_bench`: the figures of docs/benchmarks.md for the nodes over DDS.
//!
//! ```text
//! dds_bench compare  [--round-trips N] [--duration-s S] [--repeats N] [--domain-base D]  # ping-pong vs lock-step loop
//! dds_bench realtime [--duration-s S] [--domain-base D]                                  # real time at 1 kHz
//! dds_bench spoof    [--datagrams N] [--rate HZ] [--duration-s S] [--domain-base D]      # lock-step under spoofed RTPS
//! dds_bench security --keystore DIR [--repeats N] [--duration-s S] [--domain-base D]  # DDS Security on vs off
//! dds_bench --help
//! ```
//!
//! The raw ping-pong sends the loop's own messages (an Odometry out, a
//! RotorCommand back, same QoS), between two processes, so the ratio says how
//! much of the stack's limit the lock-step loop reaches. Each part runs on its own
//! ROS_DOMAIN_ID (default base 120, `--domain-base` to change it; `compare` uses
//! three per repeat): above the Rust DDS tests' 10..=99 and the container
//! flights' 110..=119, below the rclpy harness's 150..=232 (docs/ci.md), so a
//! benchmark run beside the tests changes neither.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

mod clock;
mod flights;
mod nodes;
mod pingpong;
mod spoof;

use clock::clock;
use flights::{lockstep, realtime, security};
use pingpong::{echo, pingpong};
use spoof::spoof;

/// The DDS figures of docs/benchmarks.md. The node binaries must sit beside
/// this one (`cargo build --release -p quad-nodes -p quad-bench`).
#[derive(Debug, Parser)]
#[command(name = "dds_bench", version)]
struct Cli {
    #[command(subcommand)]
    command: Bench,
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Raw ros2-client ping-pong (Odometry out, RotorCommand back) and the
    /// lock-step flight of plant, controller and reference, interleaved; prints
    /// each repeat's rates, their ratios and the median ratio.
    Compare {
        /// Round trips per ping-pong (at least 100).
        #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u32).range(100..))]
        round_trips: u32,
        #[command(flatten)]
        flight: FlightArgs,
        /// How many times to interleave the three runs.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u16).range(1..=20))]
        repeats: u16,
    },
    /// The real-time flight at 1 kHz: latency p50/p99/max, missed periods, CPU
    /// and resident memory of each node.
    Realtime {
        #[command(flatten)]
        flight: FlightArgs,
        /// SCHED_FIFO priority for the plant, the controller and the reference
        /// node (their `realtime_priority`; 0 = normal scheduling). Needs CAP_SYS_NICE or an
        /// rtprio limit; when refused, the nodes say so and run normally.
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=99))]
        priority: u8,
    },
    /// Two lock-step flights, one quiet and one while spoofed RTPS datagrams
    /// (a valid header with a random GUID prefix, then garbage submessages) go
    /// to every discovery and user port of the domain; prints both wall times,
    /// their ratio, and whether the tracking figures are identical.
    Spoof {
        #[command(flatten)]
        flight: FlightArgs,
        /// Spoofed datagrams to send during the second flight (fewer if it ends first).
        #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..))]
        datagrams: u32,
        /// Datagrams per second.
        #[arg(long, default_value_t = 1_000, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        rate: u32,
    },
    /// DDS Security's cost: the lock-step flight and the real-time flight of the
    /// three nodes without security and with it (each node in its enclave of the
    /// keystore, `ROS_SECURITY_STRATEGY=Enforce`), interleaved `repeats` times;
    /// prints each repeat's rates, latencies and CPU side by side with their
    /// ratios, and checks that the two lock-step flights have the same figures.
    Security {
        #[command(flatten)]
        flight: FlightArgs,
        /// The SROS2 keystore with the enclaves /plant, /controller and
        /// /reference (`scripts/sros2-keystore.sh create DIR`).
        #[arg(long, value_name = "DIR")]
        keystore: PathBuf,
        /// How many times to interleave the four flights.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u16).range(1..=20))]
        repeats: u16,
    },
    /// The machine's floor for period keeping: the nodes' period clock
    /// (`ros2_edge::realtime::PeriodClock`) at 1 kHz with no DDS and no work,
    /// its loop on a current-thread tokio runtime as in the nodes; prints how
    /// late the loop took its periods and how many were late by more than
    /// 100 us (the plant's count), with normal scheduling and, with
    /// `--priority`, under SCHED_FIFO too, side by side in one run.
    Clock {
        /// Seconds per run.
        #[arg(long, default_value_t = 20.0, value_parser = positive_seconds)]
        duration_s: f64,
        /// SCHED_FIFO priority of the second run (0: only the normal run).
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=99))]
        priority: u8,
    },
    /// The echo side of the ping-pong (started by `compare`).
    #[command(hide = true)]
    Echo,
}

#[derive(Debug, clap::Args)]
struct FlightArgs {
    /// Simulated seconds per flight.
    #[arg(long, default_value_t = 20.0, value_parser = positive_seconds)]
    duration_s: f64,
    /// First ROS_DOMAIN_ID; each part runs on its own from there (`compare`
    /// takes three per repeat, `security` four).
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u16).range(0..=232))]
    domain_base: u16,
}

fn positive_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 3600.0 => Ok(v),
        Ok(v) => Err(format!("{v} is outside (0, 3600]")),
        Err(e) => Err(e.to_string()),
    }
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Raw ping-pong and the lock-step loop, interleaved `repeats` times so that both
/// see the same machine; the ratio of each repeat, and their median.
async fn compare(round_trips: usize, duration_s: f64, domain_base: u16, repeats: usize) -> anyhow::Result<()> {
    println!("| repeat | raw ping-pong (round trips/s) | ping-pong p50 / p99 (us) | lock-step loop (steps/s) | ratio | lock-step, plant not recording `reference` (steps/s) | ratio |");
    println!("|---|---|---|---|---|---|---|");
    let (mut full, mut lean) = (Vec::new(), Vec::new());
    for i in 0..repeats {
        let base = domain_base + 3 * i as u16;
        let (raw, p50, p99) = pingpong(round_trips, base).await?;
        let loop_rate = lockstep(duration_s, base + 1, &[])?;
        let lean_rate = lockstep(duration_s, base + 2, &["record_reference:=false"])?;
        full.push(loop_rate / raw);
        lean.push(lean_rate / raw);
        println!(
            "| {} | {raw:.0} | {p50:.0} / {p99:.0} | {loop_rate:.0} | {:.2} | {lean_rate:.0} | {:.2} |",
            i + 1,
            loop_rate / raw,
            lean_rate / raw
        );
    }
    println!("| median | | | | {:.2} | | {:.2} |", median(&full), median(&lean));
    println!(
        "\n{} round trips per ping-pong, {} s of simulated flight per lock-step run; target: ratio >= 0.85",
        round_trips, duration_s
    );
    Ok(())
}

/// Exits with a usage error unless `repeats` of `per_repeat` domains from
/// `domain_base` stay within the ids ROS 2 allows (up to 232).
fn exit_unless_domains_fit(domain_base: u16, repeats: u16, per_repeat: usize) {
    let last = usize::from(domain_base) + per_repeat * usize::from(repeats) - 1;
    if last > 232 {
        eprintln!(
            "dds_bench: error: --domain-base {domain_base} leaves no room for {repeats} repeats \
             ({per_repeat} domains each, ids up to 232)"
        );
        std::process::exit(2);
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Bench::Echo => echo().await,
        Bench::Compare {
            round_trips,
            flight,
            repeats,
        } => {
            exit_unless_domains_fit(flight.domain_base, repeats, 3);
            compare(
                round_trips as usize,
                flight.duration_s,
                flight.domain_base,
                usize::from(repeats),
            )
            .await
        }
        Bench::Realtime { flight, priority } => realtime(flight.duration_s, flight.domain_base, priority),
        Bench::Clock { duration_s, priority } => clock(duration_s, priority),
        Bench::Security {
            flight,
            keystore,
            repeats,
        } => {
            exit_unless_domains_fit(flight.domain_base, repeats, 4);
            security(flight.duration_s, flight.domain_base, usize::from(repeats), &keystore)
        }
        Bench::Spoof {
            flight,
            datagrams,
            rate,
        } => {
            if flight.domain_base >= 232 {
                eprintln!("dds_bench: error: spoof takes two domains from --domain-base (ids up to 232)");
                std::process::exit(2);
            }
            spoof(flight.duration_s, flight.domain_base, datagrams, rate)
        }
    };
    if let Err(e) = outcome {
        eprintln!("dds_bench: error: {e:#}");
        std::process::exit(1);
    }
}
