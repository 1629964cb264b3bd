//! Reading zeroslack logs back (the report, tests).
//!
//! A complete file is read through its records in order. A file without its end magic (the
//! `.partial` file of a killed run) is read up to the first record that is cut off, and
//! [`Log::truncated`] says so.
//!
//! Every record length the file states is checked against [`MAX_RECORD_BYTES`] before
//! anything is allocated for it (the `mcap` crate's record-length limit), so a damaged length
//! is an error naming the file, never an allocation of what the damage says.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::foxglove::{FrameTransform, SceneUpdate};
use super::records::{
    EventRecord, MotorsRecord, RunMarker, StateRecord, StatusRecord, TargetRecord, TendonsRecord,
    TipMeasuredRecord, TipModelRecord,
};
use super::topics::Topic;

/// Errors reading a log, each naming the file (and the channel and time for a bad message).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{0}: not a readable MCAP file: it does not start with the MCAP magic bytes")]
    NotMcap(PathBuf),
    /// The file is not MCAP or is damaged.
    #[error("{path}: not a readable MCAP file: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message on a zeroslack channel does not decode as its record.
    #[error("{path}: {topic} message at {time_s:.6} s: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// Its log time (s).
        time_s: f64,
        /// Why.
        source: serde_json::Error,
    },
}

/// One message: channel, log time and JSON bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    /// Topic name.
    pub topic: String,
    /// Schema name, empty without a schema.
    pub schema_name: String,
    /// Message encoding of the channel.
    pub encoding: String,
    /// Log time (ns).
    pub log_time_ns: u64,
    /// Message bytes.
    pub data: Vec<u8>,
}

/// Longest record (bytes) a log may hold, compressed or decompressed: 64 MiB, sixteen times
/// the writer's largest chunk ([`super::LogOptions::chunk_size`]).
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// Every message of the MCAP file `bytes` in file order; `complete` false reads a file
/// without its end (a killed run's): the iterator then ends at the first error, which the
/// caller sees. Record lengths are limited to [`MAX_RECORD_BYTES`].
pub fn messages(
    bytes: &[u8],
    complete: bool,
) -> impl Iterator<Item = Result<mcap::Message<'static>, mcap::McapError>> + '_ {
    use mcap::sans_io::{LinearReaderOptions, MessageReadEvent, MessageReader};
    let options = LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_skip_end_magic(!complete);
    let mut reader = MessageReader::new_with_options(options);
    let mut rest = bytes;
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        loop {
            match reader.next_event()? {
                Ok(MessageReadEvent::ReadRequest(need)) => {
                    let n = need.min(rest.len());
                    let (now, later) = rest.split_at(n);
                    reader.insert(n).copy_from_slice(now);
                    reader.notify_read(n);
                    rest = later;
                }
                Ok(MessageReadEvent::Message(m)) => return Some(Ok(m)),
                Err(e) => {
                    done = true;
                    return Some(Err(e));
                }
            }
        }
    })
}

/// The bytes of the MCAP file at `path`, after checking its start magic.
pub fn bounded_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    let bytes = fs::read(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap(path.to_path_buf()));
    }
    Ok(bytes)
}

/// Every message of the file at `path`, in file order, and whether the file was incomplete
/// (no end magic: read up to its last whole record).
pub fn raw_messages(path: &Path) -> Result<(Vec<RawMessage>, bool), ReadError> {
    let bytes = bounded_bytes(path)?;
    let complete = bytes.ends_with(mcap::MAGIC);
    let mcap_err = |source| ReadError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let mut out = Vec::new();
    for m in messages(&bytes, complete) {
        match m {
            Ok(m) => out.push(RawMessage {
                topic: m.channel.topic.clone(),
                schema_name: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: m.channel.message_encoding.clone(),
                log_time_ns: m.log_time,
                data: m.data.into_owned(),
            }),
            Err(_) if !complete => {
                // A killed run: the last chunk was cut off; what came before is good.
                break;
            }
            Err(e) => return Err(mcap_err(e)),
        }
    }
    Ok((out, !complete))
}

/// A decoded log: every zeroslack channel as `(log time ns, record)` in file order.
#[derive(Debug, Clone, Default)]
pub struct Log {
    /// The file.
    pub path: PathBuf,
    /// The file had no summary and end (a killed run's `.partial` file).
    pub truncated: bool,
    /// Messages per topic, including channels this crate does not know.
    pub counts: BTreeMap<String, u64>,
    /// `/target`.
    pub targets: Vec<(u64, TargetRecord)>,
    /// `/tip/measured`.
    pub tip_measured: Vec<(u64, TipMeasuredRecord)>,
    /// `/tip/model`.
    pub tip_model: Vec<(u64, TipModelRecord)>,
    /// `/motors`.
    pub motors: Vec<(u64, MotorsRecord)>,
    /// `/tendons`.
    pub tendons: Vec<(u64, TendonsRecord)>,
    /// `/board/state`.
    pub states: Vec<(u64, StateRecord)>,
    /// `/board/events`.
    pub events: Vec<(u64, EventRecord)>,
    /// `/board/status`.
    pub statuses: Vec<(u64, StatusRecord)>,
    /// `/experiment/run`.
    pub runs: Vec<(u64, RunMarker)>,
    /// `/transforms`.
    pub transforms: Vec<(u64, FrameTransform)>,
    /// `/scene`.
    pub scenes: Vec<(u64, SceneUpdate)>,
}

fn decode<R: DeserializeOwned>(path: &Path, m: &RawMessage) -> Result<(u64, R), ReadError> {
    serde_json::from_slice(&m.data)
        .map(|r| (m.log_time_ns, r))
        .map_err(|source| ReadError::Decode {
            path: path.to_path_buf(),
            topic: m.topic.clone(),
            time_s: crate::ticks::ns_to_s(m.log_time_ns),
            source,
        })
}

impl Log {
    /// Reads and decodes every message of the file at `path`. Channels of other topics are
    /// counted and skipped.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        Self::read_topics(path, &Topic::ALL)
    }

    /// Like [`Log::read`], decoding only the channels in `topics` (the others are counted).
    pub fn read_topics(path: impl AsRef<Path>, topics: &[Topic]) -> Result<Self, ReadError> {
        let path = path.as_ref();
        let (messages, truncated) = raw_messages(path)?;
        let mut log = Log {
            path: path.to_path_buf(),
            truncated,
            ..Log::default()
        };
        for m in &messages {
            *log.counts.entry(m.topic.clone()).or_insert(0) += 1;
            let Some(topic) = Topic::from_name(&m.topic).filter(|t| topics.contains(t)) else {
                continue;
            };
            match topic {
                Topic::Target => log.targets.push(decode(path, m)?),
                Topic::TipMeasured => log.tip_measured.push(decode(path, m)?),
                Topic::TipModel => log.tip_model.push(decode(path, m)?),
                Topic::Motors => log.motors.push(decode(path, m)?),
                Topic::Tendons => log.tendons.push(decode(path, m)?),
                Topic::BoardState => log.states.push(decode(path, m)?),
                Topic::BoardEvents => log.events.push(decode(path, m)?),
                Topic::BoardStatus => log.statuses.push(decode(path, m)?),
                Topic::ExperimentRun => log.runs.push(decode(path, m)?),
                Topic::Transforms => log.transforms.push(decode(path, m)?),
                Topic::Scene => log.scenes.push(decode(path, m)?),
            }
        }
        Ok(log)
    }

    /// Messages on `topic`.
    pub fn count(&self, topic: Topic) -> u64 {
        self.counts.get(topic.name()).copied().unwrap_or(0)
    }
}
