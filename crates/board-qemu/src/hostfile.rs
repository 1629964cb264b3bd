//! Files of the machine running QEMU, through Arm semihosting (`SYS_OPEN`, `SYS_READ`,
//! `SYS_WRITE`; QEMU runs with `-semihosting-config enable=on,target=native`): the
//! processor-in-the-loop motor port.
//!
//! The motor port is a pair of files rather than a UART because QEMU's model of the
//! CMSDK UART holds one received byte and does not ask its character backend for the next one
//! when the guest reads it; the next byte waits for QEMU's main loop to wake for another
//! reason, about 0.75 ms per byte (measured: 16 lockstep ticks per second with ~80-byte
//! samples, with and without `-icount`). A semihosting call moves a whole frame at once.

use cortex_m_semihosting::{nr, syscall};

/// An open file of the host.
pub struct HostFile {
    handle: usize,
}

impl HostFile {
    /// Opens `path` (a NUL-terminated name, relative to QEMU's working directory) for reading,
    /// retrying until it exists.
    pub fn open_read(path: &'static [u8]) -> Self {
        Self::open(path, nr::open::R_BINARY)
    }

    /// Opens `path` (as in [`Self::open_read`]) for writing, retrying until it can.
    pub fn open_write(path: &'static [u8]) -> Self {
        Self::open(path, nr::open::W_TRUNC_BINARY)
    }

    fn open(path: &'static [u8], mode: usize) -> Self {
        let len = path.len().saturating_sub(1);
        loop {
            // SAFETY: SYS_OPEN reads `len` bytes of the NUL-terminated name at `path`.
            let handle = unsafe { syscall!(OPEN, path.as_ptr(), mode, len) } as isize;
            if handle >= 0 {
                return Self {
                    handle: handle as usize,
                };
            }
        }
    }

    /// Reads what is waiting into `buf`; returns the number of bytes read (0 at the end of a
    /// regular file, at once; a pipe's read waits for a byte, holding QEMU's global lock).
    pub fn read(&self, buf: &mut [u8]) -> usize {
        // SAFETY: SYS_READ writes at most `buf.len()` bytes into `buf`; it returns the number of
        // bytes it did not read.
        let left = unsafe { syscall!(READ, self.handle, buf.as_mut_ptr(), buf.len()) };
        buf.len().saturating_sub(left)
    }

    /// Writes every byte of `bytes` (stops early only if the host refuses the write).
    pub fn write_all(&self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            // SAFETY: SYS_WRITE reads `bytes.len()` bytes at `bytes`; it returns the number of
            // bytes it did not write.
            let left = unsafe { syscall!(WRITE, self.handle, bytes.as_ptr(), bytes.len()) };
            let done = bytes.len().saturating_sub(left);
            if done == 0 {
                return;
            }
            bytes = bytes.get(done..).unwrap_or_default();
        }
    }
}
