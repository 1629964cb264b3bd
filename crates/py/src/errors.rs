//! Python exceptions of the package and the mapping from the core's typed errors.
//!
//! Invalid input of any kind (parameters, shapes, NaN or infinity) is a `ValueError`; a request
//! the catheter cannot meet (tensions outside `[tmin, tmax]`) is `zeroslack.InfeasibleError`, a
//! subclass of `ValueError`. A failure inside a batch names its row.

use core::fmt;

use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use zeroslack_core::compensate::CompensatorError;
use zeroslack_core::geometry::GeometryError;
use zeroslack_core::model::ModelError;
use zeroslack_core::trajectory::TrajectoryError;
use zeroslack_core::{AllocError, ParamError};

create_exception!(
    zeroslack,
    InfeasibleError,
    PyValueError,
    "The requested curvature needs tendon tensions outside [tmin, tmax]."
);

/// Which Python exception a failure becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// `ValueError`: the input is invalid (not finite, out of range, wrong shape).
    Invalid,
    /// `InfeasibleError`: valid input that no tensions within the bounds can realise.
    Infeasible,
}

impl ErrorKind {
    /// The Python exception for this kind with `message`.
    pub fn to_pyerr(self, message: String) -> PyErr {
        match self {
            Self::Invalid => PyValueError::new_err(message),
            Self::Infeasible => InfeasibleError::new_err(message),
        }
    }
}

/// Any error of the core's maps that the bindings call, with the exception it becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoreError {
    /// From the tension allocation.
    Alloc(AllocError),
    /// From the model's maps (eqs 1-3).
    Model(ModelError),
    /// From the constant-curvature geometry.
    Geometry(GeometryError),
    /// From a trajectory.
    Trajectory(TrajectoryError),
    /// From a compensator's settings.
    Compensator(CompensatorError),
    /// From the catheter parameters.
    Params(ParamError),
    /// The binding found a NaN or infinite value (an input the core does not check itself, or
    /// a result that overflowed).
    NonFinite(&'static str),
    /// A failure of the binding itself (a worker thread that did not finish).
    Internal(&'static str),
}

impl CoreError {
    /// The exception kind: only an infeasible allocation is `InfeasibleError`.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Alloc(AllocError::Infeasible) => ErrorKind::Infeasible,
            _ => ErrorKind::Invalid,
        }
    }
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Alloc(e) => e.fmt(f),
            Self::Model(e) => e.fmt(f),
            Self::Geometry(e) => e.fmt(f),
            Self::Trajectory(e) => e.fmt(f),
            Self::Compensator(e) => e.fmt(f),
            Self::Params(e) => write!(f, "invalid catheter parameters: {e}"),
            Self::NonFinite(what) => write!(f, "{what} is NaN or infinite"),
            Self::Internal(what) => write!(f, "internal error: {what}"),
        }
    }
}

impl From<CoreError> for PyErr {
    fn from(e: CoreError) -> Self {
        e.kind().to_pyerr(e.to_string())
    }
}

macro_rules! from_core {
    ($($variant:ident($ty:ty)),* $(,)?) => {
        $(impl From<$ty> for CoreError {
            fn from(e: $ty) -> Self {
                Self::$variant(e)
            }
        })*
    };
}

from_core!(
    Alloc(AllocError),
    Model(ModelError),
    Geometry(GeometryError),
    Trajectory(TrajectoryError),
    Compensator(CompensatorError),
    Params(ParamError),
);

/// A failure at one row of an input (row 0 of a single row).
#[derive(Debug, Clone)]
pub struct RowError {
    /// Index of the row in the batch.
    pub row: usize,
    /// The offending input values, formatted (`"q = [0.0, 40.0]"`).
    pub input: String,
    /// What went wrong.
    pub error: CoreError,
}

/// The index of row `flat` of a stack of shape `lead`, as numpy writes it: `17` for a batch,
/// `(2, 3)` for a stack of two leading axes.
pub fn row_index(flat: usize, lead: &[usize]) -> String {
    if lead.len() <= 1 {
        return flat.to_string();
    }
    let mut rest = flat;
    let mut index = vec![0; lead.len()];
    for (slot, &dim) in index.iter_mut().zip(lead).rev() {
        let dim = dim.max(1);
        *slot = rest % dim;
        rest /= dim;
    }
    let parts: Vec<String> = index.iter().map(usize::to_string).collect();
    format!("({})", parts.join(", "))
}

impl RowError {
    /// The Python exception: `"row 17: q = [0.0, 40.0]: <reason>"` for a batch (`lead` the
    /// input's shape before the row axis; `row (2, 3)` for a stack), without the row for a
    /// single input.
    pub fn into_pyerr(self, lead: &[usize]) -> PyErr {
        let message = if lead.is_empty() {
            format!("{}: {}", self.input, self.error)
        } else {
            format!(
                "row {}: {}: {}",
                row_index(self.row, lead),
                self.input,
                self.error
            )
        };
        self.error.kind().to_pyerr(message)
    }
}

#[cfg(test)]
mod tests {
    use super::row_index;

    #[test]
    fn rows_are_indexed_as_numpy_indexes_them() {
        assert_eq!(row_index(17, &[20]), "17");
        assert_eq!(row_index(0, &[2, 3]), "(0, 0)");
        assert_eq!(row_index(5, &[2, 3]), "(1, 2)");
        assert_eq!(row_index(7, &[2, 2, 2]), "(1, 1, 1)");
    }
}
