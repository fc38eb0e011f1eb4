//! The one conversion of core errors to Python exceptions. The orphan rule forbids
//! `impl From<skycov_core::Error> for PyErr` here, so every binding returns this local
//! [`Error`]: `?` lifts core errors, `PyErr`s and numpy's contiguity errors into it, and PyO3
//! turns it into the Python exception (`ValueError` for a core error: its text names the
//! argument, the value and what is allowed).

use pyo3::exceptions::PyValueError;
use pyo3::PyErr;
use skycov_core as core;

/// A Python exception on its way out of a binding.
pub struct Error(PyErr);

pub type Result<T> = std::result::Result<T, Error>;

impl From<core::Error> for Error {
    fn from(e: core::Error) -> Self {
        Error(PyValueError::new_err(e.to_string()))
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error(e)
    }
}

impl From<numpy::AsSliceError> for Error {
    fn from(e: numpy::AsSliceError) -> Self {
        Error(e.into())
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        e.0
    }
}

/// A `ValueError` worded as the core's: "invalid {name} = {value}: {allowed}".
pub fn invalid(name: impl Into<String>, value: impl std::fmt::Display, allowed: impl Into<String>) -> Error {
    core::Error::invalid(name, value, allowed).into()
}
