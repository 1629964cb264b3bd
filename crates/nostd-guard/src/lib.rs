//! # nostd-guard
//!
//! Fails to build if `std` leaks into `zeroslack-core` built without its `std` feature, or
//! into `zeroslack-firmware`.
//!
//! A workspace build unifies features, so the core compiled for the host usually has `std`
//! switched on by some other member, and a dependency that quietly pulls in `std` goes
//! unnoticed until the firmware is cross-compiled. This crate is `no_std`, depends on the core
//! with `default-features = false` and on the firmware, calls into both (so they and all
//! their dependencies are really loaded) and, with the `guard` feature, defines its own
//! `#[panic_handler]`. If any crate in that graph links `std`, the `panic_impl` lang item is
//! defined twice and rustc stops with E0152. It needs no cross target, so it runs on any host:
//!
//! ```text
//! cargo build -p nostd-guard --features guard
//! ```
//!
//! Build it on its own (`-p nostd-guard`): a workspace-wide build with `--all-features` would
//! enable the guard next to members that use `std`.
#![no_std]

use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::{Axis, tip_pose};
use zeroslack_core::trajectory::{Sinusoid, Trajectory};
use zeroslack_core::{Allocator, CatheterParams, ControlStep, Model};

/// Runs one control step of the paper's catheter along a sinusoid, an allocation and the tip
/// pose: enough to reference the core's model, allocator, compensator, trajectory, geometry
/// and control step. Returns the first motor position (m), or NaN if anything was refused.
pub fn exercise(t_s: f64) -> f64 {
    let params = CatheterParams::<4>::paper_default();
    let Ok(mut step) = ControlStep::new(params, &CompensatorConfig::paper()) else {
        return f64::NAN;
    };
    let Ok(traj) = Sinusoid::new(Axis::Ap, 0.5, 10.0, 1.0, 0.0, 1.0) else {
        return f64::NAN;
    };
    let Ok(setpoint) = step.step(traj.sample(t_s), 1e-3) else {
        return f64::NAN;
    };
    let (Ok(model), Ok(alloc)) = (Model::new(params), Allocator::new(&params)) else {
        return f64::NAN;
    };
    let pose_ok = model
        .forward(&setpoint.tendon)
        .ok()
        .and_then(|q| tip_pose(q, params.l0).ok())
        .is_some();
    let alloc_ok = alloc.allocate(setpoint.curvature).is_ok();
    match (pose_ok && alloc_ok, setpoint.motor.first()) {
        (true, Some(m)) => *m,
        _ => f64::NAN,
    }
}

/// Boots the firmware for the paper's catheter and runs one tick on motors at rest, a clock at
/// tick 0 and a silent link: enough to reference the firmware's loop, state machine, guards,
/// link and queue. Returns whether the board left boot for idle.
pub fn exercise_firmware() -> bool {
    use zeroslack_core::protocol::BoardState;
    use zeroslack_firmware::hal::{Clock, Link, Motors};
    use zeroslack_firmware::{Firmware, FirmwareConfig};

    struct Still;
    impl Motors<4> for Still {
        fn set_enabled(&mut self, _enabled: bool) {}
        fn set_positions(&mut self, _setpoints: &[f64; 4]) {}
        fn positions(&self) -> [f64; 4] {
            [0.0; 4]
        }
        fn forces(&self) -> [f64; 4] {
            [0.0; 4]
        }
    }
    impl Clock for Still {
        fn ticks(&self) -> u32 {
            0
        }
        fn tick_hz(&self) -> u32 {
            1000
        }
    }
    impl Link for Still {
        fn read(&mut self, _buf: &mut [u8]) -> usize {
            0
        }
        fn write(&mut self, bytes: &[u8]) -> usize {
            bytes.len()
        }
    }

    let params = CatheterParams::<4>::paper_default();
    let Ok(mut fw) = Firmware::<4>::new(params, FirmwareConfig::default()) else {
        return false;
    };
    let (mut motors, clock, mut link) = (Still, Still, Still);
    fw.tick(&mut motors, &clock, &mut link);
    fw.state() == BoardState::Idle
}

/// The guard: std's `panic_impl` collides with this one if std is in the graph.
#[cfg(feature = "guard")]
#[panic_handler]
fn panic(_info: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        core::hint::spin_loop();
    }
}
