//! NumPy arrays in and out, through NumPy's own `frombuffer` and `tobytes`: one copy of
//! the whole array, never a Python object per robot, and nothing of CPython's but its
//! stable ABI (the buffer protocol is in the stable ABI only from Python 3.11).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyTuple};

static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

/// The `numpy` module (imported once).
pub fn numpy(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    NUMPY
        .get_or_try_init(py, || Ok(py.import("numpy")?.unbind()))
        .map(|m| m.bind(py))
}

/// Plain old data NumPy can read from its bytes.
pub trait Element: Copy {
    /// NumPy's name of the type.
    const DTYPE: &'static str;
    /// Bytes of one element.
    const SIZE: usize;
    /// Writes the element's native-endian bytes.
    fn put(self, out: &mut [u8]);
}

impl Element for f64 {
    const DTYPE: &'static str = "float64";
    const SIZE: usize = 8;
    fn put(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_ne_bytes());
    }
}

impl Element for f32 {
    const DTYPE: &'static str = "float32";
    const SIZE: usize = 4;
    fn put(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_ne_bytes());
    }
}

impl Element for bool {
    const DTYPE: &'static str = "bool";
    const SIZE: usize = 1;
    fn put(self, out: &mut [u8]) {
        out[0] = u8::from(self);
    }
}

impl Element for i64 {
    const DTYPE: &'static str = "int64";
    const SIZE: usize = 8;
    fn put(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_ne_bytes());
    }
}

/// A new array of `shape` holding `values` (row-major), read-only (NumPy's view of
/// immutable bytes): the simulation's state is changed through its methods only.
pub fn array<'py, T: Element>(
    py: Python<'py>,
    values: impl ExactSizeIterator<Item = T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let n = values.len();
    debug_assert_eq!(n, shape.iter().product::<usize>());
    let bytes = PyBytes::new_with(py, n * T::SIZE, |buf| {
        for (chunk, v) in buf.chunks_exact_mut(T::SIZE).zip(values) {
            v.put(chunk);
        }
        Ok(())
    })?;
    let flat = numpy(py)?.call_method1("frombuffer", (bytes, T::DTYPE))?;
    flat.call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// An (N, 2) float64 array of points.
pub fn points<'py>(py: Python<'py>, points: &[gamenav::geom::Vec2]) -> PyResult<Bound<'py, PyAny>> {
    array(
        py,
        points
            .iter()
            .flat_map(|p| [p.x, p.y])
            .collect::<Vec<_>>()
            .into_iter(),
        &[points.len(), 2],
    )
}

/// `obj` as a C-contiguous float64 array: its shape and its values (row-major). `what`
/// names it in errors.
pub fn read_f64(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = obj.py();
    let np = numpy(py)?;
    let a = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{what}: not an array of numbers ({e})")))?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    let bytes = a.call_method0("tobytes")?;
    let bytes = bytes.cast::<PyBytes>()?;
    let values = bytes
        .as_bytes()
        .chunks_exact(8)
        .map(|c| f64::from_ne_bytes(c.try_into().expect("8 bytes")))
        .collect();
    Ok((shape, values))
}
