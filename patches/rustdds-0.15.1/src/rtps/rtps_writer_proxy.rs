use core::ops::Bound::{Included, Unbounded};
use std::{cmp::max, collections::BTreeMap};

#[allow(unused_imports)]
use log::{debug, error, info, trace, warn};

use crate::{
  discovery::sedp_messages::DiscoveredWriterData,
  rtps::constant::{
    MAX_MISSING_SEQNUMS_PER_ACKNACK, MAX_SKIPPED_RANGES, MAX_TRACKED_CHANGES_PER_WRITER,
    PLAUSIBLE_SN_WINDOW, REANCHOR_AFTER_FRESH_SAMPLES,
  },
  structure::{
    guid::{EntityId, GUID},
    locator::Locator,
    sequence_number::SequenceNumber,
    time::Timestamp,
  },
};

#[derive(Debug)] // these are not cloneable, because contained data may be large
pub(crate) struct RtpsWriterProxy {
  /// Identifies the remote matched Writer
  pub remote_writer_guid: GUID,

  /// List of unicast (address, port) combinations that can be used to send
  /// messages to the matched Writer or Writers. The list may be empty.
  pub unicast_locator_list: Vec<Locator>,

  /// List of multicast (address, port) combinations that can be used to send
  /// messages to the matched Writer or Writers. The list may be empty.
  pub multicast_locator_list: Vec<Locator>,

  /// Identifies the group to which the matched Reader belongs
  pub remote_group_entity_id: EntityId,

  // See RTPS Spec v2.5 Section 8.4.10.4 on how the WriterProxy is supposed to
  // operate.
  // And 8.4.10.5 on statuses of the (cache) changes received from a writer.
  // The changes are identified by sequence numbers.
  // Any sequence number is at any moment in one of the following states:
  // unknown, missing, received, not_available.
  //
  // Unknown means that we have no information of that change. This is the initial state for
  // everyone. Missing means that writer claims to have it and reader may request it with
  // ACKNACK. Received means that the reader has received the change via DATA (or DATAFRAGs).
  // Not_available means that writer has informed via GAP message that change is not available.

  // Unknown can transition to Missing (via HEARTBEAT), Received (DATA), or not_available (GAP).
  // Missing can transition to Received or Not_available.
  // Received cannot transition to anything.
  // Not_available cannot transition to anything.

  // We keep a map "changes" and a sequence number counters "ack_base", to keep track of these.

  // changes.get(sn) is interpreted as follows:
  // * Some(Some(timestamp)) = received at timestamp
  // * Some(None) = not_available
  // * None = any state, see below:
  //
  // All changes below ack_base are either received or not_available.
  // All changes above hb_last are unknown (if they are not in "changes" map)
  // All changes between ack_base and hb_last (inclusive) are missing.

  // Timestamps are stored, because they are used as keys into the DDS Cache.
  changes: BTreeMap<SequenceNumber, Option<Timestamp>>,

  // The changes map is cleaned on heartbeat messages. The changes no longer available are dropped.
  pub received_heartbeat_count: i32,

  pub sent_ack_nack_count: i32,

  ack_base: SequenceNumber, // We can ACK everything before this number.
  // ack_base can be increased from N-1 to N, if we receive DATA with SequenceNumber N-1
  // heartbeat(first,last) => ack_base can be increased to first.
  // GAP is treated like receiving a message.

  // These are used for quick tracking of
  last_received_sequence_number: SequenceNumber,
  last_received_timestamp: Timestamp,

  // The count of the last HEARTBEAT processed, to drop exact duplicates (the
  // same HEARTBEAT received over unicast and multicast). None before the first.
  last_heartbeat_count: Option<i32>,

  // Where the writer is believed to be: the newest DATA sequence number that
  // continued from the previous position (within PLAUSIBLE_SN_WINDOW), or
  // last_sn of the first HEARTBEAT before any DATA. HEARTBEAT and GAP claims
  // are checked against it (`claim_is_plausible`). A DATA further ahead moves it
  // only when a second DATA confirms the jump (`jump_candidate`): a writer that
  // really is there goes on sending, a single forged or corrupted DATA does not.
  position: Option<SequenceNumber>,
  jump_candidate: Option<SequenceNumber>,

  // Run of DATA that is newer than anything received from this writer and yet
  // below `ack_base`: evidence that `ack_base` was pushed past the writer's
  // real position (see `accept_fresh_sample_below_base`).
  fresh_below_base_run: usize,
  fresh_below_base_last: SequenceNumber,

  // Numbers that ack_base passed without DATA, because a GAP or HEARTBEAT
  // declared them irrelevant or unavailable, as ranges start -> end
  // (exclusive). If the writer does send DATA for one of them, that claim was
  // not the writer's (a real writer never sends DATA for a number it declared
  // irrelevant, short of a stale duplicate, which is its data all the same), so
  // the DATA is taken, once. At most MAX_SKIPPED_RANGES, the oldest dropped
  // first. Upstream 0.15.1 dropped the DATA: a forged GAP silently dropped the
  // samples it named, or, with a range, the rest of the stream.
  skipped: BTreeMap<SequenceNumber, SequenceNumber>,

  // HEARTBEAT and GAP submessages ignored as implausible, and re-anchorings.
  implausible_claims: u64,
  reanchors: u64,
}

impl RtpsWriterProxy {
  pub fn new(
    remote_writer_guid: GUID,
    unicast_locator_list: Vec<Locator>,
    multicast_locator_list: Vec<Locator>,
    remote_group_entity_id: EntityId,
  ) -> Self {
    Self {
      remote_writer_guid,
      unicast_locator_list,
      multicast_locator_list,
      remote_group_entity_id,
      changes: BTreeMap::new(),
      received_heartbeat_count: 0,
      sent_ack_nack_count: 0,
      // Sequence numbering must start at 1.
      // Therefore, we can ACK all sequence numbers below 1 even before receiving anything.
      ack_base: SequenceNumber::new(1),
      last_received_sequence_number: SequenceNumber::new(0),
      last_received_timestamp: Timestamp::INVALID,
      last_heartbeat_count: None,
      position: None,
      jump_candidate: None,
      fresh_below_base_run: 0,
      fresh_below_base_last: SequenceNumber::new(0),
      skipped: BTreeMap::new(),
      implausible_claims: 0,
      reanchors: 0,
    }
  }

  pub fn next_ack_nack_sequence_number(&mut self) -> i32 {
    let c = self.sent_ack_nack_count;
    self.sent_ack_nack_count += 1;
    c
  }

  // Returns a bound, below which everything can be acknowledged, i.e.
  // is received either as DATA or GAP
  pub fn all_ackable_before(&self) -> SequenceNumber {
    self.ack_base
  }

  pub fn update_contents(&mut self, other: Self) {
    self.unicast_locator_list = other.unicast_locator_list;
    self.multicast_locator_list = other.multicast_locator_list;
    self.remote_group_entity_id = other.remote_group_entity_id;
  }

  // This is used to check for DEADLINE policy
  pub fn last_change_timestamp(&self) -> Option<Timestamp> {
    if self.last_received_sequence_number > SequenceNumber::new(0) {
      Some(self.last_received_timestamp)
    } else {
      None
    }
  }

  // Check if we no samples in the received state.
  pub fn no_changes_received(&self) -> bool {
    self.ack_base == SequenceNumber::new(0) && self.changes.is_empty()
  }

  // Given an availability range from a HEARTBEAT, find out what we are missing.
  //
  // Note: Heartbeat gives bounds only. Some samples within that range may
  // have been received already, or not really available, i.e. there may be GAPs
  // in the range.
  //
  // Returns at most what one ACKNACK can request: the missing sequence numbers
  // in [first_missing, first_missing + 256), in order (RTPS v2.5 8.3.5.5: a
  // SequenceNumberSet spans less than 256). The range comes from the datagram,
  // so the work is bounded by the changes tracked (at most
  // MAX_TRACKED_CHANGES_PER_WRITER) plus 256, never by hb_last - hb_first:
  // upstream 0.15.1 built a Vec of the whole range, and a HEARTBEAT claiming
  // 2^40 samples aborted the process ("memory allocation of 2147483648 bytes
  // failed").
  pub fn missing_seqnums(
    &self,
    hb_first_sn: SequenceNumber,
    hb_last_sn: SequenceNumber,
  ) -> Vec<SequenceNumber> {
    // ignore those that we already have
    let start = max(hb_first_sn, self.ack_base);
    // Need to verify start <= last, or BTreeMap::range will crash
    if start > hb_last_sn {
      if hb_first_sn > hb_last_sn.plus_1() {
        warn!("Negative range of missing_seqnums first={hb_first_sn:?} last={hb_last_sn:?}");
      } else {
        // first == last+1
        // This is normal. See RTPS 2.5 Spec Section "8.3.8.6.3 Validity"
        // It means nothing is available. Since nothing is available, nothing is
        // missing.
      }
      return vec![];
    }

    let mut missing_seqnums = Vec::new();
    // iterator over known Received and Not_available changes.
    let mut known = self
      .changes
      .range(start..=hb_last_sn)
      .map(|e| *e.0)
      .peekable();
    let mut s = start;
    loop {
      // one window: [first_missing, first_missing + 256); start >= ack_base >= 0,
      // so the difference does not overflow
      if missing_seqnums
        .first()
        .is_some_and(|&first: &SequenceNumber| {
          i64::from(s) - i64::from(first) >= MAX_MISSING_SEQNUMS_PER_ACKNACK
        })
      {
        break;
      }
      if known.peek() == Some(&s) {
        known.next(); // received or not_available => not missing
      } else {
        missing_seqnums.push(s);
      }
      if s >= hb_last_sn {
        break; // also keeps s + 1 from overflowing at i64::MAX
      }
      s = s.plus_1();
    }
    missing_seqnums
  }

  // Whether a HEARTBEAT or GAP that claims sequence numbers up to
  // `highest_claimed` is believable, and if not, counts it.
  //
  // Nothing authenticates these submessages: anyone who has seen the writer's
  // GUID (it is in every datagram) can send them. A GAP declaring everything up
  // to 2^40 irrelevant, or a HEARTBEAT whose first_sn is 2^40, moved ack_base
  // there, and every later DATA of the real writer was dropped as already
  // handled: one datagram ended the stream for good. So claims far beyond the
  // writer's position (`position`: its newest DATA, or the first HEARTBEAT
  // before any DATA) are ignored. Spec compatible: a real writer's HEARTBEAT
  // and GAP never exceed its last sequence number, and a reader may always ignore
  // a HEARTBEAT or GAP (it is repeated); the only cost is a writer that sent more
  // than PLAUSIBLE_SN_WINDOW samples that this reader never saw and then falls
  // silent: its HEARTBEATs are ignored until its next two DATA arrive.
  pub fn claim_is_plausible(&mut self, highest_claimed: SequenceNumber) -> bool {
    // First contact: nothing to compare with (believed, like every first claim).
    let Some(position) = self.position else {
      return true;
    };
    let limit = Self::window_end(position);
    if highest_claimed <= limit {
      true
    } else {
      self.implausible_claims += 1;
      if self.implausible_claims.is_power_of_two() {
        warn!(
          "Ignoring HEARTBEAT/GAP from {:?} claiming {:?}, beyond {:?} (writer at {:?} + {}); \
           {} ignored so far",
          self.remote_writer_guid,
          highest_claimed,
          limit,
          position,
          PLAUSIBLE_SN_WINDOW,
          self.implausible_claims
        );
      }
      false
    }
  }

  fn window_end(position: SequenceNumber) -> SequenceNumber {
    SequenceNumber::new(i64::from(position).saturating_add(PLAUSIBLE_SN_WINDOW))
  }

  // Called with an accepted HEARTBEAT's last_sn.
  pub fn note_heartbeat_accepted(&mut self, hb_last_sn: SequenceNumber) {
    if self.position.is_none() {
      self.position = Some(hb_last_sn);
    }
  }

  // Called with every accepted DATA (or completed DATA_FRAG).
  fn note_data(&mut self, seq_num: SequenceNumber) {
    match self.position {
      None => self.position = Some(seq_num),
      Some(position) if seq_num <= Self::window_end(position) => {
        self.position = Some(max(position, seq_num));
      }
      Some(_) => match self.jump_candidate {
        Some(candidate) if seq_num > candidate && seq_num <= Self::window_end(candidate) => {
          debug!(
            "Writer {:?} jumped ahead to {:?}, confirmed",
            self.remote_writer_guid, seq_num
          );
          self.position = Some(seq_num);
          self.jump_candidate = None;
        }
        _ => self.jump_candidate = Some(seq_num),
      },
    }
  }

  // Whether a HEARTBEAT with `count` is new; records it. Only an exact repeat of
  // the last processed count is a duplicate. Upstream 0.15.1 processed only
  // counts greater than the last one, so one forged HEARTBEAT with count
  // i32::MAX made the reader ignore every later HEARTBEAT of the real writer
  // (no more ACKNACKs, no repair). Processing a reordered older HEARTBEAT is
  // harmless: it describes an older state of the same history.
  pub fn heartbeat_count_is_new(&mut self, count: i32) -> bool {
    if self.last_heartbeat_count == Some(count) {
      false
    } else {
      self.last_heartbeat_count = Some(count);
      true
    }
  }

  // A DATA that should_ignore_change() refused: if it is newer than the
  // writer's position (its newest DATA taken) and yet below ack_base, count it;
  // after
  // REANCHOR_AFTER_FRESH_SAMPLES of them in a row (increasing), ack_base must
  // have been pushed past the writer's real position (by a forged GAP or
  // HEARTBEAT within the plausibility window, or one accepted at first
  // contact): re-anchor ack_base at this sample and return true, so that the
  // caller accepts it. A real writer never sends DATA for numbers it declared
  // irrelevant, so that run does not happen without a forged claim (at most a
  // few reordered datagrams).
  pub fn accept_fresh_sample_below_base(&mut self, seqnum: SequenceNumber) -> bool {
    let position = self.position.unwrap_or(SequenceNumber::new(0));
    if !(seqnum < self.ack_base && seqnum > position && seqnum > self.fresh_below_base_last) {
      return false;
    }
    self.fresh_below_base_last = seqnum;
    self.fresh_below_base_run += 1;
    if self.fresh_below_base_run < REANCHOR_AFTER_FRESH_SAMPLES {
      return false;
    }
    self.reanchors += 1;
    warn!(
      "Writer {:?} sends DATA {:?} below ack_base {:?} ({} in a row, beyond its position {:?}): \
       ack_base was moved past the writer, re-anchoring it here ({} re-anchorings)",
      self.remote_writer_guid,
      seqnum,
      self.ack_base,
      self.fresh_below_base_run,
      position,
      self.reanchors,
    );
    // Everything tracked is at or above the old ack_base, so it came from the
    // claim that moved it there, not from this writer's DATA.
    self.changes.clear();
    self.ack_base = seqnum;
    self.fresh_below_base_run = 0;
    true
  }

  #[cfg(test)]
  pub fn implausible_claims(&self) -> u64 {
    self.implausible_claims
  }

  #[cfg(test)]
  pub fn reanchors(&self) -> u64 {
    self.reanchors
  }

  #[cfg(test)]
  pub fn forget_skipped(&mut self) {
    self.skipped.clear();
  }

  #[cfg(test)]
  pub fn position(&self) -> Option<SequenceNumber> {
    self.position
  }

  // Check if we have already received this sequence number
  // or it has been marked as not_available
  //
  // A number only declared irrelevant or unavailable (by a GAP or HEARTBEAT),
  // never received, is not ignored: see `skipped`.
  pub fn should_ignore_change(&self, seqnum: SequenceNumber) -> bool {
    if seqnum < self.ack_base {
      !self.was_skipped(seqnum)
    } else {
      matches!(self.changes.get(&seqnum), Some(Some(_)))
    }
  }

  fn was_skipped(&self, seqnum: SequenceNumber) -> bool {
    self
      .skipped
      .range(..=seqnum)
      .next_back()
      .is_some_and(|(_, &end)| seqnum < end)
  }

  // Records that ack_base passes [start, end) without DATA.
  fn note_skipped(&mut self, start: SequenceNumber, end: SequenceNumber) {
    if start >= end {
      return;
    }
    // merge with a range ending at start (consecutive markers, ranges)
    let merged_start = match self.skipped.range(..=start).next_back() {
      Some((&s, &e)) if e >= start => {
        self.skipped.remove(&s);
        s
      }
      _ => start,
    };
    // and with every range starting within it (ranges never overlap, so that
    // the range with the greatest start at or below a number decides)
    let mut merged_end = end;
    while let Some((&s, &e)) = self.skipped.range(merged_start..=merged_end).next() {
      self.skipped.remove(&s);
      merged_end = max(merged_end, e);
    }
    self.skipped.insert(merged_start, merged_end);
    while self.skipped.len() > MAX_SKIPPED_RANGES {
      self.skipped.pop_first();
    }
  }

  // Takes seqnum out of the skipped ranges (its DATA arrived).
  fn unskip(&mut self, seqnum: SequenceNumber) {
    let Some((&start, &end)) = self.skipped.range(..=seqnum).next_back() else {
      return;
    };
    if seqnum >= end {
      return;
    }
    self.skipped.remove(&start);
    if start < seqnum {
      self.skipped.insert(start, seqnum);
    }
    if seqnum.plus_1() < end {
      self.skipped.insert(seqnum.plus_1(), end);
    }
  }

  // This is used to mark DATA as received.
  pub fn received_changes_add(&mut self, seq_num: SequenceNumber, receive_timestamp: Timestamp) {
    self.changes.insert(seq_num, Some(receive_timestamp));
    self.unskip(seq_num);
    // An accepted sample ends a run of refused ones (accept_fresh_sample_below_base).
    self.fresh_below_base_run = 0;
    self.note_data(seq_num);

    // Update deadline tracker
    if seq_num > self.last_received_sequence_number {
      self.last_received_sequence_number = seq_num;
      self.last_received_timestamp = receive_timestamp;
    }

    // We get to advance ack_base if it was equal to seq_num
    // If ack_base < seq_num, we are still missing seq_num-1 or others below
    // If ack_base > seq_num, this is either a duplicate or ack_base was wrong.
    // Remember, ack_base is the SN one past the last received/irrelevant SN.
    if seq_num == self.ack_base {
      self.advance_ack_base();
    }

    // Bound the map even when ack_base cannot advance (best-effort loss leaves a
    // permanent gap below the newly received sample).
    self.enforce_change_map_cap();
  }

  // Used to add individual irrelevant changes from GAP message
  pub fn set_irrelevant_change(&mut self, seq_num: SequenceNumber) {
    // If sequence number is still in the relevant range,
    // insert not_available marker
    if seq_num >= self.ack_base {
      self.changes.insert(seq_num, None);
    }

    if seq_num == self.ack_base {
      // ack_base can be advanced
      self.advance_ack_base();
    }
    // A GAP lists up to 256 numbers, and GAPs come from datagrams: bound the map
    // here too (upstream grew it by up to 256 entries per GAP).
    self.enforce_change_map_cap();
  }

  // Used to add range of irrelevant changes from GAP submessage or unavailable
  // changes from HEARTBEAT submessage
  pub fn irrelevant_changes_range(
    &mut self,
    remove_from: SequenceNumber,
    remove_until_before: SequenceNumber,
  ) {
    // check sanity
    if remove_from > remove_until_before {
      error!(
        "irrelevant_changes_range: negative range: remove_from={remove_from:?} \
         remove_until_before={remove_until_before:?}"
      );
      return;
    }
    // now remove_from <= remove_until_before, i.e. at least zero to remove
    //
    // Two cases here:
    // If remove_from <= self.ack_base, then we may proceed by moving
    // ack_base to remove_until_before and clearing "changes" before that.
    //
    // Else (remove_from > self.ack_base), which means we must insert not_available
    // markers to "changes".
    //
    if remove_from <= self.ack_base {
      let mut removed_and_after = self.changes.split_off(&remove_from);
      let mut after = removed_and_after.split_off(&remove_until_before);
      // let removed = removed_and_after;
      self.changes.append(&mut after);

      if remove_until_before > self.ack_base {
        // Move the base to skip the irrelevant changes, and remember which of
        // them were never received (see `skipped`).
        let mut never_received_from = self.ack_base;
        for (&sn, what) in removed_and_after.range(self.ack_base..) {
          if what.is_some() {
            self.note_skipped(never_received_from, sn);
            never_received_from = sn.plus_1();
          }
        }
        self.note_skipped(never_received_from, remove_until_before);
        self.ack_base = remove_until_before;
        // The new base might be a sample that we already have, move the base forward
        // until we hit a missing one
        self.advance_ack_base();
      }

      debug!(
        "ack_base increased to {:?} by irrelevant_changes_range {:?} to {:?}. writer={:?}",
        self.ack_base, remove_from, remove_until_before, self.remote_writer_guid
      );
    } else {
      // Mark the range not_available, but at most the top
      // MAX_TRACKED_CHANGES_PER_WRITER numbers of it: the range comes from a
      // datagram, and upstream 0.15.1 inserted every number of it (a GAP of
      // 2^40 numbers looped and allocated until the process died), only to
      // have enforce_change_map_cap() drop all but that many again. Numbers
      // below the marked part stay missing: the reader asks for them, and the
      // writer answers with another GAP, which then starts at ack_base.
      let span = i64::from(remove_until_before) - i64::from(remove_from);
      let marked_from = if span > MAX_TRACKED_CHANGES_PER_WRITER as i64 {
        remove_until_before - SequenceNumber::from(MAX_TRACKED_CHANGES_PER_WRITER)
      } else {
        remove_from
      };
      for na in
        SequenceNumber::range_inclusive(marked_from, remove_until_before - SequenceNumber::new(1))
      {
        self.changes.insert(na, None);
      }
      self.enforce_change_map_cap();
    }
  }

  // Used to mark messages irrelevant because of a HEARTBEAT message.

  //
  // smallest_seqnum is the lowest key to be retained
  pub fn irrelevant_changes_up_to(&mut self, smallest_seqnum: SequenceNumber) {
    self.irrelevant_changes_range(SequenceNumber::new(0), smallest_seqnum);
  }

  fn discovered_or_default(drd: &[Locator], default: &[Locator]) -> Vec<Locator> {
    if drd.is_empty() {
      default.to_vec()
    } else {
      drd.to_vec()
    }
  }

  pub fn from_discovered_writer_data(
    discovered_writer_data: &DiscoveredWriterData,
    default_unicast_locators: &[Locator],
    default_multicast_locators: &[Locator],
  ) -> RtpsWriterProxy {
    let unicast_locator_list = Self::discovered_or_default(
      &discovered_writer_data.writer_proxy.unicast_locator_list,
      default_unicast_locators,
    );
    let multicast_locator_list = Self::discovered_or_default(
      &discovered_writer_data.writer_proxy.multicast_locator_list,
      default_multicast_locators,
    );

    RtpsWriterProxy {
      remote_writer_guid: discovered_writer_data.writer_proxy.remote_writer_guid,
      remote_group_entity_id: EntityId::UNKNOWN,
      unicast_locator_list,
      multicast_locator_list,
      changes: BTreeMap::new(),
      received_heartbeat_count: 0,
      sent_ack_nack_count: 0,
      ack_base: SequenceNumber::default(),
      last_received_sequence_number: SequenceNumber::new(0),
      last_received_timestamp: Timestamp::INVALID,
      last_heartbeat_count: None,
      position: None,
      jump_candidate: None,
      fresh_below_base_run: 0,
      fresh_below_base_last: SequenceNumber::new(0),
      skipped: BTreeMap::new(),
      implausible_claims: 0,
      reanchors: 0,
    }
  } // fn

  // Advance ack_base as far as possible
  // This function should be called after the writer proxy has modified its
  // changes cache (for instance added a new received change) such that ack_base
  // could be advanced
  fn advance_ack_base(&mut self) {
    // Start searching from current ack_base
    let mut test_sn = self.ack_base;
    let mut skipped_markers = Vec::new();

    for (&sn, what) in self.changes.range((Included(&self.ack_base), Unbounded)) {
      if sn == test_sn {
        if what.is_none() {
          skipped_markers.push(sn);
        }
        // test_sn found from changes, ack_base can be set to test_sn + 1
        if test_sn == SequenceNumber::new(i64::MAX) {
          break; // i64::MAX + 1 does not exist (a number from a datagram)
        }
        test_sn = test_sn.plus_1();
      } else {
        // test_sn not found from changes, stop here
        break;
      }

      // The changes cache contains a string of consecutive sequence numbers from
      // ack_base-1 up to test_sn (excluded), so ack_base can be set to test_sn
      self.ack_base = test_sn;
    }

    for sn in skipped_markers {
      self.note_skipped(sn, sn.plus_1());
    }

    // Entries strictly below ack_base are already accounted for (received or
    // not_available) and are never read again: `missing_seqnums` starts at
    // max(hb_first, ack_base) and `should_ignore_change` treats anything below
    // ack_base as handled regardless of the map. Historically these entries were
    // only cleaned by HEARTBEAT/GAP, which best-effort writers never send, so
    // the map grew by one entry per received sample. Drop them eagerly here.
    self.prune_below_ack_base();
  }

  // Drop tracked changes below ack_base (they are already accounted for).
  fn prune_below_ack_base(&mut self) {
    // Only touch the map when there is actually something below ack_base to drop
    // (the common stalled-gap case has nothing below ack_base, so we skip the
    // split_off entirely and keep the receive path cheap).
    if matches!(self.changes.keys().next(), Some(&first) if first < self.ack_base) {
      // split_off returns everything from the key onward; keep that, drop the rest.
      self.changes = self.changes.split_off(&self.ack_base);
    }
  }

  // Memory-safety backstop: under best-effort loss `ack_base` can stall at a
  // permanently missing sample while received sequence numbers pile up above it,
  // so pruning below ack_base is not enough. When the map exceeds the cap, force
  // ack_base past the oldest tracked change (giving up on the stalled gap as
  // lost) so the map cannot grow without bound.
  fn enforce_change_map_cap(&mut self) {
    while self.changes.len() > MAX_TRACKED_CHANGES_PER_WRITER {
      let oldest = match self.changes.keys().next() {
        Some(&sn) => sn,
        None => break,
      };
      self.changes.remove(&oldest);
      if self.ack_base <= oldest {
        self.ack_base = oldest.plus_1();
      }
    }
    // After forcing ack_base forward, drop anything now below it.
    self.prune_below_ack_base();
  }

  #[cfg(test)]
  pub fn tracked_changes_count(&self) -> usize {
    self.changes.len()
  }
} // impl

#[cfg(test)]
mod bounded_map_tests {
  use super::*;
  use crate::structure::guid::GuidPrefix;

  fn test_proxy() -> RtpsWriterProxy {
    RtpsWriterProxy::new(
      GUID::new(GuidPrefix::UNKNOWN, EntityId::UNKNOWN),
      vec![],
      vec![],
      EntityId::UNKNOWN,
    )
  }

  // Regression: a best-effort writer sends no HEARTBEAT/GAP, so the changes map
  // used to accumulate one entry per received sample forever. With eager pruning
  // below ack_base, contiguous delivery must keep the map ~empty.
  #[test]
  fn changes_map_does_not_grow_on_contiguous_delivery() {
    let mut wp = test_proxy();
    let n: i64 = 50_000;
    for i in 1..=n {
      wp.received_changes_add(SequenceNumber::new(i), Timestamp::INVALID);
    }
    // Everything received in order: ack_base advanced past the last sample.
    assert_eq!(wp.all_ackable_before(), SequenceNumber::new(n + 1));
    assert!(
      wp.tracked_changes_count() <= 1,
      "changes map grew unbounded on contiguous delivery: {} entries",
      wp.tracked_changes_count()
    );
  }

  // Overlapping skipped ranges are merged: the range with the greatest start at
  // or below a number must decide whether it was skipped.
  #[test]
  fn skipped_ranges_stay_disjoint() {
    let sn = SequenceNumber::new;
    let mut wp = test_proxy();
    wp.note_skipped(sn(10), sn(12));
    wp.note_skipped(sn(20), sn(22));
    wp.note_skipped(sn(5), sn(30));
    wp.note_skipped(sn(30), sn(31));
    assert!((5..31).all(|n| wp.was_skipped(sn(n))));
    assert!(!wp.was_skipped(sn(4)) && !wp.was_skipped(sn(31)));
    assert_eq!(wp.skipped.len(), 1);
    wp.unskip(sn(15));
    assert!(!wp.was_skipped(sn(15)));
    assert!(wp.was_skipped(sn(14)) && wp.was_skipped(sn(16)));
  }

  // Regression: with a permanently missing sample (best-effort loss) ack_base
  // stalls, so pruning below it is not enough. The hard cap must still bound the
  // map by giving up on the stalled gap.
  #[test]
  fn changes_map_bounded_with_permanent_gap() {
    let mut wp = test_proxy();
    // Sample 1 is never delivered; deliver a long run above it.
    let n: i64 = MAX_TRACKED_CHANGES_PER_WRITER as i64 * 4;
    for i in 2..=n {
      wp.received_changes_add(SequenceNumber::new(i), Timestamp::INVALID);
    }
    assert!(
      wp.tracked_changes_count() <= MAX_TRACKED_CHANGES_PER_WRITER,
      "changes map exceeded cap {} under a permanent gap: {} entries",
      MAX_TRACKED_CHANGES_PER_WRITER,
      wp.tracked_changes_count()
    );
  }
}
