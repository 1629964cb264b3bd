//! What the board measures of itself: instructions per tick (SysTick under QEMU's
//! `-icount shift=0`: the virtual clock advances 1 ns per instruction and SysTick counts at
//! 25 MHz, so one count is 40 instructions) and the stack's high-water mark (the stack is
//! painted at boot; the deepest word no longer holding the paint is the high-water mark).
//!
//! With the `measure` feature the figures are printed over semihosting every 1000 ticks, and
//! each change of the board's state or motion watchdog as it happens (a bench's view of the
//! board, for the end-to-end test that watches it hold after its host dies).

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use zeroslack_core::protocol::BoardState;
use zeroslack_firmware::TickPart;

/// Instructions per SysTick count under `-icount shift=0` on the MPS2 boards (1 GHz / 25 MHz).
pub const INSTRUCTIONS_PER_COUNT: u32 = 40;
const PAINT: u32 = 0x5A5A_5A5A;
/// Words below the stack pointer at boot that painting leaves alone (painting's own frame).
const PAINT_MARGIN_WORDS: usize = 64;

unsafe extern "C" {
    static mut __sheap: u32;
    static _stack_start: u32;
}

fn stack_bottom() -> *mut u32 {
    // SAFETY: only the address of the linker's symbol is taken.
    core::ptr::addr_of_mut!(__sheap)
}

fn stack_top() -> *const u32 {
    // SAFETY: as above.
    core::ptr::addr_of!(_stack_start)
}

/// Fills the free stack (from the end of the static data to just below the present frame)
/// with the paint.
pub fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize as *mut u32;
    let mut p = stack_bottom();
    let end = sp.wrapping_sub(PAINT_MARGIN_WORDS);
    while p < end {
        // SAFETY: [__sheap, sp - margin) is the unused part of the stack, word-aligned.
        unsafe { core::ptr::write_volatile(p, PAINT) };
        p = p.wrapping_add(1);
    }
}

/// Bytes of stack used at most since boot.
pub fn stack_high_water_bytes() -> usize {
    let mut p = stack_bottom() as *const u32;
    let top = stack_top();
    // SAFETY: reads words of the painted region, below the stack's top.
    while p < top && unsafe { core::ptr::read_volatile(p) } == PAINT {
        p = p.wrapping_add(1);
    }
    top as usize - p as usize
}

/// Parts of a tick timed ([`TickPart::ALL`]).
const PARTS: usize = TickPart::ALL.len();

/// Times each tick and its parts with SysTick running free (a 24-bit down counter at the
/// core clock).
pub struct TickTimer {
    syst: SYST,
    start: u32,
    /// SysTick at the end of the last part marked.
    mark: u32,
    /// Instructions of each part of the present tick.
    parts: [u32; PARTS],
    /// Ticks timed.
    pub count: u64,
    /// Sum of the instructions of the ticks timed.
    pub sum: u64,
    /// Most instructions of one tick, and its tick number.
    pub worst: (u32, u32),
    /// The worst tick's parts.
    pub worst_parts: [u32; PARTS],
    /// Most instructions of each part in any tick.
    pub part_worst: [u32; PARTS],
    /// The worst tick while tracking (a stream's batches arriving), its tick and parts.
    pub worst_tracking: (u32, u32, [u32; PARTS]),
    /// The stack's high-water mark (bytes) over boot, before the loop (whose own the stack
    /// is painted again for).
    pub boot_stack_bytes: usize,
}

/// Instructions between two SysTick readings `from`, `to` (it counts down, 24 bits).
fn instructions(from: u32, to: u32) -> u32 {
    (from.wrapping_sub(to) & 0x00FF_FFFF) * INSTRUCTIONS_PER_COUNT
}

impl TickTimer {
    /// Takes SysTick and starts it free-running.
    pub fn start() -> Self {
        let Some(p) = cortex_m::Peripherals::take() else {
            loop {
                cortex_m::asm::wfi();
            }
        };
        let mut syst = p.SYST;
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        Self {
            syst,
            start: 0,
            mark: 0,
            parts: [0; PARTS],
            count: 0,
            sum: 0,
            worst: (0, 0),
            worst_parts: [0; PARTS],
            part_worst: [0; PARTS],
            worst_tracking: (0, 0, [0; PARTS]),
            boot_stack_bytes: 0,
        }
    }

    /// Marks the start of a tick.
    pub fn begin(&mut self) {
        self.start = SYST::get_current();
        self.mark = self.start;
        self.parts = [0; PARTS];
    }

    /// Marks the end of `part` of the present tick.
    pub fn part(&mut self, part: TickPart) {
        let now = SYST::get_current();
        if let Some(i) = TickPart::ALL.iter().position(|p| *p == part)
            && let (Some(v), Some(w)) = (self.parts.get_mut(i), self.part_worst.get_mut(i))
        {
            *v = instructions(self.mark, now);
            *w = (*w).max(*v);
        }
        self.mark = now;
    }

    /// Marks the end of tick `tick`, in which the board was tracking or not; `link` counts
    /// what the host link lost so far (received bytes the ring had no room for, outgoing
    /// frames dropped).
    pub fn end(&mut self, tick: u32, tracking: bool, link: (u32, u32)) {
        let instr = instructions(self.start, SYST::get_current());
        self.count += 1;
        self.sum += u64::from(instr);
        if instr > self.worst.0 {
            self.worst = (instr, tick);
            self.worst_parts = self.parts;
        }
        if tracking && instr > self.worst_tracking.0 {
            self.worst_tracking = (instr, tick, self.parts);
        }
        let _ = (&self.syst, link);
        #[cfg(feature = "measure")]
        if tick.is_multiple_of(1000) {
            let [s, c, k, r] = self.worst_parts;
            let [ws, wc, wk, wr] = self.part_worst;
            let (tw, tt, [ts, tc, tk, tr]) = self.worst_tracking;
            cortex_m_semihosting::hprintln!(
                "ticks {} mean_instr {} worst_instr {} worst_at_tick {} stack_bytes {} worst_parts sense {} commands {} control {} report {} part_worst sense {} commands {} control {} report {} tracking_worst {} at_tick {} parts sense {} commands {} control {} report {} rx_dropped {} tx_dropped {} boot_stack_bytes {}",
                self.count,
                self.sum / self.count.max(1),
                self.worst.0,
                self.worst.1,
                stack_high_water_bytes(),
                s,
                c,
                k,
                r,
                ws,
                wc,
                wk,
                wr,
                tw,
                tt,
                ts,
                tc,
                tk,
                tr,
                link.0,
                link.1,
                self.boot_stack_bytes
            );
        }
    }
}

/// Prints the board's state and motion watchdog whenever either changes:
/// `state NAME at_tick T watchdog_ms W`.
pub struct StateLog {
    last: Option<(BoardState, u16)>,
}

impl StateLog {
    /// Nothing printed yet.
    pub const fn new() -> Self {
        Self { last: None }
    }

    /// The state and watchdog (ms) at the end of tick `tick`.
    pub fn observe(&mut self, tick: u32, state: BoardState, watchdog_ms: u16) {
        if self.last == Some((state, watchdog_ms)) {
            return;
        }
        self.last = Some((state, watchdog_ms));
        #[cfg(feature = "measure")]
        cortex_m_semihosting::hprintln!(
            "state {} at_tick {} watchdog_ms {}",
            state.name(),
            tick,
            watchdog_ms
        );
        let _ = tick;
    }
}

/// Instructions `f` takes (SysTick must be running, [`TickTimer::start`]).
#[cfg(feature = "measure")]
fn cost<T>(f: impl FnOnce() -> T) -> (u32, T) {
    let from = SYST::get_current();
    let out = core::hint::black_box(f());
    (instructions(from, SYST::get_current()), out)
}

/// Prints what each step of taking a `LoadCalibration` (the default calibration) costs:
/// `loadcal frame_last_byte F verify V to_params P model M allocator A compensators C
/// control_step S offsets O`.
#[cfg(feature = "measure")]
pub fn profile_load_calibration() {
    use zeroslack_core::compensate::AnyCompensator;
    use zeroslack_core::protocol::{FrameDecoder, HostMsg, MAX_FRAME, encode_frame};
    use zeroslack_core::{Allocator, CatheterParams, ControlStep, Model};
    let params = CatheterParams::<4>::default();
    let Ok(msg) = HostMsg::load_calibration(&params) else {
        return;
    };
    let mut buf = [0u8; MAX_FRAME];
    let Ok(frame) = encode_frame(1, &msg, &mut buf) else {
        return;
    };
    let cal_frame_bytes = frame.len();
    let mut decoder = FrameDecoder::new();
    let (last, body) = frame.split_last().unwrap_or((&0, &[]));
    for b in body {
        let _ = decoder.push_msg::<HostMsg>(*b);
    }
    let (decode, decoded) = cost(|| decoder.push_msg::<HostMsg>(*last));
    let Some(Ok((_, HostMsg::LoadCalibration { cal, checksum }))) = decoded else {
        return;
    };
    let (verify, _) = cost(|| cal.verify(checksum));
    let (to_params, p) = cost(|| cal.to_params::<4>());
    let Ok(p) = p else { return };
    let (model, m) = cost(|| Model::new(p));
    let (allocator, _) = cost(|| Allocator::new(&p));
    let config = zeroslack_firmware::FirmwareConfig::default()
        .boot_config
        .compensator;
    let (compensators, _) = cost(|| {
        p.hysteresis
            .map(|h| AnyCompensator::for_axis(&config, &h).is_ok())
    });
    let (step, _) = cost(|| ControlStep::new(p, &config).is_ok());
    let (offsets, _) = cost(|| {
        m.as_ref().ok().and_then(|m| {
            let s = m.tendon_displacement(&[p.tmin; 4]).ok()?;
            Some(m.motor_from_tendon(&s))
        })
    });
    let points = (0..32u32).map(|i| zeroslack_core::protocol::TrajPoint {
        tick: 1000 + i,
        ap_rad: 0.01 * i as f32,
        rl_rad: 0.0,
    });
    let batch = HostMsg::Trajectory {
        points: points.collect(),
    };
    let mut buf = [0u8; MAX_FRAME];
    let Ok(frame) = encode_frame(2, &batch, &mut buf) else {
        return;
    };
    let (last, body) = frame.split_last().unwrap_or((&0, &[]));
    for b in body {
        let _ = decoder.push_msg::<HostMsg>(*b);
    }
    let (batch_decode, _) = cost(|| decoder.push_msg::<HostMsg>(*last).is_some());
    cortex_m_semihosting::hprintln!(
        "batch frame_bytes {} frame_last_byte {} firmware_bytes {}",
        frame.len(),
        batch_decode,
        core::mem::size_of::<zeroslack_firmware::Firmware<4>>()
    );
    cortex_m_semihosting::hprintln!(
        "loadcal frame_bytes {} frame_last_byte {} verify {} to_params {} model {} allocator {} compensators {} control_step {} offsets {}",
        cal_frame_bytes,
        decode,
        verify,
        to_params,
        model,
        allocator,
        compensators,
        step,
        offsets
    );
}
