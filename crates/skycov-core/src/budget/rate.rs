//! The budget of an asterism at one candidate frame rate, as the named steps of
//! docs/system.md "Budget" (seed §4.3):
//! 1. per-star slope noise at the rate; stars below the SNR threshold are not used;
//! 2. the used stars' estimates: their covariances, measurement noise and H;
//! 3. pass 1: the reconstructor with the open-loop noise → σ²_n per axis → the controller
//!    table's node for σ²_n and its noise propagation coefficient NPC;
//! 4. the loop-filtered noise NPC·Σ_η (the noise the reconstructor carries in closed loop);
//! 5. pass 2: the reconstructor for that noise (with prediction: of the science tilt at pass
//!    1's loop horizon);
//! 6. the controller node per axis for pass 2's σ²_n; if all but the tomography already reach
//!    the best budget so far, the rate stops here (exact: the tomography booked is ≥ 0);
//! 7. the tomography at each axis's loop horizon ([`super::horizon`]);
//! 8. the terms: tomography + NPC·σ²_n + the node's residual per disturbance component.

use super::covariances::AsterismCovariances;
use super::horizon::{horizon_cyx, HorizonColumns};
use super::sensor::MeasurementModel;
use super::star::{Star, StarNoise};
use super::terms::Budget;
use super::PreparedSystem;
use crate::error::{Error, Result};
use crate::noise::SpotResponse;
use crate::tomography::{ErrorTerms, Problem, Workspace};

/// Per-rate buffers: the stars' noise, the used stars and their estimation problem.
#[derive(Default, Clone, Debug)]
pub(super) struct RateBuffers {
    /// The slope noise (x/y block rad², SNR) per star of the asterism.
    pub(super) slope: Vec<StarNoise>,
    used: Vec<usize>,
    /// Σ_xx, Σ_yx of the used stars; measurement noise (open loop, loop-filtered); H.
    cxx: Vec<f64>,
    cyx: Vec<f64>,
    noise: Vec<f64>,
    noise_cl: Vec<f64>,
    h: Vec<f64>,
    /// Σ_yx at the prediction horizon and at the assessment horizon (or ρ = R H of the exact
    /// bookkeeping).
    cyx_pred: Vec<f64>,
    cyx_h: Vec<f64>,
    /// The axis (0: x, 1: y, 2: neither) of each of a star's measurement rows.
    row_axis: Vec<usize>,
    /// The used stars whose Σ_xx, Σ_yx and H are in `cxx`, `cyx`, `h` (valid while
    /// `estimates_valid`): a rate with the same used stars as the last one copies nothing.
    estimates_of: Vec<usize>,
    estimates_valid: bool,
}

impl RateBuffers {
    /// Forget the used stars' copied covariances: call when the asterism's covariances change.
    #[inline]
    pub(super) fn new_asterism(&mut self) {
        self.estimates_valid = false;
    }
}

impl PreparedSystem {
    /// Budget at frame-rate index `ri` (None: no usable star, no feasible controller, or —
    /// known once pass 2 has chosen the nodes — no budget below `bound`; give ∞ for the
    /// budget whatever it is). `hcols`: the stars' horizon columns (empty without a horizon
    /// table); `r`: the reconstructor's buffer.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(super) fn evaluate_rate(
        &self,
        ri: usize,
        bound: f64,
        stars: &[Star],
        responses: &[[SpotResponse; 2]],
        science: (f64, f64),
        hcols: HorizonColumns<'_>,
        ac: &AsterismCovariances,
        buf: &mut RateBuffers,
        ws: &mut Workspace,
        r: &mut Vec<f64>,
    ) -> Result<Option<Budget>> {
        // the buffers as separate locals: the optimiser then keeps their lengths and
        // pointers in registers across the steps (measured: kbench.py, see the commit)
        let RateBuffers {
            slope,
            used,
            cxx,
            cyx,
            noise,
            noise_cl,
            h,
            cyx_pred,
            cyx_h,
            row_axis,
            estimates_of,
            estimates_valid,
        } = buf;
        let rate = self.frame_rates_hz()[ri];
        let m2 = self.mas2_per_m2();
        let nmod = self.covariance.model().n_modes();
        // 1. per-star noise → used stars
        self.star_noise(stars, responses, rate, slope);
        self.used_stars(slope, ri, used);
        if used.is_empty() {
            return Ok(None);
        }
        // 2. the used stars' estimates
        let copy = !(*estimates_valid && estimates_of == used);
        let (n, nm) = self.star_estimates(ac, slope, used, copy, (cxx, cyx, h), noise);
        if copy {
            estimates_of.clone_from(used);
            *estimates_valid = true;
        }
        let has_h = matches!(self.sensor.model, MeasurementModel::Slopes { .. });
        let p1 = Problem {
            nx: n,
            nm,
            cxx,
            cyx,
            cyy: &ac.cyy,
            h: if has_h { Some(h) } else { None },
            noise,
        };
        // 3. pass 1: open-loop noise → controller choice → NPC per axis
        // the projection H Σ_xx Hᵀ in ws is of these used stars when they are the last rate's
        self.reconstruct(&p1, used, stars, science, ws, r, slope, !copy)?;
        // the noise is block-diagonal per star (step 2): its quadratic forms by blocks
        let rows = nm / used.len();
        let Some((nodes1, npc)) = self.pass1_nodes(ri, p1.noise_terms_in_blocks(r, rows), m2) else {
            return Ok(None);
        };
        // 4. loop-filtered noise
        self.loop_filtered_noise(npc, noise, nm, noise_cl, row_axis);
        // 5. pass 2
        let p2 = match (&self.horizon, self.predict) {
            (Some(tab), true) => {
                // temporal prediction: estimate the science tilt at pass 1's horizons
                let dts = self.horizons_s(nodes1, rate);
                horizon_cyx(tab, hcols, used, dts, nmod, cyx_pred)?;
                Problem {
                    noise: noise_cl,
                    cyx: cyx_pred,
                    ..p1
                }
            }
            _ => Problem {
                noise: noise_cl,
                ..p1
            },
        };
        // pass 1 projected these Σ_xx and H: only the target's Σ_yx Hᵀ is projected again
        self.reconstruct(&p2, used, stars, science, ws, r, slope, true)?;
        // p1 and p2 differ only by their noise and target: the projection in ws serves both
        let t = p1.terms_with_projection_in_blocks(r, ws, rows);
        // 6. the controller nodes for pass 2's noise
        let mut nodes = [0usize; 2];
        for a in 0..2 {
            nodes[a] = self.tables[a].select(ri, t.noise[a] * m2);
        }
        // exact early exit: all but the tomography (≥ 0) already reach the bound. The margin
        // 1e-12 covers the rounding of the two sums' different order (the bound is ≤ the
        // total exactly; a rate whose total is within 1e-12 of the bound is evaluated)
        if self.nodes_lower_bound(nodes, t.noise, m2) * (1.0 - 1e-12) >= bound {
            return Ok(None);
        }
        // 7. the tomography at each axis's loop horizon
        let dts = self.horizons_s(nodes, rate);
        let cols = (hcols, ac.exact.then_some(&ac.pcols[..]));
        let aniso = self.tomography_at_horizon(&p1, r, ws, &t, cols, used, stars.len(), nodes, dts, cyx_h)?;
        // 8. the terms
        let scale = [p1.cyy[0], p1.cyy[3]];
        Ok(self.terms_at_nodes(
            ri,
            used.len(),
            nodes,
            dts,
            &t,
            booked_tomography(aniso, scale)?,
            m2,
        ))
    }

    /// Step 2: Σ_xx, Σ_yx, the measurement noise and (slopes model) the block-diagonal
    /// H = diag((2/D) D_u) of the used stars, from the asterism's covariances. Σ_xx, Σ_yx and
    /// H depend on the used stars only: copied when `copy` (they hold another set's), the noise
    /// always (it depends on the rate). Returns the numbers of unknowns and of measurements.
    #[inline]
    fn star_estimates(
        &self,
        ac: &AsterismCovariances,
        slope: &[StarNoise],
        used: &[usize],
        copy: bool,
        (cxx, cyx, h_used): (&mut Vec<f64>, &mut Vec<f64>, &mut Vec<f64>),
        noise: &mut Vec<f64>,
    ) -> (usize, usize) {
        let nmod = self.covariance.model().n_modes();
        let rows = self.sensor.rows(nmod);
        let nx = ac.nx;
        let ku = used.len();
        let n = nmod * ku;
        let nm = rows * ku;
        // (resized only when the size changes: `resize` is a call in the quick build)
        if cxx.len() != n * n {
            cxx.resize(n * n, 0.0);
        }
        if cyx.len() != 2 * n {
            cyx.resize(2 * n, 0.0);
        }
        // only the stars' blocks are ever written below, so the zeros between them are those
        // of the last rate with these many measurements (zeroed when the size changes)
        if noise.len() != nm * nm {
            noise.clear();
            noise.resize(nm * nm, 0.0);
        }
        // rows copied as slices: one bounds check per row, not per element
        for (a, &i) in used.iter().enumerate() {
            if copy {
                for (b, &j) in used.iter().enumerate() {
                    for r in 0..nmod {
                        let dst = (nmod * a + r) * n + nmod * b;
                        let src = (nmod * i + r) * nx + nmod * j;
                        copy_row(&mut cxx[dst..dst + nmod], &ac.cxx[src..src + nmod]);
                    }
                }
                for r in 0..2 {
                    let (dst, src) = (r * n + nmod * a, r * nx + nmod * i);
                    copy_row(&mut cyx[dst..dst + nmod], &ac.cyx[src..src + nmod]);
                }
            }
            // star i's estimate noise: σ² (D/2)² (D_uᵀD_u)⁻¹ (modal) or σ² I (slopes), plus
            // for an anisotropic star the split of sensor.rs (modal) or the x/y block per
            // sub-aperture (slopes): the MMSE couples x and y through the off-diagonal
            let sn = &slope[i];
            let var = sn.mean;
            let aniso = sn.diff != 0.0 || sn.cross != 0.0;
            match &self.sensor.model {
                MeasurementModel::Modal { shape } => {
                    let split = &self.sensor.split;
                    for (r, sh) in shape.chunks_exact(nmod).enumerate() {
                        let dst = (nmod * a + r) * nm + nmod * a;
                        let o = &mut noise[dst..dst + nmod];
                        for k in 0..nmod {
                            o[k] = var * sh[k];
                        }
                        if aniso {
                            let (d, c) = (&split.diff[r * nmod..], &split.cross[r * nmod..]);
                            for (k, o) in noise[dst..dst + nmod].iter_mut().enumerate() {
                                *o += sn.diff * d[k] + sn.cross * c[k];
                            }
                        }
                    }
                }
                MeasurementModel::Slopes { .. } => {
                    let [xx, xy, _, yy] = sn.block();
                    let h = rows / 2;
                    for r in 0..h {
                        let (rx, ry) = (rows * a + r, rows * a + h + r);
                        noise[rx * nm + rx] = xx;
                        noise[ry * nm + ry] = yy;
                        // (+0 for an isotropic star: the block's cross terms are written always)
                        let c = if aniso { xy } else { 0.0 };
                        noise[rx * nm + ry] = c;
                        noise[ry * nm + rx] = c;
                    }
                }
            }
        }
        if let (true, MeasurementModel::Slopes { h, n_slopes }) = (copy, &self.sensor.model) {
            h_used.clear();
            h_used.resize(nm * n, 0.0);
            for a in 0..ku {
                for (r, hr) in h.chunks_exact(nmod).take(*n_slopes).enumerate() {
                    let dst = (rows * a + r) * n + nmod * a;
                    h_used[dst..dst + nmod].copy_from_slice(hr);
                }
            }
        }
        (n, nm)
    }

    /// Step 3: the controller node per axis for pass 1's σ²_n (mas²) and its NPC, or None when
    /// a node is infeasible.
    #[inline]
    fn pass1_nodes(&self, ri: usize, noise: [f64; 2], m2: f64) -> Option<([usize; 2], [f64; 2])> {
        let mut npc = [0.0; 2];
        let mut nodes = [0usize; 2];
        let mut feasible = true;
        for a in 0..2 {
            let node = self.tables[a].select(ri, noise[a] * m2);
            let (res, p) = self.tables[a].node(node);
            feasible &= res.is_finite() && p.is_finite();
            npc[a] = p;
            nodes[a] = node;
        }
        feasible.then_some((nodes, npc))
    }

    /// Step 4: the loop-filtered noise NPC·Σ_η into `out` (nm × nm): tip rows scaled by the
    /// x axis's NPC, tilt rows by the y axis's, rows of neither axis (higher modes) by the mean.
    #[inline]
    fn loop_filtered_noise(
        &self,
        npc: [f64; 2],
        noise: &[f64],
        nm: usize,
        out: &mut Vec<f64>,
        row_axis: &mut Vec<usize>,
    ) {
        let rows = self.sensor.rows(self.covariance.model().n_modes());
        // once per row of a star, not per element
        row_axis.clear();
        row_axis.extend((0..rows).map(|r| self.sensor.axis_of(r).min(2)));
        let npc_axis = [npc[0], npc[1], 0.5 * (npc[0] + npc[1])];
        // √(NPC_row·NPC_col) per pair of axes: 9 square roots instead of nm², the same bits
        // (index loops: in the quick build the zip adaptors here were calls)
        let mut scale = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                scale[i][j] = (npc_axis[i] * npc_axis[j]).sqrt();
            }
        }
        // the noise is block-diagonal per star (step 2): the blocks are scaled, the zeros
        // between them are +0 as a finite scale ≥ 0 leaves them (a NaN scale reaches every
        // block's diagonal, and the MMSE refuses the matrix as it did); only blocks are written
        // here, so the zeros are the last rate's (zeroed when the size changes)
        if out.len() != nm * nm {
            out.clear();
            out.resize(nm * nm, 0.0);
        }
        // index loops (see tomography::Problem::mmse_with); nm is a multiple of rows
        let row_axis = &row_axis[..rows];
        for st in 0..nm / rows {
            for r in 0..rows {
                let row = st * rows + r;
                let sr = &scale[row_axis[r]];
                let (lo, hi) = (row * nm + st * rows, row * nm + (st + 1) * rows);
                let (src, dst) = (&noise[lo..hi], &mut out[lo..hi]);
                for c in 0..rows {
                    dst[c] = src[c] * sr[row_axis[c]];
                }
            }
        }
    }

    /// Step 8: the budget at the chosen nodes (None when one is infeasible or the tomography
    /// is not finite): tomography (m² → mas², [`booked_tomography`]), NPC·σ²_n and the residual
    /// components.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn terms_at_nodes(
        &self,
        ri: usize,
        n_used: usize,
        nodes: [usize; 2],
        dts: [f64; 2],
        t: &ErrorTerms,
        aniso: [f64; 2],
        m2: f64,
    ) -> Option<Budget> {
        let mut b = Budget {
            valid: true,
            rate: ri,
            n_used,
            ..Budget::default()
        };
        for (a, &node) in nodes.iter().enumerate() {
            let s2 = t.noise[a] * m2;
            let (res, p) = self.tables[a].node(node);
            if !(res.is_finite() && p.is_finite() && aniso[a].is_finite()) {
                return None;
            }
            b.nodes[a] = node;
            b.horizon_s[a] = dts[a];
            b.tomography[a] = aniso[a] * m2;
            b.noise[a] = p * s2;
            b.temporal[a] = self.tables[a].component(node, 0);
            b.windshake[a] = self.tables[a].component(node, 1);
            b.vibration[a] = self.tables[a].component(node, 2);
        }
        Some(b)
    }
}

/// `dst` = `src`: the tip/tilt pair (the kernel's case) as two moves — a `copy_from_slice` of
/// a length unknown at compile time is a call to `memmove` (6.9 % of the kernel's samples with
/// these copies, docs/performance.md "Batch kernel, 2026-12-22 (third pass)").
#[inline(always)]
fn copy_row(dst: &mut [f64], src: &[f64]) {
    if let (2, [d0, d1], [s0, s1]) = (src.len(), &mut *dst, src) {
        *d0 = *s0;
        *d1 = *s1;
    } else {
        dst.copy_from_slice(src);
    }
}

/// How far below zero an anisoplanatic error may come out and still be rounding of the
/// tables, relative to the science tilt's variance Σ_yy of the axis. The error
/// Σ_yy − 2 R·Σ_sy + R Σ_ss Rᵀ (or the exact residual less the temporal term) cancels terms of
/// size ≈ Σ_yy, and Σ_sy at the horizon comes from the horizon table: its interpolation in Δt
/// is held to 2·10⁻⁶ Σ_yy per value (covariance/predicted.rs's test; 7.5·10⁻⁷ observed) and it
/// stores f32 (6·10⁻⁸), so a star on axis (R ≈ 1, true error ≈ 0) can come out at ≈ −2 × that:
/// 10⁻⁵ Σ_yy bounds it with margin. Measured on HARMONI (docs/performance.md, "Batch kernel,
/// 2026-12-22 (second pass)"): a bright star on axis gives −8·10⁻⁸ Σ_yy; 102 000 random
/// asterisms of the bench mixes (horizon and exact booking) none below +2.7·10⁻⁷ Σ_yy.
pub(super) const ANISO_ROUNDING: f64 = 1e-5;

/// The tomography booked per axis (m²) from the anisoplanatic error `aniso` of each axis and
/// the science tilt's variance `scale` (Σ_yy, m²): a negative value within the rounding
/// ([`ANISO_ROUNDING`]) is 0 — the rate floor of budget/common_mode.rs needs every booked
/// term ≥ 0 —, below it an error (the covariances are not those of one random field). NaN
/// passes through (the budget at that node is then not finite: `terms_at_nodes`).
pub(super) fn booked_tomography(aniso: [f64; 2], scale: [f64; 2]) -> Result<[f64; 2]> {
    let mut out = aniso;
    for (a, o) in out.iter_mut().enumerate() {
        // −0 too: booked as +0, as `max(0.0)` did
        if *o <= 0.0 {
            let allowed = -ANISO_ROUNDING * scale[a];
            if *o < allowed {
                return Err(Error::invalid(
                    format!("tomography[{a}] (anisoplanatic error, m²)"),
                    *o,
                    format!(
                        "an error variance ≥ 0, or ≥ {allowed:e} (the tables' rounding: {ANISO_ROUNDING:e} of \
                         Σ_yy = {:e}); below it the asterism's covariances are inconsistent",
                        scale[a]
                    ),
                ));
            }
            *o = 0.0;
        }
    }
    Ok(out)
}
