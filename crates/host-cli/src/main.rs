//! `zeroslack`: the host command line (see the `host_cli` library).

fn main() {}
