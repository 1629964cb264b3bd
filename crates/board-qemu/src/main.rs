//! The zeroslack board image for QEMU's MPS2 boards: the `zeroslack-firmware` loop with the
//! host link on UART0 and the motors (and the tick clock) on a semihosting motor port,
//! processor-in-the-loop against `firmware-sim --pil DIR`, which steps the plant one tick per
//! exchange (QEMU runs in `DIR`, where the port's files are).
//!
//! Build: `cargo build --release` (Cortex-M4F, mps2-an386) or with
//! `RUSTFLAGS="-C target-cpu=cortex-m7 -C link-arg=-Tlink.x"` (Cortex-M7, mps2-an500; that
//! image uses the double-precision FPU and faults on the M4F). `scripts/board-qemu.sh` builds
//! both, runs them and prints their figures.
#![no_std]
#![no_main]

mod hostfile;
mod measure;
mod pil;
mod uart;

use core::mem::MaybeUninit;
use core::panic::PanicInfo;
use core::sync::atomic::{AtomicBool, Ordering};
use cortex_m_rt::entry;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::BoardState;
use zeroslack_firmware::{Firmware, FirmwareConfig};

use pil::{PilClock, PilMotors};
use uart::{UART0, Uart};

/// UART polls between two polls of the motor port: a semihosting call costs far more than a
/// register read, and between the reads QEMU's main loop delivers the next byte.
const UART_POLLS_PER_SAMPLE_POLL: u32 = 64;

#[entry]
fn main() -> ! {
    measure::paint_stack();
    let mut timer = measure::TickTimer::start();
    #[cfg(feature = "measure")]
    {
        measure::profile_load_calibration();
        // The profile's own stack is no part of the board's.
        measure::paint_stack();
    }
    let mut host = Uart::new(UART0);
    let mut motors = PilMotors::open();
    let Some(firmware) = firmware_in_static() else {
        host.write_all(b"board-qemu: the default calibration was refused\n\0");
        loop {
            cortex_m::asm::wfi();
        }
    };
    let mut states = measure::StateLog::new();
    // The loop's own high-water mark from here, boot's kept apart.
    timer.boot_stack_bytes = measure::stack_high_water_bytes();
    measure::paint_stack();
    loop {
        // While the plant steps, the host's bytes go into the UART's ring.
        while !motors.poll_sample() {
            for _ in 0..UART_POLLS_PER_SAMPLE_POLL {
                host.poll_rx();
            }
        }
        let clock = PilClock {
            tick: motors.tick(),
        };
        timer.begin();
        firmware.tick_marked(&mut motors, &clock, &mut host, &mut |part| timer.part(part));
        timer.end(
            clock.tick,
            firmware.state() == BoardState::Tracking,
            (host.dropped + host.overruns, firmware.tx_dropped()),
        );
        states.observe(
            clock.tick,
            firmware.state(),
            firmware.board_config().watchdog_ms,
        );
    }
}

/// The firmware, built once in a `static` rather than on `main`'s stack (its state, the
/// setpoint queue and the transmit buffer among it, is most of the board's RAM); `None` when
/// the default calibration is refused, or on a second call. Not inlined, so that what is
/// built on the stack before it is written to the static stays out of `main`'s frame.
#[inline(never)]
fn firmware_in_static() -> Option<&'static mut Firmware<4>> {
    static mut FIRMWARE: MaybeUninit<Firmware<4>> = MaybeUninit::uninit();
    static TAKEN: AtomicBool = AtomicBool::new(false);
    if TAKEN.swap(true, Ordering::AcqRel) {
        return None;
    }
    // SAFETY: `TAKEN` lets this run once, so this is the only reference to `FIRMWARE`.
    let slot = unsafe { &mut *core::ptr::addr_of_mut!(FIRMWARE) };
    match Firmware::<4>::new(CatheterParams::default(), FirmwareConfig::default()) {
        Ok(firmware) => Some(slot.write(firmware)),
        Err(_) => None,
    }
}

/// A panic puts the motors in their safe state (drivers disabled) and says so on the host link
/// (a line the host's frame decoder counts as a bad frame and skips).
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    let mut motors = PilMotors::open();
    motors.disable_now();
    Uart::new(UART0).write_all(b"\0board-qemu: panic, motors disabled\n\0");
    loop {
        cortex_m::asm::wfi();
    }
}
