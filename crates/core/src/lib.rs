//! # zeroslack-core
//!
//! The controller of the zero-slack separable ICE manipulator (DeBuys et al.), written once and
//! shared by the firmware, the host and the Python package:
//!
//! - [`params`]: the catheter's calibration ([`params::CatheterParams`]) and its validation;
//! - [`model`]: the paper's linear model, eqs (1)-(3): `K q = D tau`, `y = G tau`,
//!   `q = K^-1 D G^-1 y`, and the 3:1 spool between tendon and motor;
//! - [`geometry`]: constant-curvature tip pose, bending angle <-> curvature;
//! - [`alloc`]: the minimum-energy tension allocation with `tmin <= tau <= tmax`;
//! - [`hysteresis`]: the Prandtl-Ishlinskii hysteresis model, its exact inverse, the backlash;
//! - [`droop`]: the even, pose-dependent sag of an axis under the section's weight;
//! - [`compensate`]: hysteresis compensation behind the [`compensate::Compensator`] trait;
//! - [`trajectory`]: eased sinusoids and minimum-jerk segments of bending angle;
//! - [`control`]: the control step that turns a target into motor setpoints;
//! - [`protocol`]: the host <-> board wire protocol (messages and frames).
//!
//! Units are SI throughout (m, N, N*m, rad, s). Curvature `q = [kx, ky]` is the rotation rate
//! about the x and y axes; a pulled tendon at +x bends the tip toward +x.
//!
//! The crate is `no_std` without the `std` feature and never allocates. Every fallible public
//! function returns a typed error; none panics, whatever its input (NaN and infinity included).
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod alloc;
pub mod compensate;
pub mod control;
pub mod droop;
pub mod generalized_play;
pub mod geometry;
pub mod hysteresis;
pub mod model;
pub mod params;
pub mod protocol;
pub mod trajectory;

mod num;

pub use alloc::{AllocError, Allocation, Allocator, Bound};
pub use control::{ControlStep, Setpoint, StepError};
pub use model::Model;
pub use params::{CatheterParams, ParamError};

/// Number of tendons of the paper's robot.
pub const DEFAULT_TENDONS: usize = 4;
/// Largest number of tendons the wire protocol carries.
pub const MAX_TENDONS: usize = 8;
