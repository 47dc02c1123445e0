//! Forged RTPS datagrams against the flying nodes (issue 15): nothing on the
//! wire is authenticated, so anyone who has seen the controller's
//! command-writer GUID can send HEARTBEAT and GAP submessages in its name. In
//! rustdds 0.15.1 one HEARTBEAT claiming samples up to 2^40 aborted the plant
//! (a `Vec` of every missing number), and one GAP declaring them irrelevant, or
//! a HEARTBEAT whose first number is 2^40, ended its command stream for good.
//! The patch in `patches/rustdds-0.15.1` (README.md there) ignores claims far
//! beyond the writer's position and bounds the rest; this test flies the three
//! nodes in real time and sends those datagrams to the plant.
//!
//! Run in release, like the other DDS tests (`cargo test --release -p quad-nodes forged`).

use std::net::UdpSocket;
use std::time::{Duration, Instant};

mod common;

use common::rtps::{discover_endpoints, gap, heartbeat, user_unicast_ports};
use common::*;
use ros2_edge::ros2_client::dds::rustdds::DomainParticipant;

/// Simulated seconds the plant spent on its failsafe from `from_s` to the end
/// of the flight (`end_s`), from its log lines `no valid command for ... at t = A s`
/// and `commands are back at t = B s`.
fn failsafe_time_after_s(stderr: &str, from_s: f64, end_s: f64) -> f64 {
    let time_in = |line: &str| -> Option<f64> {
        let rest = line.split(" at t = ").nth(1)?;
        rest.split(" s").next()?.trim().parse().ok()
    };
    let mut total_s = 0.0;
    let mut since: Option<f64> = None;
    for line in stderr.lines() {
        if line.contains("no valid command for") {
            since = time_in(line);
        } else if line.contains("commands are back") {
            if let (Some(a), Some(b)) = (since.take(), time_in(line)) {
                total_s += (b.min(end_s) - a.max(from_s)).max(0.0);
            }
        }
    }
    if let Some(a) = since {
        total_s += (end_s - a.max(from_s)).max(0.0);
    }
    total_s
}

/// In real time, the plant flies on the controller's commands while forged
/// HEARTBEATs (samples up to 2^40; first sample 2^40, or 60,000; counts above
/// the real ones) and GAPs (everything up to 2^40, or up to 60,000, irrelevant)
/// with the command writer's GUID reach its command reader for six seconds: it
/// neither dies nor falls back to its failsafe for the rest of the flight.
#[test]
fn forged_heartbeats_and_gaps_neither_kill_the_plant_nor_end_its_commands() {
    let mut nodes = Nodes::new();
    let domain_id = nodes.domain_id;
    // Before the nodes, so that it hears their discovery from the start.
    let participant = DomainParticipant::new(domain_id).expect("DDS participant");
    nodes.spawn(REFERENCE, &[]);
    nodes.spawn(
        CONTROLLER,
        &["--ros-args", "-p", "controller_type:=integral_backstepping"],
    );
    let flight_s = 12.0;
    let duration_arg = format!("duration_s:={flight_s}");
    nodes.spawn(
        PLANT,
        &["--ros-args", "-p", "timing_mode:=realtime", "-p", &duration_arg],
    );
    let plant_started = Instant::now();
    let (writer, reader) = discover_endpoints(&participant, "rt/command", Duration::from_secs(20));
    assert_ne!(writer.prefix, reader.prefix, "the controller writes, the plant reads");

    // From 3 s, when the plant flies on commands, to 9 s: every 0.25 s each
    // forged datagram to each participant's unicast port (the plant's among
    // them; INFO_DST names the plant).
    let attack_from = Duration::from_secs(3);
    std::thread::sleep(attack_from.saturating_sub(plant_started.elapsed()));
    let attack_started_s = plant_started.elapsed().as_secs_f64();
    let socket = UdpSocket::bind("127.0.0.1:0").expect("UDP socket");
    let two_pow_40: i64 = 1 << 40;
    let within_window: i64 = 60_000;
    let mut sent = 0_u32;
    for round in 0..24 {
        let count = 0x4000_0000 + 3 * round;
        let forged = [
            heartbeat(writer, reader, 1, two_pow_40, count),
            heartbeat(writer, reader, two_pow_40, two_pow_40, count + 1),
            gap(writer, reader, 1, two_pow_40),
            // Within 2^16 of the writer's position (it has sent about 3,000
            // to 9,000 commands): believed, but the numbers they skip are still
            // taken when the controller's DATA for them comes.
            gap(writer, reader, 1, within_window),
            heartbeat(writer, reader, within_window, within_window, count + 2),
        ];
        for bytes in &forged {
            for port in user_unicast_ports(domain_id, 8) {
                socket.send_to(bytes, ("127.0.0.1", port)).expect("send");
                sent += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let attack_ended_s = plant_started.elapsed().as_secs_f64();
    assert!(
        attack_ended_s < flight_s - 1.0,
        "the attack ({attack_started_s:.1} to {attack_ended_s:.1} s) must end before the flight ({flight_s} s)"
    );

    let (status, stdout, stderr) = nodes.wait_for_exit(PLANT, Duration::from_secs(60));
    println!("sent {sent} forged datagrams from {attack_started_s:.1} s to {attack_ended_s:.1} s\n{stdout}{stderr}");
    assert!(status.success(), "the plant died ({status}):\n{stdout}\n{stderr}");
    let steps = (flight_s * 1000.0) as u64;
    assert!(stdout.contains(&format!("plant: {steps} of {steps} steps")), "{stdout}");
    // A stream ended by the first GAP leaves every step from then (3 s) to the
    // end on the failsafe: 9,000 of 12,000. Discovery at start-up takes a
    // second or two of them at most.
    let failsafe_steps = count_after(&stdout, "failsafe steps ");
    assert!(
        failsafe_steps < 2500,
        "failsafe steps {failsafe_steps}:\n{stdout}\n{stderr}"
    );
    // And from the attack on, the plant stays on commands but for blips of a
    // loaded machine: a reader that acknowledged a forged position made the
    // controller's writer window (8,192 samples) fill 8.2 s after the first
    // forged GAP, and its commands stopped from 11.2 s on (seen before the
    // reader capped its ACKNACKs at the writer's last sample).
    let on_failsafe_s = failsafe_time_after_s(&stderr, attack_started_s, flight_s);
    assert!(
        on_failsafe_s < 0.3,
        "{on_failsafe_s:.3} s on the failsafe after {attack_started_s:.1} s:\n{stderr}"
    );
    let figures: serde_json::Value = stdout
        .lines()
        .find_map(|l| l.strip_prefix("plant: tracking figures: "))
        .and_then(|json| serde_json::from_str(json).ok())
        .unwrap_or_else(|| panic!("no tracking figures in:\n{stdout}"));
    assert_eq!(figures["diverged"].as_bool(), Some(false), "{figures}");
}
