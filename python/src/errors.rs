//! The package's exceptions: each carries the text the command line prints after `error: `.

use pyo3::prelude::*;

pyo3::create_exception!(
    gamenav,
    WorldError,
    pyo3::exceptions::PyValueError,
    "A world file (or a setting of it) that cannot be read or is not valid: the message \
     names the file, and the line, column or field."
);
pyo3::create_exception!(
    gamenav,
    ActionError,
    pyo3::exceptions::PyValueError,
    "A velocity target that cannot be used: no such robot, a value that is not finite, or an \
     array of the wrong shape."
);
pyo3::create_exception!(
    gamenav,
    GamenavError,
    pyo3::exceptions::PyRuntimeError,
    "A run that failed (a non-finite target or physics state, a recording that cannot be \
     written) or a call the simulation cannot take in its state."
);

/// A world error as the command line words it.
pub fn world_error(e: gamenav::world::WorldError) -> PyErr {
    WorldError::new_err(format!("{e:#}"))
}

/// Any other error of the library, as the command line words it.
pub fn error(e: impl Into<anyhow::Error>) -> PyErr {
    let e = e.into();
    match e.downcast_ref::<gamenav::world::WorldError>() {
        Some(_) => WorldError::new_err(format!("{e:#}")),
        None => GamenavError::new_err(format!("{e:#}")),
    }
}
