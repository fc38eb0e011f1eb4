//! Matrix exponential, for the exact discretisation of the mirrors' continuous dynamics.

use super::linalg::matmul;

/// Matrix exponential of a small dense n×n matrix: scaling and squaring with a degree-18
/// Taylor series (the scaled norm is ≤ 0.5, so the truncation error is below 1e-17)
/// [Moler & Van Loan 2003].
pub fn expm(m: &[f64], n: usize) -> Vec<f64> {
    let norm = (0..n)
        .map(|i| (0..n).map(|j| m[i * n + j].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut s = 0;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        s += 1;
    }
    let a: Vec<f64> = m.iter().map(|v| v * scale).collect();
    let mut result = vec![0.0; n * n];
    let mut term = vec![0.0; n * n];
    for i in 0..n {
        result[i * (n + 1)] = 1.0;
        term[i * (n + 1)] = 1.0;
    }
    for k in 1..=18 {
        let mut next = matmul(&term, &a, n, n, n);
        for v in next.iter_mut() {
            *v /= k as f64;
        }
        for i in 0..n * n {
            result[i] += next[i];
        }
        term = next;
    }
    for _ in 0..s {
        result = matmul(&result, &result, n, n, n);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_matches_closed_form_rotation() {
        // exp([[0, w],[−w, 0]]) = [[cos w, sin w], [−sin w, cos w]]
        let mut m = [0.0; 36];
        m[1] = 3.0;
        m[6] = -3.0;
        let e = expm(&m, 6);
        assert!((e[0] - 3f64.cos()).abs() < 1e-13 && (e[1] - 3f64.sin()).abs() < 1e-13);
        assert!((e[14] - 1.0).abs() < 1e-15);
    }
}
