//! A controller table's residuals split over the disturbance components (atmosphere, wind
//! shake, vibrations), and each node's loop horizon on the frozen-flow atmosphere
//! (docs/system.md §Loop horizon).

use super::mirrors::ToneGrid;
use super::tables::{is_variance, min_per_rate, ControllerTable, HORIZON_CAP_FRAMES};
use super::{Loop, Mirrors};
use crate::cancel::{never, poll, Cancel};
use crate::error::{Error, Result};
use rayon::prelude::*;

impl ControllerTable {
    /// Split every node's residual over the disturbance `components` (PSDs on `f_hz`, summing
    /// to the table's PSD): ∫|RTF|²·PSD_c of the node's controller, for the budget's separate
    /// atmosphere / wind-shake / vibration terms.
    pub fn with_components(
        self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        self.with_components_interruptible(f_hz, components, delay_frames, mirrors, &never)
    }

    /// [`ControllerTable::with_components`], stopped with an "interrupted" error once
    /// `cancel` says so (polled per node).
    pub fn with_components_interruptible(
        mut self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        delay_frames: f64,
        mirrors: Option<Mirrors>,
        cancel: Cancel<'_>,
    ) -> Result<Self> {
        let parts = self.split_components(f_hz, components, None, delay_frames, mirrors, cancel)?;
        self.n_components = components.len();
        self.components = parts.into_iter().flat_map(|p| p.1).collect();
        self.horizon_frames.clear();
        Ok(self)
    }

    /// [`ControllerTable::with_components`] where component `turbulence` is the frozen-flow
    /// atmosphere: every node gets its loop horizon τ* ([`Loop::horizon_frames`] on that
    /// component, within ±[`HORIZON_CAP_FRAMES`]) and that component's residual is the one
    /// left once the delay-like lag is booked in the tomography at τ*: ∫|1 − e^{i2πντ*}T|²·PSD.
    /// Each node's residual (which the node choice and the rate pruning use) becomes the sum
    /// of its components. docs/system.md §Loop horizon.
    pub fn with_turbulence_horizon(
        self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        turbulence: usize,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Result<Self> {
        self.with_turbulence_horizon_interruptible(
            f_hz,
            components,
            turbulence,
            delay_frames,
            mirrors,
            &never,
        )
    }

    /// [`ControllerTable::with_turbulence_horizon`], stopped with an "interrupted" error once
    /// `cancel` says so (polled per node).
    pub fn with_turbulence_horizon_interruptible(
        mut self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        turbulence: usize,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
        cancel: Cancel<'_>,
    ) -> Result<Self> {
        if turbulence >= components.len() {
            return Err(Error::invalid(
                "turbulence",
                turbulence,
                format!(
                    "the index of the atmosphere among the {} components",
                    components.len()
                ),
            ));
        }
        let parts =
            self.split_components(f_hz, components, Some(turbulence), delay_frames, mirrors, cancel)?;
        for (node, (_, p)) in parts.iter().enumerate() {
            if self.controllers[node].is_some() {
                self.residual[node] = p.iter().sum();
            }
        }
        self.min_residual = min_per_rate(&self.residual, self.n_noise);
        self.horizon_frames = parts.iter().map(|p| p.0).collect();
        self.n_components = components.len();
        self.components = parts.into_iter().flat_map(|p| p.1).collect();
        Ok(self)
    }

    /// Per node: (horizon in frames, residual per component); the `turbulence` component (if
    /// any) at the node's horizon, the others through the plain RTF (NaN where infeasible).
    fn split_components(
        &self,
        f_hz: &[f64],
        components: &[Vec<f64>],
        turbulence: Option<usize>,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
        cancel: Cancel<'_>,
    ) -> Result<Vec<(f64, Vec<f64>)>> {
        for (i, c) in components.iter().enumerate() {
            crate::psd::check_psd(&format!("components[{i}]"), f_hz, c)?;
        }
        let n_noise = self.n_noise;
        let rates = &self.frame_rates_hz;
        // the image sums depend on the rate only: once per rate, shared by its nodes
        let grids: Vec<ToneGrid> = rates
            .par_iter()
            .map(|&r| ToneGrid::new(f_hz, r, delay_frames, mirrors))
            .collect();
        let parts: Vec<(f64, Vec<f64>)> = self
            .controllers
            .par_iter()
            .enumerate()
            .map(|(node, ctl)| {
                if cancel() {
                    return (f64::NAN, Vec::new());
                }
                let rate = rates[node / n_noise];
                // the tone responses of a stable loop, shared by its components
                let lp = ctl.as_ref().and_then(|c| {
                    let lp = Loop::new(c.clone(), rate, delay_frames, mirrors).ok()?;
                    lp.require_stable().ok()?;
                    let t = lp.tone_responses(&grids[node / n_noise]).ok()?;
                    Some((lp, t))
                });
                let best = turbulence.and_then(|t| {
                    lp.as_ref()
                        .map(|(l, tr)| l.horizon_of(f_hz, &components[t], tr, HORIZON_CAP_FRAMES))
                });
                let comps = components
                    .iter()
                    .enumerate()
                    .map(|(c, psd)| match (Some(c) == turbulence, best) {
                        (true, Some(b)) => b.1,
                        (true, None) => f64::NAN,
                        (false, _) => lp
                            .as_ref()
                            .map_or(f64::NAN, |(_, tr)| Loop::residual_of(f_hz, psd, tr)),
                    })
                    .collect();
                (best.map_or(f64::NAN, |b| b.0), comps)
            })
            .collect();
        poll(cancel)?;
        // a feasible node's split must be variances (NaN only where no controller exists)
        for (node, (h, comps)) in parts.iter().enumerate() {
            if self.controllers[node].is_some() {
                if let Some(c) = comps.iter().position(|v| !is_variance(*v)) {
                    return Err(self.bad_node(node, format!("component {c} residual {}", comps[c])));
                }
                if turbulence.is_some() && !h.is_finite() {
                    return Err(self.bad_node(node, format!("loop horizon {h}")));
                }
            }
        }
        Ok(parts)
    }
}
