//! The cost of one noise-free physical-optics frame by phase (not a test of physics: an ignored
//! harness for docs/performance.md). The HARMONI LO sensor (ELT annulus, 1×1, H, 5 mas pixels,
//! 4×4 CoG window, global tilt removed) on a 256² grid at dk = 0.0125/m; the PSD from the raw
//! little-endian f64 file named by SKYCOV_PROFILE_PSD (256², nm²·m²; e.g. the preparation's
//! cropped residual) or the von Kármán stand-in of tests.rs. One thread; wall time per phase
//! over SKYCOV_PROFILE_PAIRS pairs (default 200):
//!
//!   cargo test --release -p skycov-core frame_profile -- --ignored --nocapture
//!
//! and its instruction counts: the same under `valgrind --tool=callgrind` with a few pairs,
//! the phases being the `#[inline(never)]` functions below (the normals are drawn twice: alone
//! for their share, then inside the synthesis; the total leaves the first out).

use super::curves::{SensorSpec, Simulator};
use super::detector::DetectorNoise;
use super::response::frame_coefficients;
use super::tests::{vk_psd, MAS};
use super::{frame_rng, Centroid};
use crate::atmosphere::Telescope;
use crate::fourier::FrequencyGrid;
use crate::math::fft::Complex64;
use crate::math::rng::SplitMix64;
use faer::{c64, Mat};
use std::hint::black_box;
use std::time::Instant;

fn harmoni() -> (Simulator, Vec<f64>) {
    let g = FrequencyGrid::new(256, 0.0125).unwrap();
    let psd = match std::env::var("SKYCOV_PROFILE_PSD") {
        Ok(path) => {
            let b = std::fs::read(&path).expect("SKYCOV_PROFILE_PSD");
            assert_eq!(b.len(), 8 * 256 * 256, "{path}: 256² little-endian f64");
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect()
        }
        Err(_) => vk_psd(&g, 2.0e3, 0.04),
    };
    let spec = SensorSpec {
        telescope: Telescope::new(39.0, 0.28).unwrap(),
        n_sub: 1,
        wavelength_m: 1.65e-6,
        pixel_scale_rad: 5.0 * MAS,
        window_px: 4,
        centroid: Centroid::Cog,
        detector: DetectorNoise::none(),
        remove_tilt: true,
        oversample: 0,
    };
    (Simulator::with_calibration(spec, &psd, g, 1, 2).unwrap(), psd)
}

#[inline(never)]
fn p_normals(sim: &Simulator, rng: &mut SplitMix64) -> Vec<Complex64> {
    sim.screens.spectrum(rng)
}

/// The whole synthesis of a pair on the support: normals, pruned transform, the two screens.
#[inline(never)]
fn p_synthesis(sim: &Simulator, rng: &mut SplitMix64) -> (Vec<f64>, Vec<f64>) {
    sim.draw_pair(rng)
}

#[inline(never)]
fn p_tilts(sim: &Simulator, s: &[f64]) -> ([f64; 2], [f64; 2]) {
    // the two fits of `Simulator::frame`: the pupil's plane (removed) and the sub-aperture's
    (
        sim.pupil.subaperture_tilt.slopes(s),
        sim.pupil.pupil_tilt.slopes(s),
    )
}

#[inline(never)]
fn p_field(sim: &Simulator, s: &[f64], remove: [f64; 2]) -> Mat<c64> {
    sim.imaging.field(&sim.pupil, s, remove, [0.0; 2])
}

#[inline(never)]
fn p_mft(sim: &Simulator, u: &Mat<c64>) -> Vec<f64> {
    sim.imaging.image_of_field(&sim.pupil, u)
}

#[inline(never)]
fn p_coefficients(sim: &Simulator, img: &[f64]) -> f64 {
    let (nw, p) = (sim.imaging.window_px, sim.imaging.pixel_scale_rad);
    frame_coefficients(Centroid::Cog, img, nw, p, 0).photon
        + frame_coefficients(Centroid::Cog, img, nw, p, 1).photon
}

#[test]
#[ignore]
fn frame_profile() {
    let pairs: usize = std::env::var("SKYCOV_PROFILE_PAIRS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let (sim, _) = harmoni();
        let mut t = [0.0f64; 6];
        let names = [
            "normals",
            "transform+copy",
            "tilts",
            "field",
            "mft",
            "coefficients",
        ];
        let t_all = Instant::now();
        for p in 0..pairs {
            // the normals alone (their share), then the whole synthesis with the same draws
            let c = Instant::now();
            black_box(p_normals(&sim, &mut frame_rng(7, 0, p as u64)));
            let t_normals = c.elapsed().as_secs_f64();
            t[0] += t_normals;
            let c = Instant::now();
            let (a, b) = p_synthesis(&sim, &mut frame_rng(7, 0, p as u64));
            t[1] += c.elapsed().as_secs_f64() - t_normals;
            for s in [a, b] {
                let c = Instant::now();
                let (_, remove) = black_box(p_tilts(&sim, &s));
                t[2] += c.elapsed().as_secs_f64();
                let c = Instant::now();
                let u = p_field(&sim, &s, remove);
                t[3] += c.elapsed().as_secs_f64();
                let c = Instant::now();
                let img = p_mft(&sim, &u);
                t[4] += c.elapsed().as_secs_f64();
                let c = Instant::now();
                black_box(p_coefficients(&sim, &img));
                t[5] += c.elapsed().as_secs_f64();
            }
        }
        let all = t_all.elapsed().as_secs_f64() - t[0];
        let frames = 2.0 * pairs as f64;
        println!(
            "{pairs} pairs, ms per frame (one thread): total {:.3}",
            1e3 * all / frames
        );
        for (name, v) in names.iter().zip(&t) {
            println!(
                "  {name:>13}: {:.4} ms ({:.1} %)",
                1e3 * v / frames,
                100.0 * v / all
            );
        }
        // the response itself over the same number of frames, one thread
        let c = Instant::now();
        let r = super::response(&sim, 2 * pairs, 7, &|| false).unwrap();
        println!(
            "  response(): {:.3} ms per frame ({} frames)",
            1e3 * c.elapsed().as_secs_f64() / frames,
            r.frames
        );
    });
}
