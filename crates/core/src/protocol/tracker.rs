//! The EM tracker's wire format: one [`TrackerSample`] per frame, in the board protocol's
//! framing ([`super::frame`]),
//!
//! ```text
//! COBS( seq:u16 LE | postcard(TrackerSample) | crc32:u32 LE ) 0x00
//! ```
//!
//! where the frame's `seq` is the low 16 bits of the sample's own 64-bit [`TrackerSample::seq`]
//! (a frame whose two disagree is refused). The tracker is a device of its own, beside the
//! board: its stream is never mixed with the board's, and it is one-way (no acks, no
//! retransmission). The receiver, [`TrackerDecoder`], resynchronises at every sync byte as the
//! board's decoder does, refuses a frame with a bad CRC, a payload that is not exactly one
//! sample, or a sample that fails [`TrackerSample::check`], and counts every refusal and every
//! sample lost in a gap of the sequence numbers ([`TrackerStats`]); nothing is ever defaulted.

use core::fmt;

use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use super::frame::{EncodeError, FrameDecoder, FrameError, FrameStats, encode_frame};

/// Largest tracker frame on the wire, sync byte included (bytes): a 10-byte varint sequence
/// number, eight `f64`, the frame's sequence number and CRC, COBS overhead and the sync byte.
pub const TRACKER_FRAME_MAX: usize = 96;

/// How far the norm of a sample's quaternion may be from 1 (relative): a tracker reports unit
/// quaternions to its output precision; anything further off is a corrupted sample.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// One measurement of the EM tracker at the catheter's tip.
///
/// Positions are in the frame at the base of the bending section (z along the straight
/// section), the frame of [`crate::geometry::tip_pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct TrackerSample {
    /// Sample number since the tracker started (0, 1, ...); a gap means samples were lost.
    pub seq: u64,
    /// Time of the sample on the board's clock (s): board tick = `time_s * tick_hz`.
    pub time_s: f64,
    /// Measured tip position `[x, y, z]` (m).
    pub position_m: [f64; 3],
    /// Measured tip orientation, unit quaternion `[w, x, y, z]`.
    pub quaternion: [f64; 4],
}

/// Why a decoded sample is not a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleError {
    /// A field holds NaN or an infinity.
    NotFinite {
        /// The field's name.
        field: &'static str,
    },
    /// The quaternion's norm is further than [`QUATERNION_NORM_TOLERANCE`] from 1.
    NotUnitQuaternion,
}

impl fmt::Display for SampleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotFinite { field } => write!(f, "`{field}` is not finite"),
            Self::NotUnitQuaternion => f.write_str("`quaternion` is not a unit quaternion"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for SampleError {}

impl TrackerSample {
    /// The measured tip direction: the sensor's z axis rotated by the quaternion,
    /// `R(q) e_z = [2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)]`.
    pub fn direction(&self) -> [f64; 3] {
        let [w, x, y, z] = self.quaternion;
        [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ]
    }

    /// Checks that the sample is a measurement: every number finite, the quaternion of unit
    /// norm (to [`QUATERNION_NORM_TOLERANCE`]).
    pub fn check(&self) -> Result<(), SampleError> {
        let finite = |field, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(SampleError::NotFinite { field })
            }
        };
        finite("time_s", &[self.time_s])?;
        finite("position_m", &self.position_m)?;
        finite("quaternion", &self.quaternion)?;
        let norm2: f64 = self.quaternion.iter().map(|v| v * v).sum();
        if (libm::sqrt(norm2) - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
            Ok(())
        } else {
            Err(SampleError::NotUnitQuaternion)
        }
    }
}

/// Frames `sample` into `out` (a [`TRACKER_FRAME_MAX`] buffer always suffices); returns the
/// frame's bytes, a prefix of `out` ending with the sync byte.
pub fn encode_tracker_frame<'o>(
    sample: &TrackerSample,
    out: &'o mut [u8],
) -> Result<&'o [u8], EncodeError> {
    encode_frame(sample.seq as u16, sample, out)
}

/// Why a tracker frame gave no sample. Every refusal is counted in [`TrackerStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerError {
    /// The frame itself was refused (bad CRC, bad COBS, too short or too long), or its
    /// payload is not exactly one sample.
    Frame(FrameError),
    /// The frame's sequence number is not the low 16 bits of the sample's.
    SeqMismatch {
        /// The frame's sequence number.
        frame_seq: u16,
        /// The sample's.
        sample_seq: u64,
    },
    /// The sample fails [`TrackerSample::check`].
    Invalid {
        /// The sample's sequence number.
        seq: u64,
        /// What is wrong with it.
        error: SampleError,
    },
    /// The sample's sequence number is not after the last accepted one (a duplicate, a
    /// reordered sample or a tracker that restarted).
    Stale {
        /// The sample's sequence number.
        seq: u64,
        /// The last accepted one.
        last: u64,
    },
}

impl fmt::Display for TrackerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Frame(FrameError::Malformed { seq }) => {
                write!(f, "frame {seq}: payload is not a tracker sample")
            }
            Self::Frame(e) => write!(f, "{e}"),
            Self::SeqMismatch {
                frame_seq,
                sample_seq,
            } => write!(f, "frame {frame_seq} carries sample {sample_seq}"),
            Self::Invalid { seq, error } => write!(f, "sample {seq}: {error}"),
            Self::Stale { seq, last } => {
                write!(f, "sample {seq} is not after the last one ({last})")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TrackerError {}

/// What a [`TrackerDecoder`] has seen (wrapping counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerStats {
    /// The framing's counters (bytes, good frames, CRC, COBS, short, oversize, unparsable).
    pub frames: FrameStats,
    /// Samples accepted.
    pub samples: u64,
    /// Samples never received: the sum of the gaps in the accepted sequence numbers.
    pub lost: u64,
    /// Frames with a good CRC refused as [`TrackerError::SeqMismatch`] or
    /// [`TrackerError::Invalid`].
    pub invalid: u64,
    /// Samples refused as [`TrackerError::Stale`].
    pub stale: u64,
}

impl TrackerStats {
    /// Every frame refused, for any reason.
    pub fn refused(&self) -> u64 {
        u64::from(self.frames.bad_total())
            .wrapping_add(self.invalid)
            .wrapping_add(self.stale)
    }
}

/// The receiving end of a tracker link: bytes in, checked samples out. No heap, never panics.
#[derive(Debug, Clone, Default)]
pub struct TrackerDecoder {
    frames: FrameDecoder,
    last_seq: Option<u64>,
    stats: TrackerStats,
}

impl TrackerDecoder {
    /// A decoder that has seen nothing.
    pub const fn new() -> Self {
        Self {
            frames: FrameDecoder::new(),
            last_seq: None,
            stats: TrackerStats {
                frames: FrameStats {
                    bytes: 0,
                    frames_ok: 0,
                    crc_errors: 0,
                    cobs_errors: 0,
                    too_short: 0,
                    oversize: 0,
                    malformed: 0,
                },
                samples: 0,
                lost: 0,
                invalid: 0,
                stale: 0,
            },
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> TrackerStats {
        TrackerStats {
            frames: *self.frames.stats(),
            ..self.stats
        }
    }

    /// Takes one byte; at the end of a frame, the sample it carries or why it was refused.
    pub fn push(&mut self, byte: u8) -> Option<Result<TrackerSample, TrackerError>> {
        let decoded = self.frames.push_msg::<TrackerSample>(byte)?;
        Some(self.accept(decoded))
    }

    /// Calls `each` with every sample (or refusal) that ends within `bytes`, in order; a
    /// partial frame at the end stays buffered for the next call.
    pub fn feed(
        &mut self,
        bytes: &[u8],
        mut each: impl FnMut(Result<TrackerSample, TrackerError>),
    ) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                each(r);
            }
        }
    }

    fn accept(
        &mut self,
        decoded: Result<(u16, TrackerSample), FrameError>,
    ) -> Result<TrackerSample, TrackerError> {
        let (frame_seq, sample) = decoded.map_err(TrackerError::Frame)?;
        if frame_seq != sample.seq as u16 {
            self.stats.invalid = self.stats.invalid.wrapping_add(1);
            return Err(TrackerError::SeqMismatch {
                frame_seq,
                sample_seq: sample.seq,
            });
        }
        if let Err(error) = sample.check() {
            self.stats.invalid = self.stats.invalid.wrapping_add(1);
            return Err(TrackerError::Invalid {
                seq: sample.seq,
                error,
            });
        }
        let expected = match self.last_seq {
            Some(last) if sample.seq <= last => {
                self.stats.stale = self.stats.stale.wrapping_add(1);
                return Err(TrackerError::Stale {
                    seq: sample.seq,
                    last,
                });
            }
            Some(last) => last + 1,
            None => 0,
        };
        // The first sample may come after the tracker has been running: no loss before it.
        if self.last_seq.is_some() {
            self.stats.lost = self.stats.lost.wrapping_add(sample.seq - expected);
        }
        self.last_seq = Some(sample.seq);
        self.stats.samples = self.stats.samples.wrapping_add(1);
        Ok(sample)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn sample(seq: u64) -> TrackerSample {
        let h = 0.1 * seq as f64;
        TrackerSample {
            seq,
            time_s: 0.025 * seq as f64,
            position_m: [1e-3 * h, -2e-3, 0.06],
            quaternion: [libm::cos(h), 0.0, libm::sin(h), 0.0],
        }
    }

    fn frame(s: &TrackerSample) -> std::vec::Vec<u8> {
        let mut buf = [0u8; TRACKER_FRAME_MAX];
        encode_tracker_frame(s, &mut buf).unwrap().to_vec()
    }

    fn decode_all(
        d: &mut TrackerDecoder,
        bytes: &[u8],
    ) -> std::vec::Vec<Result<TrackerSample, TrackerError>> {
        let mut out = std::vec::Vec::new();
        d.feed(bytes, |r| out.push(r));
        out
    }

    #[test]
    fn samples_round_trip_bit_for_bit_and_fit_the_bound() {
        let mut d = TrackerDecoder::new();
        let mut extreme = sample(u64::MAX - 1);
        extreme.position_m = [f64::MAX, f64::MIN_POSITIVE, -0.0];
        for s in [sample(0), sample(1), sample(70_000), extreme] {
            let bytes = frame(&s);
            assert!(bytes.len() <= TRACKER_FRAME_MAX);
            assert_eq!(decode_all(&mut d, &bytes), vec![Ok(s)]);
        }
        assert_eq!(d.stats().samples, 4);
    }

    #[test]
    fn a_flipped_bit_is_refused_and_the_next_sample_arrives() {
        let mut d = TrackerDecoder::new();
        let mut bytes = frame(&sample(0));
        let good = frame(&sample(1));
        for bit in 0..8 * (bytes.len() - 1) {
            let mut bad = bytes.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            for r in decode_all(&mut d, &bad) {
                assert!(r.is_err(), "bit {bit} accepted: {r:?}");
            }
        }
        assert_eq!(d.stats().samples, 0);
        assert!(d.stats().refused() > 0);
        bytes.extend_from_slice(&good);
        let got = decode_all(&mut d, &bytes);
        assert_eq!(got, vec![Ok(sample(0)), Ok(sample(1))]);
    }

    #[test]
    fn gaps_duplicates_and_bad_values_are_counted_never_defaulted() {
        let mut d = TrackerDecoder::new();
        let mut nan = sample(6);
        nan.position_m[1] = f64::NAN;
        let mut skew = sample(7);
        skew.quaternion = [0.9, 0.0, 0.0, 0.0];
        let mut wire = std::vec::Vec::new();
        for s in [
            sample(3),
            sample(4),
            sample(8),
            sample(8),
            sample(5),
            nan,
            skew,
            sample(9),
        ] {
            wire.extend(frame(&s));
        }
        let got = decode_all(&mut d, &wire);
        assert_eq!(got[0], Ok(sample(3)));
        assert_eq!(got[2], Ok(sample(8)));
        assert_eq!(got[3], Err(TrackerError::Stale { seq: 8, last: 8 }));
        assert_eq!(got[4], Err(TrackerError::Stale { seq: 5, last: 8 }));
        assert_eq!(
            got[5],
            Err(TrackerError::Invalid {
                seq: 6,
                error: SampleError::NotFinite {
                    field: "position_m"
                }
            })
        );
        assert_eq!(
            got[6],
            Err(TrackerError::Invalid {
                seq: 7,
                error: SampleError::NotUnitQuaternion
            })
        );
        assert_eq!(got[7], Ok(sample(9)));
        let st = d.stats();
        assert_eq!((st.samples, st.lost, st.stale, st.invalid), (4, 3, 2, 2));
    }

    proptest::proptest! {
        /// Any bytes, valid frames among them: no panic, every accepted sample is a checked
        /// measurement with a sequence number after the last one, and every sync byte that
        /// ends a non-empty frame is accounted for.
        #[test]
        fn any_bytes_give_only_checked_samples(
            chunks in proptest::collection::vec(
                proptest::prop_oneof![
                    proptest::collection::vec(proptest::num::u8::ANY, 0..120),
                    proptest::strategy::Strategy::prop_map((0u64..50, -1.0f64..1.0), |(seq, h)| {
                        let mut s = sample(seq);
                        s.quaternion = [libm::cos(h), libm::sin(h), 0.0, 0.0];
                        frame(&s)
                    }),
                ],
                0..40,
            )
        ) {
            let mut d = TrackerDecoder::new();
            let mut results = std::vec::Vec::new();
            for c in &chunks {
                d.feed(c, |r| results.push(r));
            }
            let mut last: Option<u64> = None;
            for s in results.iter().flatten() {
                proptest::prop_assert!(s.check().is_ok());
                proptest::prop_assert!(last.is_none_or(|l| s.seq > l));
                last = Some(s.seq);
            }
            let st = d.stats();
            proptest::prop_assert_eq!(st.samples + st.refused(), results.len() as u64);
        }
    }

    #[test]
    fn a_board_message_or_a_truncated_sample_is_not_a_sample() {
        let mut d = TrackerDecoder::new();
        let mut buf = [0u8; 64];
        let short = encode_frame(3, &(3u64, 0.5f64), &mut buf).unwrap().to_vec();
        assert_eq!(
            decode_all(&mut d, &short),
            vec![Err(TrackerError::Frame(FrameError::Malformed { seq: 3 }))]
        );
        let mut wrong_seq = [0u8; TRACKER_FRAME_MAX];
        let w = encode_frame(9, &sample(4), &mut wrong_seq)
            .unwrap()
            .to_vec();
        assert_eq!(
            decode_all(&mut d, &w),
            vec![Err(TrackerError::SeqMismatch {
                frame_seq: 9,
                sample_seq: 4
            })]
        );
        assert_eq!(d.stats().frames.malformed, 1);
        assert_eq!(d.stats().invalid, 1);
    }
}
