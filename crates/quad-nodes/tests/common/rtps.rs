//! RTPS datagrams made by hand, for the tests that forge them (dds_forged.rs,
//! dds_security.rs): a HEARTBEAT or GAP in a writer's name, sent to a reader.

use std::time::{Duration, Instant};

use ros2_edge::ros2_client::dds::rustdds::{DomainParticipant, DomainParticipantStatusEvent, StatusEvented, GUID};

/// The GUIDs of the writer and the reader of DDS topic `topic` (one of each),
/// as discovery reports them to `participant`'s status listener.
pub fn discover_endpoints(participant: &DomainParticipant, topic: &str, timeout: Duration) -> (GUID, GUID) {
    let status = participant.status_listener();
    let deadline = Instant::now() + timeout;
    let (mut writer, mut reader) = (None, None);
    while Instant::now() < deadline {
        while let Some(event) = status.try_recv_status() {
            match event {
                DomainParticipantStatusEvent::WriterDetected { writer: w } if w.topic_name == topic => {
                    writer = Some(w.guid);
                }
                DomainParticipantStatusEvent::ReaderDetected { reader: r } if r.topic_name == topic => {
                    reader = Some(r.guid);
                }
                _ => {}
            }
        }
        if let (Some(w), Some(r)) = (writer, reader) {
            return (w, r);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("discovery did not show a writer and a reader of {topic}: {writer:?} {reader:?}");
}

/// Waits until discovery has shown `participant` at least `writers` writers
/// and `readers` readers of DDS topic `topic` (distinct GUIDs); panics after
/// `timeout`.
pub fn wait_for_endpoints(
    participant: &DomainParticipant,
    topic: &str,
    writers: usize,
    readers: usize,
    timeout: Duration,
) {
    let status = participant.status_listener();
    let deadline = Instant::now() + timeout;
    let (mut seen_writers, mut seen_readers) = (std::collections::BTreeSet::new(), std::collections::BTreeSet::new());
    while Instant::now() < deadline {
        while let Some(event) = status.try_recv_status() {
            match event {
                DomainParticipantStatusEvent::WriterDetected { writer: w } if w.topic_name == topic => {
                    seen_writers.insert(w.guid);
                }
                DomainParticipantStatusEvent::ReaderDetected { reader: r } if r.topic_name == topic => {
                    seen_readers.insert(r.guid);
                }
                _ => {}
            }
        }
        if seen_writers.len() >= writers && seen_readers.len() >= readers {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!(
        "discovery did not show {writers} writer(s) and {readers} reader(s) of {topic} within {timeout:?}: \
         {seen_writers:?} {seen_readers:?}"
    );
}

// RTPS on the wire (RTPS v2.5 Section 9.4), little-endian submessages.
pub fn put_sn(out: &mut Vec<u8>, sn: i64) {
    out.extend_from_slice(&((sn >> 32) as i32).to_le_bytes());
    out.extend_from_slice(&(sn as u32).to_le_bytes());
}

pub fn submessage(out: &mut Vec<u8>, kind: u8, body: &[u8]) {
    out.push(kind);
    out.push(0x01); // E: little-endian
    out.extend_from_slice(&u16::try_from(body.len()).expect("short").to_le_bytes());
    out.extend_from_slice(body);
}

/// A datagram from `writer`'s participant to `reader`'s (INFO_DST) carrying `body_of`'s submessage.
pub fn datagram(writer: GUID, reader: GUID, kind: u8, rest: &[u8]) -> Vec<u8> {
    let (w, r) = (writer.to_bytes(), reader.to_bytes());
    let mut out = Vec::with_capacity(128);
    out.extend_from_slice(b"RTPS");
    out.extend_from_slice(&[2, 4, 0x01, 0x0f]); // version 2.4, vendor
    out.extend_from_slice(&w[..12]); // the writer's GUID prefix: the sender
    submessage(&mut out, 0x0e, &r[..12]); // INFO_DST
    let mut body = Vec::with_capacity(64);
    body.extend_from_slice(&r[12..]); // readerId
    body.extend_from_slice(&w[12..]); // writerId
    body.extend_from_slice(rest);
    submessage(&mut out, kind, &body);
    out
}

pub fn heartbeat(writer: GUID, reader: GUID, first_sn: i64, last_sn: i64, count: i32) -> Vec<u8> {
    let mut rest = Vec::new();
    put_sn(&mut rest, first_sn);
    put_sn(&mut rest, last_sn);
    rest.extend_from_slice(&count.to_le_bytes());
    datagram(writer, reader, 0x07, &rest)
}

/// GAP: `gap_start <= sn < list_base` irrelevant, and an empty list.
pub fn gap(writer: GUID, reader: GUID, gap_start: i64, list_base: i64) -> Vec<u8> {
    let mut rest = Vec::new();
    put_sn(&mut rest, gap_start);
    put_sn(&mut rest, list_base);
    rest.extend_from_slice(&0u32.to_le_bytes()); // numBits
    datagram(writer, reader, 0x08, &rest)
}

/// The user-traffic unicast ports of the first `count` participants of a
/// domain on this host (RTPS v2.5 Section 9.6.1.1: PB + DG * domain + d3 + PG * id).
pub fn user_unicast_ports(domain_id: u16, count: u16) -> impl Iterator<Item = u16> {
    (0..count).map(move |id| 7400 + 250 * domain_id + 11 + 2 * id)
}
