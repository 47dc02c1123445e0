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
/// of the flight (`end_s`), from its failsafe episodes.
fn failsafe_time_after_s(stderr: &str, from_s: f64, end_s: f64) -> f64 {
    failsafe_episodes(stderr)
        .iter()
        .map(|&(a, b)| (b.unwrap_or(end_s).min(end_s) - a.max(from_s)).max(0.0))
        .sum()
}

/// In real time, the plant flies on the controller's commands while forged
/// HEARTBEATs (samples up to 2^40; first sample 2^40, or 60,000; counts above
/// the real ones) and GAPs (everything up to 2^40, or up to 60,000, irrelevant)
/// with the command writer's GUID reach its command reader for six seconds: it
/// neither dies nor loses its commands: every failsafe episode ends with the
/// commands back, the last one before the end of the flight.
///
/// Not a test of command freshness: the plant takes commands up to 0.5 s old
/// (`max_command_age_s`, `command_timeout_s`; 20 ms and 50 ms by default), so
/// that a loaded machine does not turn into failsafe steps; a command stream
/// ended by a forged datagram still ends the flight on the failsafe. How long
/// the plant spends on its failsafe under attack is `dds_bench spoof`'s figure.
#[test]
fn forged_heartbeats_and_gaps_neither_kill_the_plant_nor_end_its_commands() -> Outcome {
    let mut nodes = launcher()?;
    let domain_id = nodes.domain_id();
    // Before the nodes, so that it hears their discovery from the start.
    let participant = DomainParticipant::new(domain_id).expect("DDS participant");
    spawn_reference_and_controller(&mut nodes)?;
    // Long enough that the attack (from 3 s for 6 s) ends well within it on a
    // loaded machine, and that a forged position acknowledged by the reader
    // would fill the controller's window (8.2 s after the first forged GAP) and
    // end the commands long before the end.
    let flight_s = 20.0;
    spawn_realtime_plant_with_relaxed_freshness(&mut nodes, flight_s)?;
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
    // The whole attack came while the plant flew: it has not written its
    // flight report yet (it does after its last step). Simulated time runs no
    // faster than the wall clock, so the attack began at most
    // `attack_started_s` of simulated time into the flight.
    assert!(
        !nodes.has_report(PLANT, 0)?,
        "the attack ({attack_started_s:.1} to {attack_ended_s:.1} s of wall time) came after the flight:\n{}",
        nodes.stdout_so_far(PLANT, 0)?
    );

    let plant = nodes.wait_for_exit(PLANT, Duration::from_secs(120))?;

    let report = plant.report()?;

    let Finished {
        status, stdout, stderr, ..
    } = plant;
    println!("sent {sent} forged datagrams from {attack_started_s:.1} s to {attack_ended_s:.1} s\n{stdout}{stderr}");
    assert!(status.success(), "the plant died ({status}):\n{stdout}\n{stderr}");
    let steps = (flight_s * 1000.0) as u64;
    assert_flew_all(&report, steps as usize, &stdout);
    // A stream ended by the first GAP leaves every step from then (3 s) to the
    // end on the failsafe, and a reader that acknowledged a forged position made
    // the controller's writer window (8,192 samples) fill 8.2 s after the first
    // forged GAP, and its commands stopped from then on (seen before the reader
    // capped its ACKNACKs at the writer's last sample): either way the flight
    // ends on the failsafe. Every episode, the hold from step 0 included, must
    // end with the commands back.
    let logs = format!("{stdout}\n{stderr}");
    assert_flight_ends_on_commands(&stderr, &logs);
    println!(
        "failsafe steps {}; {:.3} s of simulated time on the failsafe from {attack_started_s:.1} s; episodes {:?}",
        report.summary.failsafe_steps,
        failsafe_time_after_s(&stderr, attack_started_s, flight_s),
        failsafe_episodes(&stderr)
    );
    let figures = figures(&report);
    assert_eq!(figures["diverged"].as_bool(), Some(false), "{figures}");
    Ok(())
}
