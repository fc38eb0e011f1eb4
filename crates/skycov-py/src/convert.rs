//! Conversions at the seam shared by several binding files: flat arrays ↔ ndarray shapes,
//! direction pairs, Python integers → sizes (named errors, never a silent wrap), CSR offsets,
//! and the chunked, interruptible runner of long batch calls.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use skycov_core as core;

use crate::error::{invalid, Result};

pub type Array1Py<'py> = Bound<'py, PyArray1<f64>>;
pub type Array2Py<'py> = Bound<'py, PyArray2<f64>>;
pub type Array3Py<'py> = Bound<'py, PyArray3<f64>>;
pub type ComplexArray<'py> = Bound<'py, PyArray1<numpy::Complex64>>;
pub type SeriesPair<'py> = (Array1Py<'py>, Array1Py<'py>);
pub type SeriesTriple<'py> = (Array1Py<'py>, Array1Py<'py>, Array1Py<'py>);

/// Largest array (values) a size taken from Python may ask for: 2²⁸ f64 = 2 GiB. Above it an
/// allocation failure would abort the interpreter (issue 14), so the size is refused by name.
pub const MAX_ELEMENTS: usize = 1 << 28;

pub fn reshape2(v: Vec<f64>, rows: usize, cols: usize) -> Array2<f64> {
    Array2::from_shape_vec((rows, cols), v).expect("core returns rows·cols values")
}

pub fn reshape3(v: Vec<f64>, shape: (usize, usize, usize)) -> Array3<f64> {
    Array3::from_shape_vec(shape, v).expect("core returns the product of the shape's values")
}

pub fn complex_array<'py>(py: Python<'py>, v: Vec<faer::c64>) -> ComplexArray<'py> {
    v.into_iter()
        .map(|c| numpy::Complex64::new(c.re, c.im))
        .collect::<Vec<_>>()
        .into_pyarray(py)
}

/// Directions given flat [x0, y0, x1, y1, …] as (x, y) pairs.
pub fn directions(name: &str, flat: &[f64]) -> Result<Vec<(f64, f64)>> {
    if flat.len() % 2 != 0 {
        return Err(invalid(
            name,
            format!("{} values", flat.len()),
            "expected (x, y) pairs",
        ));
    }
    Ok(flat.chunks(2).map(|c| (c[0], c[1])).collect())
}

/// A Python integer as an i64; a huge one is a named `ValueError`, a non-integer a named
/// `TypeError` (PyO3's own conversion would raise an unnamed `OverflowError`).
pub fn integer(name: &str, obj: &Bound<'_, PyAny>) -> Result<i64> {
    match obj.extract::<i64>() {
        Ok(v) => Ok(v),
        Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => {
            Err(invalid(name, obj.str()?, "an integer within ±2⁶³"))
        }
        Err(e) => Err(PyTypeError::new_err(format!("invalid {name}: {e}")).into()),
    }
}

/// A random seed in [0, 2⁶⁴) from a Python integer (refused by name otherwise).
pub fn seed_u64(obj: &Bound<'_, PyAny>) -> Result<u64> {
    match obj.extract::<u64>() {
        Ok(v) => Ok(v),
        Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => {
            Err(invalid("seed", obj.str()?, "must be an integer in [0, 2⁶⁴)"))
        }
        Err(e) => Err(PyTypeError::new_err(format!("invalid seed: {e}")).into()),
    }
}

/// A count or index in [0, max] from a Python integer (refused by name otherwise).
pub fn count(name: &str, obj: &Bound<'_, PyAny>, max: usize) -> Result<usize> {
    let v = integer(name, obj)?;
    if v < 0 || v as u64 > max as u64 {
        return Err(invalid(name, v, format!("must be an integer in [0, {max}]")));
    }
    Ok(v as usize)
}

/// Check that an array of `dims` (product of sizes) stays within [`MAX_ELEMENTS`].
pub fn elements(name: &str, value: impl std::fmt::Display, dims: &[usize], what: &str) -> Result<usize> {
    match dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d)) {
        Some(n) if n <= MAX_ELEMENTS => Ok(n),
        _ => Err(invalid(
            name,
            value,
            format!("{what} must hold at most {MAX_ELEMENTS} values"),
        )),
    }
}

/// CSR offsets (first 0, last `total`, non-decreasing) from an i64 array; the core's wording.
pub fn offsets(off: &[i64], total: usize, what: &str) -> Result<Vec<usize>> {
    if let Some(bad) = off.iter().find(|&&v| v < 0 || v > u32::MAX as i64) {
        return Err(invalid("offsets", bad, "values must be in [0, 2³²)"));
    }
    let off: Vec<usize> = off.iter().map(|&v| v as usize).collect();
    if off.first() != Some(&0) || off.last() != Some(&total) {
        return Err(invalid(
            "offsets",
            format!("{} values", off.len()),
            format!("must start at 0 and end at {what} ({total})"),
        ));
    }
    if let Some(w) = off.windows(2).position(|w| w[1] < w[0]) {
        return Err(invalid(
            format!("offsets[{}]", w + 1),
            off[w + 1],
            "must not decrease",
        ));
    }
    Ok(off)
}

/// Wall time a chunk of a long call aims at: Ctrl-C is seen between chunks.
const CHUNK_TARGET_S: f64 = 0.2;

/// Run `work` over the items 0..n in consecutive chunks with the GIL released, checking for
/// signals (Ctrl-C) between chunks. Chunk sizes adapt to about [`CHUNK_TARGET_S`] of work; each
/// item's result depends on that item only, so the output equals one unchunked call. `work`
/// runs at least once (with 0..0 when n = 0) so that argument checks still happen.
pub fn chunked<T, F>(py: Python<'_>, n: usize, mut work: F) -> Result<Vec<T>>
where
    T: Send,
    F: FnMut(Range<usize>) -> core::Result<Vec<T>> + Send,
{
    let mut out = Vec::with_capacity(n);
    let (mut start, mut size) = (0, 8);
    loop {
        let end = (start + size).min(n);
        let t0 = Instant::now();
        out.extend(py.detach(|| work(start..end))?);
        py.check_signals()?;
        if end >= n {
            return Ok(out);
        }
        let per_item = t0.elapsed().as_secs_f64() / (end - start) as f64;
        let want = if per_item > 0.0 {
            (CHUNK_TARGET_S / per_item) as usize
        } else {
            usize::MAX
        };
        size = want.clamp(1, size.saturating_mul(4));
        start = end;
    }
}

/// How often a thread waiting on a long core build checks for Ctrl-C.
const POLL_SIGNALS: Duration = Duration::from_millis(50);

/// Run one long, unchunkable core build (a table's preparation) so that Ctrl-C stops it: the
/// build runs on a scoped thread with the GIL released while this thread waits for it,
/// re-acquiring the GIL every [`POLL_SIGNALS`] to check for signals. On a signal the build's
/// [`core::cancel::Cancel`] hook turns true, the build stops at its next poll and the signal's
/// exception (KeyboardInterrupt) is raised once the thread has joined.
pub fn interruptible<T, F>(py: Python<'_>, work: F) -> Result<T>
where
    T: Send,
    F: FnOnce(core::cancel::Cancel<'_>) -> core::Result<T> + Send,
{
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let (done_tx, mut done_rx) = mpsc::channel::<()>();
        let stop = &stop;
        let handle = s.spawn(move || {
            let out = work(&|| stop.load(Ordering::Relaxed));
            // the waiting thread wakes on this or on the sender's drop (a panic)
            let _ = done_tx.send(());
            out
        });
        let mut signal = None;
        loop {
            let (waited, rx) = py.detach(move || (done_rx.recv_timeout(POLL_SIGNALS), done_rx));
            done_rx = rx;
            if !matches!(waited, Err(mpsc::RecvTimeoutError::Timeout)) {
                break;
            }
            if let Err(e) = py.check_signals() {
                stop.store(true, Ordering::Relaxed);
                signal = Some(e);
                break;
            }
        }
        let out = py.detach(move || handle.join());
        let out = match out {
            Ok(out) => out,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        match signal {
            Some(e) => Err(e.into()),
            None => Ok(out?),
        }
    })
}

/// Run a long core function that has no cancellation hook (a pure computation on owned
/// inputs) on its own thread with the GIL released, checking for signals every
/// [`POLL_SIGNALS`]: on Ctrl-C the signal's exception is raised at once and the thread is
/// left to finish and drop its result (it holds nothing of the caller's).
pub fn abandonable<T, F>(py: Python<'_>, work: F) -> Result<T>
where
    T: Send + 'static,
    F: FnOnce() -> core::Result<T> + Send + 'static,
{
    let (tx, mut rx) = mpsc::channel::<core::Result<T>>();
    std::thread::spawn(move || {
        // a send fails only when the caller has given up on the result
        let _ = tx.send(work());
    });
    loop {
        let (got, back) = py.detach(move || (rx.recv_timeout(POLL_SIGNALS), rx));
        rx = back;
        match got {
            Ok(out) => return Ok(out?),
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(pyo3::exceptions::PyRuntimeError::new_err("the core computation panicked").into())
            }
            Err(mpsc::RecvTimeoutError::Timeout) => py.check_signals()?,
        }
    }
}

/// rust-numpy builds its C-API table and its borrow-checking capsule lazily, at the first array a
/// call touches, and panics if Python raises meanwhile: a Ctrl-C landing in numpy's version check
/// during a preparation became a `PanicException` (tests/test_interrupt.py). Touching both at
/// import keeps that first use out of every later call; if it fails here (the Ctrl-C during the
/// import itself) the import raises KeyboardInterrupt or ImportError, never a panic.
pub fn init_numpy(py: Python<'_>) -> PyResult<()> {
    use numpy::PyArrayMethods;
    // silent while caught (the error below says it); the import runs before any worker thread
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let touched = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let a = PyArray1::<f64>::zeros(py, 1, false);
        drop(a.readonly());
    }));
    std::panic::set_hook(hook);
    touched.map_err(|payload| {
        let why = payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        if why.contains("KeyboardInterrupt") {
            pyo3::exceptions::PyKeyboardInterrupt::new_err(())
        } else {
            pyo3::exceptions::PyImportError::new_err(format!(
                "skycov._core could not initialise numpy's C API: {why}"
            ))
        }
    })
}
