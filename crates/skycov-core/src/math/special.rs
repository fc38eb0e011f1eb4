//! Special functions: Bessel functions of the first kind of integer order, the Gamma function,
//! and Gauss–Legendre nodes.
//!
//! Formulas: DLMF §10.2 (power series), §10.17 (Hankel asymptotic expansion), §10.74 (Miller's
//! backward recurrence normalised with J0 + 2ΣJ_2k = 1, DLMF 10.12.4); Stirling series for ln Γ
//! (DLMF 5.11.1) with the recurrence Γ(x+1) = xΓ(x) and the reflection formula (DLMF 5.5.3);
//! Gauss–Legendre nodes by Newton iteration on the three-term Legendre recurrence (A&S 25.4.29).

use std::f64::consts::PI;

/// Largest integer order supported by [`bessel_j_all`] (the covariance core needs ≤ 2·n_max + 2).
pub const BESSEL_MAX_ORDER: usize = 128;

/// J_0(x), …, J_nmax(x) for x ≥ 0, written to `out[0..=nmax]`.
///
/// Relative accuracy ≈ 1e-14 where |J_n| is not tiny, absolute ≈ 1e-15 everywhere
/// (checked against the integral representation in the tests). Negative x is handled through
/// J_n(−x) = (−1)^n J_n(x).
pub fn bessel_j_all(x: f64, nmax: usize, out: &mut [f64]) {
    debug_assert!(out.len() > nmax);
    debug_assert!(nmax <= BESSEL_MAX_ORDER);
    if x < 0.0 {
        bessel_j_all(-x, nmax, out);
        for (n, v) in out.iter_mut().enumerate().take(nmax + 1) {
            if n % 2 == 1 {
                *v = -*v;
            }
        }
        return;
    }
    if x == 0.0 {
        out[0] = 1.0;
        for v in out.iter_mut().take(nmax + 1).skip(1) {
            *v = 0.0;
        }
        return;
    }
    if x < 6.0 {
        series_then_downward(x, nmax, out);
    } else if x >= 17.0 && x >= 2.0 * nmax as f64 {
        asymptotic_then_forward(x, nmax, out);
    } else {
        miller(x, nmax, out);
    }
}

/// J_n(x) of one integer order n (convenience wrapper; the hot paths use [`bessel_j_all`]).
pub fn bessel_j(n: usize, x: f64) -> f64 {
    let mut buf = [0.0; BESSEL_MAX_ORDER + 1];
    bessel_j_all(x, n, &mut buf);
    buf[n]
}

/// Power series (DLMF 10.2.2) for the two highest orders, then the downward recurrence
/// J_{k-1} = (2k/x) J_k − J_{k+1}, which is stable for Bessel J. Used for x < 6, where the
/// series terms stay below ~e^x/(2πx) and cancellation costs at most two digits.
fn series_then_downward(x: f64, nmax: usize, out: &mut [f64]) {
    let top = nmax.max(1);
    let jn_top = series(top, x);
    let jn_below = series(top - 1, x);
    if nmax == 0 {
        out[0] = jn_below;
        return;
    }
    out[top] = jn_top;
    out[top - 1] = jn_below;
    let mut k = top - 1;
    while k >= 1 {
        out[k - 1] = (2.0 * k as f64 / x) * out[k] - out[k + 1];
        k -= 1;
    }
}

fn series(n: usize, x: f64) -> f64 {
    let h = 0.5 * x;
    // (x/2)^n / n!
    let mut lead = 1.0;
    for k in 1..=n {
        lead *= h / k as f64;
    }
    if lead == 0.0 {
        return 0.0;
    }
    let q = -h * h;
    let mut term = 1.0;
    let mut sum = 1.0;
    for k in 1..200 {
        term *= q / (k as f64 * (k + n) as f64);
        sum += term;
        if term.abs() < 1e-17 * sum.abs() {
            break;
        }
    }
    lead * sum
}

/// Miller's backward recurrence from an order well above max(nmax, x), normalised with
/// J0 + 2 Σ_{k≥1} J_2k = 1 (DLMF 10.12.4). Rescales on the way to avoid overflow.
fn miller(x: f64, nmax: usize, out: &mut [f64]) {
    let big = (nmax as f64).max(x);
    let mut m = (big + 8.0 + (40.0 * big).sqrt()) as usize;
    if m % 2 == 1 {
        m += 1;
    }
    let two_over_x = 2.0 / x;
    let mut jp1 = 0.0; // J_{k+1}
    let mut jk = 1e-300_f64.sqrt(); // J_k, arbitrary tiny start
    let mut norm = 0.0;
    for v in out.iter_mut().take(nmax + 1) {
        *v = 0.0;
    }
    let mut k = m;
    loop {
        if k <= nmax {
            out[k] = jk;
        }
        if k % 2 == 0 {
            norm += if k == 0 { jk } else { 2.0 * jk };
        }
        if k == 0 {
            break;
        }
        let jm1 = k as f64 * two_over_x * jk - jp1;
        jp1 = jk;
        jk = jm1;
        k -= 1;
        if jk.abs() > 1e250 {
            let s = 1e-250;
            jk *= s;
            jp1 *= s;
            norm *= s;
            for v in out.iter_mut().take(nmax + 1) {
                *v *= s;
            }
        }
    }
    let inv = 1.0 / norm;
    for v in out.iter_mut().take(nmax + 1) {
        *v *= inv;
    }
}

/// Hankel asymptotic expansion (DLMF 10.17.3) for J0 and J1, then the forward recurrence, stable
/// for n < x. Used for x ≥ max(17, 2·nmax), where the smallest term of the divergent series
/// (near k ≈ 2x) is below 1e-15.
fn asymptotic_then_forward(x: f64, nmax: usize, out: &mut [f64]) {
    out[0] = hankel_asymptotic(0.0, x);
    if nmax == 0 {
        return;
    }
    out[1] = hankel_asymptotic(1.0, x);
    for k in 1..nmax {
        out[k + 1] = (2.0 * k as f64 / x) * out[k] - out[k - 1];
    }
}

fn hankel_asymptotic(nu: f64, x: f64) -> f64 {
    let mu = 4.0 * nu * nu;
    // a_k(ν)/x^k computed incrementally: a_k = a_{k-1} (μ − (2k−1)²) / (8k).
    let mut p = 1.0;
    let mut q = 0.0;
    let mut ak = 1.0;
    for k in 1..40 {
        let kk = k as f64;
        ak *= (mu - (2.0 * kk - 1.0).powi(2)) / (8.0 * kk * x);
        // P gets the even k with sign (−1)^{k/2}; Q the odd k with sign (−1)^{(k−1)/2}.
        match k % 4 {
            0 => p += ak,
            1 => q += ak,
            2 => p -= ak,
            _ => q -= ak,
        }
        if ak.abs() < 1e-17 {
            break;
        }
    }
    let omega = x - 0.5 * nu * PI - 0.25 * PI;
    (2.0 / (PI * x)).sqrt() * (p * omega.cos() - q * omega.sin())
}

/// ln Γ(x) for x > 0: Stirling series (DLMF 5.11.1) after shifting x above 15.
pub fn ln_gamma(x: f64) -> f64 {
    debug_assert!(x > 0.0);
    let mut z = x;
    let mut shift = 0.0;
    while z < 15.0 {
        shift += z.ln();
        z += 1.0;
    }
    let z2 = z * z;
    let series = 1.0 / (12.0 * z) - 1.0 / (360.0 * z * z2) + 1.0 / (1260.0 * z * z2 * z2)
        - 1.0 / (1680.0 * z * z2 * z2 * z2)
        + 1.0 / (1188.0 * z * z2 * z2 * z2 * z2);
    (z - 0.5) * z.ln() - z + 0.5 * (2.0 * PI).ln() + series - shift
}

/// Γ(x) for real x that is not a non-positive integer (reflection formula for x < 0.5).
pub fn gamma(x: f64) -> f64 {
    if x < 0.5 {
        PI / ((PI * x).sin() * gamma(1.0 - x))
    } else {
        ln_gamma(x).exp()
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1] (n ≥ 1).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    let nf = n as f64;
    for i in 0..n.div_ceil(2) {
        let mut z = (PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (p, d) = legendre_and_derivative(n, z);
            dp = d;
            let dz = p / d;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let (_, d) = legendre_and_derivative(n, z);
        if d.is_finite() {
            dp = d;
        }
        let w = 2.0 / ((1.0 - z * z) * dp * dp);
        nodes[i] = -z;
        nodes[n - 1 - i] = z;
        weights[i] = w;
        weights[n - 1 - i] = w;
    }
    (nodes, weights)
}

fn legendre_and_derivative(n: usize, z: f64) -> (f64, f64) {
    let mut p0 = 1.0;
    let mut p1 = z;
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let kf = k as f64;
        let p2 = ((2.0 * kf - 1.0) * z * p1 - (kf - 1.0) * p0) / kf;
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (z * p1 - p0) / (z * z - 1.0);
    (p1, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Independent truth: Bessel's integral J_n(x) = (1/π)∫_0^π cos(nτ − x sin τ) dτ. The
    /// integrand is smooth and periodic, so the trapezoid rule converges geometrically; 2000
    /// points give ~1e-15 for x ≤ 400.
    fn bessel_integral(n: usize, x: f64) -> f64 {
        let m = 4000;
        let h = PI / m as f64;
        let mut s = 0.0;
        for k in 0..=m {
            let t = k as f64 * h;
            let w = if k == 0 || k == m { 0.5 } else { 1.0 };
            s += w * (n as f64 * t - x * t.sin()).cos();
        }
        s * h / PI
    }

    #[test]
    fn bessel_matches_integral_representation_all_regimes() {
        // Covers series (x<6), Miller (6 ≤ x < 17 or x < 2n) and asymptotic (x ≥ 17) branches.
        let xs = [
            1e-6, 0.3, 1.0, 2.5, 5.99, 6.0, 9.7, 12.0, 16.99, 17.0, 17.3, 24.9, 25.0, 31.4, 47.0, 120.0,
            400.0,
        ];
        let mut buf = vec![0.0; 41];
        for &x in &xs {
            bessel_j_all(x, 40, &mut buf);
            for n in 0..=40 {
                let truth = bessel_integral(n, x);
                assert!(
                    (buf[n] - truth).abs() < 2e-14 * (1.0 + truth.abs()),
                    "J_{n}({x}) = {} vs {}",
                    buf[n],
                    truth
                );
            }
        }
    }

    #[test]
    fn bessel_small_argument_relative_accuracy() {
        // J_n(x) ≈ (x/2)^n/n! for tiny x: relative accuracy matters for the low-frequency end
        // of the covariance integrals.
        let x = 1e-4;
        let mut buf = vec![0.0; 11];
        bessel_j_all(x, 10, &mut buf);
        let mut lead = 1.0;
        for (n, &v) in buf.iter().enumerate() {
            if n > 0 {
                lead *= 0.5 * x / n as f64;
            }
            let next = -(0.5 * x).powi(2) / (n as f64 + 1.0);
            assert!((v / (lead * (1.0 + next)) - 1.0).abs() < 1e-12, "n={n}");
        }
    }

    #[test]
    fn bessel_sum_rule() {
        // DLMF 10.23.3: J0² + 2 Σ Jn² = 1.
        let mut buf = vec![0.0; 129];
        for &x in &[0.5, 7.0, 33.0, 80.0] {
            bessel_j_all(x, 128, &mut buf);
            let s: f64 = buf[0] * buf[0] + 2.0 * buf[1..].iter().map(|v| v * v).sum::<f64>();
            assert!((s - 1.0).abs() < 1e-13, "x={x}: {s}");
        }
    }

    #[test]
    fn gamma_known_values() {
        assert!((gamma(0.5) - PI.sqrt()).abs() < 1e-14);
        assert!((gamma(5.0) - 24.0).abs() < 1e-12);
        assert!((gamma(1.0 / 3.0) - 2.678_938_534_707_747_6).abs() < 1e-13);
        // Reflection: Γ(−7/6) = π / (sin(−7π/6) Γ(13/6)); Γ(13/6) = (7/6)(1/6)Γ(1/6).
        let g16 = 5.566_316_001_780_235;
        let expect = PI / ((-7.0 * PI / 6.0).sin() * (7.0 / 6.0) * (1.0 / 6.0) * g16);
        assert!((gamma(-7.0 / 6.0) / expect - 1.0).abs() < 1e-13);
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in [1, 2, 5, 10, 16, 33] {
            let (x, w) = gauss_legendre(n);
            for deg in 0..(2 * n) {
                let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(deg as i32)).sum();
                let exact = if deg % 2 == 1 {
                    0.0
                } else {
                    2.0 / (deg as f64 + 1.0)
                };
                assert!((q - exact).abs() < 1e-13, "n={n} deg={deg}: {q} vs {exact}");
            }
        }
    }
}
