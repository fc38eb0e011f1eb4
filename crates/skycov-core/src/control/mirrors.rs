//! The ELT's M4/M5 tip/tilt mirrors [seed eqs. 1–3]: their continuous plants for the sampled
//! closed loop, and the controller-independent factors of the open loop at one frequency.

use super::sampled::Plant;
use crate::error::{positive, Result};
use faer::c64;
use std::f64::consts::PI;

/// ELT mirror dynamics and the M5/M4 split [seed eqs. 2–3].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirrors {
    pub low_pass_hz: f64,
    pub m4_hz: f64,
    pub m4_damping: f64,
    pub m5_hz: f64,
}

impl Mirrors {
    pub fn elt(low_pass_hz: f64) -> Self {
        Mirrors {
            low_pass_hz,
            m4_hz: 500.0,
            m4_damping: 0.35,
            m5_hz: 10.0,
        }
    }
    pub(super) fn check(&self) -> Result<()> {
        positive("low_pass_hz", self.low_pass_hz)?;
        positive("m4_hz", self.m4_hz)?;
        positive("m5_hz", self.m5_hz)?;
        positive("m4_damping", self.m4_damping)?;
        Ok(())
    }
    pub(super) fn m4(&self, s: c64) -> c64 {
        let w4 = 2.0 * PI * self.m4_hz;
        c64::new(w4 * w4, 0.0) / (s * s + s * (2.0 * self.m4_damping * w4) + w4 * w4)
    }
    pub(super) fn m5(&self, s: c64) -> c64 {
        let w5 = 2.0 * PI * self.m5_hz;
        c64::new(w5, 0.0) / (s + w5)
    }
    /// Plant of the low-pass split: one command, states [low-pass, M5, M4, M4 rate].
    pub(super) fn split_plant(&self) -> Plant {
        let (a, b, c) = self.continuous();
        Plant {
            np: 4,
            ni: 1,
            a: a.to_vec(),
            b: b.to_vec(),
            corr: c.to_vec(),
        }
    }
    /// Plant of the double stage: commands (u4, u5), states [M4, M4 rate, M5]; the off-load
    /// sensor reads the M4 position (state 0).
    pub(super) fn double_stage_plant(&self) -> Plant {
        let w5 = 2.0 * PI * self.m5_hz;
        let w4 = 2.0 * PI * self.m4_hz;
        let xi = self.m4_damping;
        #[rustfmt::skip]
        let a = vec![
            0.0, 1.0, 0.0,
            -w4 * w4, -2.0 * xi * w4, 0.0,
            0.0, 0.0, -w5,
        ];
        #[rustfmt::skip]
        let b = vec![
            0.0, 0.0,
            w4 * w4, 0.0,
            0.0, w5,
        ];
        Plant {
            np: 3,
            ni: 2,
            a,
            b,
            corr: vec![1.0, 0.0, 1.0],
        }
    }
    /// Plant of cascaded handover 1: commands (u_inst through the low-pass split, u4 on M4,
    /// u5 on M5), states [low-pass, M5, M4, M4 rate]; the off-load sensor reads M4 (state 2).
    pub(super) fn cascade_plant(&self) -> Plant {
        let (a, b, c) = self.continuous();
        let mut b3 = vec![0.0; 12];
        for i in 0..4 {
            b3[i * 3] = b[i];
        }
        b3[3 * 3 + 1] = b[3]; // u4 enters M4 as u_inst's high-pass part does
        b3[3 + 2] = 2.0 * PI * self.m5_hz; // u5 enters M5 as the low-pass state does
        Plant {
            np: 4,
            ni: 3,
            a: a.to_vec(),
            b: b3,
            corr: c.to_vec(),
        }
    }
    /// Continuous state-space (A 4×4, B, C) of G: states [low-pass, M5, M4, M4 rate].
    fn continuous(&self) -> ([f64; 16], [f64; 4], [f64; 4]) {
        let wl = 2.0 * PI * self.low_pass_hz;
        let w5 = 2.0 * PI * self.m5_hz;
        let w4 = 2.0 * PI * self.m4_hz;
        let xi = self.m4_damping;
        let a = [
            -wl,
            0.0,
            0.0,
            0.0, //
            w5,
            -w5,
            0.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0, //
            -w4 * w4,
            0.0,
            -w4 * w4,
            -2.0 * xi * w4,
        ];
        (a, [wl, 0.0, 0.0, w4 * w4], [0.0, 1.0, 1.0, 0.0])
    }
}

/// Images each side of f in the continuous residual's rejection ([`PlantFactors::images`]):
/// |A_m|² falls as m⁻⁶ beyond M4's resonance and the folded loop's terms L_d as m⁻⁴ (tail
/// ∝ M⁻³): 32 leave ≤ 4e-5 of the rejection (16: 2.5e-4; tested against 200 images in
/// `control/intersample.rs`).
pub(super) const IMAGES: usize = 32;

/// How the controller paths combine into the correction, for the frequency responses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Topology {
    /// One path: discrete z^{−d} C, or C through the low-pass split of the mirrors.
    Single,
    /// ESO double stage: C4 drives M4, C5 off-loads M4's sampled position to M5.
    DoubleStage,
    /// Cascaded handover [seed §3.5]; `extra_frames` delays the mixed signal (variant 3).
    Cascaded {
        variant: u8,
        gamma: f64,
        extra_frames: usize,
    },
}

/// Controller-independent factors of the open loop at one frequency. Hybrid loop [seed eq. 1]:
/// `wfs` = h_wfs (zero-order hold of the integrating sensor), `hl` = h_dac h_lag, `m4`, `m5`
/// the mirror responses, `low` the continuous low-pass of the split. Discrete loop: `disc` =
/// z^{−d} and the open loop is z^{−d} C.
#[derive(Clone, Copy, Debug)]
pub(super) struct PlantFactors {
    pub(super) z: c64,
    pub(super) wfs: c64,
    hl: c64,
    m4: c64,
    m5: c64,
    low: c64,
    disc: Option<c64>,
}

impl PlantFactors {
    pub(super) fn at(f: f64, frame_rate_hz: f64, delay_frames: f64, mirrors: Option<Mirrors>) -> Self {
        let t = 1.0 / frame_rate_hz;
        let w = 2.0 * PI * f;
        let z = c64::new(0.0, w * t).exp();
        let one = c64::new(1.0, 0.0);
        match mirrors {
            None => PlantFactors {
                z,
                wfs: one,
                hl: one,
                m4: one,
                m5: one,
                low: one,
                disc: Some(c64::new(0.0, -w * t * delay_frames).exp()),
            },
            Some(m) => {
                let s = c64::new(0.0, w);
                let zoh = if f == 0.0 {
                    one
                } else {
                    (one - (-s * t).exp()) / (s * t)
                };
                let lag = (-s * ((delay_frames - 1.0) * t)).exp();
                PlantFactors::hybrid(z, s, zoh, lag, m)
            }
        }
    }

    /// The hybrid loop's factors at s = i2πf from its ZOH h_wfs and lag (h_dac h_lag = ZOH × lag);
    /// `z` is the controllers' (f's, shared by its images).
    fn hybrid(z: c64, s: c64, zoh: c64, lag: c64, m: Mirrors) -> Self {
        let one = c64::new(1.0, 0.0);
        PlantFactors {
            z,
            wfs: zoh,
            hl: zoh * lag,
            m4: m.m4(s),
            m5: m.m5(s),
            low: one / (one + s / (2.0 * PI * m.low_pass_hz)),
            disc: None,
        }
    }

    /// The hybrid loop's factors at the images f + m f_s, 0 < |m| ≤ [`IMAGES`] (m = 1, −1, 2,
    /// −2, …), of f: z is f's (the controllers see only z, which the images share), the ZOH
    /// shares its numerator (1 − e^{−sT}) and the lag rotates by e^{−i2πm(d−1)}; no exponential
    /// per image. Empty for the discrete loop, whose correction is held (no ripple).
    fn images(&self, f: f64, frame_rate_hz: f64, delay_frames: f64, mirrors: Option<Mirrors>) -> Vec<Self> {
        let Some(m) = mirrors else {
            return Vec::new();
        };
        let t = 1.0 / frame_rate_hz;
        let one = c64::new(1.0, 0.0);
        let s0 = c64::new(0.0, 2.0 * PI * f);
        let num = one - (-s0 * t).exp();
        let lag0 = (-s0 * ((delay_frames - 1.0) * t)).exp();
        let rot = c64::new(0.0, -2.0 * PI * (delay_frames - 1.0)).exp();
        let mut out = Vec::with_capacity(2 * IMAGES);
        let mut lag_m = [lag0, lag0];
        for k in 1..=IMAGES {
            lag_m[0] *= rot;
            lag_m[1] *= rot.conj();
            for (sign, lag) in [(1.0, lag_m[0]), (-1.0, lag_m[1])] {
                let fm = f + sign * k as f64 * frame_rate_hz;
                let s = c64::new(0.0, 2.0 * PI * fm);
                // the image at 0 Hz of a tone at a multiple of f_s: the ZOH's limit 1
                let zoh = if fm.abs() < 1e-9 * frame_rate_hz {
                    one
                } else {
                    num / (s * t)
                };
                out.push(PlantFactors::hybrid(self.z, s, zoh, lag, m));
            }
        }
        out
    }

    /// h_ol for the main controller's response `c` and the stage controllers' `stages`
    /// (C5 for the double stage; C4, C5 for a cascaded handover) [seed eq. 1].
    pub(super) fn open_loop(&self, topo: Topology, c: c64, stages: &[c64]) -> c64 {
        self.wfs * self.command_response(topo, c, stages, None)
    }

    /// M4's position at the frame's sampling instant per unit held command, at this
    /// frequency only: [direct (u4), through the split's high-pass (u_inst)] = [hl M4,
    /// hl (1 − h_low) M4]. Summed over f and its images it is the exactly sampled off-load
    /// sensor (a sample at kT sees every image f_m with weight 1).
    pub(super) fn m4_sample(&self) -> [c64; 2] {
        let p = self.hl * self.m4;
        [p, p * (c64::new(1.0, 0.0) - self.low)]
    }

    /// The controller-independent products the correction is linear in (every topology):
    /// [hl M4, hl (1 − h_low) M4, hl M5, hl h_low M5]; the first two are [`PlantFactors::m4_sample`].
    pub(super) fn basis(&self) -> [c64; 4] {
        let one = c64::new(1.0, 0.0);
        let (p4, p5) = (self.hl * self.m4, self.hl * self.m5);
        [p4, p4 * (one - self.low), p5, p5 * self.low]
    }

    /// The correction's coefficients on [`PlantFactors::basis`] for the main controller's
    /// response `c` and the stages' (only z enters, which f and its images share; the off-load
    /// sensor's reading `p4` is the caller's). h_sys = Σ_j coefficient_j basis_j.
    fn coefficients(
        &self,
        topo: Topology,
        c: c64,
        stages: &[c64],
        [p4_direct, p4_split]: [c64; 2],
    ) -> [c64; 4] {
        let zero = c64::new(0.0, 0.0);
        match topo {
            // G = h_low h_M5 + (1 − h_low) h_M4 [seed eq. 1]
            Topology::Single => [zero, c, zero, c],
            // M4 ← C4 s; M5 ← C5 p4, p4 the sampled M4 position
            Topology::DoubleStage => [c, zero, c * stages[0] * p4_direct, zero],
            Topology::Cascaded {
                variant: 1, gamma, ..
            } => {
                // M4 ← hl[(1 − h_low)(1 − γ)C + γC4] s, M5 ← hl[h_low (1 − γ)C s + C5(γ s + p4)]
                let (c4, c5) = (stages[0], stages[1]);
                let p4s = gamma * c4 * p4_direct + (1.0 - gamma) * c * p4_split;
                [
                    gamma * c4,
                    (1.0 - gamma) * c,
                    c5 * p4s + gamma * c5,
                    (1.0 - gamma) * c,
                ]
            }
            Topology::Cascaded {
                gamma, extra_frames, ..
            } => {
                // s' = [γ + (1 − γ)C] z^{−extra} s; M4 ← C4 s', M5 ← C5 (s' + p4)
                let (c4, c5) = (stages[0], stages[1]);
                let mix = (gamma + (1.0 - gamma) * c) * self.z.powi(-(extra_frames as i32));
                [
                    mix * c4,
                    zero,
                    mix * c5 * (c64::new(1.0, 0.0) + c4 * p4_direct),
                    zero,
                ]
            }
        }
    }

    /// The continuous correction at this frequency per unit sampled measurement, h_sys
    /// (h_ol = h_wfs h_sys [seed eqs. 9–10]). `p4` is the off-load sensor's reading of M4 per
    /// unit command ([`PlantFactors::m4_sample`]): `None` takes this frequency's own (the
    /// seed's continuous form), the tone response gives the sum over the images.
    pub(super) fn command_response(
        &self,
        topo: Topology,
        c: c64,
        stages: &[c64],
        p4: Option<[c64; 2]>,
    ) -> c64 {
        if let Some(p) = self.disc {
            return p * c;
        }
        let k = self.coefficients(topo, c, stages, p4.unwrap_or_else(|| self.m4_sample()));
        dot(&k, &self.basis())
    }
}

fn dot(a: &[c64; 4], b: &[c64; 4]) -> c64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The factors at f and, for the hybrid loop, the controller-independent sums over f's images
/// the tone response needs (`Loop::tone_response_at`): the correction is Σ_j k_j basis_j
/// ([`PlantFactors::basis`]) with k_j set by the controllers at f's z, which the images share,
/// so L_d = Σ_j k_j Σ_m h_wfs,m basis_j,m, the off-load reading is Σ_m basis_{0,1},m and the
/// ripple Σ_{m≠0}|h_sys,m|² = Σ_jk k_j k̄_k Σ_{m≠0} basis_j,m conj(basis_k,m). Summed once
/// per frequency, a controller then costs O(1) per frequency instead of 2·[`IMAGES`] + 1.
#[derive(Clone, Copy, Debug)]
pub(super) struct FoldedFactors {
    pub(super) at: PlantFactors,
    pub(super) sums: Option<ImageSums>,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct ImageSums {
    /// Σ_m h_wfs,m basis_j,m over f and its images
    pub(super) loop_sum: [c64; 4],
    /// Σ_m basis_j,m, j = 0, 1: the sampled M4 reading per unit command (direct, split)
    pub(super) m4_reading: [c64; 2],
    /// Σ_{m≠0} basis_j,m conj(basis_k,m)
    pub(super) gram: [[c64; 4]; 4],
}

impl FoldedFactors {
    pub(super) fn new(f: f64, frame_rate_hz: f64, delay_frames: f64, mirrors: Option<Mirrors>) -> Self {
        let at = PlantFactors::at(f, frame_rate_hz, delay_frames, mirrors);
        let images = at.images(f, frame_rate_hz, delay_frames, mirrors);
        if images.is_empty() {
            return FoldedFactors { at, sums: None };
        }
        let b0 = at.basis();
        let zero = c64::new(0.0, 0.0);
        let mut loop_sum = b0.map(|b| at.wfs * b);
        let mut m4_reading = [b0[0], b0[1]];
        let mut gram = [[zero; 4]; 4];
        for im in &images {
            let b = im.basis();
            for j in 0..4 {
                loop_sum[j] += im.wfs * b[j];
                for k in 0..4 {
                    gram[j][k] += b[j] * b[k].conj();
                }
            }
            m4_reading[0] += b[0];
            m4_reading[1] += b[1];
        }
        FoldedFactors {
            at,
            sums: Some(ImageSums {
                loop_sum,
                m4_reading,
                gram,
            }),
        }
    }

    /// (A_0, Σ_{m≠0}|A_m|²) for the controllers' responses at f's z ([`super::loops::ToneResponse`]).
    pub(super) fn tone(&self, topo: Topology, c: c64, stages: &[c64]) -> (c64, f64) {
        let one = c64::new(1.0, 0.0);
        let fac = &self.at;
        let (sys0, l_d, sum2) = match &self.sums {
            // the discrete loop: held correction, no images
            None => {
                let sys0 = fac.command_response(topo, c, stages, None);
                (sys0, fac.wfs * sys0, 0.0)
            }
            Some(s) => {
                let k = fac.coefficients(topo, c, stages, s.m4_reading);
                let mut sum2 = 0.0;
                for i in 0..4 {
                    for j in 0..4 {
                        sum2 += (k[i] * k[j].conj() * s.gram[i][j]).re;
                    }
                }
                (dot(&k, &fac.basis()), dot(&k, &s.loop_sum), sum2)
            }
        };
        let gain = fac.wfs / (one + l_d);
        (gain * sys0, gain.norm_sqr() * sum2.max(0.0))
    }
}

/// [`FoldedFactors`] on a frequency grid for one loop (frame rate, delay, mirrors): computed
/// once and shared by every controller on that loop (table nodes, the tuning's candidates).
#[derive(Clone, Debug)]
pub struct ToneGrid {
    pub(super) frame_rate_hz: f64,
    pub(super) delay_frames: f64,
    pub(super) mirrors: Option<Mirrors>,
    pub(super) f_hz: Vec<f64>,
    pub(super) folded: Vec<FoldedFactors>,
}

impl ToneGrid {
    pub fn new(f_hz: &[f64], frame_rate_hz: f64, delay_frames: f64, mirrors: Option<Mirrors>) -> Self {
        ToneGrid {
            frame_rate_hz,
            delay_frames,
            mirrors,
            f_hz: f_hz.to_vec(),
            folded: f_hz
                .iter()
                .map(|&f| FoldedFactors::new(f, frame_rate_hz, delay_frames, mirrors))
                .collect(),
        }
    }
    pub fn f_hz(&self) -> &[f64] {
        &self.f_hz
    }
}

#[cfg(test)]
mod tests {
    use super::super::state_space::horner_ratio;
    use super::super::{Controller, Loop};
    use super::*;

    /// The image sum written out: the correction h_sys(f_m) of every image from
    /// `command_response`, the off-load reading Σ_m m4_sample, L_d = Σ_m h_wfs h_sys and the
    /// ripple Σ_{m≠0}|h_sys|² per image (the residual's definition, `Loop::tone_response`).
    fn direct(lp: &Loop, f: f64) -> (c64, f64) {
        let at = PlantFactors::at(f, lp.frame_rate_hz, lp.delay_frames, lp.mirrors);
        let mut fac = vec![at];
        fac.extend(at.images(f, lp.frame_rate_hz, lp.delay_frames, lp.mirrors));
        let w = at.z.inv();
        let st: Vec<c64> = lp.stage_tf.iter().map(|tf| horner_ratio(tf, w)).collect();
        let c = horner_ratio(&lp.tf, w);
        let p4 = (fac.len() > 1).then(|| {
            fac.iter().fold([c64::new(0.0, 0.0); 2], |[a, b], f| {
                let [x, y] = f.m4_sample();
                [a + x, b + y]
            })
        });
        let sys: Vec<c64> = fac
            .iter()
            .map(|f| f.command_response(lp.topology, c, &st, p4))
            .collect();
        let l_d: c64 = fac.iter().zip(&sys).map(|(f, s)| f.wfs * s).sum();
        let sum2: f64 = sys[1..].iter().map(|s| s.norm_sqr()).sum();
        let k = at.wfs / (c64::new(1.0, 0.0) + l_d);
        (k * sys[0], k.norm_sqr() * sum2)
    }

    #[test]
    fn folded_sums_are_the_image_sum() {
        // The tone response from the controller-independent sums (ToneGrid, shared by the
        // loops at one rate) against the image sum per image (`direct`), for every topology
        // with the mirrors and the discrete loop, at 100 and 800 Hz, from 0.01 Hz to past f_s
        // (a multiple of f_s included): the same sums regrouped, so equal to rounding; 1e-12
        // relative on A_0 and on the ripple (measured ≤ 3e-15, printed).
        let inst = Box::new(Controller::Integrator { gain: 0.4, leak: 0.0 });
        let casc = |variant| Controller::Cascaded {
            variant,
            gamma: 0.5,
            instrument: inst.clone(),
            g4: 0.3,
            g5: 0.1,
        };
        let hybrid = [
            Controller::Integrator { gain: 0.5, leak: 0.0 },
            Controller::DoubleStage { g4: 0.5, g5: 0.1 },
            casc(1),
            casc(3),
        ];
        let mut loops = vec![];
        for fs in [100.0, 800.0] {
            for c in &hybrid {
                loops.push(Loop::new(c.clone(), fs, 2.0, Some(Mirrors::elt(10.0))).unwrap());
            }
            let c = Controller::Integrator {
                gain: 0.4,
                leak: 0.01,
            };
            loops.push(Loop::new(c, fs, 2.0, None).unwrap());
        }
        let mut worst: f64 = 0.0;
        for lp in &loops {
            let fs = lp.frame_rate_hz;
            let f: Vec<f64> = [1e-4, 0.01, 0.2, 0.5, 0.93, 1.0, 1.7]
                .iter()
                .map(|x| x * fs)
                .collect();
            let grid = ToneGrid::new(&f, fs, lp.delay_frames, lp.mirrors);
            let t = lp.tone_responses(&grid).unwrap();
            for (fi, ti) in f.iter().zip(&t) {
                let (a0, ripple) = direct(lp, *fi);
                let want = (c64::new(1.0, 0.0) - a0).norm_sqr() + ripple;
                let da = (ti.correction - a0).norm() / a0.norm();
                let dp = (ti.ripple - ripple).abs() / ripple.max(1e-300);
                // where A_0 → 1 (a tight loop at 1e-4 f_s: |1 − A_0| ~ 3e-5) the rejection
                // inherits the cancellation in 1 − A_0 of either grouping: allow 2|1 − A_0|
                // times A_0's 1e-14 on top of 1e-12 (measured there: 5e-11 relative)
                let cancel = 2.0 * (c64::new(1.0, 0.0) - a0).norm() * 1e-14 * a0.norm();
                let dr = (ti.rejection2() - want).abs();
                worst = worst.max(da).max(dp);
                assert!(
                    da < 1e-12 && (ripple == 0.0 || dp < 1e-12) && dr < 1e-12 * want + cancel,
                    "{:?} {fs} Hz f={fi}: {da:e} {dp:e} {dr:e}",
                    lp.controller
                );
            }
        }
        eprintln!("folded vs direct image sum: A_0 and ripple within {worst:e}");
        // a grid for another rate, delay or mirrors is refused, naming the field
        let lp = &loops[0];
        let g = ToneGrid::new(&[1.0], 200.0, 2.0, lp.mirrors);
        assert!(lp
            .tone_responses(&g)
            .unwrap_err()
            .to_string()
            .contains("frame_rate_hz"));
        let g = ToneGrid::new(&[1.0], lp.frame_rate_hz, 2.0, None);
        assert!(lp.tone_responses(&g).unwrap_err().to_string().contains("mirrors"));
    }
}
