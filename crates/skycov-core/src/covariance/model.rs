//! The prepared covariance model: modes, profile and source heights fixed, with the
//! azimuthal expansion of every mode pair (product-to-sum of T_i T_j, the angular integral
//! ∫ cos(pφ) e^{−ix cos(φ−ψ)} dφ = 2π (−i)^p J_p(x) cos(pψ)) so that a block is a sum of radial
//! functions R_{n n' p}(s) times cos/sin(pψ) (see the module docs of [`crate::covariance`]).

use super::checks::check_source;
use crate::atmosphere::{Atmosphere, Telescope};
use crate::error::{Error, Result};
use crate::special::BESSEL_MAX_ORDER;
use crate::zernike::{Azimuth, Mode};
use std::f64::consts::PI;

#[derive(Clone, Copy, Debug)]
pub(super) struct Term {
    pub(super) key: usize,
    pub(super) p: usize,
    pub(super) sine: bool,
    pub(super) coef: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Key {
    /// Index into `radial_pairs`.
    pub(super) nn: usize,
    pub(super) p: usize,
}

/// A prepared covariance model: modes, profile and source heights fixed; evaluates covariance
/// blocks for any separation vector (exact), or builds a [`super::CovarianceTable`].
#[derive(Clone, Debug)]
pub struct CovarianceModel {
    pub(super) modes: Vec<Mode>,
    pub(super) diameter: f64,
    /// (range along the line of sight, weight) per layer with weight > 0.
    pub(super) layers: Vec<(f64, f64)>,
    /// Profile index of each kept layer, and the profile's layer count.
    pub(super) layer_of: Vec<usize>,
    pub(super) n_profile_layers: usize,
    /// Source ranges along the line of sight (∞ for natural stars), sides a and b.
    pub(super) source_range: (f64, f64),
    pub(super) r0_los: f64,
    pub(super) inv_l0_sq: f64,
    /// Distinct (n_a, n_b) radial pairs.
    pub(super) radial_pairs: Vec<(u32, u32)>,
    pub(super) keys: Vec<Key>,
    /// Terms of all mode pairs, flat; pair i*n_modes + j owns terms[offsets[k]..offsets[k+1]].
    pub(super) terms: Vec<Term>,
    pub(super) offsets: Vec<usize>,
    pub(super) pmax: usize,
    pub(super) nmax: u32,
}

fn pair_terms(a: &Mode, b: &Mode) -> Vec<(usize, bool, f64)> {
    let (mi, mj) = (a.m as i64, b.m as i64);
    let amp = |m: &Mode| if m.m == 0 { 1.0 } else { std::f64::consts::SQRT_2 };
    let sgn = if ((a.n - a.m + b.n - b.m) / 2) % 2 == 0 {
        1.0
    } else {
        -1.0
    };
    let norm = (((a.n + 1) * (b.n + 1)) as f64).sqrt() * sgn * amp(a) * amp(b);
    // Product-to-sum of T_i T_j: (α, is_sine, signed order q).
    let raw: [(f64, bool, i64); 2] = match (a.azimuth, b.azimuth) {
        (Azimuth::Cos, Azimuth::Cos) => [(0.5, false, mi - mj), (0.5, false, mi + mj)],
        (Azimuth::Sin, Azimuth::Sin) => [(0.5, false, mi - mj), (-0.5, false, mi + mj)],
        (Azimuth::Cos, Azimuth::Sin) => [(0.5, true, mi + mj), (-0.5, true, mi - mj)],
        (Azimuth::Sin, Azimuth::Cos) => [(0.5, true, mi + mj), (0.5, true, mi - mj)],
    };
    let mut out: Vec<(usize, bool, f64)> = Vec::new();
    for (alpha, sine, q) in raw {
        let p = q.unsigned_abs() as usize;
        if sine && p == 0 {
            continue;
        }
        let alpha = if sine && q < 0 { -alpha } else { alpha };
        // i^{m_i} (−i)^{m_j} (−i)^p = i^{m_i − m_j − p}: always real.
        let e = (mi - mj - p as i64).rem_euclid(4);
        debug_assert!(e % 2 == 0);
        let phase = if e == 0 { 1.0 } else { -1.0 };
        let coef = 2.0 * PI * norm * alpha * phase;
        if let Some(t) = out.iter_mut().find(|t| t.0 == p && t.1 == sine) {
            t.2 += coef;
        } else {
            out.push((p, sine, coef));
        }
    }
    out.retain(|t| t.2 != 0.0);
    out
}

impl CovarianceModel {
    /// Prepare the covariance of `modes` (Noll indices) between sources at heights
    /// `source_height_a_m` and `source_height_b_m` above the telescope (∞ for stars).
    pub fn new(
        atm: &Atmosphere,
        tel: &Telescope,
        modes: &[u32],
        source_height_a_m: f64,
        source_height_b_m: f64,
    ) -> Result<Self> {
        if modes.is_empty() {
            return Err(Error::invalid("modes", "[]", "at least one Noll index is needed"));
        }
        let modes: Vec<Mode> = modes.iter().map(|&j| Mode::from_noll(j)).collect::<Result<_>>()?;
        if !atm.l0_m().is_finite() && modes.iter().any(|m| m.j == 1) {
            return Err(Error::invalid(
                "modes",
                1,
                "piston (j = 1) has infinite variance for L0 = inf; give a finite L0_m or drop j = 1",
            ));
        }
        let ha = check_source("source_height_m", source_height_a_m, atm)?;
        let hb = check_source("source_height_b_m", source_height_b_m, atm)?;
        let layer_of: Vec<usize> = (0..atm.layers().len())
            .filter(|&l| atm.layers()[l].weight > 0.0)
            .collect();
        let layers: Vec<(f64, f64)> = layer_of
            .iter()
            .map(|&l| (atm.range_m(l), atm.layers()[l].weight))
            .collect();
        let mut radial_pairs: Vec<(u32, u32)> = Vec::new();
        let mut keys: Vec<Key> = Vec::new();
        let mut terms = Vec::new();
        let mut offsets = vec![0];
        let mut pmax = 0;
        for a in &modes {
            for b in &modes {
                let nn = match radial_pairs.iter().position(|&p| p == (a.n, b.n)) {
                    Some(i) => i,
                    None => {
                        radial_pairs.push((a.n, b.n));
                        radial_pairs.len() - 1
                    }
                };
                for (p, sine, coef) in pair_terms(a, b) {
                    let key = Key { nn, p };
                    let k = match keys.iter().position(|&x| x == key) {
                        Some(i) => i,
                        None => {
                            keys.push(key);
                            keys.len() - 1
                        }
                    };
                    pmax = pmax.max(p);
                    terms.push(Term {
                        key: k,
                        p,
                        sine,
                        coef,
                    });
                }
                offsets.push(terms.len());
            }
        }
        let nmax = modes.iter().map(|m| m.n).max().unwrap_or(0);
        debug_assert!(pmax < BESSEL_MAX_ORDER && (nmax as usize) < BESSEL_MAX_ORDER);
        Ok(CovarianceModel {
            modes,
            diameter: tel.diameter_m,
            layers,
            layer_of,
            n_profile_layers: atm.layers().len(),
            source_range: (ha, hb),
            r0_los: atm.r0_los_m(),
            inv_l0_sq: if atm.l0_m().is_finite() {
                1.0 / atm.l0_m().powi(2)
            } else {
                0.0
            },
            radial_pairs,
            keys,
            terms,
            offsets,
            pmax,
            nmax,
        })
    }

    pub fn modes(&self) -> &[Mode] {
        &self.modes
    }
    pub fn n_modes(&self) -> usize {
        self.modes.len()
    }
    /// Scratch length needed by [`super::CovarianceTable::block`]: radial values, then cos/sin(pψ).
    pub fn scratch_len(&self) -> usize {
        self.keys.len() + 2 * (self.pmax + 1)
    }
    pub(super) fn is_ngs(&self) -> bool {
        self.source_range.0.is_infinite() && self.source_range.1.is_infinite()
    }
    pub(super) fn max_range(&self) -> f64 {
        self.layers.iter().map(|l| l.0).fold(0.0, f64::max)
    }
    /// Smallest footprint scale (1 − h/H) over layers and both sides.
    pub(super) fn min_footprint(&self) -> f64 {
        let mut s: f64 = 1.0;
        for &(h, _) in &self.layers {
            for hs in [self.source_range.0, self.source_range.1] {
                if hs.is_finite() {
                    s = s.min(1.0 - h / hs);
                }
            }
        }
        s
    }
}
