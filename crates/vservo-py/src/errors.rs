//! The library's errors as Python exceptions of the `vservo.Error` hierarchy.
//!
//! The classes are defined in Python (`vservo/_errors.py`) so that, for instance,
//! `vservo.InvalidParameterError` is both a `vservo.Error` and a `ValueError`; here each
//! variant is mapped to its class by name, the message being the library's own.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyType;
use vservo::motion::MotionFailure;
use vservo_cli::error::CliError;

/// The exception of class `name` (in `vservo._errors`) with `message`.
fn raise(name: &str, message: String) -> PyErr {
    Python::attach(|py| {
        let class = py
            .import("vservo._errors")
            .and_then(|m| m.getattr(name))
            .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
        match class {
            Ok(class) => PyErr::from_type(class, message),
            // Only if the package's Python half is broken: still the library's message.
            Err(_) => PyRuntimeError::new_err(message),
        }
    })
}

/// A library error as the matching `vservo.Error` subclass.
pub fn library(e: vservo::Error) -> PyErr {
    let class = match &e {
        vservo::Error::InvalidParameter { .. } => "InvalidParameterError",
        vservo::Error::BehindCamera { .. } => "BehindCameraError",
        vservo::Error::Singular { .. } => "SingularError",
        vservo::Error::SizeMismatch { .. } => "SizeMismatchError",
        vservo::Error::OutOfView { .. } => "OutOfViewError",
        vservo::Error::Estimation(_) => "EstimationError",
        vservo::Error::Motion(MotionFailure::TooLittleSupport { .. }) => "TooLittleSupportError",
        vservo::Error::Motion(MotionFailure::TooLittleTexture { .. }) => "TooLittleTextureError",
        vservo::Error::Motion(MotionFailure::Divergence { .. }) => "DivergenceError",
        vservo::Error::Device { .. } => "DeviceError",
    };
    raise(class, e.to_string())
}

/// A scenario error (the command's library) as `ScenarioInputError` or `ScenarioRunError`.
pub fn scenario(e: CliError) -> PyErr {
    let class = match &e {
        CliError::Input(_) => "ScenarioInputError",
        CliError::Run(_) | CliError::Io { .. } | CliError::StdoutClosed => "ScenarioRunError",
    };
    raise(class, e.to_string())
}

/// Shorthand for mapping a library result.
pub trait OrPyErr<T> {
    /// The value, or the library's error as a Python exception.
    fn py_err(self) -> PyResult<T>;
}

impl<T> OrPyErr<T> for vservo::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(library)
    }
}
