//! The schema hash of the message table, computed at compile time.
//!
//! Every message type derives [`postcard_schema::Schema`], which describes its postcard
//! encoding (variant and field names and order, field types). [`SCHEMA_HASH`] is postcard-schema's
//! const FNV-1a 64 over the schema of `(HostMsg, BoardMsg)`, then over the capacities of the
//! bounded vectors (which the schema does not record, yet they decide which messages parse) and
//! the frame's payload limit. Any change to a message changes the hash, so peers built from
//! different message tables refuse each other at `Hello` instead of misparsing frames.

use postcard_schema::key::Key;

use super::frame::MAX_PAYLOAD;
use super::messages::{BoardMsg, HostMsg, TRAJ_POINTS_MAX};
use crate::MAX_TENDONS;

const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a 64 of `state` continued over the little-endian bytes of `value`. Only evaluated at
/// compile time, where an out-of-bounds index is a build error.
#[allow(clippy::indexing_slicing)]
const fn fnv_u64(mut state: u64, value: u64) -> u64 {
    let bytes = value.to_le_bytes();
    let mut i = 0;
    while i < bytes.len() {
        state ^= bytes[i] as u64;
        state = state.wrapping_mul(FNV_PRIME);
        i += 1;
    }
    state
}

const fn schema_hash() -> u64 {
    let key = Key::for_path::<(HostMsg, BoardMsg)>("zeroslack/protocol").to_bytes();
    let mut state = u64::from_le_bytes(key);
    state = fnv_u64(state, TRAJ_POINTS_MAX as u64);
    state = fnv_u64(state, MAX_TENDONS as u64);
    fnv_u64(state, MAX_PAYLOAD as u64)
}

/// Hash of the message table; exchanged in `Hello` / `HelloAck`.
pub const SCHEMA_HASH: u64 = schema_hash();
