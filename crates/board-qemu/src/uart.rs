//! The CMSDK APB UART of QEMU's MPS2 boards (UART0 at 0x4000_4000 on mps2-an386 and
//! mps2-an500): one data register and a one-byte buffer each way, and a receive ring in RAM
//! that [`Uart::poll_rx`] fills while the board waits for its next tick (what a real board's
//! receive interrupt or DMA would do).

use core::ptr::{read_volatile, write_volatile};
use zeroslack_firmware::hal::Link;

const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;

/// UART0: the host link.
pub const UART0: usize = 0x4000_4000;
/// Bytes the receive ring holds: 1.5 s of a 921,600-baud line's worth of the host's sparse
/// stream (about 650 B/s), and more than a tick's longest frame.
const RX_RING: usize = 1024;

/// One CMSDK UART at its base address.
pub struct Uart {
    base: usize,
    /// Received bytes not yet read, `ring[head..head + len]` (wrapping).
    ring: [u8; RX_RING],
    head: usize,
    len: usize,
    /// Bytes received while the ring was full (lost).
    pub dropped: u32,
    /// Bytes the UART itself lost: one arrived while its buffer held another (overrun).
    pub overruns: u32,
}

impl Uart {
    /// Enables transmitter and receiver of the UART at `base` (such as [`UART0`]).
    pub fn new(base: usize) -> Self {
        let u = Self {
            base,
            ring: [0; RX_RING],
            head: 0,
            len: 0,
            dropped: 0,
            overruns: 0,
        };
        // The divider only matters to a real UART (25 MHz / 27 ~ 921,600 baud); QEMU needs >= 16.
        u.write_reg(BAUDDIV, 27);
        u.write_reg(CTRL, CTRL_TX_EN | CTRL_RX_EN);
        u
    }

    fn reg(&self, off: usize) -> *mut u32 {
        (self.base + off) as *mut u32
    }

    fn read_reg(&self, off: usize) -> u32 {
        // SAFETY: `base` is one of the board's UARTs; its registers are 32-bit and aligned.
        unsafe { read_volatile(self.reg(off)) }
    }

    fn write_reg(&self, off: usize, v: u32) {
        // SAFETY: as in `read_reg`.
        unsafe { write_volatile(self.reg(off), v) }
    }

    /// The byte waiting in the receive buffer, if any.
    pub fn try_read(&mut self) -> Option<u8> {
        let state = self.read_reg(STATE);
        if state & STATE_RX_OVERRUN != 0 {
            // Write one to clear.
            self.write_reg(STATE, STATE_RX_OVERRUN);
            self.overruns = self.overruns.wrapping_add(1);
        }
        if state & STATE_RX_FULL != 0 {
            Some(self.read_reg(DATA) as u8)
        } else {
            None
        }
    }

    /// Moves the byte waiting in the receive buffer, if any, into the ring (dropped when the
    /// ring is full: the frame's CRC fails and the host sends it again); returns whether there
    /// was one.
    pub fn poll_rx(&mut self) -> bool {
        let Some(b) = self.try_read() else {
            return false;
        };
        if self.len < RX_RING
            && let Some(slot) = self.ring.get_mut((self.head + self.len) % RX_RING)
        {
            *slot = b;
            self.len += 1;
        } else {
            self.dropped = self.dropped.wrapping_add(1);
        }
        true
    }

    /// Sends `b` when the transmit buffer has room; returns whether it did.
    pub fn try_write(&self, b: u8) -> bool {
        if self.read_reg(STATE) & STATE_TX_FULL != 0 {
            return false;
        }
        self.write_reg(DATA, u32::from(b));
        true
    }

    /// Sends every byte of `bytes`, waiting for the transmitter.
    pub fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            while !self.try_write(b) {}
        }
    }
}

impl Link for Uart {
    /// The ring's bytes first, then what waits in the receive buffer.
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        for slot in buf.iter_mut() {
            let byte = if self.len > 0 {
                let b = self.ring.get(self.head).copied().unwrap_or_default();
                self.head = (self.head + 1) % RX_RING;
                self.len -= 1;
                Some(b)
            } else {
                self.try_read()
            };
            match byte {
                Some(b) => {
                    *slot = b;
                    n += 1;
                }
                None => break,
            }
        }
        n
    }

    fn write(&mut self, bytes: &[u8]) -> usize {
        // QEMU's transmitter empties at once; a real one would want a DMA or an interrupt-fed
        // ring here.
        self.write_all(bytes);
        bytes.len()
    }
}
