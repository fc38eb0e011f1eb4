//! Prepared controller tables: per frame rate, the tuned controller's residual and noise
//! propagation on a grid of noise levels, for the sky-coverage engine's per-asterism look-ups.

use super::mirrors::ToneGrid;
use super::noise_cells::{cell_by_edges, cell_edges, cell_from_ln, cell_guess};
use super::tuning::{tune, Evaluator, TuneProblem};
use super::{ArModel, Controller, Loop, Mirrors};
use crate::cancel::{poll, Cancel};
use crate::error::{positive, Error, Result};
use rayon::prelude::*;

/// Prepared controller tables for the sky-coverage engine: for each candidate frame rate, the
/// tuned controller's residual and noise propagation over a log grid of measurement-noise
/// variances, so that a per-asterism look-up costs a few nanoseconds.
///
/// Built from one-parameter controller families (integrator gain; LQG with the AR model
/// identified at that frame rate and its noise variance R as the parameter): each family is
/// evaluated once per frame rate — residual r(θ), noise propagation p(θ), feasibility under the
/// margins — and for every noise level σ² the optimum of r(θ) + σ² p(θ) is located on the
/// family grid and refined by a parabola in log θ; the node then stores the exact residual and
/// noise propagation of that controller. A look-up at σ² takes the better of the two
/// neighbouring nodes' controllers evaluated at σ², so every returned budget is achieved by an
/// actual controller (an upper bound of the direct tuning, exact at the nodes; measured error
/// in docs/performance.md). Controllers with several free parameters (double integrator + lead,
/// double stage, cascaded handover) are tuned directly at every node with [`tune`] (in
/// parallel): slower to build (a few seconds), the same look-up.
#[derive(Clone, Debug)]
pub struct ControllerTable {
    pub frame_rates_hz: Vec<f64>,
    /// ln σ² of the nodes (uniform)
    ln_noise0: f64,
    d_ln_noise: f64,
    pub n_noise: usize,
    /// per (rate, node): residual variance, noise propagation, controller (None: infeasible)
    pub(super) residual: Vec<f64>,
    pub(super) npc: Vec<f64>,
    pub(super) controllers: Vec<Option<Controller>>,
    /// Optional split of each node's residual over disturbance components (atmosphere, wind
    /// shake, vibrations…): components[node · n_components + c].
    pub(super) components: Vec<f64>,
    pub n_components: usize,
    /// Per rate: the smallest residual over the feasible nodes (a lower bound of any budget
    /// at that rate, for pruning).
    pub(super) min_residual: Vec<f64>,
    /// Per node: the loop horizon τ_g in frames (empty without
    /// [`ControllerTable::with_turbulence_horizon`]).
    pub(super) horizon_frames: Vec<f64>,
    /// The noise grid's cell edges as variances ([`cell_edges`]): [`ControllerTable::select`]
    /// compares σ² with them instead of taking its logarithm (empty: the logarithm).
    cell_edges: Vec<f64>,
    /// The first guess of the cell from σ²'s bits ([`cell_by_edges`]).
    cell_guess: [f64; 2],
}

/// Loop horizons are searched within ±10 frames (very sluggish loops at the noisiest nodes hit
/// the bound): the split of the residual into tomography at a horizon and the advanced
/// temporal term is an identity for any horizon; away from the best one only the cancellation
/// of the cross term the budget neglects weakens.
pub const HORIZON_CAP_FRAMES: f64 = 10.0;

/// Per rate: the smallest finite residual over its `n_noise` nodes (∞ if none).
pub(super) fn min_per_rate(residual: &[f64], n_noise: usize) -> Vec<f64> {
    residual
        .chunks(n_noise)
        .map(|c| {
            c.iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// A variance a table may store: finite and ≥ 0.
#[inline]
pub(super) fn is_variance(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

/// One frame rate's column of a table: residuals, noise propagations, controllers per node.
type RateColumn = (Vec<f64>, Vec<f64>, Vec<Option<Controller>>);

/// Family of a table: which parameter varies.
fn family_member(template: &Controller, model_at_rate: Option<&ArModel>, ln_theta: f64) -> Controller {
    match template {
        Controller::Integrator { leak, .. } => Controller::Integrator {
            gain: ln_theta.exp(),
            leak: *leak,
        },
        Controller::Lqg { model, .. } => Controller::Lqg {
            model: model_at_rate.unwrap_or(model).clone(),
            measurement_var: ln_theta.exp(),
        },
        _ => unreachable!("checked by build"),
    }
}

/// The noise levels of a table: ln σ²_k = ln0 + k·d_ln, k < n (uniform in ln σ²).
#[derive(Clone, Copy, Debug)]
struct NoiseGrid {
    ln0: f64,
    d_ln: f64,
    n: usize,
}

impl NoiseGrid {
    fn var(&self, k: usize) -> f64 {
        (self.ln0 + self.d_ln * k as f64).exp()
    }
}

/// What a controller table is built from: the controller kind (`template`), the disturbance
/// PSD on `f_hz`, the candidate frame rates, the loop (delay, mirrors), the margins the tuned
/// controllers obey, and the noise grid (`n_noise` per-frame variances log-spaced over
/// [noise_min, noise_max], in the PSD's signal units²).
#[derive(Clone, Copy, Debug)]
pub struct TableSpec<'a> {
    pub template: &'a Controller,
    pub f_hz: &'a [f64],
    pub psd: &'a [f64],
    pub frame_rates_hz: &'a [f64],
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
    pub min_gain_margin_db: f64,
    pub min_phase_margin_deg: f64,
    pub noise_min: f64,
    pub noise_max: f64,
    pub n_noise: usize,
}

/// A build in progress: the spec and the cancellation hook, polled per node (tuned tables) or
/// per noise node of a rate's column (families).
struct Build<'a> {
    spec: &'a TableSpec<'a>,
    cancel: Cancel<'a>,
}

/// Members of a one-parameter family scanned per rate (uniform in ln θ).
const N_FAMILY: usize = 64;

impl Build<'_> {
    fn problem(&self, frame_rate_hz: f64, noise_var: f64) -> TuneProblem<'_> {
        let s = self.spec;
        TuneProblem {
            f_hz: s.f_hz,
            psd: s.psd,
            noise_var,
            frame_rate_hz,
            delay_frames: s.delay_frames,
            mirrors: s.mirrors,
            min_gain_margin_db: s.min_gain_margin_db,
            min_phase_margin_deg: s.min_phase_margin_deg,
        }
    }

    /// An LQG template's AR model refitted for the loop sampled at `rate` (same order); None for
    /// the other families.
    fn model_at_rate(&self, rate: f64) -> Result<Option<ArModel>> {
        match self.spec.template {
            Controller::Lqg { model, .. } => Ok(Some(ArModel::fit(
                self.spec.f_hz,
                self.spec.psd,
                1.0 / rate,
                model.coefs.len(),
            )?)),
            _ => Ok(None),
        }
    }

    /// A one-parameter family that cannot form a loop at all (e.g. an LQG with a fractional
    /// delay) is an input error, not a table of infeasible nodes: form one member's loop.
    fn check_forms_loop(&self, rate: f64, ln_theta: f64) -> Result<()> {
        let model = self.model_at_rate(rate)?;
        let member = family_member(self.spec.template, model.as_ref(), ln_theta);
        Loop::new(member, rate, self.spec.delay_frames, self.spec.mirrors).map(|_| ())
    }

    /// Multi-parameter controllers: [`tune`] at every (rate, noise) node, in parallel.
    fn tuned_nodes(&self, frame_rates_hz: &[f64], grid: NoiseGrid) -> Result<ControllerTable> {
        let template = self.spec.template;
        // a template that cannot form a loop (e.g. a double stage without mirrors) is an
        // input error, not a table of infeasible nodes
        Loop::new(
            template.clone(),
            frame_rates_hz[0],
            self.spec.delay_frames,
            self.spec.mirrors,
        )?;
        let n_noise = grid.n;
        let nodes: Vec<(f64, f64, Option<Controller>)> = (0..frame_rates_hz.len() * n_noise)
            .into_par_iter()
            .map(|j| {
                if (self.cancel)() {
                    return (f64::NAN, f64::NAN, None);
                }
                let problem = self.problem(frame_rates_hz[j / n_noise], grid.var(j % n_noise));
                match tune(template, &problem) {
                    Ok(t) => (t.residual_var, t.noise_propagation, Some(t.controller)),
                    Err(_) => (f64::NAN, f64::NAN, None),
                }
            })
            .collect();
        poll(self.cancel)?;
        if nodes.iter().all(|n| n.2.is_none()) {
            return Err(Error::invalid(
                "controller",
                template.name(),
                format!(
                    "no setting meets GM ≥ {} dB and PM ≥ {}° at any table node",
                    self.spec.min_gain_margin_db, self.spec.min_phase_margin_deg
                ),
            ));
        }
        let (mut residual, mut npc, mut controllers) = (Vec::new(), Vec::new(), Vec::new());
        for (r, p, c) in nodes {
            residual.push(r);
            npc.push(p);
            controllers.push(c);
        }
        Ok(ControllerTable::from_nodes(
            frame_rates_hz,
            grid,
            residual,
            npc,
            controllers,
        ))
    }

    /// One rate's column of a one-parameter family over ln θ ∈ [ln_lo, ln_hi]: scan the
    /// family once, locate its margin cuts, then per noise level choose the best member and
    /// store that controller's exact budget.
    fn family_column(&self, rate: f64, grid: NoiseGrid, ln_lo: f64, ln_hi: f64) -> Result<RateColumn> {
        poll(self.cancel)?;
        let template = self.spec.template;
        let model = self.model_at_rate(rate)?;
        let problem = self.problem(rate, 0.0);
        let ev = Evaluator::new(&problem);
        let member = |x: f64| family_member(template, model.as_ref(), x);
        let eval = |x: f64| ev.cost(&member(x)).map(|c| (c.1, c.2));
        let xs: Vec<f64> = (0..N_FAMILY)
            .map(|i| ln_lo + (ln_hi - ln_lo) * i as f64 / (N_FAMILY - 1) as f64)
            .collect();
        let fam: Vec<Option<(f64, f64)>> = xs
            .iter()
            .map(|&x| poll(self.cancel).map(|()| eval(x)))
            .collect::<Result<_>>()?;
        let edges = margin_cuts(&eval, &xs, &fam);
        poll(self.cancel)?;
        let n_noise = grid.n;
        // the exact budgets' image sums, once for the column's controllers
        let tones = ToneGrid::new(self.spec.f_hz, rate, self.spec.delay_frames, self.spec.mirrors);
        let mut res = vec![f64::NAN; n_noise];
        let mut npc = vec![f64::NAN; n_noise];
        let mut ctl = vec![None; n_noise];
        for k in 0..n_noise {
            poll(self.cancel)?;
            let s2 = grid.var(k);
            let Some(best) = best_member(&eval, &xs, &fam, &edges, s2) else {
                continue;
            };
            // the table stores the exact budget of the chosen controller
            let chosen = member(best.2);
            let exact =
                Loop::new(chosen.clone(), rate, self.spec.delay_frames, self.spec.mirrors).and_then(|lp| {
                    crate::psd::check_psd("psd", self.spec.f_hz, self.spec.psd)?;
                    lp.require_stable()?;
                    let t = lp.tone_responses(&tones)?;
                    Ok((
                        Loop::residual_of(self.spec.f_hz, self.spec.psd, &t),
                        lp.noise_propagation()?,
                    ))
                });
            let (r, p) = exact.unwrap_or(best.1);
            res[k] = r;
            npc[k] = p;
            ctl[k] = Some(chosen);
        }
        Ok((res, npc, ctl))
    }
}

/// The margins cut the family into feasible intervals; the optimum often sits on a cut, which
/// is the same for every noise level: locate each cut by 12 bisections once and keep its
/// feasible side (ln θ, (residual, noise propagation)) as an extra member.
fn margin_cuts(
    eval: &dyn Fn(f64) -> Option<(f64, f64)>,
    xs: &[f64],
    fam: &[Option<(f64, f64)>],
) -> Vec<(f64, (f64, f64))> {
    let mut edges = Vec::new();
    for j in 0..xs.len() - 1 {
        if fam[j].is_some() != fam[j + 1].is_some() {
            let (mut good, mut bad) = if fam[j].is_some() {
                (xs[j], xs[j + 1])
            } else {
                (xs[j + 1], xs[j])
            };
            let mut val = fam[if fam[j].is_some() { j } else { j + 1 }].expect("feasible side");
            for _ in 0..12 {
                let mid = 0.5 * (good + bad);
                match eval(mid) {
                    Some(v) => {
                        good = mid;
                        val = v;
                    }
                    None => bad = mid,
                }
            }
            edges.push((good, val));
        }
    }
    edges
}

/// The family member minimising r + σ² p at noise level `s2`: the best scanned member,
/// refined by a parabola through its neighbours in ln θ (kept only if feasible and better),
/// or a margin cut if better still. (total, (r, p), ln θ); None if no member is feasible.
fn best_member(
    eval: &dyn Fn(f64) -> Option<(f64, f64)>,
    xs: &[f64],
    fam: &[Option<(f64, f64)>],
    edges: &[(f64, (f64, f64))],
    s2: f64,
) -> Option<(f64, (f64, f64), f64)> {
    let n = xs.len();
    let tot = |j: usize| fam[j].map(|(r, p)| r + s2 * p).unwrap_or(f64::INFINITY);
    let jbest = (0..n)
        .filter(|&j| tot(j).is_finite())
        .min_by(|&a, &b| tot(a).partial_cmp(&tot(b)).unwrap_or(std::cmp::Ordering::Equal))?;
    let mut best = (tot(jbest), fam[jbest].expect("feasible"), xs[jbest]);
    if jbest > 0 && jbest + 1 < n {
        let (y0, y1, y2) = (tot(jbest - 1), tot(jbest), tot(jbest + 1));
        if y0.is_finite() && y2.is_finite() {
            let den = y0 - 2.0 * y1 + y2;
            if den > 0.0 {
                let h = xs[1] - xs[0];
                let x = xs[jbest] + 0.5 * h * (y0 - y2) / den;
                if let Some((r, p)) = eval(x) {
                    let t = r + s2 * p;
                    if t < best.0 {
                        best = (t, (r, p), x);
                    }
                }
            }
        }
    }
    for &(x, (r, p)) in edges {
        let t = r + s2 * p;
        if t < best.0 {
            best = (t, (r, p), x);
        }
    }
    Some(best)
}

impl ControllerTable {
    /// Build the table of `spec`. Its `template` is an integrator or an LQG (its AR order is
    /// kept; the model is re-identified from the PSD at each frame rate) — one-parameter
    /// families scanned once per rate (`Build::family_column`) — or another controller, tuned
    /// at every node. Stopped with an "interrupted" error once `cancel` says so (polled between
    /// nodes; [`crate::cancel::never`] for callers that never stop).
    pub fn build(spec: &TableSpec<'_>, cancel: Cancel<'_>) -> Result<Self> {
        let TableSpec {
            template,
            f_hz,
            psd,
            frame_rates_hz,
            noise_min,
            noise_max,
            n_noise,
            ..
        } = *spec;
        crate::psd::check_psd("psd", f_hz, psd)?;
        // the parameter range of a one-parameter family (ln θ)
        let family = match template {
            Controller::Integrator { .. } => Some(((1e-3f64).ln(), (2.0f64).ln())),
            Controller::Lqg { .. } => Some(((noise_min * 1e-3).ln(), (noise_max * 1e3).ln())),
            _ => None,
        };
        if frame_rates_hz.is_empty() {
            return Err(Error::invalid(
                "frame_rates_hz",
                "[]",
                "at least one candidate frame rate",
            ));
        }
        for (i, &r) in frame_rates_hz.iter().enumerate() {
            positive(&format!("frame_rates_hz[{i}]"), r)?;
        }
        positive("noise_min", noise_min)?;
        positive("noise_max", noise_max)?;
        if noise_max <= noise_min || n_noise < 2 {
            return Err(Error::invalid(
                "noise_max",
                noise_max,
                format!("need noise_max > noise_min ({noise_min}) and n_noise ≥ 2 (got {n_noise})"),
            ));
        }
        let ln0 = noise_min.ln();
        let grid = NoiseGrid {
            ln0,
            d_ln: (noise_max.ln() - ln0) / (n_noise - 1) as f64,
            n: n_noise,
        };
        let build = Build { spec, cancel };
        let Some((ln_lo, ln_hi)) = family else {
            return build.tuned_nodes(frame_rates_hz, grid)?.require_loops(spec);
        };
        build.check_forms_loop(frame_rates_hz[0], 0.5 * (ln_lo + ln_hi))?;
        let per_rate: Vec<Result<RateColumn>> = frame_rates_hz
            .par_iter()
            .map(|&rate| build.family_column(rate, grid, ln_lo, ln_hi))
            .collect();
        let mut residual = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        let mut npcs = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        let mut controllers = Vec::with_capacity(frame_rates_hz.len() * n_noise);
        for r in per_rate {
            let (a, b, c) = r?;
            residual.extend(a);
            npcs.extend(b);
            controllers.extend(c);
        }
        Self::from_nodes(frame_rates_hz, grid, residual, npcs, controllers).require_loops(spec)
    }

    /// A table where a user expects a loop holds no silent failure: some rate must have a
    /// feasible controller (a rate without one is a legitimate "no loop at this rate", which the
    /// budget skips), and every feasible node a budget that is a variance (finite, ≥ 0).
    fn require_loops(self, spec: &TableSpec<'_>) -> Result<Self> {
        if self.controllers.iter().all(|c| c.is_none()) {
            return Err(Error::invalid(
                "controller",
                spec.template.name(),
                format!(
                    "no setting meets GM ≥ {} dB and PM ≥ {}° at any frame rate ({:?} Hz) with {} frames of \
                     delay",
                    spec.min_gain_margin_db,
                    spec.min_phase_margin_deg,
                    self.frame_rates_hz,
                    spec.delay_frames
                ),
            ));
        }
        for (node, c) in self.controllers.iter().enumerate() {
            let (r, p) = (self.residual[node], self.npc[node]);
            for (term, v) in [("residual", r), ("noise propagation", p)] {
                if c.is_some() && !is_variance(v) {
                    return Err(self.bad_node(node, format!("{term} {v:e}")));
                }
            }
        }
        Ok(self)
    }

    /// The error of a feasible node whose budget is not a variance: names the controller, the
    /// frame rate, the node's noise level and the term.
    pub(super) fn bad_node(&self, node: usize, what: String) -> Error {
        let name = self.controllers[node]
            .as_ref()
            .map_or("no controller", Controller::name);
        Error::invalid(
            "frame_rate_hz",
            self.frame_rates_hz[node / self.n_noise],
            format!(
                "the {name} controller table's node at noise variance {:e} has a budget that is not a \
                 variance (finite, ≥ 0): {what}",
                self.noise_node(node % self.n_noise)
            ),
        )
    }

    fn from_nodes(
        frame_rates_hz: &[f64],
        grid: NoiseGrid,
        residual: Vec<f64>,
        npcs: Vec<f64>,
        controllers: Vec<Option<Controller>>,
    ) -> Self {
        let min_residual = min_per_rate(&residual, grid.n);
        ControllerTable {
            frame_rates_hz: frame_rates_hz.to_vec(),
            ln_noise0: grid.ln0,
            d_ln_noise: grid.d_ln,
            n_noise: grid.n,
            residual,
            npc: npcs,
            controllers,
            components: Vec::new(),
            n_components: 0,
            min_residual,
            horizon_frames: Vec::new(),
            cell_edges: cell_edges(grid.ln0, grid.d_ln, grid.n),
            cell_guess: cell_guess(grid.ln0, grid.d_ln),
        }
    }

    /// Loop horizon τ_g of node `node` in frames (0 without
    /// [`ControllerTable::with_turbulence_horizon`], NaN when infeasible).
    #[inline]
    pub fn horizon_frames(&self, node: usize) -> f64 {
        self.horizon_frames.get(node).copied().unwrap_or(0.0)
    }

    /// Smallest and largest loop horizon over the feasible nodes, in seconds ((0, 0) without
    /// horizons).
    pub fn horizon_range_s(&self) -> (f64, f64) {
        let mut lo: f64 = 0.0;
        let mut hi: f64 = 0.0;
        for (node, &h) in self.horizon_frames.iter().enumerate() {
            if h.is_finite() {
                let s = h / self.frame_rates_hz[node / self.n_noise];
                lo = lo.min(s);
                hi = hi.max(s);
            }
        }
        (lo, hi)
    }

    /// Node chosen at (rate index, σ²): the better of the two neighbouring nodes' controllers
    /// evaluated at σ² (an index into the node arrays; its residual is NaN when infeasible).
    #[inline]
    pub fn select(&self, rate: usize, noise_var: f64) -> usize {
        let base = rate * self.n_noise;
        // the cell: the edges ≤ σ² (NaN compares false: cell 0, as ln gave)
        let i = if self.cell_edges.is_empty() {
            cell_from_ln(noise_var, self.ln_noise0, self.d_ln_noise, self.n_noise)
        } else {
            cell_by_edges(&self.cell_edges, self.cell_guess, noise_var)
        };
        let t = |j: usize| self.residual[base + j] + noise_var * self.npc[base + j];
        // NaN (infeasible) compares false: prefer the finite one
        if t(i + 1) < t(i) || t(i).is_nan() {
            base + i + 1
        } else {
            base + i
        }
    }

    /// Smallest residual of any feasible controller at rate index `rate` (∞ if none).
    #[inline]
    pub fn min_residual(&self, rate: usize) -> f64 {
        self.min_residual[rate]
    }

    /// (residual, noise propagation) of node `node`.
    #[inline]
    pub fn node(&self, node: usize) -> (f64, f64) {
        (self.residual[node], self.npc[node])
    }

    /// Residual of node `node` on component `c` (NaN without [`ControllerTable::with_components`]).
    #[inline]
    pub fn component(&self, node: usize, c: usize) -> f64 {
        self.components
            .get(node * self.n_components + c)
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// (total, residual, noise propagation) at frame-rate index `rate` and per-frame noise
    /// variance σ² (the better of the two neighbouring nodes' controllers at σ²; beyond the
    /// grid, the end node's controller). NaN when no controller is feasible there.
    #[inline]
    pub fn lookup(&self, rate: usize, noise_var: f64) -> (f64, f64, f64) {
        let (r, p) = self.node(self.select(rate, noise_var));
        (r + noise_var * p, r, p)
    }

    /// The controller chosen at (rate, σ²) by [`ControllerTable::lookup`].
    pub fn controller(&self, rate: usize, noise_var: f64) -> Option<&Controller> {
        self.controllers[self.select(rate, noise_var)].as_ref()
    }

    /// The controller of node `node`.
    pub fn node_controller(&self, node: usize) -> Option<&Controller> {
        self.controllers[node].as_ref()
    }

    /// Noise variance of node k.
    pub fn noise_node(&self, k: usize) -> f64 {
        (self.ln_noise0 + self.d_ln_noise * k as f64).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cancel::never;

    /// A tilt-like spectrum: flat below 1 Hz, f^{-17/3} above (Conan et al. 1995).
    fn tilt_psd() -> (Vec<f64>, Vec<f64>) {
        let f: Vec<f64> = (1..2000).map(|i| i as f64 * 0.1).collect();
        let psd = f
            .iter()
            .map(|&x| 100.0 * (1.0 + x * x).powf(-17.0 / 6.0))
            .collect();
        (f, psd)
    }

    fn table(template: &Controller, delay_frames: f64, min_gain_margin_db: f64) -> Result<ControllerTable> {
        let (f, psd) = tilt_psd();
        ControllerTable::build(
            &spec(template, &f, &psd, delay_frames, min_gain_margin_db),
            &never,
        )
    }

    fn spec<'a>(
        template: &'a Controller,
        f: &'a [f64],
        psd: &'a [f64],
        delay_frames: f64,
        min_gain_margin_db: f64,
    ) -> TableSpec<'a> {
        TableSpec {
            template,
            f_hz: f,
            psd,
            frame_rates_hz: &[200.0, 500.0],
            delay_frames,
            mirrors: Some(Mirrors::elt(10.0)),
            min_gain_margin_db,
            min_phase_margin_deg: 30.0,
            noise_min: 1e-2,
            noise_max: 1e2,
            n_noise: 4,
        }
    }

    #[test]
    fn lqg_with_a_fractional_delay_is_refused_by_name() {
        let (f, psd) = tilt_psd();
        let lqg = Controller::Lqg {
            model: ArModel::fit(&f, &psd, 1.0 / 200.0, 2).unwrap(),
            measurement_var: 1.0,
        };
        let err = table(&lqg, 1.5, 6.0).unwrap_err().to_string();
        assert!(
            err.contains("invalid delay_frames = 1.5") && err.contains("LQG"),
            "{err}"
        );
        // whole frames: every node a loop
        let t = table(&lqg, 2.0, 6.0).unwrap();
        assert!((0..8).all(|n| t.node_controller(n).is_some() && t.node(n).0.is_finite()));
        // the integrator supports the fractional delay of the hybrid loop
        let integ = Controller::Integrator { gain: 0.3, leak: 0.0 };
        let t = table(&integ, 1.5, 6.0).unwrap();
        assert!((0..8).all(|n| t.node(n).0.is_finite() && t.node(n).1.is_finite()));
    }

    #[test]
    fn a_cancelled_build_stops_with_interrupted() {
        let (f, psd) = tilt_psd();
        let stop = || true;
        for template in [
            Controller::Integrator { gain: 0.3, leak: 0.0 },
            Controller::DoubleStage { g4: 0.4, g5: 0.01 },
        ] {
            let err = ControllerTable::build(&spec(&template, &f, &psd, 2.0, 6.0), &stop).unwrap_err();
            assert_eq!(err, crate::cancel::interrupted(), "{}", template.name());
        }
        // the components' split polls too; a hook that never fires changes nothing
        let integ = Controller::Integrator { gain: 0.3, leak: 0.0 };
        let t = table(&integ, 2.0, 6.0).unwrap();
        let comps = vec![psd.clone()];
        let err = t
            .clone()
            .with_turbulence_horizon_interruptible(&f, &comps, 0, 2.0, Some(Mirrors::elt(10.0)), &stop)
            .unwrap_err();
        assert_eq!(err, crate::cancel::interrupted());
        let a = t
            .clone()
            .with_components(&f, &comps, 2.0, Some(Mirrors::elt(10.0)))
            .unwrap();
        assert!((0..8).all(|n| a.component(n, 0).is_finite() || a.node_controller(n).is_none()));
    }

    #[test]
    fn a_node_whose_budget_is_not_a_variance_is_refused_by_name() {
        // A node booked with a negative noise propagation (what the cascaded-1 tables held
        // before the neutral-mode fix: −7116 at 50 Hz) or a NaN residual: the table is refused
        // with the controller, the rate, the node's noise level and the term.
        let (f, psd) = tilt_psd();
        let c = Controller::Cascaded {
            variant: 1,
            gamma: 0.5,
            instrument: Box::new(Controller::Integrator { gain: 0.3, leak: 0.0 }),
            g4: 0.2,
            g5: 0.1,
        };
        let grid = NoiseGrid {
            ln0: 0.0,
            d_ln: 1.0,
            n: 2,
        };
        let s = spec(&c, &f, &psd, 2.0, 6.0);
        for (res, npc, term) in [
            (3.2, -7116.0, "noise propagation -7.116e3"),
            (f64::NAN, 0.5, "residual NaN"),
        ] {
            let t = ControllerTable::from_nodes(
                &[50.0],
                grid,
                vec![1.0, res],
                vec![0.1, npc],
                vec![Some(c.clone()), Some(c.clone())],
            );
            let err = t.require_loops(&s).unwrap_err().to_string();
            assert!(
                err.contains("invalid frame_rate_hz = 50")
                    && err.contains("cascaded handover 1 controller table")
                    && err.contains("noise variance 2.718")
                    && err.contains(term),
                "{err}"
            );
        }
    }

    #[test]
    fn a_table_without_any_loop_is_an_error() {
        let integ = Controller::Integrator { gain: 0.3, leak: 0.0 };
        let err = table(&integ, 2.0, 80.0).unwrap_err().to_string();
        assert!(
            err.contains("GM ≥ 80 dB") && err.contains("at any frame rate"),
            "{err}"
        );
    }
}
