//! The core is const-generic over the number of tendons `N`; Python picks `N` at run time.
//! These macros turn one into the other for the supported counts, `N = 3..=8`.

/// Smallest number of tendons the bindings support (two cannot hold both axes in tension).
pub const MIN_TENDONS: usize = 3;
/// Largest number of tendons the bindings support (the wire protocol's limit).
pub const MAX_TENDONS: usize = zeroslack_core::MAX_TENDONS;

// The enums below have one variant per supported count; keep them in step with the core.
const _: () = assert!(MIN_TENDONS == 3 && MAX_TENDONS == 8);

/// Declares `enum $name { N3($inner<3>), ..., N8($inner<8>) }` for a const-generic `$inner`.
macro_rules! tendon_enum {
    ($(#[$meta:meta])* $name:ident, $inner:ident) => {
        $(#[$meta])*
        pub enum $name {
            /// Three tendons.
            N3($inner<3>),
            /// Four tendons (the paper's robot).
            N4($inner<4>),
            /// Five tendons.
            N5($inner<5>),
            /// Six tendons.
            N6($inner<6>),
            /// Seven tendons.
            N7($inner<7>),
            /// Eight tendons.
            N8($inner<8>),
        }

        $crate::dispatch::tendon_enum!(@from $name, $inner, N3 3, N4 4, N5 5, N6 6, N7 7, N8 8);
    };
    (@from $name:ident, $inner:ident, $($variant:ident $n:literal),*) => {
        $(impl From<$inner<$n>> for $name {
            fn from(value: $inner<$n>) -> Self {
                Self::$variant(value)
            }
        })*
    };
}

/// Evaluates `$body` with `$bind` bound to the value inside any variant of a `tendon_enum!`.
macro_rules! dispatch {
    ($enum:ident, $value:expr, $bind:ident => $body:expr) => {
        match $value {
            $enum::N3($bind) => $body,
            $enum::N4($bind) => $body,
            $enum::N5($bind) => $body,
            $enum::N6($bind) => $body,
            $enum::N7($bind) => $body,
            $enum::N8($bind) => $body,
        }
    };
}

/// Evaluates `$body` with the const `$n` set to the run-time count `$count` when it is
/// supported, else `$otherwise`.
macro_rules! with_tendons {
    ($count:expr, $n:ident => $body:expr, else $otherwise:expr) => {
        match $count {
            3 => {
                const $n: usize = 3;
                $body
            }
            4 => {
                const $n: usize = 4;
                $body
            }
            5 => {
                const $n: usize = 5;
                $body
            }
            6 => {
                const $n: usize = 6;
                $body
            }
            7 => {
                const $n: usize = 7;
                $body
            }
            8 => {
                const $n: usize = 8;
                $body
            }
            _ => $otherwise,
        }
    };
}

pub(crate) use {dispatch, tendon_enum, with_tendons};
