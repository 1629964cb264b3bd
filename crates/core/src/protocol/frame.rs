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

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The frame CRC (and the calibration checksum): CRC-32/ISO-HDLC (zlib's), by `crc32fast`:
/// folded with the carry-less multiply where the processor has it (detected at run time with
/// the `std` feature), slice-by-16 tables otherwise, the same values either way.
pub(crate) fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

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
    encode_frame_with(seq, out, |body| match postcard::to_slice(msg, body) {
        Ok(p) => Ok(p.len()),
        Err(postcard::Error::SerializeBufferFull) => Err(EncodeError::PayloadTooLarge),
        Err(_) => Err(EncodeError::Serialize),
    })
}

/// Frames the payload that `write` puts at the start of the buffer it is given (at most
/// [`MAX_PAYLOAD`] bytes; it returns their number) with sequence number `seq` into `out`.
pub(crate) fn encode_frame_with(
    seq: u16,
    out: &mut [u8],
    write: impl FnOnce(&mut [u8]) -> Result<usize, EncodeError>,
) -> Result<&[u8], EncodeError> {
    let mut raw = [0u8; MAX_RAW_FRAME];
    let (head, rest) = raw.split_at_mut(SEQ_LEN);
    head.copy_from_slice(&seq.to_le_bytes());
    let body = rest
        .get_mut(..MAX_PAYLOAD)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let payload_len = write(body)?;
    let crc_at = SEQ_LEN + payload_len;
    let crc = crc32(raw.get(..crc_at).ok_or(EncodeError::PayloadTooLarge)?);
    raw.get_mut(crc_at..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?
        .copy_from_slice(&crc.to_le_bytes());
    let src = raw
        .get(..crc_at + CRC_LEN)
        .ok_or(EncodeError::PayloadTooLarge)?;
    let n = cobs_encode(src, out).ok_or(EncodeError::BufferTooSmall)?;
    *out.get_mut(n).ok_or(EncodeError::BufferTooSmall)? = SYNC;
    out.get(..=n).ok_or(EncodeError::BufferTooSmall)
}

/// COBS-encodes `src` into `out`; returns the encoded length (no sync byte), or `None` if
/// `out` is too short. The same bytes as `cobs::encode` (the frames are pinned by golden
/// tests): each block is a code byte `1 + run` followed by a run of up to 254 non-zero bytes;
/// a zero ends a block, a run of 254 ends one with code `0xFF` and no zero, and input that
/// ends right after such a block adds no empty one. Runs are found eight bytes at a time and
/// copied whole (frame payloads are mostly long zero-free runs).
fn cobs_encode(src: &[u8], out: &mut [u8]) -> Option<usize> {
    let (mut r, mut w) = (0usize, 0usize);
    loop {
        let rest = src.get(r..)?;
        let limit = rest.len().min(254);
        let block = rest.get(..limit)?;
        let run = first_zero(block).unwrap_or(limit);
        *out.get_mut(w)? = run as u8 + 1;
        out.get_mut(w + 1..w + 1 + run)?
            .copy_from_slice(block.get(..run)?);
        w += run + 1;
        r += run;
        if run < limit {
            // A zero ends the block; it is implied by the code byte.
            r += 1;
        } else if run < 254 || r == src.len() {
            // The end of the input (after a full block: no empty block).
            return Some(w);
        }
    }
}

/// Index of the first zero byte of `bytes`, eight bytes per step (the classic "has a zero
/// byte" test: `(v - 0x01..) & !v & 0x80..` marks the first zero's high bit exactly).
#[inline]
fn first_zero(bytes: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let mut chunks = bytes.chunks_exact(8);
    let mut base = 0;
    for c in &mut chunks {
        let mut word = [0u8; 8];
        word.copy_from_slice(c);
        let v = u64::from_le_bytes(word);
        let z = v.wrapping_sub(LO) & !v & HI;
        if z != 0 {
            return Some(base + (z.trailing_zeros() / 8) as usize);
        }
        base += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|&b| b == 0)
        .map(|i| base + i)
}

/// Decodes a COBS block sequence in place (`buf` holds no zero byte: the frame decoder splits
/// at the sync byte); returns the decoded length, or `None` where a code byte runs past the
/// end. The same result as `cobs::decode_in_place_report` with every byte parsed.
fn cobs_decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let len = buf.len();
    let (mut s, mut d) = (0usize, 0usize);
    while s < len {
        let code = usize::from(*buf.get(s)?);
        if code == 0 || s + code > len {
            return None;
        }
        buf.copy_within(s + 1..s + code, d);
        d += code - 1;
        s += code;
        if code != 0xFF && s < len {
            *buf.get_mut(d)? = 0;
            d += 1;
        }
    }
    Some(d)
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
    /// Frames refused for their framing: bad COBS, too short or too long.
    pub fn framing_errors(&self) -> u32 {
        self.cobs_errors
            .wrapping_add(self.too_short)
            .wrapping_add(self.oversize)
    }

    /// Every refused frame except CRC errors: COBS, short, oversize and unparsable ones.
    pub fn malformed_total(&self) -> u32 {
        self.framing_errors().wrapping_add(self.malformed)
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
    ///
    /// Inlined: a data byte only stores itself; the end of a frame is handled out of line.
    #[inline]
    pub fn push(&mut self, byte: u8) -> Option<Result<RawFrame<'_>, FrameError>> {
        if self.take_data(byte) {
            return None;
        }
        self.end_frame()
    }

    /// Counts `byte` and, unless it is the sync byte, stores it (or notes the overflow);
    /// returns whether it was a data byte.
    #[inline(always)]
    fn take_data(&mut self, byte: u8) -> bool {
        self.stats.bytes = self.stats.bytes.wrapping_add(1);
        if byte == SYNC {
            return false;
        }
        if !self.overflow {
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = byte;
                    self.len += 1;
                }
                None => self.overflow = true,
            }
        }
        true
    }

    /// The sync byte: the frame so far, or why it was refused (`None` if empty).
    fn end_frame(&mut self) -> Option<Result<RawFrame<'_>, FrameError>> {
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
        let n = match cobs_decode_in_place(encoded) {
            Some(n) => n,
            None => {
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
        if crc32(body) != u32::from_le_bytes(crc) {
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
    #[inline]
    pub fn push_msg<M: DeserializeOwned>(
        &mut self,
        byte: u8,
    ) -> Option<Result<(u16, M), FrameError>> {
        if self.take_data(byte) {
            return None;
        }
        self.end_msg()
    }

    /// [`Self::push_msg`] at a sync byte.
    fn end_msg<M: DeserializeOwned>(&mut self) -> Option<Result<(u16, M), FrameError>> {
        let result = match self.end_frame()? {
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    /// The frame encoder's COBS agrees byte for byte with the `cobs` crate's, on empty input,
    /// zeros, runs around the 254-byte block length and pseudo-random frames.
    #[test]
    fn cobs_encode_matches_the_cobs_crate() {
        let mut inputs: std::vec::Vec<std::vec::Vec<u8>> = vec![vec![], vec![0], vec![0, 0]];
        for n in [1, 253, 254, 255, 256, 507, 508, 509] {
            inputs.push(vec![7; n]);
            let mut v = vec![7; n];
            v.push(0);
            inputs.push(v);
            let mut v = vec![0];
            v.extend(std::iter::repeat_n(9u8, n));
            inputs.push(v);
        }
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for len in 0..MAX_RAW_FRAME {
            let v = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    // Zeros about one byte in eight, and long zero-free stretches.
                    if x.is_multiple_of(8) && len % 3 != 0 {
                        0
                    } else {
                        (x >> 8) as u8 | 1
                    }
                })
                .collect();
            inputs.push(v);
        }
        for src in &inputs {
            let mut ours = [0xAAu8; MAX_ENCODED + 8];
            let mut theirs = [0xAAu8; MAX_ENCODED + 8];
            let n = cobs_encode(src, &mut ours).unwrap();
            let m = cobs::try_encode(src, &mut theirs).unwrap();
            assert_eq!(n, m, "length of {} bytes", src.len());
            assert_eq!(ours[..n], theirs[..m], "{src:?}");
            // And back: the decoder agrees with the crate's.
            let mut a = ours[..n].to_vec();
            assert_eq!(cobs_decode_in_place(&mut a), Some(src.len()));
            assert_eq!(&a[..src.len()], &src[..]);
            // Too short a buffer is refused, never a panic.
            if n > 0 {
                assert_eq!(cobs_encode(src, &mut ours[..n - 1]), None);
            }
        }
    }

    /// On any zero-free input, valid or not, the decoder gives what the `cobs` crate's does
    /// (an error where it errs or leaves bytes unparsed).
    #[test]
    fn cobs_decode_matches_the_cobs_crate() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for len in 1..600 {
            for _ in 0..4 {
                let src: std::vec::Vec<u8> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        // Small codes often (short blocks, overruns), any byte but zero.
                        if x.is_multiple_of(4) {
                            (x >> 8) as u8 % 12 + 1
                        } else {
                            (x >> 8) as u8 | 1
                        }
                    })
                    .collect();
                let mut ours = src.clone();
                let mut theirs = src.clone();
                let expected = match cobs::decode_in_place_report(&mut theirs) {
                    Ok(r) if r.parsed_size() == len => Some(r.frame_size()),
                    _ => None,
                };
                let got = cobs_decode_in_place(&mut ours);
                assert_eq!(got, expected, "{src:?}");
                if let Some(n) = got {
                    assert_eq!(ours[..n], theirs[..n]);
                }
            }
        }
    }
}
