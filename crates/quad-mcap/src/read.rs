//! Reading a recording.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::cdr::{self, CdrError};
use crate::MESSAGE_ENCODING;

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Not MCAP, or a damaged one.
    #[error("{path}: not a readable MCAP file: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        source: mcap::McapError,
    },
    /// A message that is not its channel's type.
    #[error("{path}: message {sequence} on {topic}: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its sequence number in the channel.
        sequence: u32,
        /// Why.
        source: CdrError,
    },
    /// A channel that is not CDR.
    #[error("{path}: topic {topic} is encoded as {encoding:?}, not cdr (not a ROS 2 recording?)")]
    Encoding {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its message encoding.
        encoding: String,
    },
}

/// A recording, read into memory.
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// One recorded message.
pub struct RecordedMessage<'a> {
    /// Its topic.
    pub topic: &'a str,
    /// Its type, `pkg/msg/Type` (the channel's schema name; empty without one).
    pub type_name: &'a str,
    /// Its sequence number in its channel.
    pub sequence: u32,
    /// When it was recorded, ns.
    pub log_time_ns: u64,
    /// When it was sent, ns.
    pub publish_time_ns: u64,
    /// Its CDR (header included).
    pub data: &'a [u8],
    path: &'a Path,
}

impl RecordedMessage<'_> {
    /// The message, decoded as `M`.
    ///
    /// # Errors
    /// Bytes that are not an `M`.
    pub fn decode<M: DeserializeOwned>(&self) -> Result<M, ReadError> {
        cdr::decode(self.data).map_err(|source| ReadError::Decode {
            path: self.path.to_owned(),
            topic: self.topic.to_owned(),
            sequence: self.sequence,
            source,
        })
    }
}

/// A topic of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// How many messages.
    pub messages: u64,
}

impl Recording {
    /// Reads the file `path`.
    ///
    /// # Errors
    /// A file that cannot be read, or is not MCAP (its magic is checked here;
    /// the records when they are read).
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_owned(),
            source,
        })?;
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(ReadError::Mcap {
                path: path.to_owned(),
                source: mcap::McapError::BadMagic,
            });
        }
        Ok(Self {
            path: path.to_owned(),
            bytes,
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Calls `each` with every message, in the order of the file.
    ///
    /// # Errors
    /// A damaged file, a channel that is not CDR, or the first error of `each`.
    pub fn each_message(
        &self,
        mut each: impl FnMut(&RecordedMessage<'_>) -> Result<(), ReadError>,
    ) -> Result<(), ReadError> {
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|source| self.mcap_error(source))?;
        for message in stream {
            let message = message.map_err(|source| self.mcap_error(source))?;
            if message.channel.message_encoding != MESSAGE_ENCODING {
                return Err(ReadError::Encoding {
                    path: self.path.clone(),
                    topic: message.channel.topic.clone(),
                    encoding: message.channel.message_encoding.clone(),
                });
            }
            let type_name = message.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            each(&RecordedMessage {
                topic: &message.channel.topic,
                type_name,
                sequence: message.sequence,
                log_time_ns: message.log_time,
                publish_time_ns: message.publish_time,
                data: &message.data,
                path: &self.path,
            })?;
        }
        Ok(())
    }

    /// Every topic with its type and message count.
    ///
    /// # Errors
    /// As [`Recording::each_message`].
    pub fn topics(&self) -> Result<BTreeMap<String, TopicInfo>, ReadError> {
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        self.each_message(|m| {
            topics
                .entry(m.topic.to_owned())
                .or_insert_with(|| TopicInfo {
                    type_name: m.type_name.to_owned(),
                    messages: 0,
                })
                .messages += 1;
            Ok(())
        })?;
        Ok(topics)
    }

    /// The metadata records, by name.
    ///
    /// # Errors
    /// A damaged file.
    pub fn metadata(&self) -> Result<BTreeMap<String, BTreeMap<String, String>>, ReadError> {
        let mut found = BTreeMap::new();
        let records = mcap::read::LinearReader::new(&self.bytes).map_err(|source| self.mcap_error(source))?;
        for record in records {
            if let mcap::records::Record::Metadata(m) = record.map_err(|source| self.mcap_error(source))? {
                found.insert(m.name, m.metadata);
            }
        }
        Ok(found)
    }

    fn mcap_error(&self, source: mcap::McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.clone(),
            source,
        }
    }
}
