//! Two-dimensional DFTs of square n×n row-major arrays on `rustfft`, in the centred layout of
//! the Fourier model (docs/conventions.md, "Long-exposure PSF"): index (i, j) holds the sample at
//! ((j − n/2)·δ, (i − n/2)·δ), zero at (n/2, n/2).
//!
//! For even n the centred DFT is the ordinary one between two checkerboards:
//! Σ_m x_m e^{∓2πi (q−h)(m−h)/n} = (−1)^q (−1)^h Σ_m (−1)^m x_m e^{∓2πi qm/n}, h = n/2, and the
//! (−1)^h of the two axes cancel in 2-D, so no fftshift copy is needed.

use super::fft::Complex64;
use crate::error::{Error, Result};
use rayon::prelude::*;
use rustfft::FftPlanner;
use std::ops::Range;

/// Largest transform side the core accepts from user input (contract of issue 11: n ≤ 4096).
pub const MAX_SIDE: usize = 4096;

/// Check a transform side: even, ≥ 4 and ≤ [`MAX_SIDE`], before anything is allocated.
pub fn check_side(name: &str, n: usize) -> Result<usize> {
    if n < 4 || n % 2 != 0 || n > MAX_SIDE {
        return Err(Error::invalid(
            name,
            n,
            format!("must be an even grid size in [4, {MAX_SIDE}]"),
        ));
    }
    Ok(n)
}

/// (−1)^(i+j), the checkerboard that moves the zero index between 0 and n/2.
#[inline]
fn checker(i: usize, j: usize) -> f64 {
    if (i + j) % 2 == 0 {
        1.0
    } else {
        -1.0
    }
}

/// One pass of 1-D transforms over every row, in parallel (each worker its own scratch).
fn rows_pass(a: &mut [Complex64], n: usize, fft: &std::sync::Arc<dyn rustfft::Fft<f64>>) {
    let rows_per_task = (a.len() / n)
        .div_ceil(rayon::current_num_threads().max(1) * 4)
        .max(1);
    a.par_chunks_mut(n * rows_per_task).for_each(|chunk| {
        let mut scratch = vec![Complex64::new(0.0, 0.0); fft.get_inplace_scratch_len()];
        fft.process_with_scratch(chunk, &mut scratch);
    });
}

/// In-place transpose of a square row-major array, by tiles (the same swaps, cache-friendly).
fn transpose(a: &mut [Complex64], n: usize) {
    const TILE: usize = 32;
    for ib in (0..n).step_by(TILE) {
        for jb in (ib..n).step_by(TILE) {
            for i in ib..(ib + TILE).min(n) {
                let j0 = if jb == ib { i + 1 } else { jb };
                for j in j0..(jb + TILE).min(n) {
                    a.swap(i * n + j, j * n + i);
                }
            }
        }
    }
}

/// In-place 2-D DFT X_q = Σ_m x_m e^{∓2πi q·m/n} of an n×n row-major array (standard layout,
/// zero index at 0): `inverse` uses e^{+…}; no 1/n² scaling in either direction.
pub fn fft2_in_place(a: &mut [Complex64], n: usize, inverse: bool) {
    assert_eq!(a.len(), n * n, "fft2: the array must hold n·n values");
    let mut planner = FftPlanner::new();
    let fft = if inverse {
        planner.plan_fft_inverse(n)
    } else {
        planner.plan_fft_forward(n)
    };
    rows_pass(a, n, &fft);
    transpose(a, n);
    rows_pass(a, n, &fft);
    transpose(a, n);
}

/// In-place centred 2-D DFT: input and output both have their zero index at (n/2, n/2)
/// (module comment); n must be even. Same sign convention and scaling as [`fft2_in_place`].
pub fn centred_fft2_in_place(a: &mut [Complex64], n: usize, inverse: bool) {
    assert!(n % 2 == 0, "centred fft2: n must be even");
    apply_checker(a, n);
    fft2_in_place(a, n, inverse);
    apply_checker(a, n);
}

/// The rectangle `rows` × `cols` of [`centred_fft2_in_place`]'s result (same sign convention
/// and scaling), row-major into `out` (rows.len() × cols.len()); `a` (n×n, n even) is consumed
/// as scratch. A pruned transform: the first pass over every row, the second only over the
/// columns in `cols` (gathered by tiles instead of two whole transposes), the outputs kept only
/// in `rows`; the same 1-D transforms of the same numbers, so the rectangle is the whole
/// transform's bit for bit. For a pupil of half the grid's side: 3/4 of the 1-D transforms.
pub fn centred_fft2_pruned(
    a: &mut [Complex64],
    n: usize,
    inverse: bool,
    rows: Range<usize>,
    cols: Range<usize>,
    out: &mut Vec<Complex64>,
) {
    assert!(n % 2 == 0, "centred fft2: n must be even");
    assert_eq!(a.len(), n * n, "fft2: the array must hold n·n values");
    assert!(
        rows.start <= rows.end && rows.end <= n && cols.start <= cols.end && cols.end <= n,
        "fft2: the rectangle must lie inside the n×n grid"
    );
    let mut planner = FftPlanner::new();
    let fft = if inverse {
        planner.plan_fft_inverse(n)
    } else {
        planner.plan_fft_forward(n)
    };
    apply_checker(a, n);
    rows_pass(a, n, &fft);
    // the columns wanted, each as a contiguous row of `t` (t[c·n + i] = a[i·n + j], c = j − j0)
    const TILE: usize = 32;
    let nc = cols.len();
    let mut t = vec![Complex64::new(0.0, 0.0); nc * n];
    for ib in (0..n).step_by(TILE) {
        for cb in (0..nc).step_by(TILE) {
            for i in ib..(ib + TILE).min(n) {
                for c in cb..(cb + TILE).min(nc) {
                    t[c * n + i] = a[i * n + cols.start + c];
                }
            }
        }
    }
    if nc > 0 {
        rows_pass(&mut t, n, &fft);
    }
    out.clear();
    out.resize(rows.len() * nc, Complex64::new(0.0, 0.0));
    for rb in (0..rows.len()).step_by(TILE) {
        for cb in (0..nc).step_by(TILE) {
            for r in rb..(rb + TILE).min(rows.len()) {
                let i = rows.start + r;
                for c in cb..(cb + TILE).min(nc) {
                    out[r * nc + c] = t[c * n + i] * checker(i, cols.start + c);
                }
            }
        }
    }
}

fn apply_checker(a: &mut [Complex64], n: usize) {
    a.par_chunks_mut(n).enumerate().for_each(|(i, row)| {
        for (j, v) in row.iter_mut().enumerate() {
            *v *= checker(i, j);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn sample(n: usize) -> Vec<Complex64> {
        (0..n * n)
            .map(|k| Complex64::new((k as f64 * 0.37).sin(), (k as f64 * 0.11).cos()))
            .collect()
    }

    /// Against the direct double sum in the centred layout (both signs), n = 6 and 8: the
    /// checkerboard identity of the module comment holds to rounding (1e-12 on O(n²) sums).
    #[test]
    fn centred_fft2_matches_direct_sum() {
        for n in [6usize, 8] {
            let x = sample(n);
            let h = (n / 2) as f64;
            for (inverse, sign) in [(false, -1.0), (true, 1.0)] {
                let mut y = x.clone();
                centred_fft2_in_place(&mut y, n, inverse);
                for qi in 0..n {
                    for qj in 0..n {
                        let mut s = Complex64::new(0.0, 0.0);
                        for mi in 0..n {
                            for mj in 0..n {
                                let ph = sign * 2.0 * PI / n as f64
                                    * ((qi as f64 - h) * (mi as f64 - h) + (qj as f64 - h) * (mj as f64 - h));
                                s += x[mi * n + mj] * Complex64::new(ph.cos(), ph.sin());
                            }
                        }
                        let d = (y[qi * n + qj] - s).norm();
                        assert!(d < 1e-12, "n={n} q=({qi},{qj}) diff {d}");
                    }
                }
            }
        }
    }

    /// Forward then inverse gives n²·x back (no scaling either way), n = 64.
    #[test]
    fn round_trip_scales_by_n_squared() {
        let n = 64;
        let x = sample(n);
        let mut y = x.clone();
        fft2_in_place(&mut y, n, false);
        fft2_in_place(&mut y, n, true);
        let err = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a * (n * n) as f64 - b).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "{err}");
    }

    /// The tiled transpose is the transpose: b[j][i] = a[i][j] exactly, for sides below, at and
    /// across the tile (8, 32, 70).
    #[test]
    fn tiled_transpose_is_the_transpose() {
        for n in [8usize, 32, 70] {
            let x = sample(n);
            let mut y = x.clone();
            transpose(&mut y, n);
            for i in 0..n {
                for j in 0..n {
                    assert_eq!(y[j * n + i], x[i * n + j], "n={n} ({i}, {j})");
                }
            }
        }
    }

    /// The pruned transform is the whole one on its rectangle, bit for bit (the same 1-D
    /// transforms of the same numbers), both signs, n = 64, for an inner rectangle, a full-width
    /// one, a single sample and an empty one.
    #[test]
    fn pruned_transform_is_the_whole_one_on_its_rectangle() {
        let n = 64;
        let x = sample(n);
        for inverse in [false, true] {
            let mut whole = x.clone();
            centred_fft2_in_place(&mut whole, n, inverse);
            for (rows, cols) in [(13..50, 17..46), (0..64, 3..9), (31..32, 40..41), (5..5, 0..64)] {
                let mut a = x.clone();
                let mut out = Vec::new();
                centred_fft2_pruned(&mut a, n, inverse, rows.clone(), cols.clone(), &mut out);
                assert_eq!(out.len(), rows.len() * cols.len());
                for (r, i) in rows.clone().enumerate() {
                    for (c, j) in cols.clone().enumerate() {
                        assert_eq!(out[r * cols.len() + c], whole[i * n + j], "({i}, {j})");
                    }
                }
            }
        }
    }

    #[test]
    fn side_is_bounded() {
        assert!(check_side("n", 4097).is_err());
        assert!(check_side("n", 7).is_err());
        assert_eq!(check_side("n", 256).unwrap(), 256);
    }
}
