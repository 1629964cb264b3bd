//! End-to-end tests across crates live in tests/tests/.
#![forbid(unsafe_code)]
