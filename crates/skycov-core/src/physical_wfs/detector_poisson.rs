//! Poisson variates: the product of uniforms (Knuth, TAOCP vol. 2 §3.4.1) for μ < 10, and the
//! transformed rejection "PTRS" of Hörmann 1993 (Insurance: Math. Econ. 12, 39, Table 1 and
//! the constants of §3) for μ ≥ 10 — exact samplers, O(1) expected work.

use crate::math::rng::SplitMix64;
use crate::special::ln_gamma;

/// One Poisson(μ) variate (μ ≥ 0; μ = 0 gives 0).
pub fn sample(mu: f64, rng: &mut SplitMix64) -> u64 {
    if mu <= 0.0 {
        return 0;
    }
    if mu < 10.0 {
        let limit = (-mu).exp();
        let mut k = 0u64;
        let mut p = rng.uniform();
        while p > limit {
            k += 1;
            p *= rng.uniform();
        }
        return k;
    }
    let smu = mu.sqrt();
    let b = 0.931 + 2.53 * smu;
    let a = -0.059 + 0.02483 * b;
    let inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
    let v_r = 0.9277 - 3.6224 / (b - 2.0);
    let ln_mu = mu.ln();
    loop {
        let u = rng.uniform() - 0.5;
        let v = rng.uniform();
        let us = 0.5 - u.abs();
        let k = ((2.0 * a / us + b) * u + mu + 0.43).floor();
        if us >= 0.07 && v <= v_r {
            return k as u64;
        }
        if k < 0.0 || (us < 0.013 && v > us) {
            continue;
        }
        if v.ln() + inv_alpha.ln() - (a / (us * us) + b).ln() <= -mu + k * ln_mu - ln_gamma(k + 1.0) {
            return k as u64;
        }
    }
}
