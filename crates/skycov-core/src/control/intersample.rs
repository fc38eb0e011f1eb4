//! The correction inside a frame: the continuous mirror output between two samples of the
//! closed loop, and the noise propagation of the continuous residual it gives.
//!
//! The science camera integrates the continuous residual r(t) = φ(t) − c(t). A sampled white
//! noise η_k (variance σ²) entering the loop gives c(t) = Σ_k η_k g(t − kT), g the loop's
//! continuous response to one noise sample (the loop is T-periodic), so the frame average of
//! Var c(t) is (σ²/T) ∫ g² dt = σ² T ∫_{−∞}^{∞} |N_c(f)|² df (Parseval), N_c = h_dac h_lag G ×
//! C/(1 + L_d) the continuous-time noise response with the images above Nyquist included
//! [Åström & Wittenmark, Computer-Controlled Systems, 3rd ed., §7.5 (intersample behaviour)
//! and §10.4 (sampled-data variance); docs/controllers.md §Noise propagation]. It is evaluated
//! here in the time domain, where the images are folded exactly: over the frame that follows a
//! step, c(t) is a linear form of the step's (S_k, w_k) [the mirror's state at the frame start
//! and the held commands], so ∫_frame c² dt = [S; w]ᵀ Q [S; w] with Q from the matrix
//! exponential of the Van Loan block [[−Mᵀ, HᵀH], [0, M]] [Van Loan 1978, Thm 1], and
//! E[[S; w]ᵀ Q [S; w]] = Q_ww + Bᵀ Y B with Y = Σ_i (Aᵀ)^i Q_SS A^i (S_k depends on past w only).

use super::closed_loop::ClosedLoop;
use crate::error::{Error, Result};
use crate::math::expm::expm;

/// A linear form over [S (n); w]: coefficients on S, then on w.
pub(super) type Form = Vec<f64>;

/// The continuous correction over the frame that follows a step, as forms over the step's
/// [S; w].
#[derive(Clone, Debug)]
pub(super) enum Window {
    /// Discrete loop: the correction is held over the frame, c = form·[S; w].
    Held(Form),
    /// Hybrid loop: the mirror's continuous output.
    Mirror(MirrorWindow),
}

/// The plant over the frame's two sub-intervals [0, τ_f) (command u_old held) and [τ_f, T)
/// (u_new held): x' = A x + B u, c = corr·x; `la` maps [S; w] to [x(0); u_old] and `lnew` to
/// u_new (np + ni and ni forms).
#[derive(Clone, Debug)]
pub(super) struct MirrorWindow {
    pub(super) np: usize,
    pub(super) ni: usize,
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) corr: Vec<f64>,
    pub(super) t: f64,
    pub(super) tf: f64,
    pub(super) la: Vec<Form>,
    pub(super) lnew: Vec<Form>,
}

impl MirrorWindow {
    fn na(&self) -> usize {
        self.np + self.ni
    }
    /// Augmented generator M = [[A, B], [0, 0]] (held input), na × na.
    fn generator(&self) -> Vec<f64> {
        let (np, ni, na) = (self.np, self.ni, self.na());
        let mut m = vec![0.0; na * na];
        for i in 0..np {
            m[i * na..i * na + np].copy_from_slice(&self.a[i * np..(i + 1) * np]);
            m[i * na + np..i * na + na].copy_from_slice(&self.b[i * ni..(i + 1) * ni]);
        }
        m
    }
    /// e^{M h}.
    fn exp(&self, h: f64) -> Vec<f64> {
        let mut m = self.generator();
        m.iter_mut().for_each(|v| *v *= h);
        expm(&m, self.na())
    }
    /// [x(τ_f); u_new] as forms over [S; w].
    fn lb(&self) -> Vec<Form> {
        let (np, na) = (self.np, self.na());
        let e = self.exp(self.tf);
        let mut out: Vec<Form> = (0..np)
            .map(|i| combine(&e[i * na..(i + 1) * na], &self.la))
            .collect();
        out.extend(self.lnew.iter().cloned());
        out
    }
    /// c at θT (θ ∈ [0, 1]) as a form over [S; w].
    fn form_at(&self, theta: f64, lb: &[Form]) -> Form {
        let (np, na) = (self.np, self.na());
        let s = theta * self.t;
        let (base, h) = if s < self.tf {
            (&self.la[..], s)
        } else {
            (lb, s - self.tf)
        };
        let e = self.exp(h);
        // corr · e^{Mh}[0..np, ·]
        let row: Vec<f64> = (0..na)
            .map(|j| (0..np).map(|i| self.corr[i] * e[i * na + j]).sum())
            .collect();
        combine(&row, base)
    }
    /// ∫_0^h ξᵀ e^{Mᵀs} HᵀH e^{Ms} ξ ds as a matrix over ξ = [x; u] (na × na), H = [corr, 0]:
    /// F22ᵀ F12 of exp([[−Mᵀ, HᵀH], [0, M]] δ) [Van Loan 1978] on a short δ = h/2^p, then p
    /// doublings W(2δ) = W(δ) + e^{Mᵀδ} W(δ) e^{Mδ}. On the whole frame at once the block's
    /// e^{−Mᵀh} grows as e^{ξω₄h} times M4's non-normality (~10¹² over a 50 Hz frame), whose
    /// rounding left 1.26e-4 in the Gramian: a constant held state read 1.000126 c̄²
    /// (control/neutral_tests.rs). With ‖M‖₁δ ≤ 1 the block grows by ≤ e and every doubling
    /// adds positive terms only.
    fn gramian(&self, h: f64) -> Vec<f64> {
        let (np, na) = (self.np, self.na());
        let m = self.generator();
        let norm = (0..na)
            .map(|j| (0..na).map(|i| m[i * na + j].abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let mut p = 0;
        let mut d = h;
        while norm * d > 1.0 && p < 64 {
            d *= 0.5;
            p += 1;
        }
        let k = 2 * na;
        let mut v = vec![0.0; k * k];
        for i in 0..na {
            for j in 0..na {
                v[i * k + j] = -m[j * na + i] * d;
                v[(na + i) * k + na + j] = m[i * na + j] * d;
            }
        }
        for i in 0..np {
            for j in 0..np {
                v[i * k + na + j] = self.corr[i] * self.corr[j] * d;
            }
        }
        let e = expm(&v, k);
        let mut w = vec![0.0; na * na];
        let mut phi = vec![0.0; na * na];
        for i in 0..na {
            for j in 0..na {
                w[i * na + j] = (0..na)
                    .map(|r| e[(na + r) * k + na + i] * e[r * k + na + j])
                    .sum();
                phi[i * na + j] = e[(na + i) * k + na + j];
            }
        }
        let mut tmp = vec![0.0; na * na];
        let mut inc = vec![0.0; na * na];
        for _ in 0..p {
            mul(&w, &phi, &mut tmp, na, false);
            mul(&phi, &tmp, &mut inc, na, true);
            w.iter_mut().zip(&inc).for_each(|(a, b)| *a += b);
            let e1 = phi.clone();
            mul(&e1, &e1, &mut phi, na, false);
        }
        w
    }
}

/// Σ_i coef_i · forms_i.
fn combine(coef: &[f64], forms: &[Form]) -> Form {
    let len = forms.first().map_or(0, |f| f.len());
    let mut out = vec![0.0; len];
    for (c, f) in coef.iter().zip(forms) {
        if *c != 0.0 {
            out.iter_mut().zip(f).for_each(|(o, v)| *o += c * v);
        }
    }
    out
}

/// Quadratic form Σ_{ab} W_ab L_a L_bᵀ over [S; w] (W k × k, L k forms).
fn pull_back(w: &[f64], l: &[Form], q: &mut [f64]) {
    let k = l.len();
    let m = l[0].len();
    for a in 0..k {
        for b in 0..k {
            let wab = w[a * k + b];
            if wab == 0.0 {
                continue;
            }
            for i in 0..m {
                let la = wab * l[a][i];
                if la != 0.0 {
                    for j in 0..m {
                        q[i * m + j] += la * l[b][j];
                    }
                }
            }
        }
    }
}

impl Window {
    /// The correction at θ_j T of the frame (θ_j ∈ [0, 1]) as forms over the step's [S; w].
    pub(super) fn forms_at(&self, thetas: &[f64]) -> Vec<Form> {
        match self {
            Window::Held(f) => thetas.iter().map(|_| f.clone()).collect(),
            Window::Mirror(m) => {
                let lb = m.lb();
                thetas.iter().map(|&th| m.form_at(th, &lb)).collect()
            }
        }
    }

    /// ∫_frame c(t)² dt as a quadratic form over [S; w] ((n + 1)², row-major).
    pub(super) fn energy(&self) -> Vec<f64> {
        match self {
            Window::Held(f) => {
                // held over the frame: its time average is c²
                let m = f.len();
                let mut q = vec![0.0; m * m];
                pull_back(&[1.0], std::slice::from_ref(f), &mut q);
                q
            }
            Window::Mirror(mw) => {
                let m = mw.la[0].len();
                let mut q = vec![0.0; m * m];
                if mw.tf > 0.0 {
                    pull_back(&mw.gramian(mw.tf), &mw.la, &mut q);
                }
                pull_back(&mw.gramian(mw.t - mw.tf), &mw.lb(), &mut q);
                // time average over the frame
                q.iter_mut().for_each(|v| *v /= mw.t);
                q
            }
        }
    }
}

impl ClosedLoop {
    /// Stationary E[[S_k; w_k]ᵀ Q [S_k; w_k]] under a unit white input w: Q_ww + Bᵀ Y B with
    /// Y = Σ_i (Aᵀ)^i Q_SS A^i (S_k depends on past w only). A loop with neutral modes the form
    /// cannot see (cascaded handover 1: a pole at z = 1 in a Jordan block, which makes A^i grow)
    /// is taken on the invariant complement of its modes at z = 1
    /// ([`ClosedLoop::spectral_gain`]).
    pub(super) fn white_gain(&self, q: &[f64]) -> Result<f64> {
        let n = self.n;
        let m = n + 1;
        let qss: Vec<f64> = (0..n * n).map(|i| q[(i / n) * m + i % n]).collect();
        let qww = q[n * m + n];
        // with neutral modes the full sum cannot be trusted even when it converges: their
        // Jordan block at z = 1, split by rounding to a modulus just below 1, grows as i^k for
        // ~10¹² frames along Q_SS's rounding-level leak (a cascaded-1 node at 50 Hz gave −7116
        // for a true 0.5645; control/neutral_tests.rs)
        if self.neutral == 0 {
            if let Some(v) = doubling(&self.a, &self.b, &qss, n) {
                return checked_gain(qww, v);
            }
        }
        self.spectral_gain(&qss).and_then(|v| checked_gain(qww, v))
    }

    /// Bᵀ Y B of a loop with neutral modes on the invariant complement R of the generalised
    /// eigenspace G at z = 1 (the `neutral` poles, unobservable: a loop with an observable pole at
    /// z = 1 is unstable). In exact arithmetic G carries nothing to the form — its reachable
    /// part is unobservable, or the gain would be infinite — so with B = P c + N d (P an
    /// orthonormal basis of R = range (A − I)^k, N of G = ker (A − I)^k, k = `neutral`, both
    /// from one SVD) the gain is cᵀ Y_R c on (PᵀAP, PᵀQ_SS P). Rank by count, not by a
    /// threshold: the Krylov bases it replaces dropped fast modes (0.053 for a true 1.26 at a
    /// 50 Hz node; tests/test_control_neutral.py), and counting every pole within 1e-5 of z = 1
    /// dropped a stable observable slow mode there with the neutral ones (a mode at 1 − 5e-6:
    /// `neutral_tests.rs`). An unobservable slow mode the census counts as neutral is dropped
    /// harmlessly (it carries nothing to the form either).
    fn spectral_gain(&self, qss: &[f64]) -> Result<f64> {
        let n = self.n;
        let k = self.neutral.min(n);
        let fail = |why: &str| Error::invalid("loop", "closed-loop noise gain", why.to_string());
        // (A − I)^k's SVD separates a mode at 1 − δ from the neutral block by δ^k against
        // rounding: beside a 2-block the gain's error grows from 1.4e-7 at δ = 2e-6 to 1e-4 at
        // 1e-6 (neutral_tests.rs); refused below 1.5e-6 rather than booked
        if self.slowest_seen < 1.5e-6 {
            return Err(fail(&format!(
                "a pole the residual sees lies {:e} from z = 1 beside {k} neutral modes (≥ 1.5e-6 needed to \
                 separate its share of the noise gain from theirs)",
                self.slowest_seen
            )));
        }
        let am = faer::Mat::<f64>::from_fn(n, n, |i, j| self.a[i * n + j] - f64::from(u8::from(i == j)));
        let mut m = faer::Mat::<f64>::identity(n, n);
        for _ in 0..k {
            m = &am * &m;
        }
        let svd = m
            .svd()
            .map_err(|e| fail(&format!("SVD of (A − I)^k failed: {e:?}")))?;
        let (u, v) = (svd.U(), svd.V());
        let r = n - k;
        // [P N] [c; d] = B
        let basis: Vec<f64> = (0..n * n)
            .map(|ij| {
                let (i, j) = (ij / n, ij % n);
                if j < r {
                    u[(i, j)]
                } else {
                    v[(i, j)]
                }
            })
            .collect();
        let inv = crate::math::linalg::invert(&basis, n)?;
        // the oblique projector on G along R, Π = N (rows r.. of [P N]⁻¹), and the loop deflated
        // of G, A(I − Π): R's poles stay where they are to second order in the subspaces'
        // rounding, where the restriction PᵀAP moved them to first order (a slow mode at
        // 1 − 5e-6 beside the neutral block lost 1 % of its gain; neutral_tests.rs)
        let pi: Vec<f64> = (0..n * n)
            .map(|ij| {
                let (i, j) = (ij / n, ij % n);
                (r..n).map(|l| basis[i * n + l] * inv[l * n + j]).sum()
            })
            .collect();
        let ad: Vec<f64> = (0..n * n)
            .map(|ij| {
                let (i, j) = (ij / n, ij % n);
                self.a[ij] - (0..n).map(|l| self.a[i * n + l] * pi[l * n + j]).sum::<f64>()
            })
            .collect();
        // B = P c + N d: the part in R, P c = (I − Π) B
        let bd: Vec<f64> = (0..n)
            .map(|i| self.b[i] - (0..n).map(|j| pi[i * n + j] * self.b[j]).sum::<f64>())
            .collect();
        doubling(&ad, &bd, qss, n)
            .ok_or_else(|| fail("the stationary sum did not converge on the loop's part away from z = 1"))
    }
}

/// Q_ww + Bᵀ Y B of a positive semi-definite form: a sum of squares, so a negative value (beyond
/// the rounding of its terms) means the sum lost its meaning; refused rather than booked.
fn checked_gain(qww: f64, v: f64) -> Result<f64> {
    let g = qww + v;
    if !(g.is_finite() && g >= -1e-12 * (qww.abs() + v.abs())) {
        return Err(Error::invalid(
            "loop",
            "closed-loop noise gain",
            format!(
                "the stationary sum of squares came out as {g:e} (Q_ww {qww:e} + BᵀYB {v:e}): not a variance, \
                 lost to rounding"
            ),
        ));
    }
    Ok(g.max(0.0))
}

/// Bᵀ (Σ_i (Aᵀ)^i Q A^i) B by doubling (Y ← Y + A_kᵀ Y A_k, A_k ← A_k²); None if the increments
/// have not fallen below 1e-13 of the sum after 64 doublings.
fn doubling(a: &[f64], b: &[f64], q: &[f64], n: usize) -> Option<f64> {
    let mut y = q.to_vec();
    let mut ak = a.to_vec();
    let mut tmp = vec![0.0; n * n];
    let mut inc = vec![0.0; n * n];
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..64 {
        mul(&y, &ak, &mut tmp, n, false);
        mul(&ak, &tmp, &mut inc, n, true);
        let (ni, ny) = (norm(&inc), norm(&y));
        y.iter_mut().zip(&inc).for_each(|(a, b)| *a += b);
        if !ni.is_finite() {
            return None;
        }
        if ni <= 1e-13 * ny {
            let by: f64 = (0..n)
                .map(|i| b[i] * (0..n).map(|j| y[i * n + j] * b[j]).sum::<f64>())
                .sum();
            return Some(by);
        }
        let a2 = ak.clone();
        mul(&a2, &a2, &mut ak, n, false);
    }
    None
}

/// out = op(a) b, op = transpose when `ta`; n × n row-major.
fn mul(a: &[f64], b: &[f64], out: &mut [f64], n: usize, ta: bool) {
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = (0..n)
                .map(|k| if ta { a[k * n + i] } else { a[i * n + k] } * b[k * n + j])
                .sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::control::{Controller, Loop, Mirrors};
    use faer::c64;
    use std::f64::consts::PI;

    fn elt_integrator(g: f64, fs: f64, d: f64) -> Loop {
        Loop::new(
            Controller::Integrator { gain: g, leak: 0.0 },
            fs,
            d,
            Some(Mirrors::elt(10.0)),
        )
        .unwrap()
    }

    /// Independent frequency-domain truth, written here from the sampled-data formulas
    /// (Åström & Wittenmark §7.5): NPC_c = 2T ∫_0^{1/2T} |C/(1 + C P_d)|² Σ_m |h_zoh G|²(f_m) df,
    /// P_d(z) = Σ_m (h_zoh² e^{−s(d−1)T} G)(f_m), f_m = f + m f_s, |m| ≤ mmax, for the integrator
    /// on the ELT split mirrors G = h_low M5 + (1 − h_low) M4 [seed eqs. 1–3].
    fn image_sum_npc(g: f64, fs: f64, d: f64, mmax: i64) -> f64 {
        let t = 1.0 / fs;
        let (wl, w5, w4, xi) = (2.0 * PI * 10.0, 2.0 * PI * 10.0, 2.0 * PI * 500.0, 0.35);
        let one = c64::new(1.0, 0.0);
        let plant = |f: f64| -> (c64, c64) {
            let s = c64::new(0.0, 2.0 * PI * f);
            let zoh = (one - (-s * t).exp()) / (s * t);
            let low = one / (one + s / wl);
            let m5 = c64::new(w5, 0.0) / (s + w5);
            let m4 = c64::new(w4 * w4, 0.0) / (s * s + s * (2.0 * xi * w4) + w4 * w4);
            let gm = low * m5 + (one - low) * m4;
            (zoh * zoh * (-s * ((d - 1.0) * t)).exp() * gm, zoh * gm)
        };
        let (gx, gw) = crate::special::gauss_legendre(32);
        let panels = 64;
        let h = 0.5 * fs / panels as f64;
        let mut acc = 0.0;
        for p in 0..panels {
            for (u, w) in gx.iter().zip(&gw) {
                let f = p as f64 * h + 0.5 * h * (u + 1.0);
                let z = c64::new(0.0, 2.0 * PI * f * t).exp();
                let c = c64::new(g, 0.0) / (one - z.inv());
                let (mut pd, mut a) = (c64::new(0.0, 0.0), 0.0);
                for m in -mmax..=mmax {
                    let (q, r) = plant(f + m as f64 * fs);
                    pd += q;
                    a += r.norm_sqr();
                }
                acc += 0.5 * h * w * (c / (one + c * pd)).norm_sqr() * a;
            }
        }
        2.0 * t * acc
    }

    #[test]
    fn noise_propagation_is_the_continuous_residuals_image_sum() {
        // The time-domain Gramian (Van Loan) against the image sum written above. Truncation:
        // |h_zoh(f_m)| ≤ 1/(π(|m| − ½)) and |G(f_m)| ≲ (ω_4/2πf_m)², so the P_d terms fall as
        // m⁻⁴ (tail ∝ M⁻³) and those of Σ|h_zoh G|² as m⁻⁶: 200 → 400 images moves the sum by
        // 6e-8 at 100 Hz (M4 sits at the 5th image), so the tail at 400 is ~1e-8; quadrature
        // (64 panels × 32 GL points) ~1e-12. Tolerance 5e-8 (measured 1.1e-8 at 100 Hz). Cases:
        // 800 Hz g = 0.49 and 100 Hz g = 0.92 (the end-to-end matrix's integrators) and a
        // fractional delay (1.65 frames).
        for (g, fs, d) in [(0.49, 800.0, 2.0), (0.92, 100.0, 2.0), (0.4, 500.0, 1.65)] {
            let lp = elt_integrator(g, fs, d);
            let npc = lp.noise_propagation().unwrap();
            let truth = image_sum_npc(g, fs, d, 400);
            let coarse = image_sum_npc(g, fs, d, 200);
            assert!(
                (truth - coarse).abs() < 1e-7 * truth,
                "truncation {truth} vs {coarse}"
            );
            assert!(
                (npc / truth - 1.0).abs() < 5e-8,
                "g={g} fs={fs} d={d}: {npc} vs {truth}"
            );
        }
    }

    #[test]
    fn the_three_noise_conventions_on_the_elt_mirrors() {
        // The end-to-end matrix's integrators (docs/controllers.md §Noise propagation): the
        // seed's 2T∫_0^{1/2T}|NTF|² (Gauss–Legendre here on Loop::ntf), the frame-averaged
        // correction's gain (what the sensor and the old Monte Carlo saw: the form corr·S' of
        // the next frame; docs/validation.md's simulated 0.455 ± 0.5 % and 0.942) and the
        // continuous residual's (checked against independent truth above and in
        // tests/test_control.py). Pinned to 1e-4 (values of this test's quadrature and the
        // sampled loop, not of the code under change). The mean of Var c(θ) over the frame
        // (64-point GL in θ) is the continuous one (Gramian vs pointwise forms: 1e-10; measured
        // 6.5e-12 at 100 Hz, where the frame holds five periods of M4's ringing — 2.4e-9 before
        // the Gramian's doublings).
        for (g, fs, want) in [
            (0.49, 800.0, [0.5174, 0.4600, 0.5305]),
            (0.92, 100.0, [0.7725, 0.9405, 1.0008]),
        ] {
            let lp = elt_integrator(g, fs, 2.0);
            let (gx, gw) = crate::special::gauss_legendre(32);
            let panels = 256;
            let h = 0.5 * fs / panels as f64;
            let mut seed = 0.0;
            for p in 0..panels {
                for (u, w) in gx.iter().zip(&gw) {
                    seed += 0.5 * h * w * lp.ntf(p as f64 * h + 0.5 * h * (u + 1.0)).norm_sqr();
                }
            }
            seed *= 2.0 / fs;
            let cl = lp.stable_closed_loop().unwrap();
            let n = cl.n;
            let frame: Vec<f64> = (0..n)
                .map(|j| (0..n).map(|i| cl.corr[i] * cl.a[i * n + j]).sum())
                .chain([cl.corr.iter().zip(&cl.b).map(|(c, b)| c * b).sum()])
                .collect();
            let q: Vec<f64> = (0..(n + 1) * (n + 1))
                .map(|i| frame[i / (n + 1)] * frame[i % (n + 1)])
                .collect();
            let averaged = cl.white_gain(&q).unwrap();
            let cont = lp.noise_propagation().unwrap();
            eprintln!("{fs} Hz g={g}: seed {seed:.6} frame-averaged {averaged:.6} continuous {cont:.6}");
            let (tx, tw) = crate::special::gauss_legendre(64);
            let th: Vec<f64> = tx.iter().map(|x| 0.5 * (x + 1.0)).collect();
            let v = lp.noise_variance_at(&th).unwrap();
            let mean: f64 = v.iter().zip(&tw).map(|(a, w)| 0.5 * w * a).sum();
            eprintln!("{fs} Hz: Gramian vs pointwise mean {:+.2e}", mean / cont - 1.0);
            assert!((mean / cont - 1.0).abs() < 1e-10, "{mean} vs {cont}");
            for (got, w) in [seed, averaged, cont].iter().zip(want) {
                assert!((got - w).abs() < 1e-4, "{fs} Hz: {got} vs {w}");
            }
        }
    }

    #[test]
    fn the_discrete_loop_keeps_its_noise_propagation() {
        // held correction: the continuous residual's gain is the frame's, the integrator's
        // closed form g(1+g)/((1−g)(2+g)) (d = 2) to 1e-9, at every instant of the frame
        for g in [0.1, 0.49, 0.8] {
            let lp = Loop::new(Controller::Integrator { gain: g, leak: 0.0 }, 800.0, 2.0, None).unwrap();
            let want = g * (1.0 + g) / ((1.0 - g) * (2.0 + g));
            assert!((lp.noise_propagation().unwrap() / want - 1.0).abs() < 1e-9);
            for v in lp.noise_variance_at(&[0.0, 0.3, 1.0]).unwrap() {
                assert!((v / want - 1.0).abs() < 1e-9);
            }
        }
        let lp = elt_integrator(0.4, 500.0, 2.0);
        let e = lp.noise_variance_at(&[1.5]).unwrap_err().to_string();
        assert!(e.contains("theta") && e.contains("1.5"), "{e}");
    }

    /// The continuous residual's rejection of a disturbance at f, from the same sampled-data
    /// formulas as `image_sum_npc`: a tone e^{i2πft} measured through h_wfs(f) gives the
    /// correction Σ_m A_m e^{i2πf_m t}, A_m = h_wfs(f) K(z) (h_zoh e^{−s(d−1)T} G)(f_m),
    /// K = C/(1 + C P_d); its time-averaged residual is |1 − A_0|² + Σ_{m≠0} |A_m|² (the images
    /// are the intersample ripple).
    fn image_sum_rejection(g: f64, fs: f64, d: f64, f: f64, mmax: i64) -> f64 {
        let t = 1.0 / fs;
        let (wl, w5, w4, xi) = (2.0 * PI * 10.0, 2.0 * PI * 10.0, 2.0 * PI * 500.0, 0.35);
        let one = c64::new(1.0, 0.0);
        let zoh = |f: f64| {
            let s = c64::new(0.0, 2.0 * PI * f);
            (one - (-s * t).exp()) / (s * t)
        };
        let hold = |f: f64| -> c64 {
            let s = c64::new(0.0, 2.0 * PI * f);
            let low = one / (one + s / wl);
            let m5 = c64::new(w5, 0.0) / (s + w5);
            let m4 = c64::new(w4 * w4, 0.0) / (s * s + s * (2.0 * xi * w4) + w4 * w4);
            zoh(f) * (-s * ((d - 1.0) * t)).exp() * (low * m5 + (one - low) * m4)
        };
        let z = c64::new(0.0, 2.0 * PI * f * t).exp();
        let c = c64::new(g, 0.0) / (one - z.inv());
        let pd: c64 = (-mmax..=mmax)
            .map(|m| zoh(f + m as f64 * fs) * hold(f + m as f64 * fs))
            .sum();
        let k = zoh(f) * c / (one + c * pd);
        let mut r = (one - k * hold(f)).norm_sqr();
        for m in (-mmax..=mmax).filter(|&m| m != 0) {
            r += (k * hold(f + m as f64 * fs)).norm_sqr();
        }
        r
    }

    /// Mean square of the continuous residual φ(t) − c(t) for φ = Σ_j a_j cos(2πf_j t + p_j)
    /// through the exact sampled loop (the sensor sees frame averages), sampled at 64 midpoints
    /// per frame over `window` s after a 2 s transient. Tones on a 0.5 Hz comb and a window of
    /// whole 2 s periods make the tones and all their images mutually orthogonal.
    fn time_domain_ms(lp: &Loop, tones: &[(f64, f64, f64)], window: f64) -> f64 {
        let fs = lp.frame_rate_hz;
        let t = 1.0 / fs;
        let m = 64;
        let mut st = lp.stepper_with_instants(m).unwrap();
        let burn = (2.0 * fs).round() as usize;
        let frames = (window * fs).round() as usize;
        let phi = |x: f64| -> f64 {
            tones
                .iter()
                .map(|&(f, a, p)| a * (2.0 * PI * f * x + p).cos())
                .sum()
        };
        // frame average of φ over [t0, t0 + T]
        let avg = |t0: f64| -> f64 {
            tones
                .iter()
                .map(|&(f, a, p)| {
                    let w = 2.0 * PI * f;
                    a * ((w * (t0 + t) + p).sin() - (w * t0 + p).sin()) / (w * t)
                })
                .sum()
        };
        let mut acc = 0.0;
        for k in 0..burn + frames {
            let t0 = k as f64 * t;
            if k >= burn {
                for (j, c) in st.corrections_at_instants().iter().enumerate() {
                    acc += (phi(t0 + (j as f64 + 0.5) * t / m as f64) - c).powi(2);
                }
            }
            st.step(avg(t0));
        }
        acc / (frames * m) as f64
    }

    #[test]
    fn the_budgets_rejection_is_the_continuous_residuals() {
        // A tone φ(t) = cos 2πf₀t through the exact sampled loop, the residual at 64 instants
        // per frame over 8 periods after the transient (midpoint rule on M4's ringing: < 0.1 %
        // of the total): its mean square equals half the image-sum rejection written above
        // (|m| ≤ 200) within 0.5 % (measured ≤ 4e-6), and so does the budget's
        // `Loop::rejection2` (32 images each side): against the image sum to 1e-4 (measured
        // ≤ 3.3e-5, at 20 Hz on the 100 Hz loop: the folded loop's tail falls as M⁻³). The seed's |RTF|² = |1/(1 + h_ol)|²
        // [seed eq. 1], its m = 0 term with h_ol for L_d, is low: at 800 Hz by 0.3 … 1.3 % up
        // to 50 Hz, at 100 Hz (g = 0.92) by 7.6 % at 1 Hz, 3.1 % at 5 Hz and 29 % at 20 Hz —
        // M4 rings after each command step for a good part of the 10 ms frame (pinned:
        // 1 Hz at 1.076 ± 0.002; docs/controllers.md §The disturbances).
        for (g, fs) in [(0.49, 800.0), (0.92, 100.0)] {
            let lp = elt_integrator(g, fs, 2.0);
            for f0 in [1.0, 5.0, 20.0, 50.0] {
                if f0 >= 0.4 * fs {
                    continue;
                }
                let ms = time_domain_ms(&lp, &[(f0, 1.0, 0.0)], 8.0 / f0);
                let exact = 0.5 * image_sum_rejection(g, fs, 2.0, f0, 200);
                let budget = 0.5 * lp.rejection2(f0);
                let seed = 0.5 * lp.rtf(f0).norm_sqr();
                eprintln!(
                    "g={g} fs={fs} f0={f0}: time domain {ms:.6e}, image sum {exact:.6e}, budget {budget:.6e} ({:+.2e}), |RTF|²/2 {seed:.6e} ({:+.2} %)",
                    budget / exact - 1.0,
                    100.0 * (ms / seed - 1.0)
                );
                assert!((ms / exact - 1.0).abs() < 5e-3, "g={g} f0={f0}: {ms} vs {exact}");
                assert!(
                    (budget / exact - 1.0).abs() < 1e-4,
                    "g={g} f0={f0}: {budget} vs {exact}"
                );
                if fs == 800.0 {
                    assert!((ms / seed - 1.0).abs() < 0.015, "f0={f0}: {ms} vs {seed}");
                } else if f0 == 1.0 {
                    assert!((budget / seed - 1.076).abs() < 2e-3, "{budget} vs {seed}");
                }
            }
        }
    }

    #[test]
    fn the_budgets_psd_residual_is_the_sampled_loops() {
        // `Loop::residual_variance` (what the controller tables book for every disturbance
        // term) of a line PSD — mass a²/2 at each tone, one grid node each with zero
        // neighbours δ away, which the trapezoid integrates exactly to (a²/2)·R(f) — against
        // the time-domain mean square of the same tones (0.5 Hz comb, random amplitudes and
        // phases, seed 7, 4 s window of whole periods) through the exact sampled loop. Tolerance
        // 0.5 % (midpoint rule in time, as above). 100 Hz integrator g = 0.92 (the ripple is
        // large there) and 800 Hz g = 0.49, tones 0.5 … 30 Hz.
        let mut rng = crate::math::rng::SplitMix64::new(7);
        let tones: Vec<(f64, f64, f64)> = [0.5, 1.0, 2.5, 4.0, 7.5, 12.0, 20.0, 30.0]
            .iter()
            .map(|&f| (f, 0.2 + 0.8 * rng.uniform(), 2.0 * PI * rng.uniform()))
            .collect();
        let d = 1e-3;
        let mut grid: Vec<(f64, f64)> = Vec::new();
        for &(f, a, _) in &tones {
            grid.extend([(f - d, 0.0), (f, 0.5 * a * a / d), (f + d, 0.0)]);
        }
        let (fg, pg): (Vec<f64>, Vec<f64>) = grid.into_iter().unzip();
        // pinned: the budget above the seed's |RTF|² by +19.7 % at 100 Hz, +0.68 % at 800 Hz
        for (g, fs, pin) in [(0.92, 100.0, 0.1972), (0.49, 800.0, 0.0068)] {
            let lp = elt_integrator(g, fs, 2.0);
            let budget = lp.residual_variance(&fg, &pg).unwrap();
            let ms = time_domain_ms(&lp, &tones, 4.0);
            let seed: f64 = tones
                .iter()
                .map(|&(f, a, _)| 0.5 * a * a * lp.rtf(f).norm_sqr())
                .sum();
            eprintln!(
                "g={g} fs={fs}: budget {budget:.6e} time domain {ms:.6e} seed {seed:.6e} ({:+.2} %)",
                100.0 * (budget / seed - 1.0)
            );
            assert!((budget / ms - 1.0).abs() < 5e-3, "fs={fs}: {budget} vs {ms}");
            assert!(
                (budget / seed - 1.0 - pin).abs() < 1e-3,
                "fs={fs}: {budget} vs {seed}"
            );
            // PSD grids hold the multiples of f_s: there the rejection is 1 (tone unseen)
            for k in [1.0, 3.0] {
                assert!((lp.rejection2(k * fs) - 1.0).abs() < 1e-6, "{k} f_s");
            }
        }
    }

    #[test]
    fn every_topologys_rejection_is_its_sampled_loops() {
        // The double stage and the cascaded handovers off-load M4's *sampled* position to M5:
        // the budget's tone response folds that reading over the images too
        // (`PlantFactors::m4_sample`). Against a tone through each exact sampled loop (time
        // domain as above, 8 periods after 2 s): 1e-3 (midpoint rule and 32 images; measured
        // ≤ 4.6e-5). The seed's |RTF|², whose off-load reading is continuous, is off by up to
        // 8 % here (printed). Handovers 2 and 3 (the end-to-end loop's steppers run them too)
        // with their own gains: handover 1's (0.4, 0.3, 0.1) make them unstable (closed-loop
        // poles at |z| 1.004 and 1.055 at 100 Hz), which is why they once "had not settled";
        // with (0.1, 0.5, 0.05) every pole lies within |z| ≤ 0.956 at both rates (measured
        // ≤ 4.3e-5; their seed's form is off by up to 30 %, at 1 Hz and 500 Hz).
        let inst = |gain| Box::new(Controller::Integrator { gain, leak: 0.0 });
        let casc = |variant, gi, g4, g5| Controller::Cascaded {
            variant,
            gamma: 0.5,
            instrument: inst(gi),
            g4,
            g5,
        };
        let ctls = [
            Controller::DoubleStage { g4: 0.5, g5: 0.1 },
            casc(1, 0.4, 0.3, 0.1),
            casc(2, 0.1, 0.5, 0.05),
            casc(3, 0.1, 0.5, 0.05),
            // the preset's LQG-AR2 node of a bright star on axis, y (800 Hz design; measured
            // ≤ 1.2e-5 here and ≤ 1.5e-4 at 800 Hz, 0.25–20 Hz; the seed's form is 85 % low at
            // 1 Hz, 500 Hz, where the residual is 1e-5 of the tone)
            Controller::Lqg {
                model: crate::control::ArModel {
                    coefs: vec![1.999_932_525_1, -0.999_947_175_7],
                    innovation_var: 4.669_597e-5,
                },
                measurement_var: 1.412_885e-3,
            },
        ];
        for c in ctls {
            for fs in [100.0, 500.0] {
                let lp = Loop::new(c.clone(), fs, 2.0, Some(Mirrors::elt(10.0))).unwrap();
                assert!(lp.is_stable().unwrap(), "{} at {fs} Hz", c.name());
                for f0 in [1.0, 5.0, 20.0] {
                    let ms = time_domain_ms(&lp, &[(f0, 1.0, 0.0)], 8.0 / f0);
                    let b = 0.5 * lp.rejection2(f0);
                    let seed = 0.5 * lp.rtf(f0).norm_sqr();
                    eprintln!(
                        "{} fs={fs} f0={f0}: time domain {ms:.6e} budget {b:.6e} ({:+.2e}) |RTF|²/2 {seed:.6e} ({:+.2e})",
                        c.name(),
                        b / ms - 1.0,
                        seed / ms - 1.0
                    );
                    assert!(
                        (b / ms - 1.0).abs() < 1e-3,
                        "{} fs={fs} f0={f0}: {b} vs {ms}",
                        c.name()
                    );
                }
                // a tone at a multiple of f_s averages to 0 over every frame: the loop does not
                // see it, the rejection is 1 (the image at 0 Hz takes the ZOH's limit)
                for k in [1.0, 2.0, 5.0] {
                    let r = lp.rejection2(k * fs);
                    assert!(
                        r.is_finite() && (r - 1.0).abs() < 1e-6,
                        "{} at {k} f_s: {r}",
                        c.name()
                    );
                }
            }
        }
    }
}
