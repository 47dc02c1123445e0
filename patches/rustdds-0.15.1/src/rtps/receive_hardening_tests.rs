// Tests of the receive path against forged and malformed datagrams (patch of
// this project, see README.md): no submessage may crash the participant, make
// it allocate or loop in proportion to a number it carries, or end a matched
// writer's stream. A child module of `reader`, so that it can look at the
// reader's private state.

use std::{
  cell::RefCell,
  rc::Rc,
  sync::{Arc, Mutex, RwLock},
};

use bytes::Bytes;

use super::*;
use crate::{
  dds::{qos::policy::Reliability, statusevents::sync_status_channel, typedesc::TypeDesc},
  messages::submessages::submessages::AckSubmessage,
  network::udp_listener::PacketOrigin,
  polling::{new_shared_timer, wake_channel, LoopWaker, WakeReceiver},
  rtps::{
    constant::{MAX_TRACKED_CHANGES_PER_WRITER, PLAUSIBLE_SN_WINDOW, REANCHOR_AFTER_FRESH_SAMPLES},
    fragment_assembler::MAX_ASSEMBLY_BYTES_PER_WRITER,
    message_receiver::MessageReceiver,
    rtps_reader_proxy::RtpsReaderProxy,
    transmit::InterfaceObservations,
  },
  structure::{
    dds_cache::DDSCache,
    guid::{EntityKind, GuidPrefix},
    sequence_number::FragmentNumberSet,
  },
  QosPolicyBuilder,
};

const READER_PREFIX: [u8; 12] = *b"ReaderPrefix";
const WRITER_PREFIX: [u8; 12] = *b"WriterPrefix";
const READER_KEY: [u8; 3] = [0, 0, 1];
const WRITER_KEY: [u8; 3] = [0, 0, 2];
// EntityKind on the wire (RTPS v2.5 Table 9.1): user-defined no-key reader and writer.
const READER_KIND: u8 = 0x04;
const WRITER_KIND: u8 = 0x03;

fn reader_guid() -> GUID {
  GUID::new(
    GuidPrefix::new(&READER_PREFIX),
    EntityId::create_custom_entity_id(READER_KEY, EntityKind::READER_NO_KEY_USER_DEFINED),
  )
}

fn writer_guid() -> GUID {
  GUID::new(
    GuidPrefix::new(&WRITER_PREFIX),
    EntityId::create_custom_entity_id(WRITER_KEY, EntityKind::WRITER_NO_KEY_USER_DEFINED),
  )
}

// A reliable reader with one matched writer, as the nodes' `command` reader is.
fn reliable_reader() -> Reader {
  let dds_cache = Arc::new(RwLock::new(DDSCache::new()));
  let qos = QosPolicyBuilder::new()
    .reliability(Reliability::Reliable {
      max_blocking_time: Duration::from_millis(100),
    })
    .build();
  let topic_cache_handle = dds_cache.write().unwrap().add_new_topic(
    "command".to_string(),
    TypeDesc::new("test_type".to_string()),
    &qos,
  );
  let (notification_sender, _notification_receiver) = crate::mio_source::notification_channel(100);
  let (_notification_event_source, notification_event_sender) =
    mio_source::make_poll_channel().unwrap();
  let (status_sender, _status_receiver) = sync_status_channel::<DataReaderStatus>(4).unwrap();
  let (participant_status_sender, _participant_status_receiver) = sync_status_channel(16).unwrap();
  let (_reader_command_sender, reader_command_receiver) =
    wake_channel::<ReaderCommand>(10, &LoopWaker::new());
  let reader_ing = ReaderIngredients {
    guid: reader_guid(),
    notification_sender,
    status_sender,
    topic_name: "command".to_string(),
    topic_cache_handle,
    like_stateless: false,
    qos_policy: qos.clone(),
    data_reader_command_receiver: reader_command_receiver,
    data_reader_waker: Arc::new(Mutex::new(None)),
    poll_event_sender: notification_event_sender,
    security_plugins: None,
    discovery_notify: None,
  };
  let mut reader = Reader::new(
    reader_ing,
    Rc::new(UDPSender::new(0).unwrap()),
    new_shared_timer(),
    participant_status_sender,
  );
  reader.matched_writer_add(writer_guid(), EntityId::UNKNOWN, vec![], vec![], &qos);
  reader
}

fn mr_state() -> MessageReceiverState<'static> {
  MessageReceiverState {
    source_guid_prefix: GuidPrefix::new(&WRITER_PREFIX),
    ..Default::default()
  }
}

fn data(sn: i64) -> Data {
  Data {
    reader_id: reader_guid().entity_id,
    writer_id: writer_guid().entity_id,
    writer_sn: SequenceNumber::new(sn),
    ..Data::default()
  }
}

fn deliver(reader: &mut Reader, sn: i64) {
  reader.handle_data_msg(
    data(sn),
    BitFlags::<DATA_Flags>::from_flag(DATA_Flags::Data),
    &mr_state(),
  );
}

fn accepted(reader: &Reader, sn: i64) -> bool {
  reader
    .seqnum_instant_map
    .contains_key(&SequenceNumber::new(sn))
}

fn heartbeat(first: i64, last: i64, count: i32) -> Heartbeat {
  Heartbeat {
    reader_id: reader_guid().entity_id,
    writer_id: writer_guid().entity_id,
    first_sn: SequenceNumber::new(first),
    last_sn: SequenceNumber::new(last),
    count,
  }
}

fn gap(start: i64, list_base: i64) -> Gap {
  Gap {
    reader_id: reader_guid().entity_id,
    writer_id: writer_guid().entity_id,
    gap_start: SequenceNumber::new(start),
    gap_list: SequenceNumberSet::new_empty(SequenceNumber::new(list_base)),
  }
}

fn proxy(reader: &Reader) -> &RtpsWriterProxy {
  reader.matched_writer(writer_guid()).expect("matched")
}

const TWO_POW_40: i64 = 1 << 40;

// The datagram of issue 15 that aborted the plant: a HEARTBEAT with the
// writer's GUID claiming samples up to 2^40 (and a count above the real one).
#[test]
fn a_heartbeat_claiming_2_pow_40_samples_neither_allocates_nor_stops_the_stream() {
  let mut reader = reliable_reader();
  for sn in 1..=5 {
    deliver(&mut reader, sn);
  }
  reader.handle_heartbeat_msg(&heartbeat(1, TWO_POW_40, i32::MAX), false, &mr_state());
  reader.handle_heartbeat_msg(
    &heartbeat(TWO_POW_40, TWO_POW_40, i32::MAX - 1),
    false,
    &mr_state(),
  );
  assert_eq!(proxy(&reader).implausible_claims(), 2);
  // The real writer's next sample and heartbeat are taken as before.
  deliver(&mut reader, 6);
  assert!(accepted(&reader, 6));
  assert_eq!(proxy(&reader).all_ackable_before(), SequenceNumber::new(7));
  // Its heartbeats count from where they were, far below the forged count.
  assert!(reader.handle_heartbeat_msg(&heartbeat(1, 8, 3), false, &mr_state()));
}

// Even at first contact (nothing to compare a claim with, so it is believed),
// the missing set is what one ACKNACK carries, not 2^40 numbers.
#[test]
fn the_missing_set_of_any_heartbeat_is_one_acknack() {
  let wp = RtpsWriterProxy::new(writer_guid(), vec![], vec![], EntityId::UNKNOWN);
  let missing = wp.missing_seqnums(SequenceNumber::new(1), SequenceNumber::new(TWO_POW_40));
  assert_eq!(missing.len(), 256);
  assert_eq!(missing.first(), Some(&SequenceNumber::new(1)));
  assert_eq!(missing.last(), Some(&SequenceNumber::new(256)));
  let at_the_end = wp.missing_seqnums(
    SequenceNumber::new(i64::MAX - 3),
    SequenceNumber::new(i64::MAX),
  );
  assert_eq!(at_the_end.len(), 4);
}

#[test]
fn the_missing_set_skips_what_was_received_and_stays_in_one_window() {
  let mut wp = RtpsWriterProxy::new(writer_guid(), vec![], vec![], EntityId::UNKNOWN);
  for sn in (1..=10).chain([12, 14]) {
    wp.received_changes_add(SequenceNumber::new(sn), Timestamp::INVALID);
  }
  let missing = wp.missing_seqnums(SequenceNumber::new(1), SequenceNumber::new(1000));
  // first missing 11, window [11, 267), 12 and 14 received
  assert_eq!(missing.first(), Some(&SequenceNumber::new(11)));
  assert_eq!(missing.last(), Some(&SequenceNumber::new(266)));
  assert_eq!(missing.len(), 254);
  assert!(!missing.contains(&SequenceNumber::new(12)));
}

// The other datagram of issue 15: a GAP declaring everything up to 2^40
// irrelevant moved ack_base there and the plant never took another command.
#[test]
fn a_gap_up_to_2_pow_40_is_ignored() {
  let mut reader = reliable_reader();
  for sn in 1..=5 {
    deliver(&mut reader, sn);
  }
  reader.handle_gap_msg(&gap(1, TWO_POW_40), &mr_state());
  reader.handle_gap_msg(&gap(6, TWO_POW_40), &mr_state());
  assert_eq!(proxy(&reader).implausible_claims(), 2);
  assert_eq!(proxy(&reader).all_ackable_before(), SequenceNumber::new(6));
  deliver(&mut reader, 6);
  assert!(accepted(&reader, 6));
}

// A GAP within the window (or one believed at first contact) still moves
// ack_base past the writer, but the numbers it skipped are remembered, and the
// writer's DATA for them is taken, each once.
#[test]
fn a_gap_within_the_window_does_not_drop_the_writers_samples() {
  let mut reader = reliable_reader();
  for sn in 1..=5 {
    deliver(&mut reader, sn);
  }
  let inside_window = 5 + PLAUSIBLE_SN_WINDOW - 100;
  reader.handle_gap_msg(&gap(6, inside_window), &mr_state());
  let mut listed = SequenceNumberSet::new(SequenceNumber::new(inside_window + 10), 8);
  listed.test_insert(SequenceNumber::new(inside_window + 12));
  reader.handle_gap_msg(
    &Gap {
      gap_list: listed,
      ..gap(inside_window, inside_window + 10)
    },
    &mr_state(),
  );
  assert_eq!(
    proxy(&reader).all_ackable_before(),
    SequenceNumber::new(inside_window + 10)
  );
  for sn in 6..40 {
    deliver(&mut reader, sn);
    assert!(accepted(&reader, sn), "{sn}");
  }
  reader.seqnum_instant_map.clear();
  deliver(&mut reader, 20);
  assert!(!accepted(&reader, 20), "taken twice");
  for sn in [inside_window + 5, inside_window + 10, inside_window + 12] {
    deliver(&mut reader, sn);
    assert!(accepted(&reader, sn), "{sn}");
  }
  assert_eq!(proxy(&reader).reanchors(), 0);
}

// When the record of skipped numbers is gone (it keeps MAX_SKIPPED_RANGES),
// the writer's next samples come below ack_base; after
// REANCHOR_AFTER_FRESH_SAMPLES of them the reader re-anchors and takes the
// stream again.
#[test]
fn a_reader_pushed_past_its_writer_reanchors_and_takes_the_stream_again() {
  let mut reader = reliable_reader();
  for sn in 1..=5 {
    deliver(&mut reader, sn);
  }
  let inside_window = 5 + PLAUSIBLE_SN_WINDOW;
  reader.handle_gap_msg(&gap(6, inside_window), &mr_state());
  reader
    .matched_writer_mut(writer_guid())
    .expect("matched")
    .forget_skipped();
  let refused = REANCHOR_AFTER_FRESH_SAMPLES as i64 - 1;
  for sn in 6..6 + refused {
    deliver(&mut reader, sn);
    assert!(!accepted(&reader, sn), "{sn} was declared irrelevant");
  }
  let first_taken = 6 + refused;
  for sn in first_taken..first_taken + 10 {
    deliver(&mut reader, sn);
    assert!(accepted(&reader, sn), "{sn} after the re-anchoring");
  }
  assert_eq!(proxy(&reader).reanchors(), 1);
  assert_eq!(
    proxy(&reader).all_ackable_before(),
    SequenceNumber::new(first_taken + 10)
  );
}

// Duplicates (repairs of samples already received) are below ack_base too, but
// never newer than what was received: they must not re-anchor.
#[test]
fn duplicates_do_not_reanchor() {
  let mut reader = reliable_reader();
  for sn in 1..=100 {
    deliver(&mut reader, sn);
  }
  for sn in 50..=100 {
    deliver(&mut reader, sn);
  }
  assert_eq!(proxy(&reader).reanchors(), 0);
  assert_eq!(
    proxy(&reader).all_ackable_before(),
    SequenceNumber::new(101)
  );
}

// A HEARTBEAT with count i32::MAX made upstream ignore every later HEARTBEAT
// of the writer (counts must increase); only an exact repeat is a duplicate now.
#[test]
fn a_forged_heartbeat_count_does_not_silence_the_writer() {
  let mut reader = reliable_reader();
  deliver(&mut reader, 1);
  assert!(reader.handle_heartbeat_msg(&heartbeat(1, 3, i32::MAX), false, &mr_state()));
  assert!(reader.handle_heartbeat_msg(&heartbeat(1, 3, 7), false, &mr_state()));
  assert!(!reader.handle_heartbeat_msg(&heartbeat(1, 3, 7), false, &mr_state()));
}

// GAP ranges above ack_base became one map entry per number (2^40 of them).
#[test]
fn a_far_gap_range_above_ack_base_marks_a_bounded_number() {
  let mut wp = RtpsWriterProxy::new(writer_guid(), vec![], vec![], EntityId::UNKNOWN);
  wp.irrelevant_changes_range(SequenceNumber::new(100), SequenceNumber::new(TWO_POW_40));
  assert!(wp.tracked_changes_count() <= MAX_TRACKED_CHANGES_PER_WRITER);
  // the numbers below the marked part stay missing: the writer is asked again
  assert_eq!(wp.all_ackable_before(), SequenceNumber::new(1));
}

// NACK_FRAG fragment numbers 0 and 2^32 - 1: an overflow and a 512 MiB bit
// vector upstream.
#[test]
fn nack_frag_numbers_outside_the_sample_are_ignored() {
  let mut rp = RtpsReaderProxy::new(reader_guid(), QosPolicies::qos_none(), false);
  let mut set = FragmentNumberSet::new(FragmentNumber::new(u32::MAX - 40), 32);
  for f in [u32::MAX - 40, u32::MAX - 9] {
    set.test_insert(FragmentNumber::new(f));
  }
  rp.mark_frags_requested(SequenceNumber::new(1), &set, 4);
  assert!(!rp.repair_frags_requested());
  let mut set = FragmentNumberSet::new(FragmentNumber::new(0), 8);
  for f in [0, 2, 5] {
    set.test_insert(FragmentNumber::new(f));
  }
  rp.mark_frags_requested(SequenceNumber::new(1), &set, 4);
  let requested: Vec<u32> = rp
    .frags_requested_iterator()
    .map(|(_, f)| f.into())
    .collect();
  assert_eq!(requested, vec![2]);
}

// ---------------------------------------------------------------------------
// A bounded random test of the whole receive path: datagrams built from every
// submessage kind with numbers drawn from edge values and random ones, some
// with random bytes flipped or cut, go through MessageReceiver (parsing and
// dispatch) into a reliable reader with its matched writer, and the ACKNACKs
// and NACK_FRAGs it forwards into a writer's reader proxy. Nothing may panic;
// the state kept stays within its caps; the process's peak memory does not
// grow by anything like what the numbers claim; and afterwards the writer's
// stream is taken again.

// SplitMix64: a seeded generator, so a failure can be replayed.
struct Rng(u64);

impl Rng {
  fn next(&mut self) -> u64 {
    self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = self.0;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
  }
  fn below(&mut self, n: u64) -> u64 {
    self.next() % n
  }
  fn chance(&mut self, percent: u64) -> bool {
    self.below(100) < percent
  }
  // A sequence number: near the stream, an edge value, or anything.
  fn sn(&mut self, near: i64) -> i64 {
    const EDGES: [i64; 12] = [
      0,
      1,
      2,
      -1,
      i64::MIN,
      i64::MAX,
      i64::MAX - 1,
      1 << 31,
      (1 << 32) - 1,
      1 << 32,
      1 << 40,
      -(1 << 40),
    ];
    match self.below(4) {
      0 | 1 => near + self.below(600) as i64 - 300,
      2 => EDGES[self.below(EDGES.len() as u64) as usize],
      _ => self.next() as i64,
    }
  }
  fn u32(&mut self) -> u32 {
    const EDGES: [u32; 9] = [0, 1, 2, 255, 256, 257, 1 << 31, u32::MAX - 1, u32::MAX];
    if self.chance(50) {
      EDGES[self.below(EDGES.len() as u64) as usize]
    } else if self.chance(50) {
      self.below(64) as u32
    } else {
      self.next() as u32
    }
  }
  fn u16(&mut self) -> u16 {
    const EDGES: [u16; 6] = [0, 1, 2, 256, 1400, u16::MAX];
    if self.chance(60) {
      EDGES[self.below(EDGES.len() as u64) as usize]
    } else {
      self.next() as u16
    }
  }
}

// RTPS on the wire, little-endian (RTPS v2.5 Section 9.4).
fn put_sn(out: &mut Vec<u8>, sn: i64) {
  out.extend_from_slice(&((sn >> 32) as i32).to_le_bytes());
  out.extend_from_slice(&(sn as u32).to_le_bytes());
}

fn put_entity(out: &mut Vec<u8>, key: [u8; 3], kind: u8) {
  out.extend_from_slice(&key);
  out.push(kind);
}

fn put_ids(out: &mut Vec<u8>) {
  put_entity(out, READER_KEY, READER_KIND);
  put_entity(out, WRITER_KEY, WRITER_KIND);
}

// A bitmap set (SequenceNumberSet / FragmentNumberSet after its base).
fn put_bitmap(out: &mut Vec<u8>, rng: &mut Rng) {
  let num_bits = if rng.chance(90) {
    rng.below(257) as u32
  } else {
    rng.u32()
  };
  out.extend_from_slice(&num_bits.to_le_bytes());
  for _ in 0..num_bits.min(256).div_ceil(32) {
    out.extend_from_slice(&(rng.next() as u32).to_le_bytes());
  }
}

fn submessage(out: &mut Vec<u8>, kind: u8, flags: u8, body: &[u8]) {
  out.push(kind);
  out.push(flags | 0x01); // E: little-endian
  out.extend_from_slice(&(body.len() as u16).to_le_bytes());
  out.extend_from_slice(body);
}

fn random_submessage(out: &mut Vec<u8>, rng: &mut Rng, near: i64, forge_data: bool) {
  let mut b = Vec::new();
  let kind = loop {
    let kind = rng.below(10);
    if forge_data || !matches!(kind, 2..=4 | 9) {
      break kind;
    }
  };
  match kind {
    0 => {
      // HEARTBEAT
      put_ids(&mut b);
      put_sn(&mut b, rng.sn(near));
      put_sn(&mut b, rng.sn(near));
      b.extend_from_slice(&(rng.next() as i32).to_le_bytes());
      submessage(out, 0x07, (rng.below(4) as u8) << 1, &b);
    }
    1 => {
      // GAP
      put_ids(&mut b);
      put_sn(&mut b, rng.sn(near));
      put_sn(&mut b, rng.sn(near));
      put_bitmap(&mut b, rng);
      submessage(out, 0x08, 0, &b);
    }
    2 => {
      // DATA, only near the stream (a forged DATA is data, see README.md)
      b.extend_from_slice(&0u16.to_le_bytes());
      b.extend_from_slice(&16u16.to_le_bytes());
      put_ids(&mut b);
      put_sn(&mut b, near + rng.below(40) as i64 - 20);
      b.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
      b.extend_from_slice(&rng.next().to_le_bytes());
      submessage(out, 0x15, 0x04, &b);
    }
    3 | 4 => {
      // DATA_FRAG
      b.extend_from_slice(&0u16.to_le_bytes());
      b.extend_from_slice(&28u16.to_le_bytes());
      put_ids(&mut b);
      put_sn(&mut b, near + rng.below(40) as i64 - 20);
      b.extend_from_slice(&rng.u32().to_le_bytes()); // fragmentStartingNum
      b.extend_from_slice(&rng.u16().to_le_bytes()); // fragmentsInSubmessage
      let fragment_size = if rng.chance(50) { 256 } else { rng.u16() };
      b.extend_from_slice(&fragment_size.to_le_bytes());
      b.extend_from_slice(&rng.u32().to_le_bytes()); // sampleSize
      let payload_len = rng.below(1200) as usize;
      b.extend((0..payload_len).map(|i| i as u8));
      submessage(out, 0x16, 0, &b);
    }
    5 => {
      // ACKNACK (to our writer side)
      put_ids(&mut b);
      put_sn(&mut b, rng.sn(near));
      put_bitmap(&mut b, rng);
      b.extend_from_slice(&(rng.next() as i32).to_le_bytes());
      submessage(out, 0x06, 0, &b);
    }
    6 => {
      // NACK_FRAG
      put_ids(&mut b);
      put_sn(&mut b, rng.sn(near));
      b.extend_from_slice(&rng.u32().to_le_bytes());
      put_bitmap(&mut b, rng);
      b.extend_from_slice(&(rng.next() as i32).to_le_bytes());
      submessage(out, 0x12, 0, &b);
    }
    7 => {
      // HEARTBEAT_FRAG
      put_ids(&mut b);
      put_sn(&mut b, rng.sn(near));
      b.extend_from_slice(&rng.u32().to_le_bytes());
      b.extend_from_slice(&(rng.next() as i32).to_le_bytes());
      submessage(out, 0x13, 0, &b);
    }
    8 => {
      // INFO_TS or INFO_DST
      if rng.chance(50) {
        b.extend_from_slice(&rng.next().to_le_bytes());
        submessage(out, 0x09, 0, &b);
      } else {
        b.extend_from_slice(&READER_PREFIX);
        submessage(out, 0x0e, 0, &b);
      }
    }
    _ => {
      // anything
      let len = rng.below(64) as usize;
      b.extend((0..len).map(|_| rng.next() as u8));
      submessage(out, rng.next() as u8, rng.next() as u8, &b);
    }
  }
}

// `forge_data`: also DATA and DATA_FRAG with the writer's GUID, random
// submessages, and random bytes changed (which may turn any submessage into a
// DATA with any sequence number).
fn datagram(rng: &mut Rng, near: i64, forge_data: bool) -> Vec<u8> {
  let mut out = Vec::with_capacity(1500);
  out.extend_from_slice(b"RTPS");
  out.extend_from_slice(&[2, 4, 0x01, 0x0f]);
  out.extend_from_slice(&WRITER_PREFIX);
  for _ in 0..1 + rng.below(4) {
    random_submessage(&mut out, rng, near, forge_data);
  }
  if forge_data && rng.chance(20) {
    // flip bytes, or cut the datagram short
    for _ in 0..1 + rng.below(8) {
      let at = rng.below(out.len() as u64) as usize;
      out[at] = rng.next() as u8;
    }
    if rng.chance(30) {
      out.truncate(rng.below(out.len() as u64) as usize);
    }
  }
  out
}

fn genuine_data(sn: i64) -> Bytes {
  let mut out = Vec::new();
  out.extend_from_slice(b"RTPS");
  out.extend_from_slice(&[2, 4, 0x01, 0x0f]);
  out.extend_from_slice(&WRITER_PREFIX);
  let mut b = Vec::new();
  b.extend_from_slice(&0u16.to_le_bytes());
  b.extend_from_slice(&16u16.to_le_bytes());
  put_ids(&mut b);
  put_sn(&mut b, sn);
  b.extend_from_slice(&[0x00, 0x01, 0x00, 0x00, 1, 2, 3, 4]);
  submessage(&mut out, 0x15, 0x04, &b);
  Bytes::from(out)
}

// Peak resident memory of this process (kB), where /proc tells it.
fn peak_rss_kb() -> Option<u64> {
  let status = std::fs::read_to_string("/proc/self/status").ok()?;
  status
    .lines()
    .find_map(|l| l.strip_prefix("VmHWM:"))
    .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn drain_into(acknacks: &WakeReceiver<(GuidPrefix, AckSubmessage)>, rp: &mut RtpsReaderProxy) {
  while let Ok((_, ack)) = acknacks.try_recv() {
    match &ack {
      AckSubmessage::AckNack(_) => rp.handle_ack_nack(&ack, SequenceNumber::new(1000)),
      AckSubmessage::NackFrag(nf) => {
        rp.mark_frags_requested(nf.writer_sn, &nf.fragment_number_state, 64);
        for (_, f) in rp.frags_requested_iterator() {
          assert!((1..=64).contains(&u32::from(f)));
        }
      }
    }
  }
}

struct Fuzz {
  receiver: MessageReceiver,
  acknacks: WakeReceiver<(GuidPrefix, AckSubmessage)>,
  writer_side: RtpsReaderProxy,
  rng: Rng,
  seed: u64,
  next_sn: i64,
}

impl Fuzz {
  fn new(default_seed: u64) -> Self {
    let waker = LoopWaker::new();
    let (acknack_sender, acknacks) = wake_channel(64, &waker);
    let (spdp_liveness_sender, _spdp_liveness_receiver) = wake_channel(64, &waker);
    let mut receiver = MessageReceiver::new(
      GuidPrefix::new(&READER_PREFIX),
      acknack_sender,
      spdp_liveness_sender,
      None,
      Rc::new(RefCell::new(InterfaceObservations::new())),
    );
    receiver.add_reader(reliable_reader());
    // RUSTDDS_RECEIVE_FUZZ_SEED replays or explores other seeds.
    let seed = std::env::var("RUSTDDS_RECEIVE_FUZZ_SEED")
      .ok()
      .and_then(|s| s.parse().ok())
      .unwrap_or(default_seed);
    // The stream is under way before anything is forged: a claim at first
    // contact, before any DATA, is believed (README.md).
    for sn in 1..=10 {
      receiver.handle_received_packet(&genuine_data(sn), PacketOrigin::UNKNOWN);
    }
    Self {
      receiver,
      acknacks,
      writer_side: RtpsReaderProxy::new(reader_guid(), QosPolicies::qos_none(), false),
      rng: Rng(seed),
      seed,
      next_sn: 11,
    }
  }

  fn reader(&mut self) -> &mut Reader {
    self
      .receiver
      .reader_mut(reader_guid().entity_id)
      .expect("reader")
  }

  // `rounds` random datagrams, with the real writer's DATA among them.
  fn run(&mut self, rounds: usize, forge_data: bool) {
    for round in 0..rounds {
      if self.rng.chance(30) {
        self
          .receiver
          .handle_received_packet(&genuine_data(self.next_sn), PacketOrigin::UNKNOWN);
        self.next_sn += 1;
      }
      let bytes = Bytes::from(datagram(&mut self.rng, self.next_sn, forge_data));
      self
        .receiver
        .handle_received_packet(&bytes, PacketOrigin::UNKNOWN);
      drain_into(&self.acknacks, &mut self.writer_side);

      if round % 500 == 0 {
        let reader = self.reader();
        let wp = reader.matched_writer(writer_guid()).expect("still matched");
        assert!(wp.tracked_changes_count() <= MAX_TRACKED_CHANGES_PER_WRITER);
        for fa in reader.fragment_assemblers.values() {
          assert!(fa.buffered_bytes() <= MAX_ASSEMBLY_BYTES_PER_WRITER);
        }
        assert!(
          reader.fragment_assemblers.len() <= 1,
          "only the matched writer's"
        );
      }
    }
  }
}

#[test]
fn random_datagrams_neither_crash_nor_grow_the_reader() {
  let peak_before = peak_rss_kb();
  let mut fuzz = Fuzz::new(0x5EED_0015);
  fuzz.run(20_000, true);
  if let (Some(before), Some(after)) = (peak_before, peak_rss_kb()) {
    // The forged numbers claim gigabytes to terabytes.
    let grown_mib = after.saturating_sub(before) / 1024;
    assert!(
      grown_mib < 512,
      "peak memory grew by {grown_mib} MiB (seed {})",
      fuzz.seed
    );
  }
  // The reader still takes the writer's DATA above everything seen so far (a
  // forged DATA is data without DDS Security: it can move the writer's
  // position, see README.md).
  let reader = fuzz.reader();
  let wp = reader.matched_writer(writer_guid()).expect("matched");
  let above = i64::from(max(
    wp.all_ackable_before(),
    wp.position().unwrap_or_default(),
  ));
  if above < i64::MAX / 2 {
    let sn = above + 1;
    fuzz
      .receiver
      .handle_received_packet(&genuine_data(sn), PacketOrigin::UNKNOWN);
    assert!(accepted(fuzz.reader(), sn), "seed {}", fuzz.seed);
  }
}

// Forged HEARTBEATs, GAPs, ACKNACKs, NACK_FRAGs, HEARTBEAT_FRAGs and INFOs,
// with any numbers, with the writer's GUID: every later sample of the writer
// is taken (claims far ahead are ignored, and numbers skipped on a claim are
// still taken when their DATA comes).
#[test]
fn random_heartbeats_and_gaps_do_not_end_the_stream() {
  let mut fuzz = Fuzz::new(0x5EED_0016);
  fuzz.run(20_000, false);
  let resume_from = fuzz.next_sn;
  let count = 100;
  for sn in resume_from..resume_from + count {
    fuzz
      .receiver
      .handle_received_packet(&genuine_data(sn), PacketOrigin::UNKNOWN);
  }
  let seed = fuzz.seed;
  let reader = fuzz.reader();
  for sn in resume_from..resume_from + count {
    assert!(
      accepted(reader, sn),
      "sample {sn} of the writer after the random datagrams of seed {seed}: {:?}",
      reader.matched_writer(writer_guid())
    );
  }
}
