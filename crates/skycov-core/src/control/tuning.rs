//! Controller tuning: minimise residual + propagated noise over a controller's free parameters
//! under stability and margin constraints (docs/controllers.md §Tuning).

use super::margins::margin_grid;
use super::mirrors::{FoldedFactors, PlantFactors};
use super::{ArModel, Controller, Loop, Margins, Mirrors};
use crate::error::{Error, Result};
use crate::math::optimise::{nelder_mead, scan_then_golden};
use faer::c64;

/// Merge weighted samples (f_i, w_i) into at most `n` log-spaced bins: (centroid, Σw) per bin.
fn compress_bins(f: &[f64], w: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    if f.len() <= n {
        return (f.to_vec(), w.to_vec());
    }
    let lo = f.iter().copied().find(|&x| x > 0.0).unwrap_or(1e-12).ln();
    let hi = f[f.len() - 1].max(1e-12).ln();
    let width = ((hi - lo) / n as f64).max(1e-300);
    let mut sw = vec![0.0; n];
    let mut swf = vec![0.0; n];
    for (&fi, &wi) in f.iter().zip(w) {
        let b = if fi > 0.0 {
            (((fi.ln() - lo) / width) as usize).min(n - 1)
        } else {
            0
        };
        sw[b] += wi;
        swf[b] += wi * fi;
    }
    let mut fo = Vec::with_capacity(n);
    let mut wo = Vec::with_capacity(n);
    for b in 0..n {
        if sw[b] > 0.0 {
            fo.push(swf[b] / sw[b]);
            wo.push(sw[b]);
        }
    }
    (fo, wo)
}

/// Precomputed plant factors on the two grids a tuning needs — the PSD grid compressed to
/// ≤ 300 bins (residual) and a 600-point log grid (margins, crossings interpolated in log f) —
/// so that a candidate costs one small complex solve per point, plus its exact noise
/// propagation from the closed loop its stability check builds. Used for the search only; the
/// reported numbers come from the exact methods.
pub struct Evaluator<'a> {
    problem: &'a TuneProblem<'a>,
    /// per residual bin: the factors at its centroid folded with its images (summed once,
    /// shared by every candidate: [`FoldedFactors`])
    res: (Vec<FoldedFactors>, Vec<f64>),
    marg: (Vec<PlantFactors>, Vec<f64>),
}

impl<'a> Evaluator<'a> {
    pub fn new(problem: &'a TuneProblem<'a>) -> Self {
        let fac = |f: f64| PlantFactors::at(f, problem.frame_rate_hz, problem.delay_frames, problem.mirrors);
        // Residual: the PSD's trapezoid weights, merged into ≤ 400 log-spaced bins, each
        // evaluated at its weight centroid (second-order accurate where the rejection varies little
        // across a bin; the search only needs the optimum's location).
        let fr = problem.f_hz;
        let nr = fr.len();
        let w_all: Vec<f64> = (0..nr)
            .map(|i| {
                let lo = if i > 0 { fr[i] - fr[i - 1] } else { 0.0 };
                let hi = if i + 1 < nr { fr[i + 1] - fr[i] } else { 0.0 };
                0.5 * (lo + hi) * problem.psd[i]
            })
            .collect();
        let (fres, wres) = compress_bins(fr, &w_all, 300);
        let fs = problem.frame_rate_hz;
        let fm = margin_grid(fs, 600);
        Evaluator {
            problem,
            res: (
                fres.iter()
                    .map(|&f| FoldedFactors::new(f, fs, problem.delay_frames, problem.mirrors))
                    .collect(),
                wres,
            ),
            marg: (fm.iter().map(|&f| fac(f)).collect(), fm),
        }
    }

    /// (total, residual, noise propagation, margins) of a candidate, or None if it is unstable
    /// or violates a margin.
    pub fn cost(&self, c: &Controller) -> Option<(f64, f64, f64, Margins)> {
        let p = self.problem;
        let lp = Loop::new(c.clone(), p.frame_rate_hz, p.delay_frames, p.mirrors).ok()?;
        let cl = lp.stable_closed_loop().ok()?;
        let h_of = |fac: &PlantFactors| lp.open_loop_at(fac);
        let hm: Vec<c64> = self.marg.0.iter().map(h_of).collect();
        let m = lp.margins_from_with(&self.marg.1, &hm, false).ok()?;
        // interpolated crossings: keep a small safety so that the exact check of the final
        // candidate (bisection on the exact response) cannot fall below the constraint
        if m.gain_db < p.min_gain_margin_db + 0.02 || m.phase_deg < p.min_phase_margin_deg + 0.1 {
            return None;
        }
        // the continuous residual's rejection, intersample ripple included (as the budget's)
        let res: f64 = self
            .res
            .0
            .iter()
            .zip(&self.res.1)
            .map(|(fac, w)| w * lp.tone_response_at(fac).rejection2())
            .sum();
        // the exact noise propagation (cheap: the closed loop is built for stability anyway)
        let npc = cl.white_gain(&cl.window.energy()).ok()?;
        let total = res + p.noise_var * npc;
        total.is_finite().then_some((total, res, npc, m))
    }
}

/// Constraints and problem of a controller tuning.
#[derive(Clone, Debug)]
pub struct TuneProblem<'a> {
    /// One-sided disturbance PSD (signal units²/Hz) on a strictly increasing grid.
    pub f_hz: &'a [f64],
    pub psd: &'a [f64],
    /// Measurement-noise variance per frame (signal units²): the sensor's, which weights the
    /// noise propagation in the cost (an LQG's own model variance is a tuned parameter).
    pub noise_var: f64,
    pub frame_rate_hz: f64,
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
    pub min_gain_margin_db: f64,
    pub min_phase_margin_deg: f64,
}

/// Result of a tuning: the controller, its loop, and the budget it achieves.
#[derive(Clone, Debug)]
pub struct Tuned {
    pub controller: Controller,
    pub residual_var: f64,
    pub noise_propagation: f64,
    pub total_var: f64,
    pub margins: Margins,
}

impl TuneProblem<'_> {
    fn check(&self) -> Result<()> {
        crate::psd::check_psd("psd", self.f_hz, self.psd)?;
        if !(self.noise_var.is_finite() && self.noise_var >= 0.0) {
            return Err(Error::invalid(
                "noise_var",
                self.noise_var,
                "must be finite and ≥ 0",
            ));
        }
        for (name, v) in [
            ("min_gain_margin_db", self.min_gain_margin_db),
            ("min_phase_margin_deg", self.min_phase_margin_deg),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(name, v, "must be finite"));
            }
        }
        Ok(())
    }

    /// Total variance (residual + propagated noise) of a candidate, or None when it is
    /// unstable or violates a margin.
    pub fn evaluate(&self, c: &Controller) -> Option<Tuned> {
        let lp = Loop::new(c.clone(), self.frame_rate_hz, self.delay_frames, self.mirrors).ok()?;
        if !lp.is_stable().ok()? {
            return None;
        }
        let m = lp.margins_on(4000).ok()?;
        if m.gain_db < self.min_gain_margin_db || m.phase_deg < self.min_phase_margin_deg {
            return None;
        }
        let res = lp.residual_variance(self.f_hz, self.psd).ok()?;
        let npc = lp.noise_propagation().ok()?;
        let total = res + self.noise_var * npc;
        total.is_finite().then_some(Tuned {
            controller: c.clone(),
            residual_var: res,
            noise_propagation: npc,
            total_var: total,
            margins: m,
        })
    }
}

/// Minimise residual + propagated noise over the free parameters of `template`'s kind, subject
/// to stability and the margins: integrator gain (log scan, then golden section); double stage
/// (g4, g5) by Nelder–Mead from the best of a coarse scan; double
/// integrator + lead (g, ν0, a) by Nelder–Mead in log-parameters from the best of a coarse
/// scan; LQG by the scale κ of its measurement-noise variance (log scan then golden section;
/// κ = 1 is the unconstrained optimum when the AR model is exact, larger κ buys margin).
pub fn tune(template: &Controller, problem: &TuneProblem) -> Result<Tuned> {
    problem.check()?;
    let ev = Evaluator::new(problem);
    let cost_of = |c: &Controller| ev.cost(c).map(|x| x.0).unwrap_or(f64::INFINITY);
    let best: Option<Controller> = match template {
        Controller::Integrator { leak, .. } => tune_integrator(&cost_of, *leak),
        Controller::Lqg {
            model,
            measurement_var,
        } => tune_lqg(&cost_of, model, *measurement_var),
        Controller::DoubleStage { .. } => tune_double_stage(&cost_of),
        Controller::DoubleIntegratorLead { .. } => {
            tune_double_integrator_lead(&cost_of, problem.frame_rate_hz)
        }
        Controller::Cascaded {
            variant,
            gamma,
            instrument,
            ..
        } => tune_cascaded(&cost_of, problem, *variant, *gamma, instrument)?,
    };
    // Final numbers from the exact methods (20 000-point margins, the exact NPC, the full PSD grid).
    best.and_then(|c| problem.evaluate(&c))
        .ok_or_else(|| infeasible(template, problem))
}

/// The error of a tuning that found no stable setting within the margins.
fn infeasible(template: &Controller, problem: &TuneProblem) -> Error {
    Error::invalid(
        "controller",
        template.name(),
        format!(
            "no stable setting meets GM ≥ {} dB and PM ≥ {}° at {} Hz with {} frames of delay",
            problem.min_gain_margin_db,
            problem.min_phase_margin_deg,
            problem.frame_rate_hz,
            problem.delay_frames
        ),
    )
}

/// Cost of a candidate for the search (∞: unstable or outside the margins).
type Cost<'c> = dyn Fn(&Controller) -> f64 + 'c;

/// Integrator gain g ∈ [10⁻³, 2]: scan in ln g, then golden section.
fn tune_integrator(cost_of: &Cost, leak: f64) -> Option<Controller> {
    let make = |lg: f64| Controller::Integrator { gain: lg.exp(), leak };
    scan_then_golden(|x| cost_of(&make(x)), (1e-3f64).ln(), (2.0f64).ln(), 40, 30).map(make)
}

/// LQG: scale κ ∈ [10⁻⁴, 10⁸] of the model's measurement-noise variance (from the template's),
/// scan in ln κ, golden section.
fn tune_lqg(cost_of: &Cost, model: &ArModel, measurement_var: f64) -> Option<Controller> {
    let base = measurement_var.max(1e-30);
    let make = |lk: f64| Controller::Lqg {
        model: model.clone(),
        measurement_var: base * lk.exp(),
    };
    scan_then_golden(|x| cost_of(&make(x)), (1e-4f64).ln(), (1e8f64).ln(), 25, 24).map(make)
}

/// The best finite-cost point of a coarse scan (the simplex start), or None if none is feasible.
fn best_start<P: AsRef<[f64]>>(
    cost: &dyn Fn(&[f64]) -> f64,
    points: impl IntoIterator<Item = P>,
) -> Option<P> {
    let mut start: Option<(f64, P)> = None;
    for p in points {
        let c = cost(p.as_ref());
        if c.is_finite() && start.as_ref().is_none_or(|s| c < s.0) {
            start = Some((c, p));
        }
    }
    start.map(|s| s.1)
}

/// Double stage (ln g4, ln g5): Nelder–Mead from the best of a 6 × 5 scan.
fn tune_double_stage(cost_of: &Cost) -> Option<Controller> {
    let make = |p: &[f64]| Controller::DoubleStage {
        g4: p[0].exp(),
        g5: p[1].exp(),
    };
    let cost = |p: &[f64]| cost_of(&make(p));
    let scan = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7]
        .into_iter()
        .flat_map(|g4| [1e-3, 3e-3, 1e-2, 3e-2, 0.1].map(|g5| [f64::ln(g4), f64::ln(g5)]));
    best_start(&cost, scan).map(|p0| make(&nelder_mead(&cost, &p0, 0.3, 200)))
}

/// Double integrator + lead (ln g, ln ν0, ln(a − 1)), ν0 ≤ 0.45 f_s: Nelder–Mead from the best
/// of a 6 × 3 × 3 scan.
fn tune_double_integrator_lead(cost_of: &Cost, fs: f64) -> Option<Controller> {
    let make = |p: &[f64]| Controller::DoubleIntegratorLead {
        gain: p[0].exp(),
        nu0_hz: p[1].exp().min(0.45 * fs),
        a: 1.0 + p[2].exp(),
    };
    let cost = |p: &[f64]| cost_of(&make(p));
    let scan = [1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3].into_iter().flat_map(|g| {
        [0.02 * fs, 0.05 * fs, 0.1 * fs]
            .into_iter()
            .flat_map(move |nu| [2.0, 5.0, 12.0].map(|a: f64| [f64::ln(g), f64::ln(nu), f64::ln(a - 1.0)]))
    });
    best_start(&cost, scan).map(|p0| make(&nelder_mead(&cost, &p0, 0.3, 300)))
}

/// A single-path controller as a function of its free parameters (logs).
type Make = Box<dyn Fn(&[f64]) -> Controller>;

/// The instrument controller's free parameters (logs) at `inst0` and the controller they make.
fn instrument_parameters(inst0: Controller, fs: f64) -> (Vec<f64>, Make) {
    match inst0 {
        Controller::Integrator { gain, leak } => (
            vec![gain.max(1e-6).ln()],
            Box::new(move |p: &[f64]| Controller::Integrator {
                gain: p[0].exp(),
                leak,
            }),
        ),
        Controller::DoubleIntegratorLead { gain, nu0_hz, a } => (
            vec![gain.max(1e-9).ln(), nu0_hz.ln(), (a - 1.0).max(1e-6).ln()],
            Box::new(move |p: &[f64]| Controller::DoubleIntegratorLead {
                gain: p[0].exp(),
                nu0_hz: p[1].exp().min(0.45 * fs),
                a: 1.0 + p[2].exp(),
            }),
        ),
        Controller::Lqg {
            model,
            measurement_var,
        } => {
            let base = measurement_var.max(1e-30);
            (
                vec![0.0],
                Box::new(move |p: &[f64]| Controller::Lqg {
                    model: model.clone(),
                    measurement_var: base * p[0].exp(),
                }),
            )
        }
        _ => unreachable!("checked by tune_cascaded"),
    }
}

/// Cascaded handover [seed §3.5]: the instrument's free parameters, starting from its
/// stand-alone tuning on the split mirrors, then (ln g4, ln g5); γ is the user's weight.
/// Nelder–Mead from the best of a scan over the instrument's gain scale, g4 and g5.
fn tune_cascaded(
    cost_of: &Cost,
    problem: &TuneProblem,
    variant: u8,
    gamma: f64,
    instrument: &Controller,
) -> Result<Option<Controller>> {
    if matches!(
        *instrument,
        Controller::DoubleStage { .. } | Controller::Cascaded { .. }
    ) {
        return Err(Error::invalid(
            "instrument",
            instrument.name(),
            "the instrument controller of a cascaded handover is a single-path controller",
        ));
    }
    let inst0 = tune(instrument, problem)
        .map(|t| t.controller)
        .unwrap_or_else(|_| instrument.clone());
    let (p_inst, make_inst) = instrument_parameters(inst0, problem.frame_rate_hz);
    let k = p_inst.len();
    let make = |p: &[f64]| Controller::Cascaded {
        variant,
        gamma,
        instrument: Box::new(make_inst(&p[..k])),
        g4: p[k].exp(),
        g5: p[k + 1].exp(),
    };
    let cost = |p: &[f64]| cost_of(&make(p));
    let mut scan = Vec::new();
    for &scale in &[1.0f64, 0.3, 0.1, 0.03] {
        for &g4 in &[0.05, 0.1, 0.2, 0.4] {
            for &g5 in &[3e-3, 3e-2, 0.1] {
                let mut p = p_inst.clone();
                p[0] += scale.ln();
                p.extend([f64::ln(g4), f64::ln(g5)]);
                scan.push(p);
            }
        }
    }
    Ok(best_start(&cost, scan).map(|p0| {
        let p = nelder_mead(&cost, &p0, 0.3, 100 * (k + 2));
        // the search's interpolated margins can pass an optimum on a margin that the exact
        // check refuses: the scan's feasible start then
        if problem.evaluate(&make(&p)).is_some() {
            make(&p)
        } else {
            make(&p0)
        }
    }))
}
