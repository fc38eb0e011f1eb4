//! The discrete algebraic Riccati equation, for the steady-state Kalman gain of the LQG.

use super::linalg::{identity, invert, matmul, transpose};
use crate::error::{Error, Result};

/// Stabilising solution X of the discrete algebraic Riccati equation (control form, as
/// scipy.linalg.solve_discrete_are): X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q, A n×n, B n×m.
/// Structure-preserving doubling algorithm [Chu, Fan, Lin & Wang 2004, J. Phys. A 37, 4]:
/// quadratic convergence; H_k → X.
pub fn solve_dare(a: &[f64], b: &[f64], q: &[f64], r: &[f64], n: usize, m: usize) -> Result<Vec<f64>> {
    for (name, v, len) in [("A", a, n * n), ("B", b, n * m), ("Q", q, n * n), ("R", r, m * m)] {
        if v.len() != len || v.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid(
                name,
                format!("{} values", v.len()),
                format!("must be {len} finite values"),
            ));
        }
    }
    let rinv = invert(r, m)?;
    let g0 = matmul(&matmul(b, &rinv, n, m, m), &transpose(b, n, m), n, m, n);
    let mut ak = a.to_vec();
    let mut gk = g0;
    let mut hk = q.to_vec();
    let eye = identity(n);
    for _ in 0..100 {
        let mut w = matmul(&gk, &hk, n, n, n);
        for i in 0..n * n {
            w[i] += eye[i];
        }
        let winv = invert(&w, n)?;
        let akt = transpose(&ak, n, n);
        let winv_a = matmul(&winv, &ak, n, n, n);
        let a_next = matmul(&ak, &winv_a, n, n, n);
        let g_next: Vec<f64> = {
            let t = matmul(&matmul(&ak, &matmul(&winv, &gk, n, n, n), n, n, n), &akt, n, n, n);
            gk.iter().zip(&t).map(|(x, y)| x + y).collect()
        };
        let h_next: Vec<f64> = {
            let t = matmul(&matmul(&akt, &hk, n, n, n), &winv_a, n, n, n);
            hk.iter().zip(&t).map(|(x, y)| x + y).collect()
        };
        let change: f64 = h_next
            .iter()
            .zip(&hk)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let scale: f64 = h_next.iter().map(|x| x.abs()).fold(0.0, f64::max).max(1e-300);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change <= 1e-15 * scale {
            // symmetrise
            let mut x = hk.clone();
            for i in 0..n {
                for j in 0..n {
                    x[i * n + j] = 0.5 * (hk[i * n + j] + hk[j * n + i]);
                }
            }
            return Ok(x);
        }
    }
    Err(Error::invalid(
        "A",
        "(Riccati)",
        "the doubling iteration did not converge: is (A, B) stabilisable?",
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_dare_matches_the_quadratic_root() {
        // n = m = 1: b² x² + (r − a² r − q b²) x − q r = 0, positive root
        let (a, b, q, r) = (0.9f64, 1.0f64, 2.0f64, 3.0f64);
        let x = solve_dare(&[a], &[b], &[q], &[r], 1, 1).unwrap()[0];
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let root = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert!((x / root - 1.0).abs() < 1e-14, "{x} vs {root}");
    }
}
