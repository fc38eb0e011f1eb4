//! The general slope-space study problem [seed §4.2, Fig. 8]: K stars, each seen by the same
//! N×N Shack-Hartmann (dimensionless Zernike-to-slope matrix D_u, any number of modes), slopes
//! s_i = (2/D) D_u a_i + η_i with η_i ~ N(0, σ_i² I). The unknowns are the "truth" modes
//! (Noll 2 … n_truth) at every star; the estimator models the first `n_est` of them (MMSE), or
//! uses each star's least-squares tip/tilt (GLAO average, virtual DM, [`super::tilt`]). The
//! error of the chosen reconstructor is evaluated on the full truth problem [seed eq. 14], so
//! unmodelled modes that produce average slope (coma, …) bias the estimate.
//!
//! Covariances (Σ_xx of the truth modes at the stars, Σ_yx with the science tip/tilt — at a
//! later time for frozen-flow prediction, [`crate::covariance::displacement`] — and Σ_yy) come
//! from [`crate::covariance`]; this file assembles H and Σ_η and runs [`Problem`].

use super::problem::{ErrorTerms, Problem, Workspace};
use super::tilt::{least_squares_tilt, tilt_reconstructor, StarTilt};
use super::Reconstructor;
use crate::error::{Error, Result};

/// One slope-space study problem (row-major matrices, star-major, mode-minor).
pub struct SlopeStudy<'a> {
    /// Dimensionless Zernike-to-slope matrix, (2 n_valid) × n_truth, tip and tilt first.
    pub d_u: &'a [f64],
    /// Truth modes per star (columns of `d_u`).
    pub n_truth: usize,
    /// Modes per star the MMSE estimator models (the first ones; 2 ≤ n_est ≤ n_truth).
    pub n_est: usize,
    pub diameter_m: f64,
    /// Star directions (rad; the virtual DM's geometry) and the science direction.
    pub stars_rad: &'a [(f64, f64)],
    pub science_rad: (f64, f64),
    /// Slope-noise variance of each star (rad² per slope).
    pub slope_noise: &'a [f64],
    /// Σ_xx (K n_truth square), Σ_yx (2 × K n_truth), Σ_yy (2 × 2), m².
    pub cxx: &'a [f64],
    pub cyx: &'a [f64],
    pub cyy: &'a [f64],
}

impl SlopeStudy<'_> {
    fn check(&self) -> Result<()> {
        let k = self.stars_rad.len();
        if k == 0 {
            return Err(Error::invalid("stars", "[]", "at least one guide star"));
        }
        if self.n_est < 2 || self.n_est > self.n_truth {
            return Err(Error::invalid(
                "n_est",
                self.n_est,
                format!("between 2 (tip, tilt) and the truth modes ({})", self.n_truth),
            ));
        }
        if self.slope_noise.len() != k {
            return Err(Error::invalid(
                "slope_noise",
                format!("{} values", self.slope_noise.len()),
                format!("one per star ({k})"),
            ));
        }
        if let Some(v) = self.slope_noise.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::invalid("slope_noise", v, "finite variances ≥ 0 rad²"));
        }
        Ok(())
    }
}

/// Error terms (m² per axis) of the chosen reconstructor and the reconstructor itself
/// (2 × K·(2 n_valid), m per rad of slope).
pub fn slope_space_error(s: &SlopeStudy, kind: Reconstructor) -> Result<(ErrorTerms, Vec<f64>)> {
    s.check()?;
    // the tip/tilt extraction also validates d_u and the diameter
    let (extract, tilt_shape) = least_squares_tilt(s.d_u, s.n_truth, s.diameter_m)?;
    let (k, ntm) = (s.stars_rad.len(), s.n_truth);
    let ns = s.d_u.len() / ntm;
    let (nx, nm) = (k * ntm, k * ns);
    // H = blockdiag((2/D) D_u), Σ_η = blockdiag(σ_i² I)
    let scale = 2.0 / s.diameter_m;
    let mut h = vec![0.0; nm * nx];
    let mut noise = vec![0.0; nm * nm];
    for i in 0..k {
        for r in 0..ns {
            let row = i * ns + r;
            for c in 0..ntm {
                h[row * nx + i * ntm + c] = scale * s.d_u[r * ntm + c];
            }
            noise[row * nm + row] = s.slope_noise[i];
        }
    }
    let full = Problem {
        nx,
        nm,
        cxx: s.cxx,
        cyx: s.cyx,
        cyy: s.cyy,
        h: Some(&h),
        noise: &noise,
    };
    let mut ws = Workspace::default();
    let r = match kind {
        Reconstructor::Mmse => mmse_on_modelled_modes(&full, k, ntm, s.n_est, &mut ws)?,
        kind => {
            let tilts: Vec<StarTilt> = s
                .stars_rad
                .iter()
                .zip(s.slope_noise)
                .map(|(&dir, &v)| StarTilt {
                    dir,
                    extract: &extract,
                    tilt_noise: tilt_shape.map(|x| v * x),
                })
                .collect();
            let mut r = Vec::new();
            tilt_reconstructor(kind, &tilts, s.science_rad, 0.5 * s.diameter_m, &mut r)?;
            r
        }
    };
    let t = full.assess(&r, &mut ws)?;
    Ok((t, r))
}

/// MMSE reconstructor of the estimator's model: the first `n_est` of the `ntm` truth modes of
/// every star (rows and columns of Σ_xx, columns of Σ_yx and H).
fn mmse_on_modelled_modes(
    full: &Problem,
    k: usize,
    ntm: usize,
    n_est: usize,
    ws: &mut Workspace,
) -> Result<Vec<f64>> {
    full_sizes(full)?;
    let (nx, nm) = (full.nx, full.nm);
    let keep: Vec<usize> = (0..k).flat_map(|i| i * ntm..i * ntm + n_est).collect();
    let nk = keep.len();
    let cxx: Vec<f64> = keep
        .iter()
        .flat_map(|&a| keep.iter().map(move |&b| full.cxx[a * nx + b]))
        .collect();
    let cyx: Vec<f64> = (0..2)
        .flat_map(|r| keep.iter().map(move |&b| full.cyx[r * nx + b]))
        .collect();
    let h_full = full.h.expect("slope-space problems have an H");
    let h: Vec<f64> = (0..nm)
        .flat_map(|i| keep.iter().map(move |&b| h_full[i * nx + b]))
        .collect();
    let p = Problem {
        nx: nk,
        nm,
        cxx: &cxx,
        cyx: &cyx,
        cyy: full.cyy,
        h: Some(&h),
        noise: full.noise,
    };
    p.mmse(ws)?;
    Ok(ws.r[..2 * nm].to_vec())
}

/// Sizes of the covariances against the assembled problem, checked before sub-selection.
fn full_sizes(p: &Problem) -> Result<()> {
    let nx = p.nx;
    for (name, len, want) in [
        ("cxx", p.cxx.len(), nx * nx),
        ("cyx", p.cyx.len(), 2 * nx),
        ("cyy", p.cyy.len(), 4),
    ] {
        if len != want {
            return Err(Error::invalid(
                name,
                format!("{len} values"),
                format!("expected {want}"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-slope-pair "sensor" seeing tip and tilt and one extra mode (coma-like, average
    /// slope 0.3 in x) — small enough to check by hand.
    const D_U: [f64; 6] = [1.0, 0.0, 0.3, 0.0, 1.0, 0.0];

    fn study<'a>(
        cxx: &'a [f64],
        cyx: &'a [f64],
        noise: &'a [f64],
        stars: &'a [(f64, f64)],
        n_est: usize,
    ) -> SlopeStudy<'a> {
        SlopeStudy {
            d_u: &D_U,
            n_truth: 3,
            n_est,
            diameter_m: 2.0,
            stars_rad: stars,
            science_rad: (0.0, 0.0),
            slope_noise: noise,
            cxx,
            cyx,
            cyy: &[1.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn glao_of_one_star_on_axis_is_the_noise_alone() {
        // D = 2 so H = D_u; one star on axis, tip/tilt truth only (third mode variance 0):
        // GLAO = LS tip/tilt, error = σ² (D/2)² (D_ttᵀD_tt)⁻¹ = σ² I (closed form)
        let cxx = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let cyx = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let (t, r) = slope_space_error(
            &study(&cxx, &cyx, &[0.04], &[(0.0, 0.0)], 2),
            Reconstructor::GlaoAverage,
        )
        .unwrap();
        assert_eq!(r, vec![1.0, 0.0, 0.0, 1.0]);
        for a in 0..2 {
            assert!(
                t.aniso[a].abs() < 1e-15 && (t.noise[a] - 0.04).abs() < 1e-15,
                "{t:?}"
            );
        }
    }

    #[test]
    fn mmse_with_an_unmodelled_mode_is_biased() {
        // truth has the third mode (variance 1), the estimator models tip/tilt only:
        // R = Σ_yx Hᵀ (H Σ Hᵀ + σ²)⁻¹ on the model = I/(1 + σ²); the x error then adds
        // r² · 0.3² · 1 from the unmodelled mode (hand algebra)
        let cxx = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let cyx = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let s2 = 0.25;
        let (t, _) =
            slope_space_error(&study(&cxx, &cyx, &[s2], &[(0.0, 0.0)], 2), Reconstructor::Mmse).unwrap();
        let g = 1.0 / (1.0 + s2);
        let base = (1.0 - g).powi(2) + g * g * s2;
        assert!(
            (t.aniso[0] + t.noise[0] - base - g * g * 0.09).abs() < 1e-14,
            "{t:?}"
        );
        assert!((t.aniso[1] + t.noise[1] - base).abs() < 1e-14, "{t:?}");
        assert!(slope_space_error(&study(&cxx, &cyx, &[s2], &[(0.0, 0.0)], 4), Reconstructor::Mmse).is_err());
        assert!(
            slope_space_error(&study(&cxx, &cyx, &[-1.0], &[(0.0, 0.0)], 2), Reconstructor::Mmse).is_err()
        );
    }
}
