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

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use clap::{Parser, Subcommand};
use futures::StreamExt;
use ros2_edge::ros2_client::{Context, ContextOptions, NodeName, NodeOptions};
use ros2_edge::{qos, NodeSetup};

use quad_msgs::{Odometry, RotorCommand, Time};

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

/// Which node binaries a flight starts, and how: plain, or each node in its
/// own enclave of an SROS2 keystore.
#[derive(Debug, Clone)]
struct NodeSet {
    bin_dir: PathBuf,
    /// DDS Security under Enforce, the enclave named after the node.
    keystore: Option<PathBuf>,
}

impl NodeSet {
    /// The default binaries, beside this one.
    fn plain() -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        let bin_dir = exe.parent().ok_or_else(|| anyhow!("no parent of {}", exe.display()))?;
        Ok(Self {
            bin_dir: bin_dir.to_owned(),
            keystore: None,
        })
    }

    /// The same binaries, secured at run time with `keystore` (each node in the
    /// enclave of its name, under Enforce): checked here, so that a wrong path
    /// is said before any flight.
    fn secured(&self, keystore: &Path) -> anyhow::Result<Self> {
        for name in ["plant", "controller", "reference"] {
            let enclave = keystore.join("enclaves").join(name);
            if !enclave.is_dir() {
                bail!(
                    "no enclave /{name} in the keystore {} (no folder {}): create it with scripts/sros2-keystore.sh create",
                    keystore.display(),
                    enclave.display()
                );
            }
        }
        Ok(Self {
            bin_dir: self.bin_dir.clone(),
            keystore: Some(keystore.to_owned()),
        })
    }
}

/// Children killed on drop.
struct Procs(Vec<(String, Child, PathBuf)>);

impl Procs {
    fn spawn(&mut self, name: &str, args: &[&str], domain: u16) -> anyhow::Result<u32> {
        self.spawn_from(&NodeSet::plain()?, name, args, domain)
    }

    /// Starts `name` of `nodes` on `domain`; its stderr goes to a file in the
    /// temporary directory, quoted when it fails.
    fn spawn_from(&mut self, nodes: &NodeSet, name: &str, args: &[&str], domain: u16) -> anyhow::Result<u32> {
        let log = std::env::temp_dir().join(format!("dds_bench-{}-{domain}-{name}.err.log", std::process::id()));
        let stderr = std::fs::File::create(&log).with_context(|| format!("create {}", log.display()))?;
        let mut command = Command::new(nodes.bin_dir.join(name));
        command
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::piped())
            .stderr(stderr);
        match &nodes.keystore {
            Some(keystore) => command
                .env("ROS_SECURITY_ENABLE", "true")
                .env("ROS_SECURITY_STRATEGY", "Enforce")
                .env("ROS_SECURITY_KEYSTORE", keystore)
                .env("ROS_SECURITY_ENCLAVE_OVERRIDE", format!("/{name}")),
            // Nothing inherited from the caller's shell turns security on by surprise.
            None => command
                .env_remove("ROS_SECURITY_ENABLE")
                .env_remove("ROS_SECURITY_ENCLAVE_OVERRIDE"),
        };
        let child = command
            .spawn()
            .with_context(|| format!("start {}", nodes.bin_dir.join(name).display()))?;
        let pid = child.id();
        self.0.push((name.to_owned(), child, log));
        Ok(pid)
    }

    fn wait_stdout(&mut self, name: &str, timeout: Duration) -> anyhow::Result<String> {
        let i = self
            .0
            .iter()
            .position(|(n, _, _)| n == name)
            .ok_or_else(|| anyhow!("{name} not started"))?;
        let (_, mut child, log) = self.0.remove(i);
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = child.try_wait()? {
                break status;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                bail!("{name} did not finish in {timeout:?}{}", stderr_tail(&log));
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut out = String::new();
        if let Some(mut s) = child.stdout.take() {
            s.read_to_string(&mut out)?;
        }
        if !status.success() {
            bail!("{name} ended with {status}{}\n{out}", stderr_tail(&log));
        }
        let _ = std::fs::remove_file(&log);
        Ok(out)
    }
}

/// The last lines of a node's stderr, for an error message.
fn stderr_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines[lines.len().saturating_sub(20)..].join("\n");
    format!("; its stderr ({}):\n{tail}", log.display())
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c, log) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(log);
        }
    }
}

/// The echo side of the ping-pong: answers each Odometry with a RotorCommand of
/// the same stamp.
async fn echo() -> anyhow::Result<()> {
    let domain = ros2_edge::domain_id_from_env()?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| anyhow!("{e:?}"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", "bench_echo").map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let spin = tokio::spawn(node.spinner().map_err(|e| anyhow!("{e:?}"))?.spin());
    let names = bench_names(domain)?;
    let ping = names.subscription::<Odometry>(&mut node, "bench_ping", qos::reliable())?;
    let pong = names.publisher::<RotorCommand>(&mut node, "bench_pong", qos::reliable())?;
    {
        let stream = ping.async_stream();
        tokio::pin!(stream);
        while let Some(Ok((odom, _))) = stream.next().await {
            if odom.child_frame_id == "stop" {
                break;
            }
            let mut answer = RotorCommand::default();
            answer.header.stamp = odom.header.stamp;
            answer.header.frame_id = quad_msgs::BASE_LINK_FRAME.into();
            pong.publish(answer).map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    drop((ping, pong));
    node.stop_spinner();
    let _ = tokio::time::timeout(Duration::from_secs(1), spin).await;
    Ok(())
}

/// Raw ros2-client ping-pong: round trips per second and latency percentiles.
async fn pingpong(round_trips: usize, domain: u16) -> anyhow::Result<(f64, f64, f64)> {
    let mut procs = Procs(Vec::new());
    procs.spawn("dds_bench", &["echo"], domain)?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| anyhow!("{e:?}"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", "bench_ping").map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let spin = tokio::spawn(node.spinner().map_err(|e| anyhow!("{e:?}"))?.spin());
    let names = bench_names(domain)?;
    let ping = names.publisher::<Odometry>(&mut node, "bench_ping", qos::reliable())?;
    let pong = names.subscription::<RotorCommand>(&mut node, "bench_pong", qos::reliable())?;
    tokio::time::timeout(Duration::from_secs(20), ping.wait_for_subscription(&node))
        .await
        .context("echo never subscribed")?;
    tokio::time::timeout(Duration::from_secs(20), pong.wait_for_publisher(&node))
        .await
        .context("echo never published")?;
    // 1 us to 100 s at 3 significant figures.
    let mut latencies_us = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 100_000_000, 3)?;
    let warmup = 500;
    let mut started = Instant::now();
    {
        let stream = pong.async_stream();
        tokio::pin!(stream);
        for k in 0..round_trips + warmup {
            if k == warmup {
                started = Instant::now();
            }
            let stamp = Time::from_seconds(k as f64 * 1e-3).map_err(|e| anyhow!("{e}"))?;
            // Same strings as the plant's, so the same size on the wire.
            let mut odom = Odometry::default();
            odom.header.stamp = stamp;
            odom.header.frame_id = quad_msgs::ODOM_FRAME.into();
            odom.child_frame_id = quad_msgs::BASE_LINK_FRAME.into();
            let sent = Instant::now();
            ping.publish(odom).map_err(|e| anyhow!("{e:?}"))?;
            loop {
                let got = tokio::time::timeout(Duration::from_secs(5), stream.next())
                    .await
                    .context("echo stopped answering")?;
                match got {
                    Some(Ok((answer, _))) if answer.header.stamp == stamp => break,
                    Some(_) => {}
                    None => bail!("pong stream ended"),
                }
            }
            if k >= warmup {
                latencies_us.saturating_record(u64::try_from(sent.elapsed().as_micros()).unwrap_or(u64::MAX).max(1));
            }
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let stop = Odometry {
        child_frame_id: "stop".into(),
        ..Odometry::default()
    };
    let _ = ping.publish(stop);
    let rate = round_trips as f64 / elapsed;
    let p50 = latencies_us.value_at_quantile(0.5) as f64;
    let p99 = latencies_us.value_at_quantile(0.99) as f64;
    drop((ping, pong));
    node.stop_spinner();
    let _ = tokio::time::timeout(Duration::from_secs(1), spin).await;
    Ok((rate, p50, p99))
}

fn field_after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.split(key).nth(1).map(|rest| {
        rest.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .find(|s| !s.is_empty())
            .unwrap_or("")
    })
}

/// The lock-step flight: closed-loop steps per second (the plant's own figure,
/// from its first applied command to its last step: discovery and the end-of-flight
/// drain are left out). `plant_params` are extra `-p` assignments for the plant.
fn lockstep(duration_s: f64, domain: u16, plant_params: &[&str]) -> anyhow::Result<f64> {
    let out = lockstep_report(&NodeSet::plain()?, duration_s, domain, plant_params)?;
    closed_loop_rate(&out)
}

/// The plant's closed-loop rate, steps/s: from its first applied command to its
/// last step, so discovery and the end-of-flight drain are left out.
fn closed_loop_rate(plant_report: &str) -> anyhow::Result<f64> {
    field_after(plant_report, "rate after the first step: ")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| anyhow!("no closed-loop rate in {plant_report}"))
}

/// The plant's report (stdout) of a lock-step flight of the three nodes.
fn lockstep_report(nodes: &NodeSet, duration_s: f64, domain: u16, plant_params: &[&str]) -> anyhow::Result<String> {
    let mut procs = Procs(Vec::new());
    let d = format!("duration_s:={duration_s}");
    procs.spawn_from(nodes, "reference", &[], domain)?;
    procs.spawn_from(nodes, "controller", &[], domain)?;
    let mut args = vec!["--ros-args", "-p", &d];
    for p in plant_params {
        args.extend(["-p", p]);
    }
    procs.spawn_from(nodes, "plant", &args, domain)?;
    procs.wait_stdout("plant", Duration::from_secs_f64(duration_s * 10.0 + 120.0))
}

/// The UDP ports RTPS uses on `domain` (DDSI-RTPS 2.5, 9.6.1.1: PB 7400, DG
/// 250, PG 2, d0..d3 = 0, 10, 1, 11): the two multicast ports, and the unicast
/// ones of participant ids 0 to 7 (the three nodes take the first).
fn rtps_ports(domain: u16) -> (Vec<u16>, Vec<u16>) {
    let base = 7400 + 250 * domain;
    let multicast = vec![base, base + 1];
    let unicast = (0..8u16)
        .flat_map(|id| [base + 10 + 2 * id, base + 11 + 2 * id])
        .collect();
    (multicast, unicast)
}

/// One spoofed datagram: the RTPS header (protocol 2.4, a vendor id, a random
/// GUID prefix), then 1 to 8 submessages of random kind, flags, length and body
/// (the length sometimes past the end of the datagram).
fn spoofed_datagram(rng: &mut u64) -> Vec<u8> {
    let mut next = || {
        // xorshift64*: the same datagrams for the same seed, no dependency.
        *rng ^= *rng >> 12;
        *rng ^= *rng << 25;
        *rng ^= *rng >> 27;
        rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let mut datagram = b"RTPS\x02\x04\x01\x0f".to_vec();
    datagram.extend((0..12).map(|_| next() as u8));
    for _ in 0..1 + next() % 8 {
        let body_len = (next() % 64) as usize;
        let kind = next() as u8;
        let flags = next() as u8;
        let claimed = if next() % 4 == 0 {
            next() as u16
        } else {
            body_len as u16
        };
        datagram.extend([kind, flags]);
        datagram.extend(if flags & 1 == 1 {
            claimed.to_le_bytes()
        } else {
            claimed.to_be_bytes()
        });
        datagram.extend((0..body_len).map(|_| next() as u8));
    }
    datagram
}

/// Sends `datagrams` spoofed datagrams at `rate` per second to every RTPS port of
/// `domain` in turn, until done or `stop`; returns how many were sent.
fn spoof_domain(domain: u16, datagrams: u32, rate: u32, stop: &std::sync::atomic::AtomicBool) -> anyhow::Result<u32> {
    use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
    use std::sync::atomic::Ordering;
    let socket = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).context("spoofing socket")?;
    socket.set_multicast_loop_v4(true)?;
    let (multicast, unicast) = rtps_ports(domain);
    let group = Ipv4Addr::new(239, 255, 0, 1);
    let targets: Vec<SocketAddrV4> = multicast
        .iter()
        .map(|&port| SocketAddrV4::new(group, port))
        .chain(unicast.iter().map(|&port| SocketAddrV4::new(Ipv4Addr::LOCALHOST, port)))
        .collect();
    let period = Duration::from_secs_f64(1.0 / f64::from(rate));
    let started = Instant::now();
    let mut rng = 0x5EED_F00D_5A00_F00D_u64;
    let mut sent = 0;
    while sent < datagrams && !stop.load(Ordering::Relaxed) {
        let target = targets[sent as usize % targets.len()];
        // A port nobody listens on answers with ICMP; that is not a failure here.
        let _ = socket.send_to(&spoofed_datagram(&mut rng), target);
        sent += 1;
        if let Some(wait) = (started + period * sent).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    Ok(sent)
}

/// The plant's tracking figures, as it printed them (JSON).
fn tracking_figures(plant_report: &str) -> Option<&str> {
    plant_report
        .lines()
        .find_map(|l| l.strip_prefix("plant: tracking figures: "))
}

/// The quiet and the spoofed lock-step flight, side by side.
fn spoof(duration_s: f64, domain_base: u16, datagrams: u32, rate: u32) -> anyhow::Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let wall_s = |out: &str| -> anyhow::Result<f64> {
        field_after(out, " steps in ")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| anyhow!("no wall time in {out}"))
    };
    let plain = NodeSet::plain()?;
    let quiet = lockstep_report(&plain, duration_s, domain_base, &[])?;
    let spoofed_domain = domain_base + 1;
    let stop = AtomicBool::new(false);
    let (spoofed, sent) = std::thread::scope(|scope| {
        let spoofer = scope.spawn(|| spoof_domain(spoofed_domain, datagrams, rate, &stop));
        let flight = lockstep_report(&plain, duration_s, spoofed_domain, &[]);
        stop.store(true, Ordering::Relaxed);
        let sent = spoofer.join().map_err(|_| anyhow!("the spoofing thread panicked"))?;
        anyhow::Ok((flight?, sent?))
    })?;
    let (quiet_s, spoofed_s) = (wall_s(&quiet)?, wall_s(&spoofed)?);
    println!("| flight | datagrams sent | wall time (s) | ratio to quiet |");
    println!("|---|---|---|---|");
    println!("| quiet | 0 | {quiet_s:.2} | 1.00 |");
    println!("| spoofed | {sent} | {spoofed_s:.2} | {:.2} |", spoofed_s / quiet_s);
    let same = tracking_figures(&quiet).is_some() && tracking_figures(&quiet) == tracking_figures(&spoofed);
    println!(
        "\n{duration_s} s of simulated lock-step flight each; {rate} spoofed datagrams/s to the domain's RTPS ports; \
         tracking figures identical: {}",
        if same { "yes" } else { "NO" }
    );
    if !same {
        bail!("the spoofed flight's figures differ:\nquiet: {quiet}\nspoofed: {spoofed}");
    }
    Ok(())
}

/// CPU seconds (user + system) and resident memory (kB) of a process.
fn proc_usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = stat.rsplit(')').next()?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are at 11 and 12 after the command name.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some((ticks / 100.0, rss))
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

fn realtime(duration_s: f64, domain: u16, priority: u8) -> anyhow::Result<()> {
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
    let mut procs = Procs(Vec::new());
    let d = format!("duration_s:={duration_s}");
    let p = format!("realtime_priority:={priority}");
    let pids = [
        (
            "reference",
            procs.spawn_from(nodes, "reference", &["--ros-args", "-p", &p], domain)?,
        ),
        (
            "controller",
            procs.spawn_from(
                nodes,
                "controller",
                &["--ros-args", "-p", "odom_timeout_s:=1.0", "-p", &p],
                domain,
            )?,
        ),
        (
            "plant",
            procs.spawn_from(
                nodes,
                "plant",
                &["--ros-args", "-p", "timing_mode:=realtime", "-p", &d, "-p", &p],
                domain,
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
    let plant_report = procs.wait_stdout("plant", Duration::from_secs(30))?;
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
fn security(
    duration_s: f64,
    domain_base: u16,
    repeats: usize,
    keystore: &Path,
) -> anyhow::Result<()> {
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

/// Names for the benchmark's own topics, in the root namespace, with no remaps.
fn bench_names(domain_id: u16) -> anyhow::Result<NodeSetup> {
    let mut setup = NodeSetup::from_args("dds_bench", ros2_edge::RosArgs::default())?;
    setup.domain_id = domain_id;
    Ok(setup)
}

/// Exits with a usage error unless `repeats` of `per_repeat` domains from
/// `domain_base` stay within the ids ROS 2 allows (up to 232).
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
fn clock(duration_s: f64, priority: u8) -> anyhow::Result<()> {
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
            security(
                flight.duration_s,
                flight.domain_base,
                usize::from(repeats),
                &keystore,
            )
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
