//! Errors of the core. Every invalid input names the argument, the value and what is allowed,
//! so that the Python layer can raise a `ValueError` that explains itself.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument outside its allowed domain.
    InvalidArgument {
        name: String,
        value: String,
        allowed: String,
    },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn invalid(name: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Error::InvalidArgument {
            name: name.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidArgument { name, value, allowed } => {
                write!(f, "invalid {name} = {value}: {allowed}")
            }
        }
    }
}

impl std::error::Error for Error {}

/// Check that a value is finite and strictly positive.
pub fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::invalid(name, v, "must be a finite number > 0"))
    }
}
