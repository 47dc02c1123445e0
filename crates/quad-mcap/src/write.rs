//! Writing a recording.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use quad_sim::record::atomic::{AtomicError, AtomicFile};
use serde::Serialize;

use quad_msgs::definitions::{ros2msg_schema, DefinitionError};
use ros2_common::RosMessageType;

use crate::cdr::{self, CdrError};
use crate::{MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created, written or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The MCAP writer refused.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        source: mcap::McapError,
    },
    /// No schema for a type.
    #[error(transparent)]
    Schema(#[from] DefinitionError),
    /// A message that does not encode.
    #[error("topic {topic}: {source}")]
    Encode {
        /// The topic.
        topic: String,
        /// Why.
        source: CdrError,
    },
    /// One topic with two types.
    #[error("topic {topic} is already recorded as {existing}, not {requested}")]
    TypeClash {
        /// The topic.
        topic: String,
        /// Its type in this recording.
        existing: String,
        /// The other type asked for.
        requested: String,
    },
}

impl From<AtomicError> for WriteError {
    fn from(e: AtomicError) -> Self {
        Self::Io {
            path: e.path,
            source: e.error,
        }
    }
}

/// A channel of a [`Recorder`] (one topic, one type).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelId(u16);

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// Where it is.
    pub path: PathBuf,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
}

struct Channel {
    id: u16,
    type_name: String,
    sequence: u32,
    count: u64,
}

/// A recording being written: `path` is created when it finishes (until then
/// the messages go to `.NAME.partial` beside it, an MCAP a streaming reader can
/// already read if the writer dies or fails: [`AtomicFile::keep_unfinished`]).
pub struct Recorder {
    writer: mcap::Writer<BufWriter<AtomicFile>>,
    path: PathBuf,
    partial: PathBuf,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, Channel>,
}

impl Recorder {
    /// Starts a recording that will be `path`; `library` names the writer in the
    /// MCAP header (e.g. `quadrotor recorder 0.1.0`).
    ///
    /// # Errors
    /// A directory that does not exist or is not writable: said now, before a
    /// flight is recorded, not at its end.
    pub fn create(path: &Path, library: &str) -> Result<Self, WriteError> {
        let file = AtomicFile::create(path)?.keep_unfinished();
        let partial = file.staging_path().to_owned();
        let options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(library)
            .compression(None);
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|source| WriteError::Mcap {
                path: partial.clone(),
                source,
            })?;
        Ok(Self {
            writer,
            path: path.to_owned(),
            partial,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
        })
    }

    /// The channel of `topic` with type `M`, added the first time it is asked for.
    ///
    /// # Errors
    /// A type without a definition, or a topic already recorded with another type.
    pub fn channel<M: RosMessageType>(&mut self, topic: &str) -> Result<ChannelId, WriteError> {
        self.channel_of(topic, &M::ros_type_name(), &BTreeMap::new())
    }

    /// [`Recorder::channel`] by type name (`pkg/msg/Type`), with channel metadata.
    ///
    /// # Errors
    /// As [`Recorder::channel`].
    pub fn channel_of(
        &mut self,
        topic: &str,
        type_name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<ChannelId, WriteError> {
        if let Some(c) = self.channels.get(topic) {
            if c.type_name != type_name {
                return Err(WriteError::TypeClash {
                    topic: topic.to_owned(),
                    existing: c.type_name.clone(),
                    requested: type_name.to_owned(),
                });
            }
            return Ok(ChannelId(c.id));
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(id) => *id,
            None => {
                let schema = ros2msg_schema(type_name)?;
                let id = self
                    .writer
                    .add_schema(type_name, SCHEMA_ENCODING, schema.as_bytes())
                    .map_err(|source| self.mcap_error(source))?;
                self.schemas.insert(type_name.to_owned(), id);
                id
            }
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, MESSAGE_ENCODING, metadata)
            .map_err(|source| self.mcap_error(source))?;
        self.channels.insert(
            topic.to_owned(),
            Channel {
                id,
                type_name: type_name.to_owned(),
                sequence: 0,
                count: 0,
            },
        );
        Ok(ChannelId(id))
    }

    /// Records `message` on `channel`, received (`log_time_ns`) and sent
    /// (`publish_time_ns`) at the given times, ns since the epoch of the
    /// recording's clock.
    ///
    /// # Errors
    /// A message that does not encode, or a write that fails.
    pub fn write<M: Serialize>(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &M,
    ) -> Result<(), WriteError> {
        let topic = self.topic_of(channel);
        let bytes = cdr::encode(message).map_err(|source| WriteError::Encode { topic, source })?;
        self.write_cdr(channel, log_time_ns, publish_time_ns, &bytes)
    }

    /// Records bytes that are already CDR (header included).
    ///
    /// # Errors
    /// A write that fails.
    pub fn write_cdr(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        bytes: &[u8],
    ) -> Result<(), WriteError> {
        let sequence = match self.channels.values_mut().find(|c| c.id == channel.0) {
            Some(c) => {
                c.sequence = c.sequence.wrapping_add(1);
                c.count += 1;
                c.sequence
            }
            None => 0,
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, bytes)
            .map_err(|source| self.mcap_error(source))
    }

    /// Adds a metadata record (`name` and its key/value pairs).
    ///
    /// # Errors
    /// A write that fails.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<(), WriteError> {
        let record = mcap::records::Metadata {
            name: name.to_owned(),
            metadata: values,
        };
        self.writer
            .write_metadata(&record)
            .map_err(|source| self.mcap_error(source))
    }

    /// Messages recorded so far, per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.channels.iter().map(|(t, c)| (t.clone(), c.count)).collect()
    }

    /// Writes the summary and puts the file under its name.
    ///
    /// # Errors
    /// A write or the rename that fails (the partial file is left for a
    /// streaming reader).
    pub fn finish(mut self) -> Result<RecordingSummary, WriteError> {
        self.writer.finish().map_err(|source| self.mcap_error(source))?;
        let messages = self.counts();
        let mut out = self.writer.into_inner();
        out.flush().map_err(|source| WriteError::Io {
            path: self.partial.clone(),
            source,
        })?;
        let file = out.into_inner().map_err(|e| WriteError::Io {
            path: self.partial.clone(),
            source: e.into_error(),
        })?;
        file.commit()?;
        Ok(RecordingSummary {
            path: self.path,
            messages,
        })
    }

    /// Ends without a file under the name (the flight failed): the partial file
    /// is removed.
    pub fn abandon(self) {
        let partial = self.partial.clone();
        drop(self);
        let _ = std::fs::remove_file(partial);
    }

    fn topic_of(&self, channel: ChannelId) -> String {
        self.channels
            .iter()
            .find(|(_, c)| c.id == channel.0)
            .map_or_else(|| format!("channel {}", channel.0), |(t, _)| t.clone())
    }

    fn mcap_error(&self, source: mcap::McapError) -> WriteError {
        WriteError::Mcap {
            path: self.partial.clone(),
            source,
        }
    }
}
