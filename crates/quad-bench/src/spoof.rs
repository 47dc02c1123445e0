//! `dds_bench spoof`: the lock-step flight quiet, then under spoofed RTPS
//! datagrams sent to every port of its domain.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};

use crate::flights::{lockstep_report, tracking_figures};
use crate::nodes::NodeSet;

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

/// The quiet and the spoofed lock-step flight, side by side.
pub fn spoof(duration_s: f64, domain_base: u16, datagrams: u32, rate: u32) -> anyhow::Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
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
    let (quiet_s, spoofed_s) = (quiet.wall_time_s, spoofed.wall_time_s);
    println!("| flight | datagrams sent | wall time (s) | ratio to quiet |");
    println!("|---|---|---|---|");
    println!("| quiet | 0 | {quiet_s:.2} | 1.00 |");
    println!("| spoofed | {sent} | {spoofed_s:.2} | {:.2} |", spoofed_s / quiet_s);
    let same = tracking_figures(&quiet)? == tracking_figures(&spoofed)?;
    println!(
        "\n{duration_s} s of simulated lock-step flight each; {rate} spoofed datagrams/s to the domain's RTPS ports; \
         tracking figures identical: {}",
        if same { "yes" } else { "NO" }
    );
    if !same {
        bail!("the spoofed flight's figures differ:\nquiet: {quiet:?}\nspoofed: {spoofed:?}");
    }
    Ok(())
}
