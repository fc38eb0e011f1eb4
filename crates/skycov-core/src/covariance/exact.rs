//! Exact covariance blocks and matrices: the radial functions by quadrature for each
//! separation (or per-layer displacement), no table.

use super::checks::{check_direction, check_directions};
use super::model::CovarianceModel;
use crate::error::Result;
use rayon::prelude::*;

impl CovarianceModel {
    /// Exact covariance block for one separation vector (radians).
    pub fn block_exact(&self, dx: f64, dy: f64, out: &mut [f64]) -> Result<()> {
        check_direction("separation", dx, dy)?;
        let s = (dx * dx + dy * dy).sqrt();
        let prep = self.prepare(s);
        let mut r = vec![0.0; self.scratch_len()];
        let (radial, trig) = r.split_at_mut(self.keys.len());
        self.radial(&prep, s, radial, None);
        self.assemble(radial, dx, dy, trig, out);
        Ok(())
    }

    /// Exact covariance block when every layer has its own footprint displacement (metres,
    /// side b relative to side a): `displacements[l]` for the l-th layer of the profile (layers
    /// of zero weight included). With d_l = h_l (θ_b − θ_a) it is [`CovarianceModel::block_exact`];
    /// temporal prediction under frozen flow adds v_l Δt [seed §4.2; Correia et al. 2015]:
    /// E{a(θ_a, t + Δt) a(θ_b, t)} uses d_l = h_l (θ_b − θ_a) + v_l Δt. Natural stars only.
    pub fn block_exact_displaced(&self, displacements: &[(f64, f64)], out: &mut [f64]) -> Result<()> {
        self.check_per_layer("displacements", "(dx, dy) in metres", displacements)?;
        let rho_max = displacements.iter().map(|d| d.0.hypot(d.1)).fold(0.0, f64::max);
        let hmax = self.max_range().max(1e-9);
        let prep = self.prepare(rho_max / hmax);
        let nm = self.n_modes();
        let mut r = vec![0.0; self.scratch_len()];
        let mut blk = vec![0.0; nm * nm];
        out.iter_mut().for_each(|v| *v = 0.0);
        for (l, &(_, wl)) in self.layers.iter().enumerate() {
            let d = displacements[self.layer_of[l]];
            let (radial, trig) = r.split_at_mut(self.keys.len());
            self.radial_one(&prep, l, wl, d.0.hypot(d.1), radial);
            self.assemble(radial, d.0, d.1, trig, &mut blk);
            for (o, b) in out.iter_mut().zip(&blk) {
                *o += b;
            }
        }
        Ok(())
    }

    /// Exact covariance matrix between direction sets (radians), direction-major,
    /// mode-minor: shape (n_a·n_modes) × (n_b·n_modes), row-major.
    pub fn matrix_exact(&self, dirs_a: &[(f64, f64)], dirs_b: &[(f64, f64)]) -> Result<Vec<f64>> {
        check_directions("directions_a", dirs_a)?;
        check_directions("directions_b", dirs_b)?;
        let mut s_max: f64 = 0.0;
        for a in dirs_a {
            for b in dirs_b {
                s_max = s_max.max((b.0 - a.0).hypot(b.1 - a.1));
            }
        }
        let prep = self.prepare(s_max);
        let nm = self.n_modes();
        let pairs: Vec<(usize, usize)> = (0..dirs_a.len())
            .flat_map(|i| (0..dirs_b.len()).map(move |j| (i, j)))
            .collect();
        let blocks: Vec<Vec<f64>> = pairs
            .par_iter()
            .map(|&(i, j)| {
                let (dx, dy) = (dirs_b[j].0 - dirs_a[i].0, dirs_b[j].1 - dirs_a[i].1);
                let mut r = vec![0.0; self.scratch_len()];
                let (radial, trig) = r.split_at_mut(self.keys.len());
                self.radial(&prep, dx.hypot(dy), radial, None);
                let mut blk = vec![0.0; nm * nm];
                self.assemble(radial, dx, dy, trig, &mut blk);
                blk
            })
            .collect();
        Ok(scatter_blocks(&pairs, &blocks, nm, dirs_b.len(), dirs_a.len()))
    }
}

pub(super) fn scatter_blocks(
    pairs: &[(usize, usize)],
    blocks: &[Vec<f64>],
    nm: usize,
    nb: usize,
    na: usize,
) -> Vec<f64> {
    let ncol = nb * nm;
    let mut out = vec![0.0; na * nm * ncol];
    for (&(i, j), blk) in pairs.iter().zip(blocks) {
        for r in 0..nm {
            for c in 0..nm {
                out[(i * nm + r) * ncol + j * nm + c] = blk[r * nm + c];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, Telescope, LAMBDA_REF_M};
    use crate::zernike::Mode;
    use std::f64::consts::PI;

    #[test]
    fn displaced_block_with_angular_offsets_is_the_plain_block() {
        // d_l = h_l θ for every layer reproduces block_exact(θ) (same quadrature; 1e-12)
        let atm = Atmosphere::new(
            &[0.0, 5000.0, 12000.0],
            &[0.5, 0.3, 0.2],
            &[5.0, 10.0, 20.0],
            &[0.0, 30.0, 90.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let m = CovarianceModel::new(&atm, &tel, &[2, 3, 7], f64::INFINITY, f64::INFINITY).unwrap();
        let th = (20e-5, -7e-5);
        let mut a = vec![0.0; 9];
        let mut b = vec![0.0; 9];
        m.block_exact(th.0, th.1, &mut a).unwrap();
        let d: Vec<(f64, f64)> = (0..3)
            .map(|l| (atm.range_m(l) * th.0, atm.range_m(l) * th.1))
            .collect();
        m.block_exact_displaced(&d, &mut b).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * a[0].abs(), "{x} vs {y}");
        }
    }
    use crate::special::gamma;

    fn one_layer(h: f64, l0: f64) -> Atmosphere {
        Atmosphere::new(&[h], &[1.0], &[10.0], &[0.0], 0.15, l0, 0.0).unwrap()
    }

    /// Noll (1976) / Wang & Markey (1978) closed form, Kolmogorov, same direction, written with
    /// the Weber–Schafheitlin integral ∫ x^{-14/3} J_{n+1} J_{n'+1} dx (DLMF 10.22.57); rad² of
    /// phase at 500 nm for D/r0 = `d_over_r0`.
    fn noll_closed_form(a: &Mode, b: &Mode, d_over_r0: f64) -> f64 {
        if a.m != b.m || (a.m != 0 && a.azimuth != b.azimuth) {
            return 0.0;
        }
        let (mu, nu, lam) = (a.n as f64 + 1.0, b.n as f64 + 1.0, 14.0 / 3.0);
        let ws = gamma(lam) * gamma((mu + nu - lam + 1.0) / 2.0)
            / (2f64.powf(lam)
                * gamma((-mu + nu + lam + 1.0) / 2.0)
                * gamma((mu + nu + lam + 1.0) / 2.0)
                * gamma((mu - nu + lam + 1.0) / 2.0));
        let sign = if ((a.n + b.n - 2 * a.m) / 2) % 2 == 0 {
            1.0
        } else {
            -1.0
        };
        // C = 2π c (D/r0)^{5/3} · 4 π^{5/3} √((n+1)(n'+1)) (−1)^{…} WS
        2.0 * PI
            * crate::atmosphere::vk_constant()
            * d_over_r0.powf(5.0 / 3.0)
            * 4.0
            * PI.powf(5.0 / 3.0)
            * (((a.n + 1) * (b.n + 1)) as f64).sqrt()
            * sign
            * ws
    }

    #[test]
    fn kolmogorov_same_direction_matches_noll_closed_form() {
        let atm = one_layer(0.0, f64::INFINITY);
        let tel = Telescope::new(8.0, 0.0).unwrap();
        let modes: Vec<u32> = (2..=21).collect();
        let model = CovarianceModel::new(&atm, &tel, &modes, f64::INFINITY, f64::INFINITY).unwrap();
        let nm = modes.len();
        let mut blk = vec![0.0; nm * nm];
        model.block_exact(0.0, 0.0, &mut blk).unwrap();
        let to_rad2 = (2.0 * PI / LAMBDA_REF_M).powi(2);
        let dr = 8.0 / 0.15;
        let mut worst: f64 = 0.0;
        for (i, a) in model.modes().iter().enumerate() {
            for (j, b) in model.modes().iter().enumerate() {
                let truth = noll_closed_form(a, b, dr);
                let got = blk[i * nm + j] * to_rad2;
                let scale = (noll_closed_form(a, a, dr) * noll_closed_form(b, b, dr)).sqrt();
                worst = worst.max((got - truth).abs() / scale);
            }
        }
        eprintln!("worst {worst}");
        assert!(worst < 1e-7, "worst relative error {worst}");
        // And the Z-tilt coefficient of Noll (1976), 0.448879 (D/r0)^{5/3} rad².
        let tilt = blk[0] * to_rad2 / dr.powf(5.0 / 3.0);
        assert!((tilt - 0.448_879).abs() < 2e-6, "tilt coefficient {tilt}");
    }

    #[test]
    fn symmetry_between_directions() {
        let atm = Atmosphere::new(
            &[0.0, 5e3, 1.2e4],
            &[0.5, 0.3, 0.2],
            &[5.0; 3],
            &[0.0; 3],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let modes = [2, 3, 4, 5, 6, 7, 8];
        let model = CovarianceModel::new(&atm, &tel, &modes, f64::INFINITY, f64::INFINITY).unwrap();
        let a = 1e-4;
        let (mut ab, mut ba) = (vec![0.0; 49], vec![0.0; 49]);
        model.block_exact(a, -0.6 * a, &mut ab).unwrap();
        model.block_exact(-a, 0.6 * a, &mut ba).unwrap();
        for i in 0..7 {
            for j in 0..7 {
                let scale = (ab[i * 7 + i] * ab[j * 7 + j]).sqrt();
                assert!((ab[i * 7 + j] - ba[j * 7 + i]).abs() < 1e-12 * scale);
            }
        }
    }
}
