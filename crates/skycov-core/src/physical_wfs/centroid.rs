//! Centroiding of the window's pixels and the RTC's gain calibration.
//!
//! * Windowed centre of gravity over N_w×N_w pixels centred on the reference (the
//!   sub-aperture's axis): x̂ = Σ x_i I_i / Σ I_i (rad), x_i the pixel centres; the estimate is
//!   clamped to the window, |x̂| ≤ N_w p/2 (an RTC cannot report a spot outside its window —
//!   the low-flux saturation of the seed's Fig. 2).
//! * Quad cell (2×2 pixels): x̂ = (I_R − I_L)/(I_R + I_L), clamped to [−1, 1].
//! * Σ I = 0 (no signal at all) gives 0.
//!
//! Gain (as an RTC calibrates it): the slope of the estimate against a small known tilt ±δ
//! applied to the noise-free mean image of the same spot, g = (x̂(+δ) − x̂(−δ))/(2δ), per axis;
//! a measured slope is x̂/g (rad). δ = 0.1 λ/d (well inside the linear range of both).

use crate::error::{Error, Result};

/// The centroiding algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Centroid {
    Cog,
    QuadCell,
}

impl Centroid {
    /// By its Python name, "cog" or "quad_cell".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "cog" => Ok(Centroid::Cog),
            "quad_cell" => Ok(Centroid::QuadCell),
            other => Err(Error::invalid(
                "centroider",
                format!("{other:?}"),
                "'cog' or 'quad_cell'",
            )),
        }
    }

    /// The raw estimate (CoG: rad; quad cell: the normalised difference) of a window of
    /// `nw`×`nw` pixels of `pixel_rad` (row-major (iy, ix), pixel centres symmetric about 0).
    pub fn estimate(&self, pixels: &[f64], nw: usize, pixel_rad: f64) -> [f64; 2] {
        let total: f64 = pixels.iter().sum();
        if total == 0.0 {
            return [0.0; 2];
        }
        match self {
            Centroid::Cog => {
                let (mut sx, mut sy) = (0.0, 0.0);
                for iy in 0..nw {
                    let y = (iy as f64 + 0.5 - 0.5 * nw as f64) * pixel_rad;
                    for ix in 0..nw {
                        let v = pixels[iy * nw + ix];
                        sx += v * (ix as f64 + 0.5 - 0.5 * nw as f64) * pixel_rad;
                        sy += v * y;
                    }
                }
                let lim = 0.5 * nw as f64 * pixel_rad;
                [(sx / total).clamp(-lim, lim), (sy / total).clamp(-lim, lim)]
            }
            Centroid::QuadCell => {
                // the 2×2 quadrants of the window (for nw = 2, the four pixels)
                let h = nw / 2;
                let (mut right, mut top) = (0.0, 0.0);
                for iy in 0..nw {
                    for ix in 0..nw {
                        let v = pixels[iy * nw + ix];
                        if ix >= h {
                            right += v;
                        }
                        if iy >= h {
                            top += v;
                        }
                    }
                }
                let x = (2.0 * right - total) / total;
                let y = (2.0 * top - total) / total;
                [x.clamp(-1.0, 1.0), y.clamp(-1.0, 1.0)]
            }
        }
    }
}
