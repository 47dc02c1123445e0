//! The reference node's references held back: what a full writer window
//! refused, kept in order and sent when the window has room, or on a new writer
//! when they are about to be needed (the `reference` binary's documentation
//! says when and why).

use std::collections::VecDeque;

use quad_msgs::TrajectoryReference;
use ros2_edge::ros2_client::Node;
use ros2_edge::writer::ResilientPublisher;

use crate::LOCKSTEP_DEAD_READER;

/// The references a full window refused, oldest first, with their steps.
pub struct HeldBack {
    references: VecDeque<(usize, TrajectoryReference)>,
    /// The newest clock tick's step.
    tick: usize,
    /// Held back this close to the newest tick (steps), a reference is about
    /// to be needed: half the lookahead.
    needed_within: usize,
    /// References of a re-sent window that a full window refused (dropped).
    pub resends_refused: u64,
    /// How many times references began to be held back.
    pub times_held: u64,
}

impl HeldBack {
    /// Nothing held; a reference is needed within half of `lookahead` steps of the tick.
    pub fn new(lookahead: usize) -> Self {
        Self {
            references: VecDeque::new(),
            tick: 0,
            needed_within: lookahead / 2,
            resends_refused: 0,
            times_held: 0,
        }
    }

    /// Nothing is held back.
    pub fn is_empty(&self) -> bool {
        self.references.is_empty()
    }

    /// References held back.
    pub fn len(&self) -> usize {
        self.references.len()
    }

    /// A clock tick at step `k` with the references it brings, in step order
    /// (`again`: a repeated or earlier tick, whose window re-sends references
    /// already sent); then [`Self::send`].
    pub fn tick(
        &mut self,
        node: &mut Node,
        writer: &mut ResilientPublisher<TrajectoryReference>,
        k: usize,
        again: bool,
        window: Vec<(usize, TrajectoryReference)>,
    ) -> anyhow::Result<()> {
        self.tick = k;
        if !again {
            self.references.extend(window);
            return self.send(node, writer);
        }
        // The references from the oldest one held on are held already.
        let held_from = self.references.front().map(|(j, _)| *j);
        for (j, reference) in window {
            if held_from.is_some_and(|from| j >= from) {
                break;
            }
            if !self.references.is_empty() || writer.try_publish(node, reference)?.is_some() {
                self.resends_refused += 1;
            }
        }
        self.send(node, writer)
    }

    /// Offers the references held back to the writer, oldest first, until one
    /// is refused; replaces the writer when the oldest one left is about to be
    /// needed or the reader has been silent for [`LOCKSTEP_DEAD_READER`], then sends on.
    pub fn send(
        &mut self,
        node: &mut Node,
        writer: &mut ResilientPublisher<TrajectoryReference>,
    ) -> anyhow::Result<()> {
        let was_holding = writer.refused_for().is_some();
        let mut replaced = false;
        while let Some((j, reference)) = self.references.pop_front() {
            match writer.try_publish(node, reference)? {
                None => continue,
                Some(refused) => {
                    self.references.push_front((j, refused));
                    if !was_holding && !replaced {
                        self.times_held += 1;
                    }
                    let refused_for = writer.refused_for().unwrap_or_default();
                    let needed = j <= self.tick + self.needed_within;
                    if replaced || !(needed || refused_for >= LOCKSTEP_DEAD_READER) {
                        // Held back (a new writer refusing too waits for the next try).
                        return Ok(());
                    }
                    // The new writer waits for its matches (`rematching`).
                    writer.replace(node, refused_for)?;
                    replaced = true;
                }
            }
        }
        Ok(())
    }
}
