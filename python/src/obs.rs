//! An observation as plain values in LIBERO's keys, and the dict Python gets.

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

/// One observation as plain values (LIBERO's keys), turned into a dict by [`to_dict`].
#[derive(Debug, Clone, Default)]
pub(crate) struct Obs {
    pub images: Vec<(&'static str, Vec<u8>)>,
    pub vectors: Vec<(String, Vec<f64>)>,
    pub tracks: Option<String>,
}

pub(crate) fn to_dict<'py>(py: Python<'py>, obs: &Obs) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in &obs.images {
        d.set_item(*k, PyBytes::new(py, v))?;
    }
    // Little-endian float64 bytes: NumPy reads them without a Python float per value.
    for (k, v) in &obs.vectors {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        d.set_item(k, PyBytes::new(py, &bytes))?;
    }
    if let Some(t) = &obs.tracks {
        d.set_item("tracks", t)?;
    }
    Ok(d)
}
