//! The board's telemetry frame, encoded without serde: the stream's hot path.
//!
//! The board sends one [`Telemetry`] per tick (1 kHz by default). [`encode_telemetry_frame`]
//! writes exactly the bytes [`encode_frame`](super::encode_frame) writes for
//! `BoardMsg::Telemetry(t)` (checked in the tests for every board state and random values),
//! but puts the payload down directly in postcard's format instead of through serde's
//! per-field calls, which cost more than the CRC and the COBS step together:
//!
//! ```text
//! varint(4)                      BoardMsg variant: Telemetry
//! varint(tick)                   u32, LEB128
//! f32 f32 | f32 f32              desired_rad, commanded_rad (arrays: no length)
//! 4 x (varint(len) len x f32)    motor_setpoint_m, motor_pos_m, motor_force_n, tension_n
//! varint(state)                  BoardState variant
//! ```
//!
//! `f32` are their IEEE bits, little-endian; varints are LEB128 (7 bits a byte, low first).

use super::frame::{EncodeError, encode_frame_with};
use super::messages::{BoardState, PerTendon, Telemetry};

/// `BoardMsg::Telemetry`'s variant index (declaration order; tested against postcard).
const TELEMETRY_VARIANT: u32 = 4;

/// Frames `BoardMsg::Telemetry(*t)` with sequence number `seq` into `out`, byte for byte as
/// [`super::encode_frame`] does; returns the frame (a prefix of `out`, sync byte last).
pub fn encode_telemetry_frame<'o>(
    seq: u16,
    t: &Telemetry,
    out: &'o mut [u8],
) -> Result<&'o [u8], EncodeError> {
    encode_frame_with(seq, out, |body| {
        let mut w = Writer { buf: body, len: 0 };
        w.varint(TELEMETRY_VARIANT);
        w.varint(t.tick);
        for v in t.desired_rad.iter().chain(t.commanded_rad.iter()) {
            w.f32(*v);
        }
        for values in [
            &t.motor_setpoint_m,
            &t.motor_pos_m,
            &t.motor_force_n,
            &t.tension_n,
        ] {
            w.seq(values);
        }
        w.varint(state_index(t.state));
        w.finish()
    })
}

/// The serde variant index of `state` (its declaration order).
fn state_index(state: BoardState) -> u32 {
    state as u32
}

/// A bounded cursor: writes past the end are dropped and reported by [`Writer::finish`].
struct Writer<'a> {
    buf: &'a mut [u8],
    /// Bytes written, or `usize::MAX` once one did not fit.
    len: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        let end = self.len.saturating_add(bytes.len());
        match self.buf.get_mut(self.len..end) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.len = end;
            }
            None => self.len = usize::MAX,
        }
    }

    fn byte(&mut self, b: u8) {
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = b;
                self.len += 1;
            }
            None => self.len = usize::MAX,
        }
    }

    fn varint(&mut self, mut v: u32) {
        while v >= 0x80 {
            self.byte((v as u8) | 0x80);
            v >>= 7;
        }
        self.byte(v as u8);
    }

    fn f32(&mut self, v: f32) {
        self.put(&v.to_le_bytes());
    }

    fn seq(&mut self, values: &PerTendon<f32>) {
        // A PerTendon holds at most MAX_TENDONS (8) values: its length fits one byte.
        self.varint(values.len() as u32);
        for v in values {
            self.f32(*v);
        }
    }

    fn finish(&self) -> Result<usize, EncodeError> {
        if self.len == usize::MAX {
            Err(EncodeError::PayloadTooLarge)
        } else {
            Ok(self.len)
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use crate::protocol::frame::MAX_FRAME;
    use crate::protocol::messages::BoardMsg;
    use crate::protocol::{MAX_PAYLOAD, encode_frame};

    fn telemetry(seed: u32, state: BoardState, tendons: usize) -> Telemetry {
        // Values that exercise every byte pattern: zeros (COBS), large ticks (5-byte varint),
        // negative, tiny and non-finite floats.
        let f = |i: u32| {
            let x = seed
                .wrapping_mul(2_654_435_761)
                .wrapping_add(i.wrapping_mul(40_503));
            match x % 7 {
                0 => 0.0,
                1 => f32::from_bits(x),
                2 => -1.0e-3 * (x % 1000) as f32,
                3 => f32::NAN,
                _ => (x % 100_000) as f32 * 1e-4,
            }
        };
        let per = |k: u32| (0..tendons as u32).map(|i| f(k * 10 + i)).collect();
        Telemetry {
            tick: seed.wrapping_mul(0x9E37_79B9),
            desired_rad: [f(1), f(2)],
            commanded_rad: [f(3), f(4)],
            motor_setpoint_m: per(1),
            motor_pos_m: per(2),
            motor_force_n: per(3),
            tension_n: per(4),
            state,
        }
    }

    #[test]
    fn frames_match_the_serde_encoding_byte_for_byte() {
        let mut seed = 0u32;
        for state in BoardState::ALL {
            for tendons in [0, 1, 3, 4, 8] {
                for _ in 0..200 {
                    seed = seed.wrapping_add(1);
                    let t = telemetry(seed, state, tendons);
                    let mut a = [0u8; MAX_FRAME];
                    let mut b = [0u8; MAX_FRAME];
                    let want = encode_frame(seed as u16, &BoardMsg::Telemetry(t.clone()), &mut a);
                    let got = encode_telemetry_frame(seed as u16, &t, &mut b);
                    assert_eq!(got, want, "{t:?}");
                }
            }
        }
    }

    #[test]
    fn a_short_buffer_is_an_error() {
        let t = telemetry(7, BoardState::Tracking, 4);
        let mut small = [0u8; 20];
        assert_eq!(
            encode_telemetry_frame(1, &t, &mut small),
            Err(EncodeError::BufferTooSmall)
        );
        let mut body = [0u8; 10];
        let mut w = Writer {
            buf: &mut body,
            len: 0,
        };
        w.seq(&t.tension_n);
        assert_eq!(w.finish(), Err(EncodeError::PayloadTooLarge));
    }

    // The largest telemetry payload (8 tendons, a 5-byte tick) fits one frame.
    const _: () = assert!(MAX_PAYLOAD > 1 + 5 + 16 + 4 * (1 + 4 * 8) + 1);
}
