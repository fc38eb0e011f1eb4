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
        }
    }

    /// The factors at f followed by those at its images ([`PlantFactors::images`]), as
    /// `Loop::tone_response_at` takes them.
    pub(super) fn with_images(
        f: f64,
        frame_rate_hz: f64,
        delay_frames: f64,
        mirrors: Option<Mirrors>,
    ) -> Vec<Self> {
        let fac = Self::at(f, frame_rate_hz, delay_frames, mirrors);
        let mut out = vec![fac];
        out.extend(fac.images(f, frame_rate_hz, delay_frames, mirrors));
        out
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
                out.push(PlantFactors {
                    z: self.z,
                    wfs: zoh,
                    hl: zoh * lag,
                    m4: m.m4(s),
                    m5: m.m5(s),
                    low: one / (one + s / (2.0 * PI * m.low_pass_hz)),
                    disc: None,
                });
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
        let one = c64::new(1.0, 0.0);
        let (hl, m4, m5, low) = (self.hl, self.m4, self.m5, self.low);
        let [p4_direct, p4_split] = p4.unwrap_or_else(|| self.m4_sample());
        match topo {
            // G = h_low h_M5 + (1 − h_low) h_M4 [seed eq. 1]
            Topology::Single => hl * (low * m5 + (one - low) * m4) * c,
            // M4 ← C4 s; M5 ← C5 p4, p4 the sampled M4 position
            Topology::DoubleStage => hl * c * (m4 + stages[0] * m5 * p4_direct),
            Topology::Cascaded {
                variant: 1, gamma, ..
            } => {
                // M4 ← hl[(1 − h_low)(1 − γ)C + γC4] s, M5 ← hl[h_low (1 − γ)C s + C5(γ s + p4)]
                let (c4, c5) = (stages[0], stages[1]);
                let a = gamma * c4 + (1.0 - gamma) * c * (one - low);
                let p4s = gamma * c4 * p4_direct + (1.0 - gamma) * c * p4_split;
                hl * (a * m4 + c5 * m5 * p4s + gamma * c5 * m5 + (1.0 - gamma) * c * low * m5)
            }
            Topology::Cascaded {
                gamma, extra_frames, ..
            } => {
                // s' = [γ + (1 − γ)C] z^{−extra} s; M4 ← C4 s', M5 ← C5 (s' + p4)
                let (c4, c5) = (stages[0], stages[1]);
                let mix = (gamma + (1.0 - gamma) * c) * self.z.powi(-(extra_frames as i32));
                hl * mix * (c4 * m4 + c5 * m5 * (one + c4 * p4_direct))
            }
        }
    }
}
