//! Reconstructors from each star's own tip/tilt estimate [seed §4.2]:
//! - GLAO-like average, R = (1/K)[E_1 … E_K];
//! - virtual DMs over two layers [Correia et al. 2013; seed §4.2]: a ground layer carrying
//!   tip/tilt and an altitude layer (range h) carrying the meta-pupil's quadratic modes
//!   (focus, astigmatisms: the "plate-scale" modes, the only ones that give a tilt varying
//!   across the field), fitted by noise-weighted least squares to the stars' tip/tilt
//!   estimates and evaluated in the science direction. With tilt-only layers the two layers are
//!   indistinguishable and the estimate is the noise-weighted average of the stars' tilts — the
//!   GLAO average for equal noise (seed §4.2). Under-determined plate-scale modes (fewer than
//!   three stars) take the minimum-norm solution (regularisation 1e-9 of the normal matrix).

use super::cholesky::{cholesky, cholesky_solve};
use super::Reconstructor;
use crate::error::{Error, Result};

/// Pupil tip/tilt produced in direction (cx, cy) (footprint centre on the layer, metres) by the
/// quadratic modes (Noll 4, 5, 6) of a layer with normalisation radius `rm`, for a pupil of
/// radius `rp`: the gradient of a quadratic is linear, so its Zernike tilt over the footprint
/// is (rp/2)·∇f at the centre. Z4 = √3(2ρ² − 1), Z5 = 2√6 xy, Z6 = √6(x² − y²) (ρ = r/rm).
fn plate_scale_rows(cx: f64, cy: f64, rp: f64, rm: f64) -> [[f64; 3]; 2] {
    let k = 0.5 * rp / (rm * rm);
    let s3 = 3f64.sqrt();
    let s6 = 6f64.sqrt();
    [
        [k * 4.0 * s3 * cx, k * 2.0 * s6 * cy, k * 2.0 * s6 * cx],
        [k * 4.0 * s3 * cy, k * 2.0 * s6 * cx, -k * 2.0 * s6 * cy],
    ]
}

/// Per-star ingredients of the GLAO and virtual-DM reconstructors.
pub struct StarTilt<'a> {
    /// Star direction (rad).
    pub dir: (f64, f64),
    /// 2 × nm_i operator taking the star's measurements to its tip/tilt estimate (m).
    pub extract: &'a [f64],
    /// 2 × 2 noise covariance of that estimate (m²).
    pub tilt_noise: [f64; 4],
}

/// GLAO or virtual-DM reconstructor (2 × nm, nm = Σ nm_i, stars in order) into `r`.
/// `science` is the science direction (rad), `pupil_radius` in metres.
pub fn tilt_reconstructor(
    kind: Reconstructor,
    stars: &[StarTilt],
    science: (f64, f64),
    pupil_radius: f64,
    r: &mut Vec<f64>,
) -> Result<()> {
    let k = stars.len();
    if k == 0 {
        return Err(Error::invalid("stars", "[]", "at least one guide star"));
    }
    let nms: Vec<usize> = stars.iter().map(|s| s.extract.len() / 2).collect();
    let nm: usize = nms.iter().sum();
    r.clear();
    r.resize(2 * nm, 0.0);
    // per-star 2×2 weights applied to the star's tilt estimate, then mapped through `extract`
    let mut weights: Vec<[f64; 4]> = Vec::with_capacity(k);
    match kind {
        Reconstructor::GlaoAverage => {
            for _ in 0..k {
                weights.push([1.0 / k as f64, 0.0, 0.0, 1.0 / k as f64]);
            }
        }
        Reconstructor::VirtualDm { altitude_m } => {
            if !(altitude_m.is_finite() && altitude_m >= 0.0) {
                return Err(Error::invalid("altitude_m", altitude_m, "must be finite and ≥ 0"));
            }
            // unknowns u = [ground tip, ground tilt, b4, b5, b6]; t_i = A_i u
            let rows = |d: (f64, f64)| -> [[f64; 5]; 2] {
                let p = plate_scale_rows(altitude_m * d.0, altitude_m * d.1, pupil_radius, pupil_radius);
                [
                    [1.0, 0.0, p[0][0], p[0][1], p[0][2]],
                    [0.0, 1.0, p[1][0], p[1][1], p[1][2]],
                ]
            };
            let mut w_all = Vec::with_capacity(k);
            let mut nmat = [0.0; 25];
            for s in stars {
                let w = inv2(&s.tilt_noise).ok_or_else(|| {
                    Error::invalid(
                        "tilt_noise",
                        format!("{:?}", s.tilt_noise),
                        "must be positive definite",
                    )
                })?;
                let a = rows(s.dir);
                // N += Aᵀ W A
                for p in 0..5 {
                    for q in 0..5 {
                        let mut v = 0.0;
                        for i in 0..2 {
                            for j in 0..2 {
                                v += a[i][p] * w[i * 2 + j] * a[j][q];
                            }
                        }
                        nmat[p * 5 + q] += v;
                    }
                }
                w_all.push((a, w));
            }
            // minimum-norm plate-scale modes: a tiny ridge on them only
            let scale = (nmat[0] + nmat[6]).max(f64::MIN_POSITIVE);
            for p in 2..5 {
                nmat[p * 5 + p] += 1e-9 * scale;
            }
            let mut l = nmat;
            if !cholesky(&mut l, 5) {
                return Err(Error::invalid("virtual DM", "normal matrix", "is singular"));
            }
            // G = A_β N⁻¹ (2 × 5): solve N Gᵀ = A_βᵀ
            let ab = rows(science);
            let mut gt = [0.0; 10];
            for p in 0..5 {
                gt[p * 2] = ab[0][p];
                gt[p * 2 + 1] = ab[1][p];
            }
            cholesky_solve(&l, 5, &mut gt, 2);
            for (a, w) in &w_all {
                // weight_i = G A_iᵀ W_i (2 × 2)
                let mut aw = [[0.0; 2]; 5]; // A_iᵀ W_i
                for p in 0..5 {
                    for j in 0..2 {
                        aw[p][j] = (0..2).map(|i| a[i][p] * w[i * 2 + j]).sum();
                    }
                }
                let mut out = [0.0; 4];
                for r_ in 0..2 {
                    for j in 0..2 {
                        out[r_ * 2 + j] = (0..5).map(|p| gt[p * 2 + r_] * aw[p][j]).sum();
                    }
                }
                weights.push(out);
            }
        }
        Reconstructor::Mmse => {
            return Err(Error::invalid(
                "reconstructor",
                "mmse",
                "the MMSE reconstructor comes from Problem::mmse",
            ))
        }
    }
    let mut off = 0;
    for (s, (w, &ni)) in stars.iter().zip(weights.iter().zip(&nms)) {
        for a in 0..2 {
            for c in 0..ni {
                r[a * nm + off + c] = w[a * 2] * s.extract[c] + w[a * 2 + 1] * s.extract[ni + c];
            }
        }
        off += ni;
    }
    Ok(())
}

fn inv2(m: &[f64; 4]) -> Option<[f64; 4]> {
    let det = m[0] * m[3] - m[1] * m[2];
    (det > 0.0 && det.is_finite() && m[0] > 0.0).then(|| [m[3] / det, -m[1] / det, -m[2] / det, m[0] / det])
}

/// Relative pivot below which D_ttᵀD_tt counts as singular (as for the budget's sensor).
const PIVOT_TOL: f64 = 1e-10;

/// Least-squares tip/tilt of one star from its own slopes s = (2/D) D_u a + η [seed §4.3]:
/// â_tt = (D/2)(D_ttᵀD_tt)⁻¹ D_ttᵀ s on the tip/tilt columns of the dimensionless D_u
/// ((2 n_valid) × n_modes, tip and tilt first). Returns the 2 × (2 n_valid) operator (m per
/// rad of slope) and the estimate's noise per unit slope-noise variance, (D/2)²(D_ttᵀD_tt)⁻¹
/// (m² per rad², 2 × 2 row-major): the per-star ingredients of the GLAO average and the
/// virtual DM ([`StarTilt`]).
pub fn least_squares_tilt(d_u: &[f64], n_modes: usize, diameter_m: f64) -> Result<(Vec<f64>, [f64; 4])> {
    if n_modes < 2 || d_u.is_empty() || d_u.len() % n_modes != 0 || (d_u.len() / n_modes) % 2 != 0 {
        return Err(Error::invalid(
            "slope_matrix",
            format!("{} values for {n_modes} modes", d_u.len()),
            "(2 n_valid) × n_modes, n_modes ≥ 2 (tip, tilt first)",
        ));
    }
    if !(diameter_m.is_finite() && diameter_m > 0.0) {
        return Err(Error::invalid("diameter_m", diameter_m, "a diameter > 0 m"));
    }
    let ns = d_u.len() / n_modes;
    let mut g = [0.0; 4];
    for i in 0..2 {
        for j in 0..2 {
            g[i * 2 + j] = (0..ns).map(|r| d_u[r * n_modes + i] * d_u[r * n_modes + j]).sum();
        }
    }
    let tt_inv = super::cholesky::spd_inverse(&g, 2, PIVOT_TOL).ok_or_else(|| {
        Error::invalid(
            "slope_matrix",
            "tip/tilt columns",
            "the sensor must see tip and tilt",
        )
    })?;
    let k = 0.5 * diameter_m;
    let mut e = vec![0.0; 2 * ns];
    for a in 0..2 {
        for r in 0..ns {
            e[a * ns + r] = k * (tt_inv[a * 2] * d_u[r * n_modes] + tt_inv[a * 2 + 1] * d_u[r * n_modes + 1]);
        }
    }
    let shape = [
        tt_inv[0] * k * k,
        tt_inv[1] * k * k,
        tt_inv[2] * k * k,
        tt_inv[3] * k * k,
    ];
    Ok((e, shape))
}
