//! Small dense linear algebra on row-major slices: products, transposes, inverses and complex
//! solves of the n ≤ 20 matrices of the control core (controllers, Kalman filters, closed
//! loops), plus eigenvalues through faer.
//!
//! The products and eliminations stay hand-written: at these sizes faer's dispatch and
//! allocation dominate (measured with `cargo bench -p skycov-core --bench linalg`, numbers in
//! each function's comment), and they run millions of times in a controller-table build. Larger
//! problems (Cholesky of the tomography, eigenvalues) belong on faer.

use crate::error::{Error, Result};
use faer::c64;

/// C = A B with A n×k and B k×m (row-major).
// Hand-written: 4×4 25 ns vs faer 0.24 250 ns, 16×16 0.9 µs vs 1.4 µs (benches/linalg.rs).
pub fn matmul(a: &[f64], b: &[f64], n: usize, k: usize, m: usize) -> Vec<f64> {
    let mut c = vec![0.0; n * m];
    for i in 0..n {
        for l in 0..k {
            let v = a[i * k + l];
            for j in 0..m {
                c[i * m + j] += v * b[l * m + j];
            }
        }
    }
    c
}

/// Aᵀ of an n×m matrix (m×n).
pub fn transpose(a: &[f64], n: usize, m: usize) -> Vec<f64> {
    let mut t = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            t[j * n + i] = a[i * m + j];
        }
    }
    t
}

/// The n×n identity (row-major).
pub fn identity(n: usize) -> Vec<f64> {
    (0..n * n)
        .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
        .collect()
}

/// Inverse of a small dense matrix by Gauss–Jordan with partial pivoting.
// Hand-written: 2×2 40 ns vs faer 0.24 LU inverse 600 ns (benches/linalg.rs).
pub fn invert(a: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut m = a.to_vec();
    let mut inv = identity(n);
    for col in 0..n {
        let mut p = col;
        for r in col + 1..n {
            if m[r * n + col].abs() > m[p * n + col].abs() {
                p = r;
            }
        }
        if m[p * n + col].abs() < 1e-300 {
            return Err(Error::invalid(
                "matrix",
                "singular",
                "Riccati iteration met a singular matrix",
            ));
        }
        for j in 0..n {
            m.swap(col * n + j, p * n + j);
            inv.swap(col * n + j, p * n + j);
        }
        let piv = m[col * n + col];
        for j in 0..n {
            m[col * n + j] /= piv;
            inv[col * n + j] /= piv;
        }
        for r in 0..n {
            if r != col {
                let f = m[r * n + col];
                if f != 0.0 {
                    for j in 0..n {
                        m[r * n + j] -= f * m[col * n + j];
                        inv[r * n + j] -= f * inv[col * n + j];
                    }
                }
            }
        }
    }
    Ok(inv)
}

/// Solve M x = b in place (x holds b on entry) by Gaussian elimination with partial pivoting;
/// allocation-free, for the resolvent (zI − A)⁻¹B evaluated at every frequency of every
/// tuning candidate.
// Hand-written: 4×4 complex 60 ns vs faer 0.24 partial-pivot LU 700 ns (benches/linalg.rs).
pub fn solve_complex(m: &mut [c64], x: &mut [c64], n: usize) {
    for col in 0..n {
        let mut p = col;
        for r in col + 1..n {
            if m[r * n + col].norm() > m[p * n + col].norm() {
                p = r;
            }
        }
        if p != col {
            for j in 0..n {
                m.swap(col * n + j, p * n + j);
            }
            x.swap(col, p);
        }
        let piv = m[col * n + col];
        for r in col + 1..n {
            let f = m[r * n + col] / piv;
            if f == c64::new(0.0, 0.0) {
                continue;
            }
            for j in col..n {
                let v = m[col * n + j];
                m[r * n + j] -= f * v;
            }
            let v = x[col];
            x[r] -= f * v;
        }
    }
    for col in (0..n).rev() {
        let mut v = x[col];
        for j in col + 1..n {
            v -= m[col * n + j] * x[j];
        }
        x[col] = v / m[col * n + col];
    }
}

/// Eigenvalues of a dense n×n matrix (row-major) by faer; `what` names the matrix in the error.
pub fn eigenvalues(a: &[f64], n: usize, what: &str) -> Result<Vec<c64>> {
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
    m.eigenvalues()
        .map_err(|e| Error::invalid("loop", what, format!("eigenvalue computation failed: {e:?}")))
}
