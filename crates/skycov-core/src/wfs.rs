//! Shack-Hartmann measurement model: the Zernike-to-average-slope matrix over an annular pupil.
//!
//! Coordinates are normalised to the pupil radius (pupil = annulus ε ≤ ρ ≤ 1, sub-apertures
//! tile [−1, 1]² in N×N squares). The slope of sub-aperture k for mode j is the average over
//! its illuminated area of ∂Z_j/∂x (or ∂y), so a coefficient a (metres of OPD) produces the
//! angle D_kj · a / R radians (R = D_tel/2); γ_T = D(Z2) = 2 for a full-aperture sensor
//! [seed §2.2]. Integrals are exact up to quadrature of smooth functions: along x the
//! gradient integrates to Z at the ends of each illuminated chord (fundamental theorem of
//! calculus); along y Gauss–Legendre runs on pieces between the points where the chord's ends
//! change nature (square edge, outer or inner circle), circle ends being parametrised by angle
//! so that the integrand stays smooth.

use crate::error::{Error, Result};
use crate::special::gauss_legendre;
use crate::zernike::Mode;

/// One valid sub-aperture: grid indices, bounds (normalised pupil units) and illuminated fraction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Subaperture {
    pub ix: usize,
    pub iy: usize,
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
    pub fill: f64,
}

const QUAD_POINTS: usize = 24;

#[derive(Clone, Copy, Debug, PartialEq)]
enum End {
    Const(f64),
    /// u = σ √(r² − v²)
    Circle {
        r: f64,
        sigma: f64,
    },
}

impl End {
    fn at(&self, v: f64) -> f64 {
        match *self {
            End::Const(u) => u,
            End::Circle { r, sigma } => sigma * (r * r - v * v).max(0.0).sqrt(),
        }
    }
}

/// Illuminated chords {u : (u, v) in the annulus, u0 ≤ u ≤ u1} at v, as (start, end) ends.
fn chords(u0: f64, u1: f64, v: f64, eps: f64) -> Vec<(End, End)> {
    let mut out = Vec::with_capacity(2);
    if v.abs() >= 1.0 {
        return out;
    }
    let c1 = (1.0 - v * v).sqrt();
    let lo = if u0 >= -c1 {
        End::Const(u0)
    } else {
        End::Circle { r: 1.0, sigma: -1.0 }
    };
    let hi = if u1 <= c1 {
        End::Const(u1)
    } else {
        End::Circle { r: 1.0, sigma: 1.0 }
    };
    if lo.at(v) >= hi.at(v) {
        return out;
    }
    if eps > 0.0 && v.abs() < eps {
        let ce = (eps * eps - v * v).sqrt();
        // Left part [lo, min(hi, −ce)], right part [max(lo, ce), hi].
        if lo.at(v) < -ce {
            let end = if hi.at(v) <= -ce {
                hi
            } else {
                End::Circle { r: eps, sigma: -1.0 }
            };
            out.push((lo, end));
        }
        if hi.at(v) > ce {
            let start = if lo.at(v) >= ce {
                lo
            } else {
                End::Circle { r: eps, sigma: 1.0 }
            };
            out.push((start, hi));
        }
    } else {
        out.push((lo, hi));
    }
    out
}

/// ∫_{va}^{vb} g(end(v), v) dv for one chord end, smooth by construction.
fn integrate_end(end: End, va: f64, vb: f64, g: &dyn Fn(f64, f64) -> f64, gl: &(Vec<f64>, Vec<f64>)) -> f64 {
    let (xs, ws) = gl;
    match end {
        End::Const(u) => {
            let h = 0.5 * (vb - va);
            xs.iter()
                .zip(ws)
                .map(|(x, w)| w * g(u, va + h * (x + 1.0)))
                .sum::<f64>()
                * h
        }
        End::Circle { r, sigma } => {
            // v = r sin θ, u = σ r cos θ, dv = r cos θ dθ.
            let ta = (va / r).clamp(-1.0, 1.0).asin();
            let tb = (vb / r).clamp(-1.0, 1.0).asin();
            let h = 0.5 * (tb - ta);
            xs.iter()
                .zip(ws)
                .map(|(x, w)| {
                    let t = ta + h * (x + 1.0);
                    w * g(sigma * r * t.cos(), r * t.sin()) * r * t.cos()
                })
                .sum::<f64>()
                * h
        }
    }
}

/// ∫∫ over (square [u0,u1]×[v0,v1]) ∩ annulus of ∂G/∂u, given the antiderivative G(u, v).
fn region_integral(u0: f64, u1: f64, v0: f64, v1: f64, eps: f64, g: &dyn Fn(f64, f64) -> f64) -> f64 {
    let gl = gauss_legendre(QUAD_POINTS);
    let mut breaks = vec![v0, v1];
    for r in [1.0, eps] {
        if r <= 0.0 {
            continue;
        }
        breaks.push(r);
        breaks.push(-r);
        for u in [u0, u1] {
            if u.abs() < r {
                let v = (r * r - u * u).sqrt();
                breaks.push(v);
                breaks.push(-v);
            }
        }
    }
    breaks.retain(|&b| b >= v0 && b <= v1);
    breaks.sort_by(|a, b| a.partial_cmp(b).unwrap());
    breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-15);
    let mut total = 0.0;
    for w in breaks.windows(2) {
        let (va, vb) = (w[0], w[1]);
        if vb - va < 1e-15 {
            continue;
        }
        // The nature of the chord ends is constant on a piece; test it off-centre, away from
        // tangency points (v = 0 where a square edge touches a circle, e.g. N = 1).
        for (start, end) in chords(u0, u1, va + 0.381_966 * (vb - va), eps) {
            total += integrate_end(end, va, vb, g, &gl) - integrate_end(start, va, vb, g, &gl);
        }
    }
    total
}

fn check_grid(n_subapertures: usize, obstruction: f64, fill_threshold: f64) -> Result<()> {
    if n_subapertures == 0 || n_subapertures > 200 {
        return Err(Error::invalid(
            "n_subapertures",
            n_subapertures,
            "must be between 1 and 200",
        ));
    }
    if !(obstruction.is_finite() && (0.0..1.0).contains(&obstruction)) {
        return Err(Error::invalid("obstruction", obstruction, "must be in [0, 1)"));
    }
    if !(fill_threshold.is_finite() && fill_threshold > 0.0 && fill_threshold <= 1.0) {
        return Err(Error::invalid(
            "fill_threshold",
            fill_threshold,
            "must be in (0, 1]",
        ));
    }
    Ok(())
}

/// Sub-apertures of an N×N lenslet array whose illuminated fraction is ≥ `fill_threshold`,
/// in row-major order (iy, then ix), iy = 0 at y = −1.
pub fn valid_subapertures(
    n_subapertures: usize,
    obstruction: f64,
    fill_threshold: f64,
) -> Result<Vec<Subaperture>> {
    check_grid(n_subapertures, obstruction, fill_threshold)?;
    let n = n_subapertures;
    let side = 2.0 / n as f64;
    let mut out = Vec::new();
    for iy in 0..n {
        for ix in 0..n {
            let (x0, x1) = (-1.0 + ix as f64 * side, -1.0 + (ix + 1) as f64 * side);
            let (y0, y1) = (-1.0 + iy as f64 * side, -1.0 + (iy + 1) as f64 * side);
            let area = region_integral(x0, x1, y0, y1, obstruction, &|u, _| u);
            let fill = area / (side * side);
            if fill >= fill_threshold * (1.0 - 1e-12) {
                out.push(Subaperture {
                    ix,
                    iy,
                    x0,
                    x1,
                    y0,
                    y1,
                    fill,
                });
            }
        }
    }
    Ok(out)
}

/// Zernike-to-average-slope matrix D (dimensionless, normalised pupil units), shape
/// (2·n_valid) × n_modes row-major: rows 0..n_valid are x-slopes, then y-slopes, in the order
/// of [`valid_subapertures`].
pub fn slope_matrix(
    n_subapertures: usize,
    obstruction: f64,
    fill_threshold: f64,
    modes: &[u32],
) -> Result<(Vec<f64>, Vec<Subaperture>)> {
    if modes.is_empty() {
        return Err(Error::invalid("modes", "[]", "at least one Noll index is needed"));
    }
    let modes: Vec<Mode> = modes.iter().map(|&j| Mode::from_noll(j)).collect::<Result<_>>()?;
    let subs = valid_subapertures(n_subapertures, obstruction, fill_threshold)?;
    let nv = subs.len();
    let nm = modes.len();
    let mut d = vec![0.0; 2 * nv * nm];
    for (k, s) in subs.iter().enumerate() {
        let area = s.fill * (s.x1 - s.x0) * (s.y1 - s.y0);
        for (c, mode) in modes.iter().enumerate() {
            // x-slope: u = x, v = y, antiderivative of ∂Z/∂x along x is Z itself.
            let gx = region_integral(s.x0, s.x1, s.y0, s.y1, obstruction, &|u, v| mode.eval(u, v));
            // y-slope: u = y, v = x.
            let gy = region_integral(s.y0, s.y1, s.x0, s.x1, obstruction, &|u, v| mode.eval(v, u));
            d[k * nm + c] = gx / area;
            d[(nv + k) * nm + c] = gy / area;
        }
    }
    Ok((d, subs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_aperture_tilt_gain_is_two() {
        for eps in [0.0, 0.28] {
            let (d, subs) = slope_matrix(1, eps, 0.5, &[2, 3, 4, 8]).unwrap();
            assert_eq!(subs.len(), 1);
            // rows: x then y; columns Z2 Z3 Z4 Z8
            assert!((d[0] - 2.0).abs() < 1e-13);
            assert!(d[1].abs() < 1e-13 && d[2].abs() < 1e-13);
            assert!((d[4 + 1] - 2.0).abs() < 1e-13);
            // D_x(Z8) = √8 (1 + 3ε²) (divergence theorem on the annulus).
            assert!(
                (d[3] - 8f64.sqrt() * (1.0 + 3.0 * eps * eps)).abs() < 1e-12,
                "{}",
                d[3]
            );
            let fill = std::f64::consts::PI * (1.0 - eps * eps) / 4.0;
            assert!((subs[0].fill - fill).abs() < 1e-13);
        }
    }

    #[test]
    fn areas_add_up_to_the_annulus() {
        for n in [2, 4, 10, 20] {
            let subs = valid_subapertures(n, 0.28, 1e-9).unwrap();
            let side = 2.0 / n as f64;
            let total: f64 = subs.iter().map(|s| s.fill * side * side).sum();
            let expect = std::f64::consts::PI * (1.0 - 0.28 * 0.28);
            assert!((total - expect).abs() < 1e-11, "N={n}: {total} vs {expect}");
        }
    }

    #[test]
    fn tilt_slopes_are_uniform_and_focus_is_radial() {
        let (d, subs) = slope_matrix(10, 0.28, 0.5, &[2, 4]).unwrap();
        let nv = subs.len();
        for k in 0..nv {
            assert!((d[k * 2] - 2.0).abs() < 1e-12);
            // Z4 = √3 (2ρ² − 1): ∂/∂x = 4√3 x; the area average is 4√3 times the x-centroid.
            let s = subs[k];
            let cx = region_integral(s.x0, s.x1, s.y0, s.y1, 0.28, &|u, _| 0.5 * u * u)
                / (s.fill * (s.x1 - s.x0) * (s.y1 - s.y0));
            assert!((d[k * 2 + 1] - 4.0 * 3f64.sqrt() * cx).abs() < 1e-12);
        }
    }

    #[test]
    fn rejects_bad_grids() {
        assert!(valid_subapertures(0, 0.0, 0.5)
            .unwrap_err()
            .to_string()
            .contains("n_subapertures"));
        assert!(valid_subapertures(4, 1.2, 0.5)
            .unwrap_err()
            .to_string()
            .contains("obstruction"));
        assert!(valid_subapertures(4, 0.2, 0.0)
            .unwrap_err()
            .to_string()
            .contains("fill_threshold"));
    }
}
