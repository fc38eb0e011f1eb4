//! The disturbances common to every star and to the science direction — the telescope's wind
//! shake and vibrations, and the telescope jitter when it goes through the loop — in the
//! budget (issue #12 item 4; docs/system.md §Common-mode disturbances):
//! 1. the MMSE prior holds them: H Σ_xx Hᵀ + σ²_cm u uᵀ, Σ_yx Hᵀ + σ²_cm uᵀ per axis
//!    ([`crate::tomography::Problem::mmse_with_common_mode`]), σ²_cm their open-loop variance
//!    ∫S dν on the PSD grid. Open loop, not the closed-loop residual: the reconstruction runs in
//!    pseudo-open loop, ŷ = R(m + c 1) with the applied correction c added back, so R sees the
//!    whole disturbance (a reconstructor of residual slopes would see ∫|E|²S instead);
//! 2. what still leaks is booked exactly: the reconstructor passes G = R(1 ⊗ u) of a common
//!    tilt, the axis-a correction is H_a = 1 − E_a times the reconstructed signal (E_a the
//!    rejection of the node's loop), so the residual of a common d is d_a − H_a(G_aa d_a + G_ab d_b):
//!    ∫|1 − g H_a|² S_a + G_ab² ∫|H_a|² S_b = (1 − g)² v + 2g(1 − g) e + g² r + G_ab² h
//!    (g = G_aa; v = ∫S_a, e = ∫Re(E_a) S_a, r = ∫|E_a|² S_a — the controller table's own
//!    component — and h = ∫|H_a|² S_b, tabulated per node here). G = 1 gives r bit for bit.
//!    With the mirrors H_a is the correction's component A_0 at ν and E_a = 1 − A_0; the
//!    intersample ripple Σ_{m≠0}|A_m|² scales as |H_a|² does, so it joins every |H_a|² and
//!    |E_a|² above (r, h: `control::loops::ToneResponse`).

use super::sensor::MeasurementModel;
use super::terms::Budget;
use super::PreparedSystem;
use crate::cancel::{poll, Cancel};
use crate::control::{ControllerTable, Loop, Mirrors, ToneGrid};
use crate::error::{Error, Result};
use crate::tomography::CommonMode;
use rayon::prelude::*;

/// The common-mode disturbances booked through the loop: [wind shake, vibrations, telescope
/// jitter (loop-filtered form)].
pub const N_COMMON: usize = 3;

/// Per-node integrals of one common disturbance on one axis a (mas²): v = ∫S_a, e = ∫Re(E_a) S_a,
/// h = ∫(|1 − E_a|² + ripple) S_b (b the other axis). NaN at an infeasible node.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LeakIntegrals {
    pub v: f64,
    pub e: f64,
    pub h: f64,
}

impl LeakIntegrals {
    /// Residual of the disturbance through the loop when the reconstructor passes g of it on
    /// its own axis and c of the other axis's; `r` = ∫|E|²S (the table's component).
    #[inline]
    pub fn residual(&self, g: f64, c: f64, r: f64) -> f64 {
        let u = 1.0 - g;
        // g = 1, c = 0: 0 + 0 + r + 0, the table's component exactly
        u * u * self.v + 2.0 * g * u * self.e + g * g * r + c * c * self.h
    }

    /// Smallest residual over the own-axis gain g (c = 0): the quadratic g² b − 2g(v − e) + v
    /// with b = v − 2e + r = ∫|H|²S ≥ 0, for the rate pruning's lower bound.
    fn min_residual(&self, r: f64) -> f64 {
        let b = self.v - 2.0 * self.e + r;
        if b > 0.0 {
            (self.v - (self.v - self.e).powi(2) / b).min(r)
        } else {
            r
        }
    }
}

/// The prepared common mode: its prior, its signature in a star's measurement and the leak
/// integrals per axis and controller-table node.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CommonModes {
    /// Open-loop variance ∫S dν per axis and disturbance ([`N_COMMON`]; mas²): their sum is
    /// σ²_cm of the prior.
    pub var_mas2: [[f64; N_COMMON]; 2],
    /// Measurement of a unit tilt on axis b in one star's rows (modal: e_b; slopes: H's column b).
    pub signature: [Vec<f64>; 2],
    /// leak[axis][node][k], k over [`N_COMMON`].
    pub leak: [Vec<[LeakIntegrals; N_COMMON]>; 2],
    /// Per rate: the smallest σ²_x + σ²_y of the tables' nodes with the common-mode booking,
    /// before the after-the-loop jitter ([`PreparedSystem::update_bound_shift`]).
    pub rate_floor: Vec<f64>,
    /// node_floor[axis][node]: the least a budget at that node books on that axis besides its
    /// tomography and noise, temporal + Σ_k min_g Q_k (NaN where infeasible or without
    /// components): the kernel's early exit once the nodes are known (budget/rate.rs).
    pub node_floor: [Vec<f64>; 2],
}

/// Per node of `table`: the integrals of every (own-axis PSD, other-axis PSD) pair of `pairs`
/// through the node's loop (one RTF evaluation per frequency for all pairs).
pub(super) fn leak_integrals(
    table: &ControllerTable,
    f_hz: &[f64],
    pairs: &[(&[f64], &[f64])],
    delay_frames: f64,
    mirrors: Option<Mirrors>,
    cancel: Cancel<'_>,
) -> Result<Vec<Vec<LeakIntegrals>>> {
    for (k, (own, other)) in pairs.iter().enumerate() {
        crate::psd::check_psd(&format!("common[{k}]"), f_hz, own)?;
        crate::psd::check_psd(&format!("common[{k}]"), f_hz, other)?;
    }
    let n_nodes = table.frame_rates_hz.len() * table.n_noise;
    let nan = LeakIntegrals {
        v: f64::NAN,
        e: f64::NAN,
        h: f64::NAN,
    };
    // the image sums depend on the rate only: once per rate, shared by its nodes
    let grids: Vec<ToneGrid> = table
        .frame_rates_hz
        .par_iter()
        .map(|&r| ToneGrid::new(f_hz, r, delay_frames, mirrors))
        .collect();
    let out: Vec<Result<Vec<LeakIntegrals>>> = (0..n_nodes)
        .into_par_iter()
        .map(|node| {
            let ctl = match table.node_controller(node) {
                Some(c) if !cancel() => c,
                // infeasible (never chosen), or stopped: polled below
                _ => return Ok(vec![nan; pairs.len()]),
            };
            let rate = table.frame_rates_hz[node / table.n_noise];
            let lp = Loop::new(ctl.clone(), rate, delay_frames, mirrors)?;
            // E = 1 − A_0; the ripple scales with the correction's gain as |A_0|² does
            let tone = lp.tone_responses(&grids[node / table.n_noise])?;
            let res: Vec<LeakIntegrals> = pairs
                .iter()
                .map(|(own, other)| {
                    let we: Vec<f64> = tone
                        .iter()
                        .zip(*own)
                        .map(|(t, s)| (1.0 - t.correction.re) * s)
                        .collect();
                    let wh: Vec<f64> = tone
                        .iter()
                        .zip(*other)
                        .map(|(t, s)| (t.correction.norm_sqr() + t.ripple) * s)
                        .collect();
                    LeakIntegrals {
                        v: crate::psd::integrate(f_hz, own),
                        e: crate::psd::integrate(f_hz, &we),
                        h: crate::psd::integrate(f_hz, &wh),
                    }
                })
                .collect();
            if let Some(bad) = res.iter().find(|l| !(l.e.is_finite() && l.h.is_finite())) {
                return Err(Error::invalid(
                    format!("controller table node {node}"),
                    format!("{bad:?}"),
                    "a feasible node's loop must give finite common-mode integrals",
                ));
            }
            Ok(res)
        })
        .collect();
    poll(cancel)?;
    out.into_iter().collect()
}

impl CommonModes {
    /// The common mode of a system with `sensor` rows per star, and the given per-node leak
    /// integrals of wind shake and vibrations (`leak[axis][node] = [shake, vibrations]`); no
    /// telescope jitter through the loop yet.
    pub(super) fn new(model: &MeasurementModel, n_modes: usize, leak: [Vec<Vec<LeakIntegrals>>; 2]) -> Self {
        let signature = [0, 1].map(|b| match model {
            MeasurementModel::Modal { .. } => (0..n_modes).map(|r| f64::from(u8::from(r == b))).collect(),
            MeasurementModel::Slopes { h, n_slopes } => (0..*n_slopes).map(|r| h[r * n_modes + b]).collect(),
        });
        let leak = leak.map(|axis| {
            axis.into_iter()
                .map(|l| [l[0], l[1], LeakIntegrals::default()])
                .collect::<Vec<_>>()
        });
        // ∫S is node-independent: that of the first feasible node
        let var_mas2 = [0, 1].map(|a| {
            leak[a]
                .iter()
                .find(|l| l[0].v.is_finite())
                .map_or([0.0; N_COMMON], |l| [l[0].v, l[1].v, 0.0])
        });
        CommonModes {
            var_mas2,
            signature,
            leak,
            rate_floor: Vec::new(),
            node_floor: [Vec::new(), Vec::new()],
        }
    }

    /// The gains G[a][b] = R_a · (1 ⊗ u_b) of the reconstructor `r` (2 × nm) on a common tilt.
    #[inline]
    pub(super) fn gain(&self, r: &[f64]) -> [[f64; 2]; 2] {
        let nm = r.len() / 2;
        let mut g = [[0.0; 2]; 2];
        for (a, ga) in g.iter_mut().enumerate() {
            let ra = &r[a * nm..(a + 1) * nm];
            for (b, gab) in ga.iter_mut().enumerate() {
                let sig = &self.signature[b][..];
                let rows = sig.len();
                // index loops, the sums in the order of the per-star iterator sums they replace
                // (each from −0: `Sum for f64`)
                let mut g_ab = -0.0;
                for st in 0..nm / rows {
                    let star = &ra[st * rows..(st + 1) * rows];
                    let mut s = -0.0;
                    for k in 0..rows {
                        s += star[k] * sig[k];
                    }
                    g_ab += s;
                }
                *gab = g_ab;
            }
        }
        g
    }

    /// The MMSE prior's common mode in the problem's units (m² of coefficient).
    pub(super) fn prior(&self, mas2_per_m2: f64) -> CommonMode<'_> {
        let var = |a: usize| self.var_mas2[a].iter().sum::<f64>() / mas2_per_m2;
        CommonMode {
            var: [var(0), var(1)],
            signature: [&self.signature[0], &self.signature[1]],
        }
    }
}

impl PreparedSystem {
    /// The per-rate floor of the budget (the rate pruning's lower bound before the jitter added
    /// after the loop) from the tables' components, the leak integrals and the loop-filtered
    /// telescope jitter (call after either changes). A budget at node n of axis a books
    /// temporal(n) + Q_k(G) for each common disturbance k, and Q_k(G) ≥ min_g Q_k (the
    /// quadratic of [`LeakIntegrals::residual`], c = 0: c² h ≥ 0), tomography and noise ≥ 0: so
    /// min over the rate's feasible nodes of temporal + Σ_k min_g Q_k, per axis, is an exact lower
    /// bound. Taking it per node, not the tables' smallest residual plus the largest
    /// common-mode reduction of any node (two different nodes), keeps it tight: the reduction
    /// (g > 1 undoes the under-correction of a noisy node's loop) is largest where the residual
    /// is largest.
    pub(super) fn update_bound_shift(&mut self) {
        let nr = self.frame_rates_hz().len();
        let mut floor = vec![0.0; nr];
        for (a, t) in self.tables.iter().enumerate() {
            // the booked temporal term itself (not residual − the other components): the
            // early exit compares it with a budget's own terms
            let node_floor = (0..nr * t.n_noise)
                .map(|node| match t.node_controller(node) {
                    None => f64::NAN,
                    Some(_) => {
                        let l = &self.common.leak[a][node];
                        let r = self.common_components(a, node);
                        t.component(node, 0) + (0..N_COMMON).map(|k| l[k].min_residual(r[k])).sum::<f64>()
                    }
                })
                .collect();
            self.common.node_floor[a] = node_floor;
            for (ri, f) in floor.iter_mut().enumerate() {
                let mut lo = f64::INFINITY;
                for node in ri * t.n_noise..(ri + 1) * t.n_noise {
                    if t.node_controller(node).is_none() {
                        continue;
                    }
                    let l = &self.common.leak[a][node];
                    let r = self.common_components(a, node);
                    // temporal(n) = residual(n) − wind shake − vibrations (the table's
                    // residual is the sum of its components; the jitter is not in it)
                    let res = t.node(node).0;
                    let booked =
                        res - r[0] - r[1] + (0..N_COMMON).map(|k| l[k].min_residual(r[k])).sum::<f64>();
                    // without components (NaN) the booking gives no finite budget at the node:
                    // its table residual keeps the bound finite
                    lo = lo.min(if booked.is_finite() { booked } else { res });
                }
                *f += lo;
            }
        }
        self.common.rate_floor = floor;
    }

    /// The least σ²_x + σ²_y a budget at the nodes `nodes` with pass 2's noise terms `noise`
    /// (m²) can book, whatever its tomography: every budget books tomography ≥ 0
    /// ([`super::rate::booked_tomography`]), NPC·σ²_n (the node's NPC times its noise), the
    /// temporal term, Q_k(G) ≥ min_g Q_k per common disturbance (c² h ≥ 0, [`LeakIntegrals`])
    /// and the jitter after the loop; so this sum of all but the tomography, with min_g Q_k
    /// for Q_k, is ≤ the budget's total. NaN where a node has no floor (never an exit).
    #[inline]
    pub(super) fn nodes_lower_bound(&self, nodes: [usize; 2], noise: [f64; 2], m2: f64) -> f64 {
        let mut lb = 0.0;
        for a in 0..2 {
            let f = self.common.node_floor[a]
                .get(nodes[a])
                .copied()
                .unwrap_or(f64::NAN);
            let p = self.tables[a].node(nodes[a]).1;
            lb += f + p * (noise[a] * m2) + self.telescope_jitter.residual[a];
        }
        lb
    }

    /// ∫|E|²S of the common disturbances at `node` of axis `a`: the table's wind-shake and
    /// vibration components and the loop-filtered telescope jitter (0 without it).
    #[inline]
    fn common_components(&self, a: usize, node: usize) -> [f64; N_COMMON] {
        let j = self.telescope_jitter.filtered[a]
            .get(node)
            .copied()
            .unwrap_or(0.0);
        [
            self.tables[a].component(node, 1),
            self.tables[a].component(node, 2),
            j,
        ]
    }

    /// `b` (a valid budget at its nodes) with its common-mode terms through the reconstructor
    /// `r` of its rate: wind shake, vibrations and the telescope jitter (its after-the-loop
    /// residual plus its loop-filtered leak).
    #[inline]
    pub(super) fn book_common_mode(&self, mut b: Budget, r: &[f64]) -> Budget {
        let g = self.common.gain(r);
        for a in 0..2 {
            let node = b.nodes[a];
            let l = &self.common.leak[a][node];
            let [ws, vib, jit] = self.common_components(a, node);
            let (gaa, gab) = (g[a][a], g[a][1 - a]);
            b.windshake[a] = l[0].residual(gaa, gab, ws);
            b.vibration[a] = l[1].residual(gaa, gab, vib);
            b.telescope_jitter[a] = self.telescope_jitter.residual[a] + l[2].residual(gaa, gab, jit);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixture::{self, star, DELAY_FRAMES, RATES_HZ};
    use super::super::tests::{design_gain, leak_quadrature};
    use super::super::Scratch;
    use crate::control::Loop;
    use crate::math::rng::SplitMix64;
    use crate::tomography::Reconstructor;

    #[test]
    fn the_booking_is_the_direct_quadrature_for_any_gain() {
        // Independent truth: ∫|1 − g H|² S_a + c² ∫|H|² S_b by the test's own trapezoid on the
        // node's `Loop` (H = 1 − RTF), for random gains g ∈ [0.3, 1.7], c ∈ [−0.2, 0.2] (seed 7)
        // at every feasible node of both axes, wind shake and vibrations: relative 1e-9 (four
        // tabulated integrals against the direct integrand, rounding only). g = 1, c = 0 gives
        // the table's own component bit for bit (the earlier budget).
        let sys = fixture::system(Reconstructor::Mmse, false);
        let (f, comps) = fixture::spectra();
        let mut rng = SplitMix64::new(7);
        let mut checked = 0;
        for a in 0..2 {
            let t = &sys.tables[a];
            for node in 0..RATES_HZ.len() * t.n_noise {
                let Some(ctl) = t.node_controller(node) else {
                    continue;
                };
                let lp = Loop::new(ctl.clone(), RATES_HZ[node / t.n_noise], DELAY_FRAMES, None).unwrap();
                for k in 0..2 {
                    let l = sys.common.leak[a][node][k];
                    let r = t.component(node, k + 1);
                    assert_eq!(l.residual(1.0, 0.0, r), r);
                    let g = 0.3 + 1.4 * rng.uniform();
                    let c = 0.4 * rng.uniform() - 0.2;
                    let want = leak_quadrature(&lp, &f, &comps[k + 1], &comps[k + 1], g, c);
                    let got = l.residual(g, c, r);
                    assert!(
                        (got - want).abs() <= 1e-9 * want,
                        "axis {a} node {node} component {k}: {got} vs {want} (g {g}, c {c})"
                    );
                    // the rate bound's minimum over g is below every gain's residual
                    assert!(l.min_residual(r) <= got * (1.0 + 1e-12) && l.min_residual(r) <= r);
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "{checked} nodes × components");
    }

    #[test]
    fn glao_and_the_virtual_dm_pass_a_common_tilt_with_unit_gain() {
        // Closed form: the GLAO average of unbiased tilt estimates passes a common tilt with
        // G = I; so does the virtual DM (a common tilt is fitted exactly by the ground layer's
        // tip/tilt, the plate-scale modes stay 0). Three unequal stars: |G − I| < 1e-12, and the
        // budget's wind shake and vibrations are then the tables' components (relative 1e-12).
        let stars = [
            star(20.0, 5.0, 4e5, 0.4),
            star(-12.0, 18.0, 2e5, 0.4),
            star(3.0, -25.0, 1e5, 0.4),
        ];
        for kind in [
            Reconstructor::GlaoAverage,
            Reconstructor::VirtualDm { altitude_m: 10_000.0 },
        ] {
            let sys = fixture::system(kind, false);
            let g = design_gain(&sys, &stars);
            for (a, ga) in g.iter().enumerate() {
                for (b, gab) in ga.iter().enumerate() {
                    let want = f64::from(u8::from(a == b));
                    assert!((gab - want).abs() < 1e-12, "{kind:?} G[{a}][{b}] = {gab}");
                }
            }
            let bud = sys
                .evaluate(&stars, (0.0, 0.0), &mut Scratch::default(), None)
                .unwrap();
            assert_eq!(bud.n_used, 3);
            for a in 0..2 {
                let t = &sys.tables[a];
                for (got, k) in [(bud.windshake[a], 1), (bud.vibration[a], 2)] {
                    let want = t.component(bud.nodes[a], k);
                    assert!(
                        (got - want).abs() <= 1e-12 * want,
                        "{kind:?} axis {a}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_mmse_prior_passes_a_dominant_common_mode() {
        // The MMSE prior with the common mode: one noisy star 20″ off axis. Sherman–Morrison
        // (tomography::problem's test) gives 1 − G = (1 − p)/(1 + σ²q), q = 1/(σ²_tilt + σ²_n)
        // for one star: without the common mode (σ²_cm = 0) the MMSE shrinks the noisy star's
        // tilt, 1 − G = 1 − p (measured 0.035); with the fixture's wind shake ×10⁶ (σ²_cm ≈
        // 1.7·10⁷ mas² against σ²_tilt + σ²_n ≈ 3·10³ on the 8 m fixture) the shortfall drops by
        // 1 + σ²q ≈ 5·10³: below 1e-3 of it. Cross gains stay < 1e-6 (one star on the x axis).
        let stars = [star(20.0, 0.0, 2e4, 0.4)];
        let plain = {
            let mut s = fixture::system(Reconstructor::Mmse, false);
            s.common.var_mas2 = [[0.0; 3]; 2];
            design_gain(&s, &stars)
        };
        let mut strong = fixture::system(Reconstructor::Mmse, false);
        for v in strong.common.var_mas2.iter_mut() {
            v[0] *= 1e6;
        }
        let g = design_gain(&strong, &stars);
        for a in 0..2 {
            let short = 1.0 - plain[a][a];
            assert!(short > 1e-3, "axis {a}: plain MMSE G = {}", plain[a][a]);
            assert!(
                (1.0 - g[a][a]).abs() < 1e-3 * short,
                "axis {a}: G = {} (plain {})",
                g[a][a],
                plain[a][a]
            );
            assert!(g[a][1 - a].abs() < 1e-6, "axis {a}: cross gain {}", g[a][1 - a]);
        }
    }
}
