//! Framing: one message per frame,
//!
//! ```text
//! COBS( seq:u16 LE | postcard(message) | crc32:u32 LE ) 0x00
//! ```
//!
//! The CRC is CRC-32/ISO-HDLC (the zlib CRC) over `seq | payload`. COBS removes every zero from
//! the frame so the trailing `0x00` is an unambiguous sync byte: after garbage, a lost byte or
//! a corrupted frame, the decoder throws away what it has and starts again at the next zero
//! (as Klipper's framing does at its sync byte). Empty frames (consecutive zeros) are ignored,
//! so a sender may send a lone `0x00` to flush the receiver's partial frame, for example when
//! it connects.
//!
//! A frame is at most [`MAX_FRAME`] bytes on the wire, sync byte included; the payload is at
//! most [`MAX_PAYLOAD`] bytes.

use core::fmt;

use crc::{CRC_32_ISO_HDLC, Crc};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// The frame CRC (and the calibration checksum): CRC-32/ISO-HDLC.
pub(crate) const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Bytes of the sequence number at the start of a decoded frame.
pub const SEQ_LEN: usize = 2;
/// Bytes of the CRC at the end of a decoded frame.
pub const CRC_LEN: usize = 4;
/// Largest decoded frame: `seq | payload | crc` (bytes).
pub const MAX_RAW_FRAME: usize = 504;
/// Largest postcard payload of one frame (bytes).
pub const MAX_PAYLOAD: usize = MAX_RAW_FRAME - SEQ_LEN - CRC_LEN;
/// Largest COBS-encoded frame without its sync byte (bytes).
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_RAW_FRAME);
/// Largest frame on the wire, sync byte included (bytes). A buffer this long holds any frame.
pub const MAX_FRAME: usize = MAX_ENCODED + 1;
/// The sync byte that ends every frame.
pub const SYNC: u8 = 0x00;

const _: () = assert!(
    MAX_FRAME <= 512,
    "frames must stay within 512 bytes on the wire"
);

/// Why a message could not be framed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The message's postcard encoding is longer than [`MAX_PAYLOAD`].
    PayloadTooLarge,
    /// The output buffer is too short for the encoded frame (a [`MAX_FRAME`] buffer always
    /// suffices).
    BufferTooSmall,
    /// postcard refused the message (cannot happen for the protocol's message types).
    Serialize,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::PayloadTooLarge => "message too large for one frame",
            Self::BufferTooSmall => "output buffer too small for the frame",
            Self::Serialize => "message could not be serialized",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for EncodeError {}

/// Frames `msg` with sequence number `seq` into `out`; returns the frame's bytes (a prefix of
/// `out`, ending with the sync byte).
pub fn encode_frame<'o, M: Serialize + ?Sized>(
    seq: u16,
    msg: &M,
    out: &'o mut [u8],
) -> Result<&'o [u8], EncodeError> {
    let mut raw = [0u8; MAX_RAW_FRAME];
    let (head, rest) = raw.split_at_mut(SEQ_LEN);
    head.copy_from_slice(&seq.to_le_bytes());
    let body = rest
        .get_mut(..MAX_PAYLOAD)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let payload_len = match postcard::to_slice(msg, body) {
        Ok(p) => p.len(),
        Err(postcard::Error::SerializeBufferFull) => return Err(EncodeError::PayloadTooLarge),
        Err(_) => return Err(EncodeError::Serialize),
    };
    let crc_at = SEQ_LEN + payload_len;
    let crc = CRC32.checksum(raw.get(..crc_at).ok_or(EncodeError::PayloadTooLarge)?);
    raw.get_mut(crc_at..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?
        .copy_from_slice(&crc.to_le_bytes());
    let src = raw
        .get(..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let n = cobs::try_encode(src, out).map_err(|_| EncodeError::BufferTooSmall)?;
    *out.get_mut(n).ok_or(EncodeError::BufferTooSmall)? = SYNC;
    out.get(..=n).ok_or(EncodeError::BufferTooSmall)
}

/// Why a frame was refused. Every error is counted in [`FrameStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// More than [`MAX_ENCODED`] bytes before a sync byte; skipped to the next one.
    Oversize,
    /// Not a valid COBS encoding.
    Cobs,
    /// Shorter than a sequence number and a CRC.
    TooShort,
    /// The CRC does not match.
    Crc,
    /// The CRC matches but the payload does not parse as a message (or has trailing bytes).
    /// The sequence number is trustworthy and is given.
    Malformed {
        /// The frame's sequence number.
        seq: u16,
    },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Oversize => write!(f, "frame longer than {MAX_ENCODED} bytes"),
            Self::Cobs => write!(f, "bad COBS encoding"),
            Self::TooShort => write!(f, "frame too short"),
            Self::Crc => write!(f, "CRC mismatch"),
            Self::Malformed { seq } => write!(f, "frame {seq}: payload does not parse"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FrameError {}

/// Counts of what a [`FrameDecoder`] has seen (wrapping).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Bytes pushed into the decoder.
    pub bytes: u64,
    /// Frames with a good CRC.
    pub frames_ok: u32,
    /// [`FrameError::Crc`] frames.
    pub crc_errors: u32,
    /// [`FrameError::Cobs`] frames.
    pub cobs_errors: u32,
    /// [`FrameError::TooShort`] frames.
    pub too_short: u32,
    /// [`FrameError::Oversize`] frames.
    pub oversize: u32,
    /// [`FrameError::Malformed`] frames (counted by the typed API, [`FrameDecoder::push_msg`]
    /// and [`FrameDecoder::feed`]; a good-CRC frame is also counted in `frames_ok`).
    pub malformed: u32,
}

impl FrameStats {
    /// Every refused frame except CRC errors: COBS, short, oversize and unparsable ones.
    pub fn malformed_total(&self) -> u32 {
        self.cobs_errors
            .wrapping_add(self.too_short)
            .wrapping_add(self.oversize)
            .wrapping_add(self.malformed)
    }

    /// Every refused frame.
    pub fn bad_total(&self) -> u32 {
        self.malformed_total().wrapping_add(self.crc_errors)
    }
}

/// A frame with a good CRC, its payload not yet parsed. Borrows the decoder's buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawFrame<'a> {
    /// Sequence number.
    pub seq: u16,
    /// The postcard payload.
    pub payload: &'a [u8],
}

impl RawFrame<'_> {
    /// Parses the payload as `M`; trailing bytes are refused.
    pub fn parse<M: DeserializeOwned>(&self) -> Result<M, FrameError> {
        parse_payload(self.seq, self.payload)
    }
}

/// Parses `payload` as exactly one `M`, for a frame with sequence number `seq`.
pub fn parse_payload<M: DeserializeOwned>(seq: u16, payload: &[u8]) -> Result<M, FrameError> {
    match postcard::take_from_bytes::<M>(payload) {
        Ok((m, [])) => Ok(m),
        _ => Err(FrameError::Malformed { seq }),
    }
}

/// Incremental, no-heap frame decoder with a fixed [`MAX_ENCODED`]-byte buffer. Feed it the
/// byte stream in any pieces; it never panics and resynchronises at every sync byte.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflow: bool,
    stats: FrameStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow: false,
            stats: FrameStats {
                bytes: 0,
                frames_ok: 0,
                crc_errors: 0,
                cobs_errors: 0,
                too_short: 0,
                oversize: 0,
                malformed: 0,
            },
        }
    }

    /// What the decoder has seen so far.
    pub fn stats(&self) -> &FrameStats {
        &self.stats
    }

    /// Bytes of the current partial frame.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Forgets the partial frame (the counters stay).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Takes one byte; at a sync byte that ends a non-empty frame, returns that frame or why it
    /// was refused.
    pub fn push(&mut self, byte: u8) -> Option<Result<RawFrame<'_>, FrameError>> {
        self.stats.bytes = self.stats.bytes.wrapping_add(1);
        if byte != SYNC {
            if self.overflow {
                return None;
            }
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = byte;
                    self.len += 1;
                }
                None => self.overflow = true,
            }
            return None;
        }
        let len = core::mem::replace(&mut self.len, 0);
        if core::mem::replace(&mut self.overflow, false) {
            self.stats.oversize = self.stats.oversize.wrapping_add(1);
            return Some(Err(FrameError::Oversize));
        }
        if len == 0 {
            return None;
        }
        Some(self.finish(len))
    }

    fn finish(&mut self, len: usize) -> Result<RawFrame<'_>, FrameError> {
        let stats = &mut self.stats;
        let Some(encoded) = self.buf.get_mut(..len) else {
            stats.oversize = stats.oversize.wrapping_add(1);
            return Err(FrameError::Oversize);
        };
        let n = match cobs::decode_in_place_report(encoded) {
            Ok(r) if r.parsed_size() == len => r.frame_size(),
            _ => {
                stats.cobs_errors = stats.cobs_errors.wrapping_add(1);
                return Err(FrameError::Cobs);
            }
        };
        let (Some(body), Some(crc_bytes)) = (
            encoded.get(..n.saturating_sub(CRC_LEN)),
            encoded.get(n.saturating_sub(CRC_LEN)..n),
        ) else {
            stats.cobs_errors = stats.cobs_errors.wrapping_add(1);
            return Err(FrameError::Cobs);
        };
        if n < SEQ_LEN + CRC_LEN {
            stats.too_short = stats.too_short.wrapping_add(1);
            return Err(FrameError::TooShort);
        }
        let mut crc = [0u8; CRC_LEN];
        crc.copy_from_slice(crc_bytes);
        if CRC32.checksum(body) != u32::from_le_bytes(crc) {
            stats.crc_errors = stats.crc_errors.wrapping_add(1);
            return Err(FrameError::Crc);
        }
        let (seq_bytes, payload) = body.split_at(SEQ_LEN);
        let mut seq = [0u8; SEQ_LEN];
        seq.copy_from_slice(seq_bytes);
        stats.frames_ok = stats.frames_ok.wrapping_add(1);
        Ok(RawFrame {
            seq: u16::from_le_bytes(seq),
            payload,
        })
    }

    /// Takes one byte; at the end of a frame, returns its sequence number and message, or why
    /// it was refused. Unparsable payloads are counted in [`FrameStats::malformed`].
    pub fn push_msg<M: DeserializeOwned>(
        &mut self,
        byte: u8,
    ) -> Option<Result<(u16, M), FrameError>> {
        let result = match self.push(byte)? {
            Ok(frame) => frame.parse::<M>().map(|m| (frame.seq, m)),
            Err(e) => return Some(Err(e)),
        };
        if result.is_err() {
            self.stats.malformed = self.stats.malformed.wrapping_add(1);
        }
        Some(result)
    }

    /// Every frame (or error) that ends within `bytes`, in order. The iterator consumes
    /// `bytes` as it goes: drive it to the end to take all of them (a partial frame at the end
    /// stays buffered for the next call).
    pub fn feed<'d, 'b, M: DeserializeOwned>(&'d mut self, bytes: &'b [u8]) -> Feed<'d, 'b, M> {
        Feed {
            decoder: self,
            bytes,
            _msg: core::marker::PhantomData,
        }
    }
}

/// Iterator of [`FrameDecoder::feed`].
#[derive(Debug)]
pub struct Feed<'d, 'b, M> {
    decoder: &'d mut FrameDecoder,
    bytes: &'b [u8],
    _msg: core::marker::PhantomData<fn() -> M>,
}

impl<M> Feed<'_, '_, M> {
    /// Bytes not yet pushed into the decoder.
    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }
}

impl<M: DeserializeOwned> Iterator for Feed<'_, '_, M> {
    type Item = Result<(u16, M), FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some((&b, rest)) = self.bytes.split_first() {
            self.bytes = rest;
            if let Some(r) = self.decoder.push_msg::<M>(b) {
                return Some(r);
            }
        }
        None
    }
}
