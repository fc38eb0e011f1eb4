//! Zernike polynomials in Noll's (1976) convention.
//!
//! Z_j(ρ, θ) = √(n+1) R_n^m(ρ) × {√2 cos mθ (j even, m≠0); √2 sin mθ (j odd, m≠0); 1 (m=0)},
//! unit rms over the unit disk; j = 1 piston, 2 = tip (2ρ cos θ, along x), 3 = tilt (along y).
//! R_n^m(ρ) = Σ_s (−1)^s (n−s)! / (s! ((n+m)/2−s)! ((n−m)/2−s)!) ρ^{n−2s}  [Noll 1976, eq. 2].
//!
//! Fourier transform over the pupil, with the pupil-weighted projection
//! a_j = (1/πR²)∫_{|r|<R} Z_j(r/R) φ(r) d²r and M_j(f) = (1/πR²)∫ Z_j(r/R) e^{−2πi f·r} d²r:
//! M_j(f, φ) = √(n+1) (−i)^m (−1)^{(n−m)/2} J_{n+1}(πfD)/(πfD/2) × T_j(φ)   [Noll 1976, eq. 8,
//! with the e^{−2πi} sign convention], f in cycles per metre, D = 2R.

use crate::error::{Error, Result};
use crate::special::bessel_j_all;

/// Highest radial order supported (Noll j ≤ 231).
pub const MAX_RADIAL_ORDER: u32 = 20;

/// Angular factor of a Zernike mode: 1 (m = 0), √2 cos mθ or √2 sin mθ.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Azimuth {
    Cos,
    Sin,
}

/// One Zernike mode in Noll indexing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mode {
    pub j: u32,
    pub n: u32,
    pub m: u32,
    pub azimuth: Azimuth,
}

impl Mode {
    /// Mode from Noll index j ≥ 1.
    pub fn from_noll(j: u32) -> Result<Self> {
        if j < 1 {
            return Err(Error::invalid(
                "modes entry",
                j,
                "Noll indices start at 1 (piston)",
            ));
        }
        let (n, m) = noll_to_nm(j);
        if n > MAX_RADIAL_ORDER {
            return Err(Error::invalid(
                "modes entry",
                j,
                format!("Noll index ≤ 231 (radial order ≤ {MAX_RADIAL_ORDER})"),
            ));
        }
        let azimuth = if m == 0 || j % 2 == 0 {
            Azimuth::Cos
        } else {
            Azimuth::Sin
        };
        Ok(Mode { j, n, m, azimuth })
    }

    /// √(n+1) (and √2 for m ≠ 0) normalisation: unit rms over the disk.
    pub fn norm(&self) -> f64 {
        let base = ((self.n + 1) as f64).sqrt();
        if self.m == 0 {
            base
        } else {
            base * std::f64::consts::SQRT_2
        }
    }

    /// Angular factor T_j(θ) without the √2: cos mθ, sin mθ, or 1.
    pub fn angular(&self, theta: f64) -> f64 {
        match self.azimuth {
            Azimuth::Cos => (self.m as f64 * theta).cos(),
            Azimuth::Sin => (self.m as f64 * theta).sin(),
        }
    }

    /// Z_j at polar coordinates (ρ, θ) on the unit disk (no pupil mask applied).
    pub fn eval_polar(&self, rho: f64, theta: f64) -> f64 {
        self.norm() * radial(self.n, self.m, rho) * self.angular(theta)
    }

    /// Z_j at Cartesian (x, y) on the unit disk (no pupil mask applied).
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        self.eval_polar(x.hypot(y), y.atan2(x))
    }
}

/// Noll index j → (n, m), m ≥ 0 [Noll 1976, Table I ordering].
pub fn noll_to_nm(j: u32) -> (u32, u32) {
    assert!(j >= 1);
    // n is the largest integer with n(n+1)/2 < j.
    let mut n = 0u32;
    while (n + 1) * (n + 2) / 2 < j {
        n += 1;
    }
    // Position inside the row, 0-based; the row holds n+1 modes sorted by increasing m, each
    // m > 0 appearing twice (cos for even j, sin for odd j).
    let k = j - n * (n + 1) / 2 - 1;
    let m = if n % 2 == 0 {
        2 * k.div_ceil(2)
    } else {
        2 * (k / 2) + 1
    };
    (n, m)
}

/// (n, m, azimuth) → Noll index. `Azimuth::Cos` is used for m = 0.
pub fn nm_to_noll(n: u32, m: u32, azimuth: Azimuth) -> Result<u32> {
    if m > n || (n - m) % 2 == 1 {
        return Err(Error::invalid(
            "m",
            m,
            format!("0 ≤ m ≤ n with n − m even (n = {n})"),
        ));
    }
    let first = n * (n + 1) / 2 + 1;
    for j in first..first + n + 1 {
        let (_, mm) = noll_to_nm(j);
        if mm == m {
            let az = if m == 0 || j % 2 == 0 {
                Azimuth::Cos
            } else {
                Azimuth::Sin
            };
            if m == 0 || az == azimuth {
                return Ok(j);
            }
        }
    }
    unreachable!("every valid (n, m) has a Noll index")
}

/// Zernike radial polynomial R_n^m(ρ) [Noll 1976, eq. 2].
pub fn radial(n: u32, m: u32, rho: f64) -> f64 {
    debug_assert!(m <= n && (n - m) % 2 == 0);
    let mut sum = 0.0;
    let half_plus = (n + m) / 2;
    let half_minus = (n - m) / 2;
    for s in 0..=half_minus {
        let c = factorial(n - s) / (factorial(s) * factorial(half_plus - s) * factorial(half_minus - s));
        let sign = if s % 2 == 0 { 1.0 } else { -1.0 };
        sum += sign * c * rho.powi((n - 2 * s) as i32);
    }
    sum
}

fn factorial(k: u32) -> f64 {
    (1..=k).fold(1.0, |a, b| a * b as f64)
}

/// Largest pupil grid side: 8192 pixels (an ELT pupil at 5 mm).
pub const MAX_GRID_PIX: usize = 8192;
/// Largest grid output, n_modes × n_pix²: 2^28 values (2 GiB of f64).
pub const MAX_GRID_VALUES: usize = 1 << 28;

/// [`eval_grid`] with its inputs checked before anything is allocated: 1 ≤ n_pix ≤
/// [`MAX_GRID_PIX`], n_modes · n_pix² ≤ [`MAX_GRID_VALUES`], obstruction in [0, 1).
pub fn grid(modes: &[Mode], n_pix: usize, obstruction: f64) -> Result<Vec<f64>> {
    if !(1..=MAX_GRID_PIX).contains(&n_pix) {
        return Err(Error::invalid(
            "n_pix",
            n_pix,
            format!("the grid side must be 1 … {MAX_GRID_PIX} pixels"),
        ));
    }
    let values = modes.len() * n_pix * n_pix;
    if values > MAX_GRID_VALUES {
        return Err(Error::invalid(
            "n_pix",
            n_pix,
            format!(
                "{} modes × {n_pix}² = {values} values: at most {MAX_GRID_VALUES} (2^28)",
                modes.len()
            ),
        ));
    }
    if !(obstruction.is_finite() && (0.0..1.0).contains(&obstruction)) {
        return Err(Error::invalid("obstruction", obstruction, "must be in [0, 1)"));
    }
    Ok(eval_grid(modes, n_pix, obstruction))
}

/// Evaluate modes on an n×n grid spanning [−1, 1]² (pixel centres); values outside the unit
/// disk (or inside the central obstruction ε) are 0. Output is mode-major, row-major (y, x).
/// Unchecked: inputs from users go through [`grid`].
pub fn eval_grid(modes: &[Mode], n_pix: usize, obstruction: f64) -> Vec<f64> {
    let mut out = vec![0.0; modes.len() * n_pix * n_pix];
    let step = 2.0 / n_pix as f64;
    for (k, mode) in modes.iter().enumerate() {
        for iy in 0..n_pix {
            let y = -1.0 + (iy as f64 + 0.5) * step;
            for ix in 0..n_pix {
                let x = -1.0 + (ix as f64 + 0.5) * step;
                let r = x.hypot(y);
                if r <= 1.0 && r >= obstruction {
                    out[(k * n_pix + iy) * n_pix + ix] = mode.eval(x, y);
                }
            }
        }
    }
    out
}

/// Radial part of the pupil Fourier transform, B_n(x) = J_{n+1}(x)/(x/2), x = πfD (B_0(0) = 1).
pub fn ft_radial(n: u32, x: f64) -> f64 {
    if x == 0.0 {
        return if n == 0 { 1.0 } else { 0.0 };
    }
    let mut buf = [0.0; crate::special::BESSEL_MAX_ORDER + 1];
    bessel_j_all(x, n as usize + 1, &mut buf);
    buf[n as usize + 1] / (0.5 * x)
}

/// Pupil Fourier transform M_j(f) (complex, as (re, im)) at spatial frequency (f cycles/m,
/// azimuth φ) for a pupil of diameter D, normalised so that a_j = ∫ φ̂(f) M_j*(f) d²f.
pub fn fourier_transform(mode: &Mode, f: f64, phi: f64, diameter: f64) -> (f64, f64) {
    let x = std::f64::consts::PI * f * diameter;
    let sign = if ((mode.n - mode.m) / 2) % 2 == 0 {
        1.0
    } else {
        -1.0
    };
    let amp = sign
        * ((mode.n + 1) as f64).sqrt()
        * ft_radial(mode.n, x)
        * if mode.m == 0 {
            1.0
        } else {
            std::f64::consts::SQRT_2
        }
        * mode.angular(phi);
    // (−i)^m
    match mode.m % 4 {
        0 => (amp, 0.0),
        1 => (0.0, -amp),
        2 => (-amp, 0.0),
        _ => (0.0, amp),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noll_table_start() {
        // Noll 1976 Table I.
        let expect = [
            (1, 0, 0),
            (2, 1, 1),
            (3, 1, 1),
            (4, 2, 0),
            (5, 2, 2),
            (6, 2, 2),
            (7, 3, 1),
            (8, 3, 1),
            (9, 3, 3),
            (10, 3, 3),
            (11, 4, 0),
            (12, 4, 2),
            (13, 4, 2),
            (14, 4, 4),
            (15, 4, 4),
            (16, 5, 1),
            (21, 5, 5),
            (22, 6, 0),
            (66, 10, 10),
        ];
        for (j, n, m) in expect {
            assert_eq!(noll_to_nm(j), (n, m), "j={j}");
        }
    }

    #[test]
    fn noll_roundtrip() {
        for j in 1..=231 {
            let mode = Mode::from_noll(j).unwrap();
            assert_eq!(nm_to_noll(mode.n, mode.m, mode.azimuth).unwrap(), j);
        }
        assert!(Mode::from_noll(0).is_err());
        assert!(Mode::from_noll(232).is_err());
    }

    #[test]
    fn tip_is_2x() {
        let z2 = Mode::from_noll(2).unwrap();
        let z3 = Mode::from_noll(3).unwrap();
        assert!((z2.eval(0.3, -0.4) - 0.6).abs() < 1e-15);
        assert!((z3.eval(0.3, -0.4) + 0.8).abs() < 1e-15);
        let z4 = Mode::from_noll(4).unwrap();
        assert!((z4.eval(0.6, 0.0) - 3f64.sqrt() * (2.0 * 0.36 - 1.0)).abs() < 1e-14);
    }

    #[test]
    fn grid_size_is_bounded_before_allocation() {
        let z2 = [Mode::from_noll(2).unwrap()];
        let err = grid(&z2, 1_000_000, 0.0).unwrap_err().to_string();
        assert!(
            err.contains("invalid n_pix = 1000000") && err.contains("8192"),
            "{err}"
        );
        let all: Vec<Mode> = (1..=66).map(|j| Mode::from_noll(j).unwrap()).collect();
        let err = grid(&all, 4096, 0.0).unwrap_err().to_string();
        assert!(err.contains("n_pix = 4096") && err.contains("66 modes"), "{err}");
        assert!(grid(&z2, 0, 0.0).is_err() && grid(&z2, 8, 1.0).is_err());
        assert_eq!(grid(&z2, 8, 0.0).unwrap(), eval_grid(&z2, 8, 0.0));
    }

    /// Orthonormality over the unit disk by Gauss–Legendre in ρ (exact for polynomials) and
    /// the trapezoid rule in θ (exact for trigonometric polynomials of degree < number of points).
    /// Each mode is evaluated once on the 24 × 64 nodes, the pairs summed from those values (the
    /// same products in the same order as evaluating per pair).
    #[test]
    fn orthonormal_on_disk_up_to_j66() {
        let (xg, wg) = crate::special::gauss_legendre(24);
        let nt = 64;
        let modes: Vec<Mode> = (1..=66).map(|j| Mode::from_noll(j).unwrap()).collect();
        let nodes: Vec<(f64, f64, f64)> = xg
            .iter()
            .zip(&wg)
            .flat_map(|(x, &w)| {
                let rho = 0.5 * (x + 1.0);
                (0..nt).map(move |k| (w, rho, 2.0 * std::f64::consts::PI * k as f64 / nt as f64))
            })
            .collect();
        let values: Vec<Vec<f64>> = modes
            .iter()
            .map(|m| nodes.iter().map(|&(_, rho, th)| m.eval_polar(rho, th)).collect())
            .collect();
        for (a, va) in modes.iter().zip(&values) {
            for (b, vb) in modes.iter().zip(&values) {
                let mut s = 0.0;
                for (&(w, rho, _), (za, zb)) in nodes.iter().zip(va.iter().zip(vb)) {
                    s += 0.5 * w * rho * za * zb;
                }
                s *= 2.0 * std::f64::consts::PI / nt as f64 / std::f64::consts::PI;
                let expect = if a.j == b.j { 1.0 } else { 0.0 };
                assert!((s - expect).abs() < 1e-12, "<Z{} Z{}> = {s}", a.j, b.j);
            }
        }
    }
}
