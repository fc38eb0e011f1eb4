//! Small dense Cholesky factorisation and solves (row-major, in place).
//!
//! Kept hand-written: it is the hot path of the batch kernel (a 2K × 2K solve per asterism
//! and frame rate, K ≤ 4 stars), run from per-thread buffers without allocation. It should
//! later join the crate's shared linear algebra (`math::linalg`, on faer) once that exists,
//! with the speed measured against faer for these sizes.

/// In-place Cholesky A = L Lᵀ (lower triangle, row-major n × n). False if not positive definite.
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solve L Lᵀ X = B in place, B n × nrhs row-major.
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64], nrhs: usize) {
    for c in 0..nrhs {
        for i in 0..n {
            let mut s = b[i * nrhs + c];
            for k in 0..i {
                s -= l[i * n + k] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i * nrhs + c];
            for k in i + 1..n {
                s -= l[k * n + i] * b[k * nrhs + c];
            }
            b[i * nrhs + c] = s / l[i * n + i];
        }
    }
}

/// Inverse of the symmetric positive-definite `g` (n × n, row-major), or None when it is
/// not positive definite or some pivot is below `rel_tol` of the largest diagonal entry
/// (squared pivots are compared: L_ii² < rel_tol · max_i g_ii).
pub fn spd_inverse(g: &[f64], n: usize, rel_tol: f64) -> Option<Vec<f64>> {
    let mut l = g.to_vec();
    let scale = (0..n).map(|i| g[i * n + i]).fold(0.0, f64::max);
    if !cholesky(&mut l, n) || (0..n).any(|i| l[i * n + i].powi(2) < rel_tol * scale) {
        return None;
    }
    let mut inv = vec![0.0; n * n];
    for i in 0..n {
        inv[i * n + i] = 1.0;
    }
    cholesky_solve(&l, n, &mut inv, n);
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let mut l = a0;
        assert!(cholesky(&mut l, 3));
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a0[i * 3 + j] * x[j]).sum())
            .collect();
        cholesky_solve(&l, 3, &mut b, 1);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn spd_inverse_of_a_known_matrix_and_a_singular_one() {
        // [[2, 1], [1, 2]]⁻¹ = [[2, −1], [−1, 2]] / 3 (closed form; 1e-15 is a few ulps)
        let inv = spd_inverse(&[2.0, 1.0, 1.0, 2.0], 2, 1e-10).unwrap();
        for (got, want) in inv.iter().zip([2.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0, 2.0 / 3.0]) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        // rank one: the second pivot vanishes
        assert!(spd_inverse(&[1.0, 1.0, 1.0, 1.0], 2, 1e-10).is_none());
    }
}
