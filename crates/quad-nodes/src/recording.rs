//! The recorder's topics: one reader per topic into one MCAP channel, each
//! reader's matched writers, and the writing of what they receive (the
//! `recorder` binary's documentation says what it records).

use std::pin::Pin;
use std::rc::Rc;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use futures::stream::{Stream, StreamExt};
use serde::de::DeserializeOwned;
use serde::Serialize;

use quad_mcap::{ChannelId, Recorder};
use ros2_edge::ros2_client::log::LogLevel;
use ros2_edge::ros2_client::{Node, QosProfile};
use ros2_edge::{log, NodeSetup, RosMessage};

/// One received message: its channel, when the DDS reader received it (wall
/// clock, ns since the epoch; `None` if it did not say), and its CDR or why it
/// could not be read.
pub type Received = (usize, Option<u64>, Result<Vec<u8>, String>);

/// The number of writers a reader is matched with (asked of its node).
pub type MatchCount = Box<dyn Fn(&Node) -> usize>;

/// The recorder's readers, one per topic, each with its MCAP channel.
pub struct Topics<'a> {
    setup: &'a NodeSetup,
    recorder: &'a mut Recorder,
    /// Per channel: its id and its topic's resolved name.
    pub channels: Vec<(ChannelId, String)>,
    /// Per channel: what its reader receives.
    pub streams: Vec<Pin<Box<dyn Stream<Item = Received>>>>,
    /// Per channel: its reader's matched writers.
    pub matches: Vec<MatchCount>,
}

impl<'a> Topics<'a> {
    /// No topic yet: [`Self::add`] each.
    pub fn new(setup: &'a NodeSetup, recorder: &'a mut Recorder) -> Self {
        Self {
            setup,
            recorder,
            channels: Vec::new(),
            streams: Vec::new(),
            matches: Vec::new(),
        }
    }

    /// Subscribes to the topic the nodes call `name` with type `M`.
    pub fn add<M>(&mut self, node: &mut Node, name: &str, qos: QosProfile) -> anyhow::Result<()>
    where
        M: RosMessage + Serialize + DeserializeOwned + 'static,
    {
        let resolved = self.setup.topic_name(name)?.to_string();
        let channel = self.recorder.channel::<M>(&resolved)?;
        let subscription = Rc::new(self.setup.subscription::<M>(node, name, qos)?);
        let index = self.channels.len();
        self.channels.push((channel, resolved));
        let counted = Rc::clone(&subscription);
        self.matches
            .push(Box::new(move |node: &Node| counted.get_publisher_count(node)));
        // The subscription lives as long as its stream: moved into it.
        let stream = futures::stream::unfold(subscription, move |subscription| async move {
            let next = {
                let mut stream = std::pin::pin!(subscription.async_stream());
                stream.next().await
            };
            next.map(|received| {
                let (received_ns, item) = match received {
                    Ok((message, info)) => (
                        info.received_timestamp().and_then(|t| u64::try_from(t.to_nanos()).ok()),
                        quad_mcap::cdr::encode(&message).map_err(|e| e.to_string()),
                    ),
                    Err(e) => (None, Err(format!("{e:?}"))),
                };
                ((index, received_ns, item), subscription)
            })
        });
        self.streams.push(Box::pin(stream));
        Ok(())
    }
}

/// Writes received messages into the file, counting those that do not read.
pub struct Taker<'a> {
    /// The file.
    pub recorder: &'a mut Recorder,
    /// [`Topics::channels`].
    pub channels: &'a [(ChannelId, String)],
    /// Samples that did not read (not recorded).
    pub unreadable: u64,
}

impl Taker<'_> {
    /// Records one received message; an error is the file's (the recording
    /// cannot go on), a sample that does not read is only counted.
    pub fn take(&mut self, node: &Node, index: usize, item: Result<Vec<u8>, String>) -> anyhow::Result<()> {
        let (channel, topic) = &self.channels[index];
        match item {
            Ok(bytes) => {
                let now_ns = wall_clock_ns();
                self.recorder
                    .write_cdr(*channel, now_ns, now_ns, &bytes)
                    .with_context(|| format!("recording {topic}"))
            }
            Err(e) => {
                // Said once: a reader error is the sender's (a sample that
                // does not decode), not the recording's.
                self.unreadable += 1;
                if self.unreadable == 1 {
                    log!(
                        node,
                        LogLevel::Warn,
                        &format!("{topic}: a sample that does not read: {e} (not recorded; counted)")
                    );
                }
                Ok(())
            }
        }
    }
}

/// The wall clock in ns since the epoch (the MCAP log and publish times).
pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}
