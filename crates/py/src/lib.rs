//! # zeroslack-py
//!
//! The native module `zeroslack._native` of the Python package `zeroslack`: a thin pyo3 layer
//! over `zeroslack-core`. Nothing here models, allocates or plans; every value comes from the
//! core, and this crate only converts numpy arrays to rows and back, picks the tendon count
//! `N` at run time (3 to 8) and turns the core's typed errors into Python exceptions.
//!
//! Batches (arrays of shape `(M, ...)`) are one call into Rust that releases the GIL.
//!
//! Logs are read by host-cli's MCAP reader (`read_mcap`) and experiments run by host-cli's
//! experiment command (`run_experiment`); this crate only converts their results.
//!
//! The Python API is documented twice, the same words in both: in the doc comments here (the
//! docstrings that `help()` and Jupyter show) and in the type stub
//! `python/zeroslack/_native.pyi` (what type checkers and editors read); a test keeps them
//! equal.

mod arrays;
mod board;
mod columns;
mod compensate;
mod dispatch;
mod errors;
mod experiment;
mod geometry;
mod json;
mod model;
mod params;
mod read_log;
mod sweep;
mod trajectory;

use pyo3::prelude::*;

// A Python object's storage is aligned to 16 bytes only: a class holding anything aligned
// more (the simulator's SIMD lanes) must box it, or an aligned load faults.
const _: () = {
    use std::mem::align_of;
    assert!(align_of::<board::PySimulatedBoard>() <= 16);
    assert!(align_of::<compensate::PyDirectionalShift>() <= 16);
    assert!(align_of::<compensate::PyNoCompensation>() <= 16);
    assert!(align_of::<model::PyModel>() <= 16);
    assert!(align_of::<params::PyCatheterParams>() <= 16);
    assert!(align_of::<trajectory::PySinusoid>() <= 16);
    assert!(align_of::<trajectory::PyMinJerk>() <= 16);
};

/// The native module: classes and functions re-exported by `zeroslack/__init__.py`.
#[pymodule]
mod _native {
    use pyo3::prelude::*;

    #[pymodule_export]
    use crate::board::{PySimulatedBoard, write_calibration};
    #[pymodule_export]
    use crate::compensate::{PyDirectionalShift, PyNoCompensation};
    #[pymodule_export]
    use crate::experiment::{experiment_defaults, run_experiment};
    #[pymodule_export]
    use crate::geometry::{angles_from_curvature, curvature_from_angles, tip_pose};
    #[pymodule_export]
    use crate::model::PyModel;
    #[pymodule_export]
    use crate::params::PyCatheterParams;
    #[pymodule_export]
    use crate::read_log::read_mcap;
    #[pymodule_export]
    use crate::sweep::{sweep_local, sweep_run, sweep_runs};
    #[pymodule_export]
    use crate::trajectory::{PyMinJerk, PySinusoid};

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        let py = m.py();
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add(
            "InfeasibleError",
            py.get_type::<crate::errors::InfeasibleError>(),
        )?;
        m.add("MIN_TENDONS", crate::dispatch::MIN_TENDONS)?;
        m.add("MAX_TENDONS", crate::dispatch::MAX_TENDONS)?;
        Ok(())
    }
}
