//! The closed loop in the time domain: its discrete state-space matrix (the discrete loop, or the
//! exact sampled hybrid loop with the mirrors), its poles and stability, and simulation.

use super::intersample::{Form, Window};
use super::mirrors::Topology;
use super::sampled::{sampled_closed_loop, MimoBuilder, Sig};
use super::{Loop, Mirrors};
use crate::error::{Error, Result};
use crate::math::linalg::eigenvalues;
use faer::c64;

pub(super) struct ClosedLoop {
    pub(super) n: usize,
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
    /// correction averaged over the current frame = corr·S
    pub(super) corr: Vec<f64>,
    /// index in S of the main path's latest command u_k (after a step)
    pub(super) u_slot: usize,
    /// the continuous correction over the frame that follows a step
    pub(super) window: Window,
    /// neutral modes (poles at z = 1 the residual cannot see), set by
    /// [`Loop::stable_closed_loop`]: the noise gain must leave them out ([`ClosedLoop::white_gain`])
    pub(super) neutral: usize,
    /// distance from z = 1 of the closest pole the residual sees, when it is within 1e-5 (set
    /// with `neutral`; ∞ otherwise)
    pub(super) slowest_seen: f64,
}

impl ClosedLoop {
    fn poles(&self) -> Result<Vec<c64>> {
        eigenvalues(&self.a, self.n, "closed-loop matrix")
    }

    /// Stable (see `census`)? Sets `neutral`, the poles at z = 1 the residual cannot see.
    pub(super) fn classify(&mut self) -> Result<bool> {
        let (stable, neutral, slowest) = census(self)?;
        self.neutral = if stable { neutral } else { 0 };
        self.slowest_seen = slowest;
        Ok(stable)
    }

    /// Poles of the part of the loop the residual sees: with Q an orthonormal basis of the
    /// observable subspace span{corrᵀ, Aᵀcorrᵀ, …} (Gram–Schmidt, twice, on the Krylov
    /// sequence; a direction is dependent below 1e-10 of its norm), the eigenvalues of QᵀAQ
    /// (the unobservable subspace is A-invariant, so QᵀAQ is the induced map on the quotient).
    fn observable_poles(&self) -> Result<Vec<c64>> {
        let n = self.n;
        let mut q: Vec<Vec<f64>> = Vec::new();
        let mut v = self.corr.clone();
        for _ in 0..n {
            let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm0 == 0.0 {
                break;
            }
            for _ in 0..2 {
                for b in &q {
                    let d: f64 = b.iter().zip(&v).map(|(x, y)| x * y).sum();
                    for (vi, bi) in v.iter_mut().zip(b) {
                        *vi -= d * bi;
                    }
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm < 1e-10 * norm0 {
                break;
            }
            v.iter_mut().for_each(|x| *x /= norm);
            // next Krylov direction Aᵀ q_k
            let next: Vec<f64> = (0..n)
                .map(|j| (0..n).map(|i| self.a[i * n + j] * v[i]).sum())
                .collect();
            q.push(v);
            v = next;
        }
        let r = q.len();
        let aq: Vec<Vec<f64>> = q
            .iter()
            .map(|b| {
                (0..n)
                    .map(|i| (0..n).map(|j| self.a[i * n + j] * b[j]).sum())
                    .collect()
            })
            .collect();
        let m = faer::Mat::<f64>::from_fn(r, r, |i, j| q[i].iter().zip(&aq[j]).map(|(x, y)| x * y).sum());
        m.eigenvalues().map_err(|e| {
            Error::invalid(
                "loop",
                "observable part of the closed loop",
                format!("eigenvalue computation failed: {e:?}"),
            )
        })
    }
}

impl Loop {
    pub(super) fn require_stable(&self) -> Result<()> {
        self.stable_closed_loop().map(|_| ())
    }

    /// Stable when every closed-loop pole is inside the unit circle, except neutral modes
    /// (see [`Loop::neutral_modes`]) which leave the residual bounded.
    pub fn is_stable(&self) -> Result<bool> {
        Ok(self.pole_census()?.0)
    }

    /// Number of closed-loop poles at z = 1 that the residual cannot see: two integrators
    /// driving the same actuator with no reference between them (cascaded handover 1: the
    /// instrument's low-pass path and C5 both integrate into M5). Their split drifts as a random
    /// walk under noise — a stroke and off-load concern, not a residual one.
    pub fn neutral_modes(&self) -> Result<usize> {
        Ok(self.pole_census()?.1)
    }

    /// (stable, neutral modes). Poles on or outside the unit circle away from z = 1 are
    /// unstable. Poles at z = 1 (within 1e-5: a Jordan block splits them by ~ε^{1/k}) are
    /// neutral when they are not poles of the residual's observable part (Kalman
    /// decomposition: A restricted to the Krylov space of (Aᵀ, corrᵀ)).
    fn pole_census(&self) -> Result<(bool, usize)> {
        census(&self.closed_loop_matrix()?).map(|(s, n, _)| (s, n))
    }

    /// The closed-loop matrix of a stable loop, or the error naming the loop.
    pub(super) fn stable_closed_loop(&self) -> Result<ClosedLoop> {
        let mut cl = self.closed_loop_matrix()?;
        if cl.classify()? {
            return Ok(cl);
        }
        let worst = cl.poles()?.iter().map(|p| p.norm()).fold(0.0, f64::max);
        Err(Error::invalid(
            "loop",
            format!(
                "{} at {} Hz, delay {} frames",
                self.controller.name(),
                self.frame_rate_hz,
                self.delay_frames
            ),
            format!("the closed loop is unstable (largest pole modulus {worst:.6}); no residual exists"),
        ))
    }

    /// Closed-loop poles (z-plane) of the sampled loop.
    pub fn closed_loop_poles(&self) -> Result<Vec<c64>> {
        self.closed_loop_matrix()?.poles()
    }

    /// Closed-loop discrete system driven by (φ̄_k, η_k): state S, S' = A S + B_φ φ̄ + B_η η,
    /// residual r_k = φ̄_k − (correction averaged over frame k) = c_r·S + φ̄_k, u_k = c_u·S + d_u e_k.
    fn closed_loop_matrix(&self) -> Result<ClosedLoop> {
        let ss = &self.ss;
        let nc = ss.n;
        match self.mirrors {
            None => {
                let d = self.delay_frames.round() as usize;
                // State [xc (nc), u_{k−1} … u_{k−d} (d)]; e_k = φ_k + η_k − u_{k−d}.
                let n = nc + d;
                let mut a = vec![0.0; n * n];
                let mut b = vec![0.0; n];
                let last = n - 1;
                for i in 0..nc {
                    for j in 0..nc {
                        a[i * n + j] = ss.a[i * nc + j];
                    }
                    a[i * n + last] -= ss.b[i];
                    b[i] = ss.b[i];
                }
                // slot nc holds u_k = Cc xc + Dc e_k
                for j in 0..nc {
                    a[nc * n + j] = ss.c[j];
                }
                a[nc * n + last] -= ss.d;
                b[nc] = ss.d;
                for i in nc + 1..n {
                    a[i * n + i - 1] = 1.0;
                }
                let mut corr = vec![0.0; n];
                corr[last] = 1.0; // correction applied at k is u_{k−d}
                                  // held over the next frame: corr·S' = corr·(A S + B w)
                let held: Form = (0..n).map(|j| a[last * n + j]).chain([b[last]]).collect();
                Ok(ClosedLoop {
                    n,
                    a,
                    b,
                    corr,
                    u_slot: nc,
                    window: Window::Held(held),
                    neutral: 0,
                    slowest_seen: f64::INFINITY,
                })
            }
            Some(mirrors) => self.hybrid_closed_loop(&mirrors),
        }
    }

    /// Exact sampled loop of the mirrors with the controller paths of the topology; the
    /// controller reads v = [measurement e, sensors…] (sensor rows over the plant states).
    fn hybrid_closed_loop(&self, mirrors: &Mirrors) -> Result<ClosedLoop> {
        let t = self.period();
        let tau = (self.delay_frames - 1.0) * t;
        let mut b = MimoBuilder::new(2);
        let e = b.input(0);
        let p4 = b.input(1);
        let (plant, outputs, sensors) = match self.topology {
            Topology::Single => {
                let u = b.siso(&self.ss, &e);
                (mirrors.split_plant(), vec![u], vec![])
            }
            Topology::DoubleStage => {
                let u4 = b.siso(&self.ss, &e);
                let u5 = b.siso(&self.stages[0], &p4);
                (
                    mirrors.double_stage_plant(),
                    vec![u4, u5],
                    vec![vec![1.0, 0.0, 0.0]],
                )
            }
            Topology::Cascaded {
                variant: 1, gamma, ..
            } => {
                // a path of zero weight gets no states (they would be pure modes at z = 1)
                let inst = if gamma < 1.0 {
                    b.siso(&self.ss, &e).scaled(1.0 - gamma)
                } else {
                    Sig::default()
                };
                let u4 = if gamma > 0.0 {
                    b.siso(&self.stages[0], &e.scaled(gamma))
                } else {
                    Sig::default()
                };
                let u5 = b.siso(&self.stages[1], &e.scaled(gamma).plus(&p4));
                (
                    mirrors.cascade_plant(),
                    vec![inst, u4, u5],
                    vec![vec![0.0, 0.0, 1.0, 0.0]],
                )
            }
            Topology::Cascaded {
                gamma, extra_frames, ..
            } => {
                let inst = if gamma < 1.0 {
                    b.siso(&self.ss, &e).scaled(1.0 - gamma)
                } else {
                    Sig::default()
                };
                let mix = b.delay(&e.scaled(gamma).plus(&inst), extra_frames);
                let u4 = b.siso(&self.stages[0], &mix);
                let u5 = b.siso(&self.stages[1], &mix.plus(&p4));
                (
                    mirrors.double_stage_plant(),
                    vec![u4, u5],
                    vec![vec![1.0, 0.0, 0.0]],
                )
            }
        };
        let nin = 1 + sensors.len();
        let ctrl = b.finish(&outputs, nin);
        sampled_closed_loop(&plant, &ctrl, &sensors, t, tau)
    }

    /// [`Loop::simulate_with_instants`] with the frame-averaged residual.
    pub fn simulate(&self, disturbance: &[f64], noise: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        self.simulate_with_instants(disturbance, noise, 0)
    }

    /// Time-domain simulation: `disturbance` are frame-averaged values φ̄_k, `noise` the
    /// measurement noise η_k (same length). Returns (residual, command u_k); the loop starts at
    /// rest. `instants` = 0: the residual averaged over each frame, r_k = φ̄_k − c̄_k (what the
    /// sensor sees); `instants` = m ≥ 1: the residual at the m midpoints (j + ½)T/m of each frame,
    /// φ̄_k − c(t), frame-major (m values per frame) — c(t) the mirrors' continuous output, what
    /// the science camera integrates ([`Loop::noise_propagation`] is its time average).
    pub fn simulate_with_instants(
        &self,
        disturbance: &[f64],
        noise: &[f64],
        instants: usize,
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        crate::psd::check_samples("disturbance", disturbance.len(), "the simulated length")?;
        if disturbance.len() != noise.len() {
            return Err(Error::invalid(
                "noise",
                format!("{} samples", noise.len()),
                format!("must match the disturbance ({} samples)", disturbance.len()),
            ));
        }
        for (name, v) in [("disturbance", disturbance), ("noise", noise)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(
                    format!("{name}[{i}]"),
                    v[i],
                    "samples must be finite",
                ));
            }
        }
        let mut st = self.stepper_with_instants(instants)?;
        let mut res = Vec::with_capacity(disturbance.len() * instants.max(1));
        let mut cmd = Vec::with_capacity(disturbance.len());
        for (&phi, &eta) in disturbance.iter().zip(noise) {
            if instants == 0 {
                res.push(phi - st.correction());
            } else {
                res.extend(st.corrections_at_instants().iter().map(|c| phi - c));
            }
            st.step(phi + eta);
            cmd.push(st.s[st.u_slot]);
        }
        Ok((res, cmd))
    }
}

/// (stable, neutral modes, distance from z = 1 of the closest observable pole within 1e-5 of
/// it, else ∞) of a closed-loop matrix (see `Loop::pole_census`). Poles near z = 1
/// are always checked against the observable part, whatever their modulus: a neutral Jordan
/// block at z = 1 (cascaded handover 1) is split by rounding into 1 + O(ε^{1/k}) on either
/// side of the unit circle — e.g. a pair at 1 ± 2.7e-8 i of modulus 1 − 2.3e-12, which the
/// modulus test alone took for a strictly stable mode; the noise gain's sum then ran along the
/// block's rounding-level growth and returned −7116 (docs/validation.md, cascaded_1).
fn census(sys: &ClosedLoop) -> Result<(bool, usize, f64)> {
    let poles = sys.poles()?;
    let edge = |p: &c64| p.norm() >= 1.0 - 1e-12;
    let near_one = |p: &c64| (*p - 1.0).norm() < 1e-5;
    if !poles.iter().any(|p| edge(p) || near_one(p)) {
        return Ok((true, 0, f64::INFINITY));
    }
    if poles.iter().any(|p| edge(p) && !near_one(p)) {
        return Ok((false, 0, f64::INFINITY));
    }
    let observable = sys.observable_poles()?;
    let stable = !observable.iter().any(edge);
    let at_one = |v: &[c64]| v.iter().filter(|p| near_one(p)).count();
    let slowest = observable
        .iter()
        .filter(|p| near_one(p))
        .map(|p| (*p - 1.0).norm())
        .fold(f64::INFINITY, f64::min);
    Ok((
        stable,
        at_one(&poles).saturating_sub(at_one(&observable)),
        slowest,
    ))
}

/// Most instants per frame of [`Loop::stepper_with_instants`].
pub const MAX_INSTANTS: usize = 64;

/// The closed loop one frame at a time, for callers that form the measurement themselves (the
/// end-to-end Monte Carlo, [`crate::end_to_end`]); [`Loop::simulate`] runs on it.
/// Per frame: read [`LoopStepper::correction`] (the correction averaged over the frame) or
/// [`LoopStepper::corrections_at_instants`] (the continuous correction inside it), measure the
/// residual, then [`LoopStepper::step`] with the pseudo-open-loop value measured residual +
/// correction (the loop's matrix holds the feedback of its own correction).
#[derive(Clone, Debug)]
pub struct LoopStepper {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    corr: Vec<f64>,
    u_slot: usize,
    s: Vec<f64>,
    next: Vec<f64>,
    /// the correction at the instants of the next frame, as forms over [S; w]
    forms: Vec<Form>,
    /// its values over the current frame
    at: Vec<f64>,
    /// ∫_frame c² dt / T as a quadratic form over [S; w] (with instants), and its value over
    /// the current frame
    energy: Option<Vec<f64>>,
    mean_square: f64,
}

impl LoopStepper {
    /// Correction (frame-averaged) applied during the current frame.
    pub fn correction(&self) -> f64 {
        self.corr.iter().zip(&self.s).map(|(c, x)| c * x).sum()
    }
    /// The continuous correction at the stepper's instants (j + ½)T/m of the current frame
    /// (empty for a stepper without instants).
    pub fn corrections_at_instants(&self) -> &[f64] {
        &self.at
    }
    /// (1/T) ∫ c(t)² dt over the current frame, exactly (the mirrors' intersample response;
    /// 0 for a stepper without instants). The mean square of the continuous correction, which
    /// a few instants per frame cannot resolve when M4 rings within the frame (at 100 Hz the
    /// midpoint rule on 4 instants overestimates the noise's by 15 %).
    pub fn mean_square_correction(&self) -> f64 {
        self.mean_square
    }
    /// Advance one frame with the pseudo-open-loop measurement (residual + noise + correction).
    pub fn step(&mut self, pseudo_open_loop: f64) {
        let n = self.n;
        // the next frame's continuous correction depends on this frame's state and input
        for (v, f) in self.at.iter_mut().zip(&self.forms) {
            *v = f[..n].iter().zip(&self.s).map(|(a, x)| a * x).sum::<f64>() + f[n] * pseudo_open_loop;
        }
        if let Some(q) = &self.energy {
            let xi = |i: usize| if i < n { self.s[i] } else { pseudo_open_loop };
            let m = n + 1;
            self.mean_square = (0..m)
                .map(|i| xi(i) * (0..m).map(|j| q[i * m + j] * xi(j)).sum::<f64>())
                .sum();
        }
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            self.next[i] =
                self.b[i] * pseudo_open_loop + row.iter().zip(&self.s).map(|(a, x)| a * x).sum::<f64>();
        }
        std::mem::swap(&mut self.s, &mut self.next);
    }
}

impl Loop {
    /// The loop at rest as a [`LoopStepper`] (frame-averaged correction only).
    pub fn stepper(&self) -> Result<LoopStepper> {
        self.stepper_with_instants(0)
    }

    /// The loop at rest as a [`LoopStepper`] that also gives the continuous correction at the
    /// `instants` midpoints of each frame (0 ≤ instants ≤ [`MAX_INSTANTS`]).
    pub fn stepper_with_instants(&self, instants: usize) -> Result<LoopStepper> {
        if instants > MAX_INSTANTS {
            return Err(Error::invalid(
                "instants",
                instants,
                format!("instants per frame in [0, {MAX_INSTANTS}]"),
            ));
        }
        let cl = self.closed_loop_matrix()?;
        let thetas: Vec<f64> = (0..instants)
            .map(|j| (j as f64 + 0.5) / instants as f64)
            .collect();
        Ok(LoopStepper {
            n: cl.n,
            s: vec![0.0; cl.n],
            next: vec![0.0; cl.n],
            forms: cl.window.forms_at(&thetas),
            at: vec![0.0; instants],
            energy: (instants > 0).then(|| cl.window.energy()),
            mean_square: 0.0,
            a: cl.a,
            b: cl.b,
            corr: cl.corr,
            u_slot: cl.u_slot,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::control::Controller;

    #[test]
    fn cascaded_neutral_mode_is_seen_only_where_it_exists() {
        // variant 1: instrument low-pass path and C5 both integrate into M5 → one neutral pole
        let casc = |variant: u8, g: f64, g4: f64, g5: f64| {
            Loop::new(
                Controller::Cascaded {
                    variant,
                    gamma: 0.5,
                    instrument: Box::new(Controller::Integrator { gain: g, leak: 0.0 }),
                    g4,
                    g5,
                },
                500.0,
                2.0,
                Some(Mirrors::elt(10.0)),
            )
            .unwrap()
        };
        let v1 = casc(1, 0.3, 0.2, 0.03);
        assert!(v1.is_stable().unwrap());
        assert_eq!(v1.neutral_modes().unwrap(), 1);
        let v2 = casc(2, 0.033, 0.53, 0.062);
        assert!(v2.is_stable().unwrap());
        assert_eq!(v2.neutral_modes().unwrap(), 0);
        // an unstable cascade stays unstable
        assert!(!casc(2, 3.0, 0.5, 0.1).is_stable().unwrap());
    }
}
