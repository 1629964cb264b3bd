//! The bench's EM tracker on its own link (a TCP port or a serial device): frames of the
//! tracker's wire format ([`zeroslack_core::protocol::tracker`]) in, checked samples out.
//!
//! A frame with a bad CRC, a payload that is not one sample, a sample with a non-finite number
//! or a non-unit quaternion, or a stale sequence number is counted and skipped, as is every
//! sample lost in a gap of the sequence numbers ([`TrackerStats`]); nothing is defaulted. The
//! link fails only when the tracker has sent no good sample for [`TRACKER_SILENCE_LIMIT`] of
//! wall time, or when the connection itself fails.

use std::io::{self, ErrorKind, Read};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use zeroslack_core::protocol::{TrackerDecoder, TrackerError, TrackerSample, TrackerStats};

use super::net::{open_raw, set_nonblocking};

/// Longest the tracker may go without a good sample (wall time) before the run is aborted.
/// A tracker samples at tens of hertz: two seconds of silence is a link or device failure,
/// not noise.
pub const TRACKER_SILENCE_LIMIT: Duration = Duration::from_secs(2);

/// A tracker link: the byte source, its decoder and the time of its last good sample.
pub struct TrackerLink {
    source: Box<dyn Read + Send>,
    decoder: TrackerDecoder,
    last_good: Instant,
    last_error: Option<TrackerError>,
    silence_limit: Duration,
    name: String,
}

impl std::fmt::Debug for TrackerLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrackerLink")
            .field("name", &self.name)
            .field("stats", &self.decoder.stats())
            .finish()
    }
}

impl TrackerLink {
    /// The tracker at `spec`: a device path (starting with `/`, opened raw) or `HOST:PORT`.
    pub fn open(spec: &str) -> io::Result<Self> {
        let source: Box<dyn Read + Send> = if spec.starts_with('/') {
            let f = open_raw(spec)?;
            set_nonblocking(&f)?;
            Box::new(f)
        } else {
            let s = TcpStream::connect(spec)?;
            s.set_nonblocking(true)?;
            Box::new(s)
        };
        Ok(Self::from_source(source, spec))
    }

    /// A link reading from `source` (non-blocking), named `name` in messages.
    pub fn from_source(source: Box<dyn Read + Send>, name: &str) -> Self {
        Self {
            source,
            decoder: TrackerDecoder::new(),
            last_good: Instant::now(),
            last_error: None,
            silence_limit: TRACKER_SILENCE_LIMIT,
            name: name.to_owned(),
        }
    }

    /// The same link with another silence limit (tests).
    pub fn with_silence_limit(mut self, limit: Duration) -> Self {
        self.silence_limit = limit;
        self
    }

    /// What the link has seen: samples, refusals by cause, samples lost.
    pub fn stats(&self) -> TrackerStats {
        self.decoder.stats()
    }

    /// The last refusal, if any (for messages).
    pub fn last_error(&self) -> Option<TrackerError> {
        self.last_error
    }

    /// The samples that arrived since the last call; an error when the source failed or
    /// has been silent (no good sample) for longer than the silence limit.
    pub fn samples(&mut self) -> io::Result<Vec<TrackerSample>> {
        let mut buf = [0u8; 4096];
        let mut out = Vec::new();
        let mut closed = false;
        loop {
            match self.source.read(&mut buf) {
                Ok(0) => {
                    closed = true;
                    break;
                }
                Ok(n) => {
                    let (decoder, last_error) = (&mut self.decoder, &mut self.last_error);
                    decoder.feed(buf.get(..n).unwrap_or(&[]), |r| match r {
                        Ok(s) => out.push(s),
                        Err(e) => *last_error = Some(e),
                    });
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        if !out.is_empty() {
            self.last_good = Instant::now();
        } else if closed {
            return Err(io::Error::new(
                ErrorKind::UnexpectedEof,
                format!("tracker {}: the connection was closed", self.name),
            ));
        } else if self.last_good.elapsed() > self.silence_limit {
            let st = self.stats();
            let why = self
                .last_error
                .map(|e| format!("; last refused frame: {e}"))
                .unwrap_or_default();
            return Err(io::Error::new(
                ErrorKind::TimedOut,
                format!(
                    "tracker {}: no good sample for {:.1} s (limit {:.1} s); {} accepted, {} refused{why}",
                    self.name,
                    self.last_good.elapsed().as_secs_f64(),
                    self.silence_limit.as_secs_f64(),
                    st.samples,
                    st.refused()
                ),
            ));
        }
        Ok(out)
    }
}

/// One line about a tracker link's health: `tracker: N samples, M lost, K refused (...)`.
pub fn describe_stats(st: &TrackerStats) -> String {
    let f = &st.frames;
    format!(
        "tracker: {} samples, {} lost, {} refused (crc {}, framing {}, not a sample {}, invalid {}, stale {})",
        st.samples,
        st.lost,
        st.refused(),
        f.crc_errors,
        f.framing_errors(),
        f.malformed,
        st.invalid,
        st.stale
    )
}
