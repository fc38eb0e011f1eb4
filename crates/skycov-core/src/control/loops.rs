//! The closed tip/tilt loop in the frequency domain: open-loop, rejection and noise transfer
//! functions, noise propagation, residuals, the loop's lag and its horizon against a disturbance.

use super::controller::integer_delay;
use super::mirrors::{FoldedFactors, PlantFactors, ToneGrid, Topology};
use super::state_space::horner_ratio;
use super::{Controller, Mirrors, StateSpace};
use crate::error::{positive, Error, Result};
use faer::c64;
use std::f64::consts::PI;

/// A tone's continuous residual through the loop [Åström & Wittenmark §7.5]: a tone at f,
/// measured through h_wfs(f), gives the correction Σ_m A_m e^{i2π(f + m f_s)t} with
/// A_m = h_wfs(f) h_sys(f_m)/(1 + L_d), L_d = Σ_m h_ol(f_m) the exactly sampled loop and
/// h_sys = h_ol/h_wfs; the time-averaged residual per unit tone power is
/// |1 − A_0|² + Σ_{m≠0}|A_m|² (the images are the intersample ripple). A double stage or
/// cascaded handover off-loads M4's sampled position, so its reading of M4 is also folded
/// over the images ([`PlantFactors::m4_sample`]). The seed's
/// |RTF|² = |1/(1 + h_ol)|² [seed eq. 1] is its m = 0 term with h_ol for L_d. Discrete loop: the
/// correction is held, A_0 = 1 − RTF and no ripple (docs/controllers.md §The disturbances).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToneResponse {
    /// A_0, the correction's component at the tone's frequency per unit tone.
    pub correction: c64,
    /// Σ_{m≠0} |A_m|², the ripple's power at the images per unit tone power.
    pub ripple: f64,
}

impl ToneResponse {
    /// |1 − A_0|² + Σ_{m≠0}|A_m|²: the disturbance rejection the PSDs integrate against.
    #[inline]
    pub fn rejection2(&self) -> f64 {
        (c64::new(1.0, 0.0) - self.correction).norm_sqr() + self.ripple
    }
    /// The same with the loop's input advanced by `phase` = e^{i2πfΔ}: |1 − phase A_0|² + ripple
    /// (an advance scales every A_m by the same phase, so the images' power is unchanged).
    #[inline]
    pub fn advanced(&self, phase: c64) -> f64 {
        (c64::new(1.0, 0.0) - phase * self.correction).norm_sqr() + self.ripple
    }
}

/// A closed tip/tilt loop: controller, frame rate, total delay, optional mirror dynamics.
#[derive(Clone, Debug)]
pub struct Loop {
    pub controller: Controller,
    /// Main path: WFS measurement → command (M4 for the double stage, the instrument's
    /// controller for a cascaded handover).
    pub ss: StateSpace,
    /// The telescope's stage integrators ([`Controller::stage_state_spaces`]).
    pub stages: Vec<StateSpace>,
    /// Transfer functions (in z⁻¹) of `ss` and `stages`, for fast frequency responses.
    pub(super) tf: (Vec<f64>, Vec<f64>),
    pub(super) stage_tf: Vec<(Vec<f64>, Vec<f64>)>,
    pub(super) topology: Topology,
    pub frame_rate_hz: f64,
    pub delay_frames: f64,
    pub mirrors: Option<Mirrors>,
}

impl Loop {
    pub fn new(
        controller: Controller,
        frame_rate_hz: f64,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        positive("frame_rate_hz", frame_rate_hz)?;
        if !(delay_frames.is_finite() && delay_frames >= 0.0) {
            return Err(Error::invalid(
                "delay_frames",
                delay_frames,
                "must be finite and ≥ 0",
            ));
        }
        match mirrors {
            None => {
                integer_delay(delay_frames).map_err(|_| {
                    Error::invalid(
                        "delay_frames",
                        delay_frames,
                        "the discrete loop needs a whole number of frames ≥ 1",
                    )
                })?;
            }
            Some(m) => {
                m.check()?;
                if delay_frames < 1.0 {
                    return Err(Error::invalid(
                        "delay_frames",
                        delay_frames,
                        "the hybrid loop needs ≥ 1 frame (WFS integration + DAC hold make 1 frame)",
                    ));
                }
            }
        }
        let ss = controller.state_space(frame_rate_hz, delay_frames)?;
        let stages = controller.stage_state_spaces()?;
        if !stages.is_empty() && mirrors.is_none() {
            return Err(Error::invalid(
                "mirrors",
                "None",
                format!(
                    "the {} drives M4 and M5 separately: give mirror dynamics (EltM4M5)",
                    controller.name()
                ),
            ));
        }
        let topology = match controller {
            Controller::DoubleStage { .. } => Topology::DoubleStage,
            Controller::Cascaded { variant, gamma, .. } => {
                let extra_frames = if variant == 3 {
                    // the second real-time computer adds the loop's latency (d − 1 frames)
                    let x = delay_frames - 1.0;
                    if (x - x.round()).abs() > 1e-9 {
                        return Err(Error::invalid(
                            "delay_frames",
                            delay_frames,
                            "cascaded handover 3 repeats the latency (d − 1 frames) in the telescope's \
                             computer: d must be a whole number of frames",
                        ));
                    }
                    x.round() as usize
                } else {
                    0
                };
                Topology::Cascaded {
                    variant,
                    gamma,
                    extra_frames,
                }
            }
            _ => Topology::Single,
        };
        let tf = ss.to_tf();
        let stage_tf = stages.iter().map(|o| o.to_tf()).collect();
        Ok(Loop {
            controller,
            ss,
            stages,
            tf,
            stage_tf,
            topology,
            frame_rate_hz,
            delay_frames,
            mirrors,
        })
    }

    pub(super) fn period(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }

    /// (h_ol, h_wfs) at frequency f (Hz).
    pub(super) fn responses(&self, f: f64) -> (c64, c64) {
        let fac = PlantFactors::at(f, self.frame_rate_hz, self.delay_frames, self.mirrors);
        (self.open_loop_at(&fac), fac.wfs)
    }

    /// h_ol from precomputed plant factors (Horner on the controllers' transfer functions).
    pub(super) fn open_loop_at(&self, fac: &PlantFactors) -> c64 {
        let w = fac.z.inv();
        let mut st = [c64::new(0.0, 0.0); 2];
        for (v, tf) in st.iter_mut().zip(&self.stage_tf) {
            *v = horner_ratio(tf, w);
        }
        fac.open_loop(self.topology, horner_ratio(&self.tf, w), &st)
    }

    pub fn open_loop(&self, f: f64) -> c64 {
        self.responses(f).0
    }

    /// [`ToneResponse`] from the factors at f folded with its images: the controllers are
    /// evaluated once, at f's z, which the images share.
    pub(super) fn tone_response_at(&self, fac: &FoldedFactors) -> ToneResponse {
        let w = fac.at.z.inv();
        let mut st = [c64::new(0.0, 0.0); 2];
        for (v, tf) in st.iter_mut().zip(&self.stage_tf) {
            *v = horner_ratio(tf, w);
        }
        let (correction, ripple) = fac.tone(self.topology, horner_ratio(&self.tf, w), &st);
        ToneResponse { correction, ripple }
    }

    /// The continuous residual's response to a tone at f (Hz): [`ToneResponse`].
    pub fn tone_response(&self, f: f64) -> ToneResponse {
        self.tone_response_at(&FoldedFactors::new(
            f,
            self.frame_rate_hz,
            self.delay_frames,
            self.mirrors,
        ))
    }

    /// The tone responses on a [`ToneGrid`] built for this loop's frame rate, delay and
    /// mirrors (an error names the one that differs).
    pub fn tone_responses(&self, grid: &ToneGrid) -> Result<Vec<ToneResponse>> {
        for (name, mine, its) in [
            ("frame_rate_hz", self.frame_rate_hz, grid.frame_rate_hz),
            ("delay_frames", self.delay_frames, grid.delay_frames),
        ] {
            if mine != its {
                return Err(Error::invalid(
                    name,
                    its,
                    format!("the tone grid must be the loop's ({mine})"),
                ));
            }
        }
        if self.mirrors != grid.mirrors {
            return Err(Error::invalid(
                "mirrors",
                format!("{:?}", grid.mirrors),
                format!("the tone grid must be the loop's ({:?})", self.mirrors),
            ));
        }
        Ok(grid.folded.iter().map(|f| self.tone_response_at(f)).collect())
    }

    /// The disturbance rejection |1 − A_0|² + Σ_{m≠0}|A_m|² at f (Hz), intersample ripple
    /// included ([`ToneResponse`]); |RTF|² for the discrete loop.
    pub fn rejection2(&self, f: f64) -> f64 {
        self.tone_response(f).rejection2()
    }

    /// Rejection transfer function 1/(1 + h_ol) (complex) [seed eq. 1]: with the mirrors it
    /// misses the exactly sampled loop and the ripple; the budget integrates
    /// [`Loop::rejection2`].
    pub fn rtf(&self, f: f64) -> c64 {
        c64::new(1.0, 0.0) / (c64::new(1.0, 0.0) + self.open_loop(f))
    }

    /// Noise transfer function (h_ol/h_wfs)/(1 + h_ol) (complex).
    pub fn ntf(&self, f: f64) -> c64 {
        let (h, wfs) = self.responses(f);
        (h / wfs) / (c64::new(1.0, 0.0) + h)
    }

    /// Noise propagation of the continuous residual the science camera integrates: the time
    /// average over a frame of Var c(t) per unit per-frame noise variance, T ∫_{−∞}^{∞} |N_c|² df
    /// with N_c = h_dac h_lag G C/(1 + L_d) the continuous-time noise response, the images above
    /// Nyquist included (sampled-data Parseval; evaluated exactly in the time domain:
    /// [`super::intersample`], docs/controllers.md §Noise propagation). The discrete loop holds
    /// its correction over the frame, so there it is 2T ∫_0^{1/2T} |NTF|² dν (the integrator's
    /// closed forms, tested to 1e-9); with the mirrors it is neither the seed's 2T∫_0^{1/2T}
    /// of the continuous NTF nor the frame-averaged correction's gain the sensor sees.
    pub fn noise_propagation(&self) -> Result<f64> {
        let cl = self.stable_closed_loop()?;
        cl.white_gain(&cl.window.energy())
    }

    /// Var c(θT) per unit noise variance at fractions θ ∈ [0, 1] of the frame (stationary,
    /// T-periodic): the instants a Monte Carlo samples; their mean over the frame is
    /// [`Loop::noise_propagation`].
    pub fn noise_variance_at(&self, thetas: &[f64]) -> Result<Vec<f64>> {
        if let Some(&th) = thetas.iter().find(|t| !(0.0..=1.0).contains(*t)) {
            return Err(Error::invalid("theta", th, "a fraction of the frame in [0, 1]"));
        }
        let cl = self.stable_closed_loop()?;
        cl.window
            .forms_at(thetas)
            .iter()
            .map(|f| {
                let m = f.len();
                let q: Vec<f64> = (0..m * m).map(|i| f[i / m] * f[i % m]).collect();
                cl.white_gain(&q)
            })
            .collect()
    }

    /// ∫ R PSD dν over the PSD's grid (trapezoid), R = [`Loop::rejection2`] (|RTF|² for the
    /// discrete loop; with the mirrors the continuous residual's, intersample ripple included).
    pub fn residual_variance(&self, f_hz: &[f64], psd: &[f64]) -> Result<f64> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        Ok(Self::residual_of(f_hz, psd, &self.correction(f_hz)))
    }

    /// [`Loop::residual_variance`] from the tone responses `t` on the PSD's grid (a
    /// [`ToneGrid`]'s, shared by the loops at one frame rate).
    pub fn residual_of(f_hz: &[f64], psd: &[f64], t: &[ToneResponse]) -> f64 {
        let w: Vec<f64> = t.iter().zip(psd).map(|(t, &p)| p * t.rejection2()).collect();
        crate::psd::integrate(f_hz, &w)
    }

    /// ∫ (|1 − e^{i2πνΔ} A_0|² + ripple) PSD dν ([`ToneResponse::advanced`]; A_0 = 1 − RTF for
    /// the discrete loop) over the PSD's grid (trapezoid): the
    /// residual when the loop's input is the disturbance predicted Δ = `advance_frames` frames
    /// ahead (a feed-forward advance of the pseudo-open-loop signal; the loop itself — delay,
    /// controller, mirrors — is unchanged). Δ = 0 is [`Loop::residual_variance`]; Δ < 0 is a
    /// horizon in the past (a loop whose correction leads, e.g. a double integrator). Temporal
    /// prediction of the atmospheric tilt: docs/system.md §Temporal prediction.
    pub fn residual_variance_advanced(&self, f_hz: &[f64], psd: &[f64], advance_frames: f64) -> Result<f64> {
        if advance_frames == 0.0 {
            return self.residual_variance(f_hz, psd);
        }
        if !advance_frames.is_finite() {
            return Err(Error::invalid(
                "advance_frames",
                advance_frames,
                "a finite horizon in frames (negative for a loop that leads)",
            ));
        }
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        let t = self.correction(f_hz);
        let mut buf = vec![0.0; f_hz.len()];
        Ok(self.advanced_integral(f_hz, psd, &t, advance_frames, &mut buf))
    }

    /// The tone responses on `f_hz`.
    pub(super) fn correction(&self, f_hz: &[f64]) -> Vec<ToneResponse> {
        let grid = ToneGrid::new(f_hz, self.frame_rate_hz, self.delay_frames, self.mirrors);
        grid.folded.iter().map(|f| self.tone_response_at(f)).collect()
    }

    /// ∫ (|1 − e^{i2πντ}A_0|² + ripple) PSD dν (τ in frames) from the tone responses on the
    /// PSD's grid; `buf` holds the integrand.
    pub(super) fn advanced_integral(
        &self,
        f_hz: &[f64],
        psd: &[f64],
        t: &[ToneResponse],
        tau: f64,
        buf: &mut [f64],
    ) -> f64 {
        let w = 2.0 * PI * tau / self.frame_rate_hz;
        for (b, ((&f, &p), &ti)) in buf.iter_mut().zip(f_hz.iter().zip(psd).zip(t)) {
            *b = p * ti.advanced(c64::new(0.0, w * f).exp());
        }
        crate::psd::integrate(f_hz, buf)
    }

    /// Low-frequency group delay of the correction, in frames: T = A_0 ≈ e^{−i2πν τ_g}
    /// as ν → 0, τ_g = −arg T(ν₀)/(2πν₀T) at ν₀ = 10⁻⁵ f_s. An integrator of gain g has
    /// τ_g = 1/g frames whatever the delay (closed form in docs/controllers.md; tested); a type-2 loop
    /// (double integrator) has τ_g → 0. The budget assesses the tomography at this horizon
    /// (docs/system.md §Loop horizon), where the anisoplanatism–lag cross term vanishes to
    /// first order.
    pub fn lag_frames(&self) -> Result<f64> {
        self.require_stable()?;
        let f0 = 1e-5 * self.frame_rate_hz;
        let t = self.tone_response(f0).correction;
        Ok(-t.im.atan2(t.re) / (2.0 * PI * 1e-5))
    }

    /// Loop horizon against a disturbance: the pure delay τ (frames, in [−cap, cap]) that best
    /// fits the correction, τ* = argmin_τ ∫(|1 − e^{i2πντ}A_0|² + ripple)·PSD dν
    /// ([`ToneResponse`]), and that
    /// minimum. Booking the tomography at τ* and the temporal error as this minimum moves the
    /// delay-like part of the lag into the spatio-temporal covariance, where frozen flow makes
    /// it exact; the cross term the budget drops is at most 2√(residual × tomography)
    /// (Cauchy–Schwarz), so the smallest residual is the best horizon. For a type-1 loop τ* → τ_g
    /// ([`Loop::lag_frames`]; an integrator: 1/g). docs/system.md §Loop horizon.
    pub fn horizon_frames(&self, f_hz: &[f64], psd: &[f64], cap: f64) -> Result<(f64, f64)> {
        crate::psd::check_psd("psd", f_hz, psd)?;
        self.require_stable()?;
        if !(cap.is_finite() && cap >= 0.0) {
            return Err(Error::invalid("cap", cap, "a horizon bound ≥ 0 frames"));
        }
        Ok(self.horizon_of(f_hz, psd, &self.correction(f_hz), cap))
    }

    /// [`Loop::horizon_frames`] from the tone responses `t` on the PSD's grid (a
    /// [`ToneGrid`]'s); the caller checks the PSD, the loop's stability and `cap`.
    pub fn horizon_of(&self, f_hz: &[f64], psd: &[f64], t: &[ToneResponse], cap: f64) -> (f64, f64) {
        let mut buf = vec![0.0; f_hz.len()];
        // coarse scan (¼ frame), then golden-section refinement around the best node
        let n = (4.0 * 2.0 * cap).ceil().max(1.0) as usize;
        let grid: Vec<f64> = (0..=n).map(|i| -cap + 2.0 * cap * i as f64 / n as f64).collect();
        let best = self.coarse_minimum(f_hz, psd, t, &grid, &mut buf);
        golden_refinement(&grid, best, |tau| {
            self.advanced_integral(f_hz, psd, t, tau, &mut buf)
        })
    }

    /// The first grid node of least cost, and that cost, exactly as a scan of
    /// [`Loop::advanced_integral`] at every node finds them, for a fraction of its sines and
    /// cosines: the phases e^{i2πν τ_j/f_s} of the equispaced nodes are rotated from node to
    /// node (angle addition; re-seeded exactly every [`RESEED`] nodes, so the rounding drift
    /// stays ≤ ~RESEED·ε), and the nodes within [`SCAN_SLACK`] of the rotated minimum are
    /// costed again exactly — the node chosen and its cost are those of the exact scan
    /// (tested bit for bit).
    fn coarse_minimum(
        &self,
        f_hz: &[f64],
        psd: &[f64],
        t: &[ToneResponse],
        grid: &[f64],
        buf: &mut [f64],
    ) -> (usize, f64) {
        let approx = self.rotated_costs(f_hz, psd, t, grid);
        let least = approx.iter().copied().fold(f64::INFINITY, f64::min);
        let slack = SCAN_SLACK * least.abs();
        let (mut ib, mut cb) = (0, f64::INFINITY);
        for (j, &a) in approx.iter().enumerate() {
            // every node outside the slack costs more than the exact minimum (the drift is far
            // below it); a non-finite scan is costed exactly everywhere
            if least.is_finite() && a > least + slack {
                continue;
            }
            let c = self.advanced_integral(f_hz, psd, t, grid[j], buf);
            if c < cb {
                (ib, cb) = (j, c);
            }
        }
        (ib, cb)
    }

    /// [`Loop::advanced_integral`] at the equispaced `grid`'s nodes by phase rotation
    /// ([`Loop::coarse_minimum`]).
    fn rotated_costs(&self, f_hz: &[f64], psd: &[f64], t: &[ToneResponse], grid: &[f64]) -> Vec<f64> {
        let mut buf = vec![0.0; f_hz.len()];
        let h = if grid.len() > 1 { grid[1] - grid[0] } else { 0.0 };
        let w_step = 2.0 * PI * h / self.frame_rate_hz;
        let rot: Vec<c64> = f_hz.iter().map(|&f| c64::new(0.0, w_step * f).exp()).collect();
        let mut phase = vec![c64::new(1.0, 0.0); f_hz.len()];
        let mut approx = Vec::with_capacity(grid.len());
        for (j, &tau) in grid.iter().enumerate() {
            if j % RESEED == 0 {
                // the exact phase, formed as advanced_integral forms it
                let w = 2.0 * PI * tau / self.frame_rate_hz;
                for (p, &f) in phase.iter_mut().zip(f_hz) {
                    *p = c64::new(0.0, w * f).exp();
                }
            } else {
                for (p, r) in phase.iter_mut().zip(&rot) {
                    *p *= r;
                }
            }
            for (b, ((&p, ti), ph)) in buf.iter_mut().zip(psd.iter().zip(t).zip(&phase)) {
                *b = p * ti.advanced(*ph);
            }
            approx.push(crate::psd::integrate(f_hz, &buf));
        }
        approx
    }
}

/// Golden-section refinement of the coarse `grid`'s best node `(ib, cb)` over its two
/// neighbouring intervals (40 steps); the refined (τ, cost), or the node where it is no better.
fn golden_refinement(grid: &[f64], (ib, cb): (usize, f64), mut cost: impl FnMut(f64) -> f64) -> (f64, f64) {
    let n = grid.len() - 1;
    let (mut a, mut b) = (grid[ib.saturating_sub(1)], grid[(ib + 1).min(n)]);
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
    let (mut f1, mut f2) = (cost(x1), cost(x2));
    for _ in 0..40 {
        if f1 < f2 {
            b = x2;
            (x2, f2) = (x1, f1);
            x1 = b - r * (b - a);
            f1 = cost(x1);
        } else {
            a = x1;
            (x1, f1) = (x2, f2);
            x2 = a + r * (b - a);
            f2 = cost(x2);
        }
    }
    let (x, fx) = if f1 < f2 { (x1, f1) } else { (x2, f2) };
    if fx < cb {
        (x, fx)
    } else {
        (grid[ib], cb)
    }
}

/// Nodes between exact phases in [`Loop::coarse_minimum`]'s rotation.
const RESEED: usize = 16;
/// Relative slack of [`Loop::coarse_minimum`]'s exact re-costing: > 100 times the worst rotation
/// drift measured (6e-12 of the least cost, where |1 − φA_0| nearly cancels), so the exact scan's
/// node is always among those re-costed.
const SCAN_SLACK: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;

    fn integrator(g: f64, d: f64) -> Loop {
        Loop::new(Controller::Integrator { gain: g, leak: 0.0 }, 500.0, d, None).unwrap()
    }

    #[test]
    fn integrator_noise_propagation_closed_forms() {
        for g in [0.1, 0.3, 0.5, 0.8] {
            let npc = integrator(g, 2.0).noise_propagation().unwrap();
            let expect = g * (1.0 + g) / ((1.0 - g) * (2.0 + g));
            assert!((npc / expect - 1.0).abs() < 1e-9, "g={g}: {npc} vs {expect}");
        }
        for g in [0.2, 0.9, 1.5] {
            let npc = integrator(g, 1.0).noise_propagation().unwrap();
            assert!((npc / (g / (2.0 - g)) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn integrator_lag_is_one_over_gain() {
        // Closed form: T = g z^{-d}/(1 − z^{-1} + g z^{-d}) has phase −ω/g + O(ω³) whatever d
        // (expand z = e^{iω}); 1e-6 covers the O(ω²) of the numerical derivative at 1e-5 f_s.
        for (g, d) in [(0.5, 2.0), (0.2, 2.0), (0.9, 1.0), (0.3, 3.0)] {
            let tau = integrator(g, d).lag_frames().unwrap();
            assert!((tau * g - 1.0).abs() < 1e-6, "g={g} d={d}: τ = {tau}");
        }
    }

    #[test]
    fn advanced_residual_limits() {
        // Δ = 0 is the plain residual (identical code path up to the phase factor: 1e-12);
        // g = 1, d = 1 gives T = z^{-1}, so advancing the input by one frame corrects it
        // exactly: the advanced residual vanishes (to rounding, 1e-20 of the PSD's variance).
        let f: Vec<f64> = (1..2000).map(|i| i as f64 * 0.1).collect();
        // a tilt-like spectrum: flat below 1 Hz, f^{-17/3} above (Conan et al. 1995)
        let psd: Vec<f64> = f.iter().map(|&x| (1.0 + x * x).powf(-17.0 / 6.0)).collect();
        let lp = integrator(0.4, 2.0);
        let a = lp.residual_variance(&f, &psd).unwrap();
        let b = lp.residual_variance_advanced(&f, &psd, 0.0).unwrap();
        assert!((a - b).abs() <= 1e-12 * a);
        let c = lp.residual_variance_advanced(&f, &psd, 1e-9).unwrap();
        assert!((a - c).abs() <= 1e-6 * a, "{a} vs {c}");
        let var = crate::psd::integrate(&f, &psd);
        let exact = integrator(1.0, 1.0)
            .residual_variance_advanced(&f, &psd, 1.0)
            .unwrap();
        assert!(exact.abs() < 1e-20 * var, "{exact}");
        // the best-fitting horizon of an integrator is its lag 1/g (first order in ν/f_s: 1 %
        // for a spectrum concentrated below a few Hz), its residual is the advanced residual there and
        // is below the residual at horizons a frame either side
        let (tau, best) = lp.horizon_frames(&f, &psd, 10.0).unwrap();
        assert!((tau * 0.4 - 1.0).abs() < 1e-2, "τ* = {tau}");
        let at = |k: f64| lp.residual_variance_advanced(&f, &psd, k).unwrap();
        assert!((best - at(tau)).abs() <= 1e-12 * best);
        assert!(best < at(tau - 1.0) && best < at(tau + 1.0) && best < a);
        assert!(lp.residual_variance_advanced(&f, &psd, f64::NAN).is_err());
    }

    #[test]
    fn the_discrete_loop_keeps_the_seeds_rejection() {
        // No mirrors: the correction is held, so the tone response has no ripple and its A_0
        // is 1 − RTF; the rejection is |1/(1 + h_ol)|² [seed eq. 1] to 1e-9 (measured: rounding,
        // ~1e-15), for a pure and a leaky integrator at d = 1, 2, 3.
        let ctls = [
            Controller::Integrator { gain: 0.4, leak: 0.0 },
            Controller::Integrator {
                gain: 0.2,
                leak: 0.01,
            },
        ];
        for c in ctls {
            for d in [1.0, 2.0, 3.0] {
                let lp = Loop::new(c.clone(), 500.0, d, None).unwrap();
                for f in [0.01, 0.3, 3.0, 30.0, 249.0] {
                    let t = lp.tone_response(f);
                    assert_eq!(t.ripple, 0.0);
                    let want = lp.rtf(f).norm_sqr();
                    assert!((t.rejection2() / want - 1.0).abs() < 1e-9, "{c:?} d={d} f={f}");
                }
            }
        }
    }

    #[test]
    fn integrator_stability_limits() {
        assert!(integrator(0.99, 2.0).is_stable().unwrap());
        assert!(!integrator(1.01, 2.0).is_stable().unwrap());
        assert!(integrator(1.99, 1.0).is_stable().unwrap());
        assert!(!integrator(2.01, 1.0).is_stable().unwrap());
        assert!(integrator(1.5, 2.0).noise_propagation().is_err());
    }
}

#[cfg(test)]
mod horizon_scan_tests {
    use super::*;

    /// The horizon search before the phase rotation: every coarse node costed by
    /// `advanced_integral` (its own sines and cosines), then the same `golden_refinement`.
    fn horizon_by_exact_scan(lp: &Loop, f: &[f64], psd: &[f64], t: &[ToneResponse], cap: f64) -> (f64, f64) {
        let mut buf = vec![0.0; f.len()];
        let mut cost = |tau: f64| lp.advanced_integral(f, psd, t, tau, &mut buf);
        let n = (4.0 * 2.0 * cap).ceil().max(1.0) as usize;
        let grid: Vec<f64> = (0..=n).map(|i| -cap + 2.0 * cap * i as f64 / n as f64).collect();
        let (mut ib, mut cb) = (0, f64::INFINITY);
        for (i, &g) in grid.iter().enumerate() {
            let c = cost(g);
            if c < cb {
                (ib, cb) = (i, c);
            }
        }
        golden_refinement(&grid, (ib, cb), cost)
    }

    #[test]
    fn the_rotated_scan_finds_the_exact_scans_horizon_bit_for_bit() {
        // The coarse scan by phase rotation against the exact scan above, on loops with and
        // without the ELT mirrors (integrators tight and loose, a double stage, a cascaded
        // handover; 100 to 1000 Hz; delays 1 to 3.5) and three spectra (tilt-like, a 40 Hz
        // vibration peak on it, white): the horizon and its residual are equal bit for bit,
        // at the search's cap of 10 frames and at 3.3 and 0. The rotated costs themselves drift
        // from the exact ones by ≤ 1e-10 of the least cost (measured 6e-12, printed), so
        // SCAN_SLACK = 1e-9 keeps the exact node among those re-costed.
        let f: Vec<f64> = (1..3000).map(|i| i as f64 * 0.17).collect();
        let tilt: Vec<f64> = f.iter().map(|&x| (1.0 + x * x).powf(-17.0 / 6.0)).collect();
        let peak: Vec<f64> = f
            .iter()
            .zip(&tilt)
            .map(|(&x, &p)| p + 1e-3 * (-((x - 40.0) / 0.5).powi(2)).exp())
            .collect();
        let white = vec![1e-4; f.len()];
        let integ = |g| Controller::Integrator { gain: g, leak: 0.0 };
        let mut loops = vec![];
        for (fs, d) in [(100.0, 2.0), (500.0, 2.5), (1000.0, 3.5)] {
            for c in [
                integ(0.05),
                integ(0.5),
                Controller::DoubleStage { g4: 0.5, g5: 0.1 },
            ] {
                if let Ok(lp) = Loop::new(c, fs, d, Some(Mirrors::elt(10.0))) {
                    loops.push(lp);
                }
            }
            loops.push(
                Loop::new(
                    Controller::Cascaded {
                        variant: 1,
                        gamma: 0.5,
                        instrument: Box::new(integ(0.4)),
                        g4: 0.3,
                        g5: 0.1,
                    },
                    fs,
                    d,
                    Some(Mirrors::elt(10.0)),
                )
                .unwrap(),
            );
        }
        for (g, d) in [(0.3, 1.0), (0.6, 2.0), (0.02, 3.0)] {
            loops.push(Loop::new(integ(g), 500.0, d, None).unwrap());
        }
        let (mut worst, mut n_cases) = (0.0f64, 0);
        for lp in loops.iter().filter(|l| l.require_stable().is_ok()) {
            let grid = ToneGrid::new(&f, lp.frame_rate_hz, lp.delay_frames, lp.mirrors);
            let t = lp.tone_responses(&grid).unwrap();
            for psd in [&tilt, &peak, &white] {
                for cap in [10.0, 3.3, 0.0] {
                    let got = lp.horizon_of(&f, psd, &t, cap);
                    let want = horizon_by_exact_scan(lp, &f, psd, &t, cap);
                    assert_eq!(
                        got.0.to_bits(),
                        want.0.to_bits(),
                        "{:?} cap {cap}: {got:?} vs {want:?}",
                        lp.controller
                    );
                    assert_eq!(
                        got.1.to_bits(),
                        want.1.to_bits(),
                        "{:?} cap {cap}: {got:?} vs {want:?}",
                        lp.controller
                    );
                    n_cases += 1;
                }
                let n = 80;
                let nodes: Vec<f64> = (0..=n).map(|i| -10.0 + 20.0 * i as f64 / n as f64).collect();
                let mut buf = vec![0.0; f.len()];
                let rotated = lp.rotated_costs(&f, psd, &t, &nodes);
                let exact: Vec<f64> = nodes
                    .iter()
                    .map(|&tau| lp.advanced_integral(&f, psd, &t, tau, &mut buf))
                    .collect();
                let least = exact.iter().copied().fold(f64::INFINITY, f64::min);
                for (r, e) in rotated.iter().zip(&exact) {
                    worst = worst.max((r - e).abs() / least);
                }
            }
        }
        eprintln!(
            "rotated scan: {n_cases} searches equal bit for bit; cost drift ≤ {worst:e} of the least cost"
        );
        assert!(n_cases >= 100, "{n_cases}");
        assert!(worst < 1e-10, "{worst:e}");
    }
}
