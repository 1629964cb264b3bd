//! Reading zeroslack logs back (the report, tests, Python's `read_mcap`).
//!
//! A complete file is read through its index: only the chunks that hold the topics asked for
//! are read from the file, one at a time, and only those topics' messages are decoded, so
//! reading one topic holds about that topic's decoded records and one chunk. A file without
//! its end magic or summary (the `.partial` file of a killed run) is read whole, in order, up
//! to the first record that is cut off, and [`Log::truncated`] says so.
//!
//! Every record length the file states is checked against [`MAX_RECORD_BYTES`] before
//! anything is allocated for it (the `mcap` crate's record-length limit), so a damaged length
//! is an error naming the file, never an allocation of what the damage says.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::foxglove::{FrameTransform, LogMessage, SceneUpdate};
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
    /// A message on a zeroslack channel does not decode as its record (JSON) or as its
    /// Foxglove message (protobuf).
    #[error("{path}: {topic} message at {time_s:.6} s: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// Its log time (s).
        time_s: f64,
        /// Why.
        source: super::topics::EncodeError,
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
    /// `/board/log`.
    pub board_log: Vec<(u64, LogMessage)>,
}

fn decode_err(
    path: &Path,
    topic: Topic,
    log_time_ns: u64,
) -> impl Fn(super::topics::EncodeError) -> ReadError {
    move |source| ReadError::Decode {
        path: path.to_path_buf(),
        topic: topic.name().to_owned(),
        time_s: crate::ticks::ns_to_s(log_time_ns),
        source,
    }
}

/// A JSON record.
fn decode<R: DeserializeOwned>(
    path: &Path,
    topic: Topic,
    log_time_ns: u64,
    data: &[u8],
) -> Result<(u64, R), ReadError> {
    serde_json::from_slice(data)
        .map(|r| (log_time_ns, r))
        .map_err(|e| decode_err(path, topic, log_time_ns)(e.into()))
}

/// A Foxglove protobuf message.
fn decode_pb<R: ::foxglove::Decode>(
    path: &Path,
    topic: Topic,
    log_time_ns: u64,
    data: &[u8],
) -> Result<(u64, R), ReadError>
where
    R::Error: Send + Sync + 'static,
{
    R::decode(data)
        .map(|r| (log_time_ns, r))
        .map_err(|e| decode_err(path, topic, log_time_ns)(e.into()))
}

/// The summary of the complete file `file` (`len` bytes), if it has one with statistics and
/// chunk indexes (every file this crate writes does).
fn indexed_summary(file: &mut fs::File, len: u64) -> Result<Option<mcap::Summary>, std::io::Error> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let options = SummaryReaderOptions::default()
        .with_file_size(len)
        .with_record_length_limit(MAX_RECORD_BYTES);
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.map_err(std::io::Error::other)? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to)?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader
        .finish()
        .filter(|s| s.stats.is_some() && !s.chunk_indexes.is_empty()))
}

impl Log {
    /// Reads and decodes every message of the file at `path`. Channels of other topics are
    /// counted and skipped.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        Self::read_topics(path, &Topic::ALL)
    }

    /// Like [`Log::read`], decoding only the channels in `topics` (the others are counted).
    pub fn read_topics(path: impl AsRef<Path>, topics: &[Topic]) -> Result<Self, ReadError> {
        use std::io::{Read, Seek, SeekFrom};
        let path = path.as_ref();
        let open_err = |source| ReadError::Open {
            path: path.to_path_buf(),
            source,
        };
        let mut file = fs::File::open(path).map_err(open_err)?;
        let len = file.metadata().map_err(open_err)?.len();
        let magic = mcap::MAGIC.len() as u64;
        let mut tail = [0u8; 8];
        let complete = len >= 2 * magic
            && file.seek(SeekFrom::Start(len - magic)).is_ok()
            && file.read_exact(&mut tail).is_ok()
            && tail.as_slice() == mcap::MAGIC;
        let mut log = Log {
            path: path.to_path_buf(),
            ..Log::default()
        };
        let mut head = [0u8; 8];
        file.seek(SeekFrom::Start(0)).map_err(open_err)?;
        match file.read_exact(&mut head) {
            Err(e) if e.kind() != std::io::ErrorKind::UnexpectedEof => return Err(open_err(e)),
            Ok(()) if head.as_slice() == mcap::MAGIC => {}
            _ => return Err(ReadError::NotMcap(path.to_path_buf())),
        }
        if complete && let Ok(Some(summary)) = indexed_summary(&mut file, len) {
            log.read_indexed(&mut file, &summary, topics)?;
            return Ok(log);
        }
        let (messages, truncated) = raw_messages(path)?;
        log.truncated = truncated;
        for m in &messages {
            *log.counts.entry(m.topic.clone()).or_insert(0) += 1;
            if let Some(topic) = Topic::from_name(&m.topic).filter(|t| topics.contains(t)) {
                log.push(topic, m.log_time_ns, &m.data)?;
            }
        }
        Ok(log)
    }

    /// Reads the messages of `topics` through the file's chunk indexes, in file order; the
    /// counts of every channel come from the file's statistics.
    fn read_indexed(
        &mut self,
        file: &mut fs::File,
        summary: &mcap::Summary,
        topics: &[Topic],
    ) -> Result<(), ReadError> {
        use mcap::sans_io::indexed_reader::{
            IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
        };
        use std::io::{Read, Seek, SeekFrom};
        let path = self.path.clone();
        let mcap_err = |source| ReadError::Mcap {
            path: path.clone(),
            source,
        };
        if let Some(stats) = &summary.stats {
            for (id, n) in &stats.channel_message_counts {
                if let Some(c) = summary.channels.get(id) {
                    *self.counts.entry(c.topic.clone()).or_insert(0) += n;
                }
            }
        }
        let options = IndexedReaderOptions::new()
            .with_order(ReadOrder::File)
            .include_topics(topics.iter().map(|t| t.name()))
            .with_record_length_limit(MAX_RECORD_BYTES);
        let mut reader = IndexedReader::new_with_options(summary, options).map_err(mcap_err)?;
        let mut chunk = Vec::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(mcap_err)? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    chunk.resize(length, 0);
                    file.seek(SeekFrom::Start(offset))
                        .and_then(|_| file.read_exact(&mut chunk))
                        .map_err(|source| ReadError::Open {
                            path: path.clone(),
                            source,
                        })?;
                    reader
                        .insert_chunk_record_data(offset, &chunk)
                        .map_err(mcap_err)?;
                }
                IndexedReadEvent::Message { header, data } => {
                    let topic = summary
                        .channels
                        .get(&header.channel_id)
                        .and_then(|c| Topic::from_name(&c.topic));
                    if let Some(topic) = topic.filter(|t| topics.contains(t)) {
                        self.push(topic, header.log_time, data)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Decodes one message of `topic` into its column.
    fn push(&mut self, topic: Topic, t: u64, data: &[u8]) -> Result<(), ReadError> {
        let p = self.path.clone();
        let p = p.as_path();
        match topic {
            Topic::Target => self.targets.push(decode(p, topic, t, data)?),
            Topic::TipMeasured => self.tip_measured.push(decode(p, topic, t, data)?),
            Topic::TipModel => self.tip_model.push(decode(p, topic, t, data)?),
            Topic::Motors => self.motors.push(decode(p, topic, t, data)?),
            Topic::Tendons => self.tendons.push(decode(p, topic, t, data)?),
            Topic::BoardState => self.states.push(decode(p, topic, t, data)?),
            Topic::BoardEvents => self.events.push(decode(p, topic, t, data)?),
            Topic::BoardStatus => self.statuses.push(decode(p, topic, t, data)?),
            Topic::ExperimentRun => self.runs.push(decode(p, topic, t, data)?),
            Topic::Transforms => self.transforms.push(decode_pb(p, topic, t, data)?),
            Topic::Scene => self.scenes.push(decode_pb(p, topic, t, data)?),
            Topic::Log => self.board_log.push(decode_pb(p, topic, t, data)?),
        }
        Ok(())
    }

    /// Messages on `topic`.
    pub fn count(&self, topic: Topic) -> u64 {
        self.counts.get(topic.name()).copied().unwrap_or(0)
    }
}
