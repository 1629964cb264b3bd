//! The MCAP log writer.
//!
//! # Files, and what a failure leaves behind
//!
//! [`LogWriter::create`]`("run.mcap")` writes to `run.mcap.partial`; only
//! [`LogWriter::finish`] (summary written, file synced) renames it to `run.mcap`. So a file
//! under the final name is always complete, and:
//!
//! - a run that ends with an error the caller handles calls [`LogWriter::discard`] (nothing
//!   is left) or [`LogWriter::finish`] (what was logged is kept, complete);
//! - Ctrl-C is handled by the caller, who stops the board and calls `finish`;
//! - a killed process (SIGKILL, power loss) leaves `run.mcap.partial` without a summary. The
//!   writer flushes a complete zstd chunk to the file every [`LogOptions::flush_every_s`] of
//!   log time or of wall time, whichever comes first, or every
//!   [`LogOptions::flush_every_messages`] messages, so the partial file holds everything up
//!   to the last flush (a real-time run loses at most the last 0.25 s), and readers that
//!   tolerate a missing summary (this crate's [`super::read`], the Python `mcap` package's
//!   non-seeking reader) read it; `zeroslack recover` ([`super::recover`]) rewrites it as a
//!   complete, indexed file;
//! - a writer dropped without `finish` or `discard` (a panic) still writes the summary into
//!   the `.partial` file (the `mcap` crate finishes on drop) but does not rename it.
//!
//! A `.partial` file left by an earlier run of the same name is overwritten.
//!
//! # Channels
//!
//! Every [`Topic`] gets its schema and channel when the file is created, so every log has the
//! same channels (a Foxglove layout finds them all even when a run wrote none of some).
//!
//! # Live view
//!
//! With the `live` feature, `LogWriter::serve_live` adds a second sink: every message
//! written to the file is also published, as the same bytes at the same log time, on the
//! live view's (`super::live::LiveView`) channel of its topic.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::topics::{Record, Topic};

/// The file a log at `path` is written to: `path` itself, or, for a symlink to a regular
/// file, its target (so the link stays a link); a FIFO, a device or a dangling symlink is
/// refused rather than replaced.
fn regular_target(path: &Path) -> Result<PathBuf, LogError> {
    let link = fs::symlink_metadata(path).ok();
    match (fs::metadata(path), link) {
        (Ok(m), _) if !m.is_file() => Err(LogError::NotRegular(path.to_owned())),
        (Ok(_), Some(l)) if l.file_type().is_symlink() => {
            fs::canonicalize(path).map_err(|source| LogError::Create {
                path: path.to_owned(),
                source,
            })
        }
        (Err(_), Some(_)) => Err(LogError::NotRegular(path.to_owned())),
        _ => Ok(path.to_owned()),
    }
}

/// Errors of the log writer, each naming the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be created.
    #[error("{path}: cannot create log: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The path has no file name to append `.partial` to.
    #[error("{0}: not a file path")]
    NotAFile(PathBuf),
    /// The path is a FIFO, a device or a dangling symlink: an MCAP log is written to a
    /// regular file (its summary is written after its data and the file renamed into place).
    #[error("{0}: not a regular file (a log is written to a regular file or a new name)")]
    NotRegular(PathBuf),
    /// Writing MCAP records failed (usually an I/O error: disk full, file removed).
    #[error("{path}: writing log failed: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message could not be encoded (a NaN or infinite value in a JSON record).
    #[error("{path}: {topic}: cannot encode message: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: &'static str,
        /// Why.
        source: super::topics::EncodeError,
    },
    /// Closing, syncing or renaming the finished file failed.
    #[error("{path}: finishing log failed: {source}")]
    Finish {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
}

/// Writer settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LogOptions {
    /// Flush (close the chunk and write it to the file) after this much log time or wall time
    /// (s) since the last flush. Default 0.25 s: what a killed real-time run may lose.
    pub flush_every_s: f64,
    /// Flush after this many messages since the last flush. Default 20 000 (about 4 s at 1 kHz
    /// with every channel, so the time rule normally decides).
    pub flush_every_messages: u32,
    /// zstd level; 0 is zstd's default (3). Default 0.
    pub zstd_level: u32,
    /// zstd worker threads; 0 compresses on the calling thread. Default 0.
    pub compression_threads: u32,
    /// Largest uncompressed chunk (bytes) before a chunk is closed regardless of flushes.
    /// Default 4 MiB.
    pub chunk_size: u64,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            flush_every_s: 0.25,
            flush_every_messages: 20_000,
            zstd_level: 0,
            compression_threads: 0,
            chunk_size: 4 << 20,
        }
    }
}

/// What a finished log holds.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSummary {
    /// The final file.
    pub path: PathBuf,
    /// Its size (bytes).
    pub bytes: u64,
    /// Messages per topic name.
    pub messages: BTreeMap<&'static str, u64>,
    /// Log time of the first and last messages (ns), if any.
    pub time_range_ns: Option<(u64, u64)>,
}

impl LogSummary {
    /// All messages.
    pub fn total_messages(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// Writes a zeroslack MCAP log: one channel per [`Topic`], zstd chunks, periodic
/// flushes, atomic rename on [`finish`](Self::finish). See the module docs.
pub struct LogWriter {
    mcap: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    partial: PathBuf,
    options: LogOptions,
    flush_every_ns: u64,
    channels: [u16; Topic::ALL.len()],
    sequence: [u32; Topic::ALL.len()],
    counts: [u64; Topic::ALL.len()],
    buf: Vec<u8>,
    last_flush_ns: Option<u64>,
    last_flush_wall: std::time::Instant,
    unflushed: u32,
    time_range_ns: Option<(u64, u64)>,
    #[cfg(feature = "live")]
    live: Option<super::live::LiveView>,
}

/// `run.mcap` -> `run.mcap.partial`.
pub fn partial_path(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?;
    let mut partial = name.to_os_string();
    partial.push(".partial");
    Some(path.with_file_name(partial))
}

impl LogWriter {
    /// Creates `path.partial` with the default [`LogOptions`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::create_with(path, LogOptions::default())
    }

    /// Creates `path.partial`, writes the header, every schema and channel.
    pub fn create_with(path: impl AsRef<Path>, options: LogOptions) -> Result<Self, LogError> {
        let path = regular_target(path.as_ref())?;
        let partial = partial_path(&path).ok_or_else(|| LogError::NotAFile(path.clone()))?;
        let file = File::create(&partial).map_err(|source| LogError::Create {
            path: partial.clone(),
            source,
        })?;
        let mcap_err = |source| LogError::Mcap {
            path: partial.clone(),
            source,
        };
        let mut mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .compression_threads(options.compression_threads)
            .chunk_size(Some(options.chunk_size.max(1)))
            .profile("")
            .library(concat!("zeroslack host-cli ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(mcap_err)?;
        let mut channels = [0u16; Topic::ALL.len()];
        for (slot, topic) in channels.iter_mut().zip(Topic::ALL) {
            let schema = topic.schema();
            let schema_id = mcap
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .map_err(mcap_err)?;
            *slot = mcap
                .add_channel(
                    schema_id,
                    topic.name(),
                    &topic.message_encoding(),
                    &BTreeMap::new(),
                )
                .map_err(mcap_err)?;
        }
        let flush_every_ns = if options.flush_every_s.is_finite() && options.flush_every_s > 0.0 {
            crate::ticks::s_to_ns(options.flush_every_s)
        } else {
            u64::MAX
        };
        Ok(Self {
            mcap,
            path,
            partial,
            options,
            flush_every_ns,
            channels,
            sequence: [0; Topic::ALL.len()],
            counts: [0; Topic::ALL.len()],
            buf: Vec::with_capacity(4096),
            last_flush_ns: None,
            last_flush_wall: std::time::Instant::now(),
            unflushed: 0,
            time_range_ns: None,
            #[cfg(feature = "live")]
            live: None,
        })
    }

    /// Also publishes every message written from now on to `live` (see the module docs);
    /// the live view is closed when the writer finishes or is discarded.
    #[cfg(feature = "live")]
    pub fn serve_live(&mut self, live: super::live::LiveView) {
        self.live = Some(live);
    }

    /// The live view this writer publishes to, if any.
    #[cfg(feature = "live")]
    pub fn live(&self) -> Option<&super::live::LiveView> {
        self.live.as_ref()
    }

    /// The final path (exists only after [`finish`](Self::finish)).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file being written.
    pub fn partial_path(&self) -> &Path {
        &self.partial
    }

    /// Messages written so far to `topic`.
    pub fn count(&self, topic: Topic) -> u64 {
        self.counts.get(topic.index()).copied().unwrap_or(0)
    }

    fn mcap_err(&self, source: mcap::McapError) -> LogError {
        LogError::Mcap {
            path: self.partial.clone(),
            source,
        }
    }

    /// Writes an MCAP `Metadata` record `name` holding `entries` (key -> text).
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        let m = mcap::records::Metadata {
            name: name.to_owned(),
            metadata: entries,
        };
        self.mcap.write_metadata(&m).map_err(|e| self.mcap_err(e))
    }

    /// Writes an MCAP `Attachment` `name` (a file, whole) of type `media_type`, at log time
    /// `log_time_ns`.
    pub fn attach(
        &mut self,
        log_time_ns: u64,
        name: &str,
        media_type: &str,
        data: &[u8],
    ) -> Result<(), LogError> {
        let a = mcap::Attachment {
            log_time: log_time_ns,
            create_time: log_time_ns,
            name: name.to_owned(),
            media_type: media_type.to_owned(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.mcap.attach(&a).map_err(|e| self.mcap_err(e))
    }

    /// Writes `record` to its channel at log time `log_time_ns` (board time, ns). Flushes
    /// when the flush interval is reached. A record with a non-finite value is refused
    /// ([`LogError::Encode`]) and nothing is written.
    pub fn write<R: Record>(&mut self, log_time_ns: u64, record: &R) -> Result<(), LogError> {
        let topic = R::TOPIC;
        self.buf.clear();
        if let Err(source) = record.encode(&mut self.buf) {
            return Err(LogError::Encode {
                path: self.partial.clone(),
                topic: topic.name(),
                source,
            });
        }
        let i = topic.index();
        let (Some(&channel_id), Some(seq)) = (self.channels.get(i), self.sequence.get_mut(i))
        else {
            // Unreachable: both arrays have one slot per topic.
            return Ok(());
        };
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        *seq = seq.wrapping_add(1);
        if let Err(e) = self.mcap.write_to_known_channel(&header, &self.buf) {
            return Err(self.mcap_err(e));
        }
        #[cfg(feature = "live")]
        if let Some(live) = &self.live {
            live.publish(topic, log_time_ns, &self.buf);
        }
        if let Some(c) = self.counts.get_mut(i) {
            *c += 1;
        }
        self.time_range_ns = Some(match self.time_range_ns {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        self.unflushed += 1;
        let last = *self.last_flush_ns.get_or_insert(log_time_ns);
        // The wall clock is read every 64 messages (about 4 ms at 1 kHz with every channel).
        if self.unflushed >= self.options.flush_every_messages.max(1)
            || log_time_ns.saturating_sub(last) >= self.flush_every_ns
            || (self.unflushed.is_multiple_of(64)
                && self.last_flush_wall.elapsed().as_nanos() >= u128::from(self.flush_every_ns))
        {
            self.flush_at(log_time_ns)?;
        }
        Ok(())
    }

    fn flush_at(&mut self, log_time_ns: u64) -> Result<(), LogError> {
        if let Err(e) = self.mcap.flush() {
            return Err(self.mcap_err(e));
        }
        self.last_flush_ns = Some(log_time_ns);
        self.last_flush_wall = std::time::Instant::now();
        self.unflushed = 0;
        Ok(())
    }

    /// Closes the current chunk and writes it to the file now (for example when the board
    /// goes quiet), so a killed process keeps every message written so far.
    pub fn flush(&mut self) -> Result<(), LogError> {
        if self.unflushed == 0 {
            return Ok(());
        }
        let t = self.time_range_ns.map_or(0, |(_, b)| b);
        self.flush_at(t)
    }

    /// Writes an MCAP metadata record `name` with string key-value pairs (the calibration,
    /// the plant file, the command line).
    pub fn write_metadata(
        &mut self,
        name: &str,
        values: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        let m = mcap::records::Metadata {
            name: name.to_owned(),
            metadata: values,
        };
        self.mcap.write_metadata(&m).map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary and footer, syncs the file and renames it to its final name.
    /// On error the `.partial` file is left as it is.
    pub fn finish(mut self) -> Result<LogSummary, LogError> {
        #[cfg(feature = "live")]
        if let Some(live) = self.live.take() {
            live.close();
        }
        if let Err(e) = self.mcap.finish() {
            return Err(self.mcap_err(e));
        }
        let partial = self.partial.clone();
        let finish_err = |source| LogError::Finish {
            path: partial.clone(),
            source,
        };
        let file = self
            .mcap
            .into_inner()
            .into_inner()
            .map_err(|e| finish_err(e.into_error()))?;
        file.sync_all().map_err(finish_err)?;
        let bytes = file.metadata().map_err(finish_err)?.len();
        drop(file);
        fs::rename(&self.partial, &self.path).map_err(|source| LogError::Finish {
            path: self.path.clone(),
            source,
        })?;
        let messages = Topic::ALL
            .iter()
            .zip(self.counts.iter())
            .map(|(t, c)| (t.name(), *c))
            .collect();
        Ok(LogSummary {
            path: self.path,
            bytes,
            messages,
            time_range_ns: self.time_range_ns,
        })
    }

    /// Abandons the log and removes the `.partial` file: for a run refused before it did
    /// anything worth keeping.
    pub fn discard(self) -> Result<(), LogError> {
        let partial = self.partial.clone();
        drop(self.mcap);
        fs::remove_file(&partial).map_err(|source| LogError::Finish {
            path: partial,
            source,
        })
    }
}
