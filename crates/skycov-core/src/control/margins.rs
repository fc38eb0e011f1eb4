//! Gain, phase and modulus margins of a loop's open-loop response [seed Table 1].

use super::Loop;
use crate::error::Result;
use crate::math::optimise::bisect;
use faer::c64;
use std::f64::consts::PI;

/// Stability margins of an open-loop response, the seed's Table 1 quantities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    /// Gain margin (dB) and the phase-crossover frequency (Hz); +∞ when the phase never
    /// crosses −180° below Nyquist.
    pub gain_db: f64,
    pub gain_hz: f64,
    /// Phase margin (degrees) and the gain-crossover frequency (Hz); +∞ if |h_ol| never crosses 1.
    pub phase_deg: f64,
    pub phase_hz: f64,
    /// Modulus margin min |1 + h_ol| and where it occurs.
    pub modulus: f64,
    pub modulus_hz: f64,
}

impl Loop {
    /// Gain, phase and modulus margins from the open-loop response on (0, f_s/2], located on a
    /// dense logarithmic grid and refined by bisection.
    pub fn margins(&self) -> Result<Margins> {
        self.margins_on(20000)
    }

    /// [`Loop::margins`] with `n` grid points (crossings are refined by bisection either way;
    /// a coarse grid can only miss crossings closer together than its spacing).
    pub fn margins_on(&self, n: usize) -> Result<Margins> {
        let grid = margin_grid(self.frame_rate_hz, n);
        let h: Vec<c64> = grid.iter().map(|&f| self.open_loop(f)).collect();
        self.margins_from(&grid, &h)
    }

    /// Margins from the open loop `h` sampled on the increasing `grid` (crossings refined by
    /// bisection on the exact response).
    fn margins_from(&self, grid: &[f64], h: &[c64]) -> Result<Margins> {
        self.margins_from_with(grid, h, true)
    }

    /// `refine`: locate crossings by bisection on the exact response; otherwise by linear
    /// interpolation in log f between grid points (error ~ (Δ ln f)², used in searches).
    pub(super) fn margins_from_with(&self, grid: &[f64], h: &[c64], refine: bool) -> Result<Margins> {
        // unwrap phase
        let mut ph = vec![0.0; h.len()];
        ph[0] = h[0].arg();
        for i in 1..h.len() {
            let mut p = h[i].arg();
            while p - ph[i - 1] > PI {
                p -= 2.0 * PI;
            }
            while p - ph[i - 1] < -PI {
                p += 2.0 * PI;
            }
            ph[i] = p;
        }
        let mut gm = (f64::INFINITY, f64::NAN);
        let mut pm = (f64::INFINITY, f64::NAN);
        for i in 0..h.len() - 1 {
            // phase crossings of −180° (mod 360°)
            let k0 = ((ph[i] + PI) / (2.0 * PI)).floor();
            let k1 = ((ph[i + 1] + PI) / (2.0 * PI)).floor();
            if k0 != k1 {
                let target = -PI + 2.0 * PI * k0.max(k1);
                let (f, g) = if refine {
                    let f = bisect(grid[i], grid[i + 1], |f| {
                        self.unwrapped_phase_near(f, ph[i]) - target
                    });
                    (f, -20.0 * self.open_loop(f).norm().log10())
                } else {
                    let t = (target - ph[i]) / (ph[i + 1] - ph[i]);
                    let lf = grid[i].ln() + t * (grid[i + 1].ln() - grid[i].ln());
                    let lh = h[i].norm().ln() + t * (h[i + 1].norm().ln() - h[i].norm().ln());
                    (lf.exp(), -20.0 * lh / std::f64::consts::LN_10)
                };
                if g.abs() < gm.0.abs() || gm.0.is_infinite() {
                    gm = (g, f);
                }
            }
            let (m0, m1) = (h[i].norm_sqr() - 1.0, h[i + 1].norm_sqr() - 1.0);
            if m0 == 0.0 || m0 * m1 < 0.0 {
                let (f, p) = if refine {
                    let f = bisect(grid[i], grid[i + 1], |f| self.open_loop(f).norm() - 1.0);
                    (f, self.unwrapped_phase_near(f, ph[i]))
                } else {
                    let (l0, l1) = (h[i].norm().ln(), h[i + 1].norm().ln());
                    let t = l0 / (l0 - l1);
                    let lf = grid[i].ln() + t * (grid[i + 1].ln() - grid[i].ln());
                    (lf.exp(), ph[i] + t * (ph[i + 1] - ph[i]))
                };
                // margin = distance of the phase to the nearest −180° (mod 360°)
                let mut marg = (p + PI).rem_euclid(2.0 * PI);
                if marg > PI {
                    marg -= 2.0 * PI;
                }
                let deg = marg.to_degrees();
                if deg.abs() < pm.0.abs() || pm.0.is_infinite() {
                    pm = (deg, f);
                }
            }
        }
        let (mut mm, mut mf) = (f64::INFINITY, f64::NAN);
        for (i, hv) in h.iter().enumerate() {
            let d = (c64::new(1.0, 0.0) + hv).norm_sqr();
            if d < mm {
                mm = d;
                mf = grid[i];
            }
        }
        let mm = mm.sqrt();
        Ok(Margins {
            gain_db: gm.0,
            gain_hz: gm.1,
            phase_deg: pm.0,
            phase_hz: pm.1,
            modulus: mm,
            modulus_hz: mf,
        })
    }

    fn unwrapped_phase_near(&self, f: f64, reference: f64) -> f64 {
        let mut p = self.open_loop(f).arg();
        while p - reference > PI {
            p -= 2.0 * PI;
        }
        while p - reference < -PI {
            p += 2.0 * PI;
        }
        p
    }
}

pub(super) fn margin_grid(frame_rate_hz: f64, n: usize) -> Vec<f64> {
    let fmax = 0.5 * frame_rate_hz;
    let fmin = fmax * 1e-6;
    (0..=n)
        .map(|i| fmin * (fmax / fmin).powf(i as f64 / n as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::control::Controller;

    fn integrator(g: f64, d: f64) -> Loop {
        Loop::new(Controller::Integrator { gain: g, leak: 0.0 }, 500.0, d, None).unwrap()
    }

    #[test]
    fn integrator_gain_margin_is_one_over_g() {
        for g in [0.2, 0.5] {
            let m = integrator(g, 2.0).margins().unwrap();
            assert!((m.gain_db - 20.0 * (1.0 / g).log10()).abs() < 1e-6, "{m:?}");
        }
    }
}
