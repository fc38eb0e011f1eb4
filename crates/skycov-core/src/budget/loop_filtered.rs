//! The exact loop-filtered tomography (issue #12 item 4; docs/system.md §Loop horizon).
//!
//! The closed-loop residual of the science tilt on one axis is r = φ_β − T ŷ with ŷ = ρ s the
//! linear estimate from the stars' modes s (ρ the modal reconstructor row of that axis) and T
//! the correction of the axis's controller node. With h_k the impulse response of T at the
//! frame lags (T(ν) = Σ_k h_k e^{−i2πνk/F} on |ν| ≤ F/2) and frozen flow,
//!
//!   E r² = C_ββ(0) − 2 ρ·X + ρᵀ Y ρ,  X = Σ_k h_k C_βs(k/F),  Y = Σ_u a_u C_ss(u/F),
//!
//! a_u = Σ_k h_k h_{k+u} the autocorrelation of h, C_βs(τ) = E{φ_β(t + τ) s(t)ᵀ} and
//! C_ss(u) = E{s(t + u) s(t)ᵀ}, both the [`PredictedCrossTable`]'s blocks (offsets θ_star − θ_sci
//! and θ_j − θ_i). No cross term is dropped: this is the tomography, the lag and their cross
//! term at once. Per node the lags collapse onto the table's horizon nodes (its cubic
//! interpolation is linear in the tabulated values), so the kernel reads weighted sums of a
//! few horizons per star and per star pair.

use super::PreparedSystem;
use crate::cancel::{poll, Cancel};
use crate::control::{ControllerTable, Loop, Mirrors};
use crate::covariance::{CovarianceModel, PredictedCrossTable};
use crate::error::{Error, Result};
use crate::math::fft::{fft_in_place, Complex64};
use rayon::prelude::*;

/// How the kernel books the atmosphere's tomography and lag (`reconstruction.tomography`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TomographyBooking {
    /// Tomography at each node's loop horizon τ* plus ∫|1 − e^{i2πντ*}T|²·S (drops the
    /// cross term: exact for integrators, conservative for LQG). The default: on HARMONI it is
    /// within 0.1 % of the exact residual and the kernel is faster (docs/performance.md).
    #[default]
    Horizon,
    /// The exact loop-filtered residual C_ββ − 2ρ·X_T + ρᵀY_Tρ ([`LoopFiltered`]) for every
    /// asterism.
    Exact,
    /// The asterism search ranks with the horizon bookkeeping and reports the chosen
    /// asterism's budget re-evaluated exactly ([`crate::search`]); every other evaluation
    /// (single asterisms, the batch kernel) books the horizon. docs/validation.md §Loop horizon.
    ExactChosen,
}

impl TomographyBooking {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "exact" => Ok(Self::Exact),
            "horizon" => Ok(Self::Horizon),
            "exact_chosen" => Ok(Self::ExactChosen),
            other => Err(Error::invalid(
                "reconstruction.tomography",
                format!("{other:?}"),
                "\"exact\" (the loop-filtered covariances), \"horizon\" (tomography at the loop horizon) \
                 or \"exact_chosen\" (the search ranks with \"horizon\", the chosen asterism is booked exactly)",
            )),
        }
    }

    /// Whether the exact tables (impulse responses, their weights, the table's wider lags) are
    /// needed: only when some evaluation books exactly.
    pub fn needs_exact_tables(self) -> bool {
        self != Self::Horizon
    }
}

/// Truncation of the impulse responses: the lags kept carry all but ε = 1e-5 of ‖h‖₁. The
/// residual computed is then the exact one of the truncated filter h̃: with δ = ‖h − h̃‖₁ σ_ŷ
/// ≤ ε ‖h‖₁ σ_ŷ the rms of (h − h̃) ∗ ŷ (Minkowski; σ_ŷ the rms of the estimate), the variance
/// moves by at most 2σ_r δ + δ². For HARMONI (σ_ŷ ≲ 50 mas, ‖h‖₁ < 2, σ_r ~ 1 mas) that is
/// ≤ 2e-3 mas², tested on an integrator against its untruncated recursion.
pub const TRUNCATION: f64 = 1e-5;

/// Longest impulse response (s, after truncation) booked exactly: a node whose correction
/// rings longer (a very sluggish loop at the noisiest nodes, where the temporal error
/// dominates) keeps the horizon bookkeeping. It bounds the horizons the frozen-flow table must
/// cover, ±`MAX_RESPONSE_S`, hence its memory (docs/performance.md).
pub const MAX_RESPONSE_S: f64 = 0.5;

/// Impulse response of one node's correction at the frame lags: h[i] is lag `first + i`.
#[derive(Clone, Debug, PartialEq)]
pub struct ImpulseResponse {
    pub first: i64,
    pub h: Vec<f64>,
}

impl ImpulseResponse {
    /// h_k of the loop's correction T = 1 − RTF: the inverse DFT of T over one frame rate's
    /// band (exact for the discrete loop, whose T is periodic). With M4/M5 T is not periodic
    /// (hold, mirrors), and its band-limited kernel would ring as 1/k: T is tapered smoothly
    /// (C^∞) to 0 between F/4 and F/2, where the tilt's power is < 1e-6 of its total (the
    /// spectrum falls as ν^{−17/3} beyond ~v/D), so h reproduces T where the atmosphere is
    /// and decays with the loop's poles. Truncated to the
    /// shortest window holding all but [`TRUNCATION`] of ‖h‖₁, of at most `max_lags` lags
    /// (else an error). `lp` must be stable.
    pub fn of_loop(lp: &Loop, max_lags: usize) -> Result<Self> {
        let fs = lp.frame_rate_hz;
        let too_long = || {
            Error::invalid(
                "controller",
                lp.controller.name(),
                format!("an impulse response shorter than {max_lags} frames"),
            )
        };
        let mut n = 256usize;
        loop {
            let mut t: Vec<Complex64> = vec![Complex64::new(0.0, 0.0); n];
            for m in 0..=n / 2 {
                // T(0) of a type-1 loop is 1 (the RTF has a zero there): a tiny ν avoids 1/0
                let f = (m as f64 / n as f64 * fs).max(1e-9 * fs);
                let r = lp.rtf(f);
                let w = if lp.mirrors.is_some() {
                    taper(2.0 * m as f64 / n as f64)
                } else {
                    1.0
                };
                let v = Complex64::new(1.0 - r.re, -r.im) * w;
                t[m] = v;
                if m > 0 && m < n / 2 {
                    t[n - m] = v.conj();
                }
            }
            t[n / 2] = Complex64::new(t[n / 2].re, 0.0);
            fft_in_place(&mut t, true);
            // lag k (|k| < n/2) sits at index k mod n
            let lag = |k: i64| t[k.rem_euclid(n as i64) as usize].re / n as f64;
            let half = (n / 2) as i64;
            let h: Vec<f64> = (-half..half).map(lag).collect();
            if h.iter().any(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "controller",
                    lp.controller.name(),
                    "a correction with a finite impulse response (a stable loop)",
                ));
            }
            let norm: f64 = h.iter().map(|v| v.abs()).sum();
            let tail = 0.5 * TRUNCATION * norm;
            // the outer half of the window must be negligible, else the response is aliased
            let outer: f64 = h[..n / 4].iter().chain(&h[3 * n / 4..]).map(|v| v.abs()).sum();
            if outer > tail {
                if n / 4 > max_lags {
                    return Err(too_long());
                }
                n *= 2;
                continue;
            }
            let (mut lo, mut acc) = (0usize, 0.0);
            while acc + h[lo].abs() <= tail {
                acc += h[lo].abs();
                lo += 1;
            }
            let (mut hi, mut acc) = (h.len() - 1, 0.0);
            while acc + h[hi].abs() <= tail {
                acc += h[hi].abs();
                hi -= 1;
            }
            if hi + 1 - lo > max_lags {
                return Err(too_long());
            }
            return Ok(ImpulseResponse {
                first: lo as i64 - half,
                h: h[lo..=hi].to_vec(),
            });
        }
    }

    /// Last lag kept.
    pub fn last(&self) -> i64 {
        self.first + self.h.len() as i64 - 1
    }

    /// a_u = Σ_k h_k h_{k+u} for u = 0 … len − 1 (a_{−u} = a_u).
    pub fn autocorrelation(&self) -> Vec<f64> {
        let h = &self.h;
        (0..h.len())
            .map(|u| h.iter().zip(&h[u..]).map(|(x, y)| x * y).sum())
            .collect()
    }
}

/// The nonzero run of `w`: (its first index, the values from there to the last nonzero one).
fn compact(w: &[f64]) -> (usize, Vec<f64>) {
    let Some(lo) = w.iter().position(|&v| v != 0.0) else {
        return (0, vec![0.0]);
    };
    let hi = w.iter().rposition(|&v| v != 0.0).unwrap_or(lo);
    (lo, w[lo..=hi].to_vec())
}

/// A C^∞ window of x = |ν|/(F/2): 1 up to x = ½, 0 at x = 1, the smooth step
/// ψ(t)/(ψ(t) + ψ(1 − t)), ψ(t) = e^{−1/t}, in between.
fn taper(x: f64) -> f64 {
    let psi = |t: f64| if t > 0.0 { (-1.0 / t).exp() } else { 0.0 };
    let t = ((1.0 - x) / 0.5).clamp(0.0, 1.0);
    let (a, b) = (psi(t), psi(1.0 - t));
    if a + b > 0.0 {
        a / (a + b)
    } else {
        1.0
    }
}

/// Per axis, per controller node (None: infeasible) its frame rate (Hz) and the impulse
/// response of its correction.
pub type NodeResponses = [Vec<Option<(f64, ImpulseResponse)>>; 2];

/// The impulse responses of every feasible node of both tables (in parallel; `cancel` polled
/// per node).
pub fn node_responses(
    tables: &[ControllerTable; 2],
    delay_frames: f64,
    mirrors: Option<Mirrors>,
    cancel: Cancel<'_>,
) -> Result<NodeResponses> {
    let one = |t: &ControllerTable| -> Result<Vec<Option<(f64, ImpulseResponse)>>> {
        let n = t.frame_rates_hz.len() * t.n_noise;
        let out: Result<Vec<Option<(f64, ImpulseResponse)>>> = (0..n)
            .into_par_iter()
            .map(|node| {
                if cancel() {
                    return Ok(None);
                }
                let Some(ctl) = t.node_controller(node) else {
                    return Ok(None);
                };
                let rate = t.frame_rates_hz[node / t.n_noise];
                let lp = Loop::new(ctl.clone(), rate, delay_frames, mirrors)?;
                // too long (or not finite): the node keeps the horizon bookkeeping
                Ok(
                    ImpulseResponse::of_loop(&lp, (MAX_RESPONSE_S * rate).ceil() as usize)
                        .ok()
                        .map(|r| (rate, r)),
                )
            })
            .collect();
        poll(cancel)?;
        out
    };
    Ok([one(&tables[0])?, one(&tables[1])?])
}

/// Horizons (s) the table must cover for `responses`: the lags of h and ±those of a.
pub fn lag_range_s(responses: &NodeResponses) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for &(fs, ref r) in responses.iter().flatten().flatten() {
        let span = (r.h.len() - 1) as f64;
        lo = lo.min((r.first as f64).min(-span) / fs);
        hi = hi.max((r.last() as f64).max(span) / fs);
    }
    (lo, hi)
}

/// The nodes' lags collapsed onto a [`PredictedCrossTable`]'s horizons: per axis and node, the
/// weights of X (from h) and of Y (from a), `n_horizons` each (empty: infeasible node), and the
/// on-axis pieces of C_ββ(0) and Y_ii (the same for every natural star: no cone effect).
#[derive(Clone, Debug)]
pub struct LoopFiltered {
    n_dt: usize,
    /// per axis and node: (first horizon index, weights from it on): a node's response covers
    /// a few of the table's horizons, so the kernel reads only those
    wx: [Vec<(usize, Vec<f64>)>; 2],
    wy: [Vec<(usize, Vec<f64>)>; 2],
    /// per axis and node: Y at zero offset (2 × 2, row-major)
    y0: [Vec<[f64; 4]>; 2],
    /// C_ββ(0) per axis, from the table (the same source as X and Y: their common part cancels)
    c0: [f64; 2],
}

impl LoopFiltered {
    /// Weights of `responses` on `tab`'s horizons (which must cover [`lag_range_s`]). Needs
    /// tip/tilt-only tables (n_modes = 2): Y is a star–star block, and the table holds the
    /// science's tip and tilt rows only.
    pub fn new(responses: &NodeResponses, tab: &PredictedCrossTable) -> Result<Self> {
        if tab.n_modes() != 2 {
            return Err(Error::invalid(
                "reconstruction.tomography",
                format!("\"exact\" with {} modes", tab.n_modes()),
                "the exact loop-filtered tomography needs n_modes = 3 (tip and tilt); use \"horizon\"",
            ));
        }
        let (lo, hi) = tab.horizon_range_s();
        let (need_lo, need_hi) = lag_range_s(responses);
        let tol = 1e-9 * (hi - lo).abs().max(1e-9);
        if need_lo < lo - tol || need_hi > hi + tol {
            return Err(Error::invalid(
                "horizon",
                format!("[{lo}, {hi}] s"),
                format!("must cover the controllers' impulse responses [{need_lo}, {need_hi}] s"),
            ));
        }
        let n_dt = tab.n_horizons();
        let mut col0 = vec![0.0; tab.column_len()];
        tab.column(0.0, 0.0, &mut col0)?;
        let collapse = |lags: &mut dyn Iterator<Item = (f64, f64)>| -> Vec<f64> {
            let mut w = vec![0.0; n_dt];
            for (dt, v) in lags {
                let (it, l) = tab.horizon_weights(dt);
                for q in 0..4 {
                    w[it + q] += v * l[q];
                }
            }
            w
        };
        // Σ_q w_q · block(q) at zero offset, rows r of the science, columns c of the star
        let on_axis = |w: &[f64], r: usize, c: usize| -> f64 {
            (0..n_dt).map(|q| w[q] * col0[q * 4 + r * 2 + c]).sum()
        };
        let mut out = LoopFiltered {
            n_dt,
            wx: [Vec::new(), Vec::new()],
            wy: [Vec::new(), Vec::new()],
            y0: [Vec::new(), Vec::new()],
            c0: [0.0; 2],
        };
        let (it0, l0) = tab.horizon_weights(0.0);
        for a in 0..2 {
            out.c0[a] = (0..4).map(|q| l0[q] * col0[(it0 + q) * 4 + a * 2 + a]).sum();
            for r in &responses[a] {
                let Some((fs, r)) = r else {
                    out.wx[a].push((0, Vec::new()));
                    out.wy[a].push((0, Vec::new()));
                    out.y0[a].push([f64::NAN; 4]);
                    continue;
                };
                let fs = *fs;
                let wx = collapse(
                    &mut r
                        .h
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| ((r.first + i as i64) as f64 / fs, v)),
                );
                let acf = r.autocorrelation();
                let wy = collapse(&mut acf.iter().enumerate().flat_map(|(u, &v)| {
                    let both = if u == 0 {
                        vec![(0.0, v)]
                    } else {
                        vec![(u as f64 / fs, v), (-(u as f64) / fs, v)]
                    };
                    both.into_iter()
                }));
                out.y0[a].push([
                    on_axis(&wy, 0, 0),
                    on_axis(&wy, 0, 1),
                    on_axis(&wy, 1, 0),
                    on_axis(&wy, 1, 1),
                ]);
                out.wx[a].push(compact(&wx));
                out.wy[a].push(compact(&wy));
            }
        }
        Ok(out)
    }

    /// Columns the kernel reads per asterism for Y: one per star pair i < j, offset θ_j − θ_i.
    pub fn n_pairs(k: usize) -> usize {
        k * k.saturating_sub(1) / 2
    }

    /// The exact residual E r² (m²) of axis `a` at node `node` for the modal reconstructor row
    /// `rho` (2 per used star), from the used stars' science columns (`cols`, all stars,
    /// star-major) and the pair columns (`pcols`, pairs (i, j), i < j, of all `k` stars in
    /// row order). None at a node booked at its horizon (infeasible, or [`MAX_RESPONSE_S`]).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn residual(
        &self,
        a: usize,
        node: usize,
        rho: &[f64],
        cols: &[f64],
        pcols: &[f64],
        used: &[usize],
        k: usize,
    ) -> Option<f64> {
        let (qx, wx) = &self.wx[a][node];
        if wx.is_empty() {
            return None;
        }
        let (qy, wy) = &self.wy[a][node];
        let y0 = &self.y0[a][node];
        let len = self.n_dt * 4;
        let pair = |i: usize, j: usize| i * k - i * (i + 1) / 2 + (j - i - 1);
        let mut cross = 0.0;
        let mut quad = 0.0;
        for (p, &i) in used.iter().enumerate() {
            let col = &cols[i * len..(i + 1) * len];
            let (rx, ry) = (rho[2 * p], rho[2 * p + 1]);
            let (mut x0, mut x1) = (0.0, 0.0);
            for (q, &w) in wx.iter().enumerate().map(|(i, w)| (i + qx, w)) {
                x0 += w * col[q * 4 + a * 2];
                x1 += w * col[q * 4 + a * 2 + 1];
            }
            cross += rx * x0 + ry * x1;
            quad += rx * (y0[0] * rx + y0[1] * ry) + ry * (y0[2] * rx + y0[3] * ry);
            for (pp, &j) in used.iter().enumerate().skip(p + 1) {
                // Y_ij, i < j in the asterism's order (Y_ji = Y_ijᵀ: a is even)
                let (lo, hi, sl, sh) = if i < j { (i, j, p, pp) } else { (j, i, pp, p) };
                let pc = &pcols[pair(lo, hi) * len..(pair(lo, hi) + 1) * len];
                let mut y = [0.0; 4];
                for (q, &w) in wy.iter().enumerate().map(|(i, w)| (i + qy, w)) {
                    for (e, v) in y.iter_mut().enumerate() {
                        *v += w * pc[q * 4 + e];
                    }
                }
                let (ax, ay) = (rho[2 * sl], rho[2 * sl + 1]);
                let (bx, by) = (rho[2 * sh], rho[2 * sh + 1]);
                quad += 2.0 * (ax * (y[0] * bx + y[1] * by) + ay * (y[2] * bx + y[3] * by));
            }
        }
        Some(self.c0[a] - 2.0 * cross + quad)
    }
}

/// The pair columns of the star offsets `stars` (rad) for [`LoopFiltered::residual`]: pairs
/// i < j in row order, offset θ_j − θ_i, into `out`.
pub fn pair_columns(tab: &PredictedCrossTable, stars: &[(f64, f64)], out: &mut Vec<f64>) -> Result<()> {
    let len = tab.column_len();
    let k = stars.len();
    out.resize(LoopFiltered::n_pairs(k) * len, 0.0);
    let mut p = 0;
    for i in 0..k {
        for j in i + 1..k {
            tab.column(
                stars[j].0 - stars[i].0,
                stars[j].1 - stars[i].1,
                &mut out[p * len..(p + 1) * len],
            )?;
            p += 1;
        }
    }
    Ok(())
}

impl PreparedSystem {
    /// Whether the kernel books every asterism exactly (the asterism search's re-evaluation of
    /// its chosen asterism asks for it explicitly, [`TomographyBooking::ExactChosen`]).
    #[inline]
    pub(super) fn books_exact(&self) -> bool {
        self.tomography == TomographyBooking::Exact
    }

    /// The pair columns of `stars` into `out` when `exact` (nothing without the exact tables).
    pub(super) fn pair_columns(&self, stars: &[super::Star], exact: bool, out: &mut Vec<f64>) -> Result<()> {
        let (true, Some(_), Some(tab)) = (exact, &self.loop_filtered, &self.horizon) else {
            return Ok(());
        };
        let xy: Vec<(f64, f64)> = stars.iter().map(|s| (s.x, s.y)).collect();
        pair_columns(tab, &xy, out)
    }
}

/// The exact loop-filtered residual (m²) of the science tip (`axis` 0) or tilt (1) on axis for
/// the loop `lp` and the modal reconstructor row `rho` (2 per star) of the stars at offsets
/// `stars` (rad) from the science, under the frozen flow of `model` with the per-profile-layer
/// winds `wind_mps`: the kernel's computation ([`LoopFiltered::residual`]) on a table of its
/// own, for tests against an independent quadrature.
pub fn loop_filtered_residual(
    model: &CovarianceModel,
    wind_mps: &[(f64, f64)],
    lp: &Loop,
    stars: &[(f64, f64)],
    rho: &[f64],
    axis: usize,
) -> Result<f64> {
    if axis > 1 {
        return Err(Error::invalid("axis", axis, "0 (tip) or 1 (tilt)"));
    }
    if rho.len() != 2 * stars.len() {
        return Err(Error::invalid(
            "reconstructor",
            format!("{} values", rho.len()),
            format!("2 per star ({})", 2 * stars.len()),
        ));
    }
    let fs = lp.frame_rate_hz;
    // a test's slow loops may ring longer than the kernel's bound: up to 2 s here
    let h = ImpulseResponse::of_loop(lp, (2.0 * fs).ceil() as usize)?;
    let responses: NodeResponses = [vec![Some((fs, h.clone()))], vec![Some((fs, h))]];
    let (lo, hi) = lag_range_s(&responses);
    let sep = stars
        .iter()
        .flat_map(|&(x, y)| [x.abs(), y.abs()])
        .chain(stars.iter().flat_map(|a| {
            stars
                .iter()
                .map(move |b| (a.0 - b.0).abs().max((a.1 - b.1).abs()))
        }))
        .fold(1e-6, f64::max);
    let tab = model.predicted_cross_table(wind_mps, lo, hi, sep * 1.01, None)?;
    let lf = LoopFiltered::new(&responses, &tab)?;
    let len = tab.column_len();
    let mut cols = vec![0.0; stars.len() * len];
    for (i, &(x, y)) in stars.iter().enumerate() {
        tab.column(x, y, &mut cols[i * len..(i + 1) * len])?;
    }
    let mut pcols = Vec::new();
    pair_columns(&tab, stars, &mut pcols)?;
    let used: Vec<usize> = (0..stars.len()).collect();
    Ok(lf
        .residual(axis, 0, rho, &cols, &pcols, &used, stars.len())
        .unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, Telescope, RAD_TO_ARCSEC};
    use crate::control::Controller;
    use crate::covariance::displacement::layer_wind_mps;

    fn integrator(g: f64, rate: f64, d: f64) -> Loop {
        Loop::new(Controller::Integrator { gain: g, leak: 0.0 }, rate, d, None).unwrap()
    }

    #[test]
    fn integrator_impulse_response_is_its_recursion() {
        // Independent truth: T = g z^{−d}/(1 − z^{−1} + g z^{−d}) is the recursion
        // y_k = y_{k−1} − g y_{k−d} + g δ_{k−d}. The inverse DFT of T matches it to 1e-12
        // (round-off); the lags kept hold all but TRUNCATION of ‖h‖₁, so Σh = T(0) = 1 to it.
        let (g, d) = (0.4, 2usize);
        let lp = integrator(g, 500.0, d as f64);
        let r = ImpulseResponse::of_loop(&lp, 50).unwrap();
        assert!(r.first >= 0, "a causal discrete loop: first lag {}", r.first);
        let mut y = vec![0.0; 400];
        for k in 0..y.len() {
            let prev = if k >= 1 { y[k - 1] } else { 0.0 };
            let del = if k >= d { y[k - d] } else { 0.0 };
            y[k] = prev - g * del + if k == d { g } else { 0.0 };
        }
        for (i, &h) in r.h.iter().enumerate() {
            let k = (r.first + i as i64) as usize;
            assert!((h - y[k]).abs() < 1e-12, "lag {k}: {h} vs {}", y[k]);
        }
        let kept: f64 = r.h.iter().sum();
        let norm: f64 = y.iter().map(|v| v.abs()).sum();
        assert!((kept - 1.0).abs() <= TRUNCATION * norm, "Σh = {kept}");
        // a slow loop rings for ~ 1/g frames: beyond the bound it is refused
        assert!(ImpulseResponse::of_loop(&integrator(0.01, 500.0, 2.0), 50).is_err());
    }

    #[test]
    fn exact_residual_matches_the_lag_sums_of_exact_blocks() {
        // Independent truth: the residual written as the double sum over the frame lags,
        // C_ββ(0) − 2 Σ_k h_k ρ·C_βs(k/F) + Σ_j Σ_k h_j h_k ρᵀC_ss((k − j)/F)ρ, each block the
        // per-layer Bessel quadrature at the exact displacements h_l Δθ + v_l τ
        // (block_exact_displaced): no table, no collapse onto its horizons, no autocorrelation.
        // The table's interpolation is within 2e-5 of the tilt variance per entry; the residual
        // is a few % of that variance here, and must agree to 2e-5 of the variance.
        let atm = Atmosphere::new(
            &[0.0, 5000.0, 12000.0],
            &[0.6, 0.25, 0.15],
            &[8.0, 15.0, 30.0],
            &[10.0, 120.0, 250.0],
            0.15,
            25.0,
            0.0,
        )
        .unwrap();
        let tel = Telescope::elt();
        let m = CovarianceModel::new(&atm, &tel, &[2, 3], f64::INFINITY, f64::INFINITY).unwrap();
        let wind: Vec<(f64, f64)> = atm.layers().iter().map(layer_wind_mps).collect();
        let lp = integrator(0.5, 500.0, 2.0);
        let stars = [
            (30.0 / RAD_TO_ARCSEC, 0.0),
            (-20.0 / RAD_TO_ARCSEC, 40.0 / RAD_TO_ARCSEC),
        ];
        let rho = [0.55, 0.05, 0.4, -0.03];
        let h = ImpulseResponse::of_loop(&lp, 50).unwrap();
        let fs = lp.frame_rate_hz;
        let block = |d_theta: (f64, f64), tau: f64| -> [f64; 4] {
            let d: Vec<(f64, f64)> = (0..3)
                .map(|l| {
                    let r = atm.range_m(l);
                    (r * d_theta.0 + wind[l].0 * tau, r * d_theta.1 + wind[l].1 * tau)
                })
                .collect();
            let mut b = [0.0; 4];
            m.block_exact_displaced(&d, &mut b).unwrap();
            b
        };
        let lag = |i: usize| (h.first + i as i64) as f64 / fs;
        let mut var = [0.0; 4];
        m.block_exact(0.0, 0.0, &mut var).unwrap();
        for axis in 0..2 {
            let mut cross = 0.0;
            for (i, &hk) in h.h.iter().enumerate() {
                for (s, st) in stars.iter().enumerate() {
                    let b = block(*st, lag(i));
                    cross += hk * (rho[2 * s] * b[axis * 2] + rho[2 * s + 1] * b[axis * 2 + 1]);
                }
            }
            let mut quad = 0.0;
            let n = h.h.len() as i64;
            for u in -(n - 1)..n {
                // Σ_{k − j = u} h_j h_k, summed here directly
                let w: f64 = (0..n)
                    .filter(|&j| j + u >= 0 && j + u < n)
                    .map(|j| h.h[j as usize] * h.h[(j + u) as usize])
                    .sum();
                for (si, a) in stars.iter().enumerate() {
                    for (sj, b) in stars.iter().enumerate() {
                        // C_ss(u)[r, c] = E{a_r(θ_i, t + u) a_c(θ_j, t)}: offset θ_j − θ_i
                        let c = block((b.0 - a.0, b.1 - a.1), u as f64 / fs);
                        let (ri, rj) = ([rho[2 * si], rho[2 * si + 1]], [rho[2 * sj], rho[2 * sj + 1]]);
                        quad += w
                            * (ri[0] * (c[0] * rj[0] + c[1] * rj[1]) + ri[1] * (c[2] * rj[0] + c[3] * rj[1]));
                    }
                }
            }
            let truth = var[axis * 3] - 2.0 * cross + quad;
            let got = loop_filtered_residual(&m, &wind, &lp, &stars, &rho, axis).unwrap();
            let err = (got - truth).abs() / var[0];
            assert!(
                err < 2e-5,
                "axis {axis}: {got:e} vs {truth:e} ({err:e} of the variance)"
            );
            assert!(
                truth > 1e-3 * var[0],
                "a residual well above the tolerance: {truth:e}"
            );
        }
    }

    #[test]
    fn the_kernel_books_the_exact_residual_of_its_design() {
        // Wiring: with tomography = Exact the kernel's tomography + temporal per axis is the
        // exact residual of the design it reports (chosen rate, nodes, used stars and pass-2
        // reconstructor), recomputed here on a table of its own (the physics is tested against
        // the quadrature in tests/test_control_horizon.py). Two tables' interpolations differ by
        // ≲ 2e-5 of the tilt variance: 1 % of these residuals.
        use super::super::{fixture, MeasurementModel, PreparedSystem};
        use crate::tomography::Reconstructor;
        let mut spec = fixture::spec(Reconstructor::Mmse, true);
        spec.tomography = TomographyBooking::Exact;
        let sys = PreparedSystem::prepare(&spec, &crate::cancel::never).unwrap();
        assert!(sys.loop_filtered.is_some());
        let stars = [
            fixture::star(20.0, 5.0, 2e6, 0.3),
            fixture::star(-15.0, 25.0, 1e6, 0.3),
        ];
        let d = sys
            .loop_design(&stars, (0.0, 0.0))
            .unwrap()
            .expect("a valid asterism");
        assert!(
            matches!(sys.sensor.model, MeasurementModel::Modal { .. }),
            "ρ = R for modal estimates"
        );
        let wind: Vec<(f64, f64)> = spec.atmosphere.layers().iter().map(layer_wind_mps).collect();
        let xy: Vec<(f64, f64)> = d.used.iter().map(|&i| (stars[i].x, stars[i].y)).collect();
        let nm = 2 * xy.len();
        let m2 = sys.mas2_per_m2();
        for a in 0..2 {
            let ctl = sys.tables[a].node_controller(d.budget.nodes[a]).unwrap().clone();
            let lp = Loop::new(ctl, d.rate_hz, fixture::DELAY_FRAMES, None).unwrap();
            let rho = &d.reconstructor[a * nm..(a + 1) * nm];
            let truth = loop_filtered_residual(sys.covariance.model(), &wind, &lp, &xy, rho, a).unwrap() * m2;
            let got = d.budget.tomography[a] + d.budget.temporal[a];
            assert!(d.budget.tomography[a] > 0.0, "not clamped: {:?}", d.budget);
            assert!(
                (got - truth).abs() < 1e-2 * truth,
                "axis {a}: {got} vs {truth} mas²"
            );
        }
    }

    #[test]
    fn bad_bookings_are_named() {
        let e = TomographyBooking::parse("exactly").unwrap_err().to_string();
        assert!(
            e.contains("reconstruction.tomography") && e.contains("exactly") && e.contains("horizon"),
            "{e}"
        );
        assert_eq!(
            TomographyBooking::parse("horizon").unwrap(),
            TomographyBooking::Horizon
        );
    }
}
