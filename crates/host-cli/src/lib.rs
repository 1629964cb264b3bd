//! host-cli (work in progress).
