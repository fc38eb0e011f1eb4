//! A small prepared system for the kernel's unit tests: an 8 m telescope, a two-layer
//! profile, a 1×1 quad-cell tip/tilt sensor and integrator tables at three frame rates on
//! analytic disturbance spectra (cheap to build: well under a second in the test profile).

use super::{AxisSpec, LoopSpec, PrepareSpec, PreparedSystem, SensorSpec, Star};
use crate::atmosphere::{Atmosphere, Telescope, RAD_TO_ARCSEC};
use crate::control::Controller;
use crate::noise::{Centroider, Detector, Spot};
use crate::tomography::Reconstructor;

pub(crate) const DIAMETER_M: f64 = 8.0;
pub(crate) const DELAY_FRAMES: f64 = 1.0;
pub(crate) const RATES_HZ: [f64; 3] = [100.0, 250.0, 500.0];
/// Open-loop variance per axis reported for invalid asterisms: [atmosphere, wind shake,
/// vibrations] (mas²).
pub(crate) const OPEN_LOOP: [[f64; 3]; 2] = [[900.0, 25.0, 4.0], [950.0, 25.0, 4.0]];
pub(crate) const SNR_MIN: f64 = 3.0;
pub(crate) const READ_NOISE_E: f64 = 1.0;
/// Quad-cell pixel (rad) and the diffraction core λ/d at 1.65 µm over the full pupil.
pub(crate) const CORE_FWHM_RAD: f64 = 1.65e-6 / DIAMETER_M;

pub(crate) fn arcsec(a: f64) -> f64 {
    a / RAD_TO_ARCSEC
}

/// Frequencies and the disturbance components [atmosphere, wind shake, vibrations] (mas²/Hz).
pub(crate) fn spectra() -> (Vec<f64>, Vec<Vec<f64>>) {
    let f: Vec<f64> = (0..240)
        .map(|i| 0.05 * (5000.0f64).powf(i as f64 / 239.0))
        .collect();
    let atm = f
        .iter()
        .map(|&x| 200.0 / (1.0 + (x / 2.0).powf(11.0 / 3.0)))
        .collect();
    let ws = f.iter().map(|&x| 10.0 / (1.0 + (x / 1.5).powi(4))).collect();
    let vib = f
        .iter()
        .map(|&x| 0.4 * (-0.5 * ((x - 40.0) / 4.0).powi(2)).exp())
        .collect();
    (f, vec![atm, ws, vib])
}

pub(crate) fn star(x_arcsec: f64, y_arcsec: f64, flux_e_per_s: f64, strehl: f64) -> Star {
    Star {
        x: arcsec(x_arcsec),
        y: arcsec(y_arcsec),
        flux_e_per_s,
        spot: Spot {
            strehl,
            core_fwhm: CORE_FWHM_RAD,
            halo_fwhm: arcsec(0.6),
        },
        window: None,
    }
}

/// The fixture's preparation spec with the given reconstructor; `horizon`: with the
/// loop-horizon table (frozen flow, winds 10 m/s along +x and 20 m/s along +y) and
/// horizon-aware controller tables.
pub(crate) fn spec(reconstructor: Reconstructor, horizon: bool) -> PrepareSpec {
    let atmosphere = Atmosphere::new(
        &[0.0, 10_000.0],
        &[0.6, 0.4],
        &[10.0, 20.0],
        &[0.0, 90.0],
        0.15,
        25.0,
        0.0,
    )
    .unwrap();
    let (f_hz, comps) = spectra();
    let [atm, ws, vib]: [Vec<f64>; 3] = comps.try_into().unwrap();
    let axis = AxisSpec {
        template: Controller::Integrator { gain: 0.3, leak: 0.0 },
        components: [atm, ws, vib],
    };
    let detector = Detector {
        centroider: Centroider::QuadCell,
        pixel_scale: arcsec(0.3),
        read_noise_e: READ_NOISE_E,
        excess_noise: 1.0,
        aliasing_var: 0.0,
    };
    PrepareSpec {
        atmosphere,
        telescope: Telescope::new(DIAMETER_M, 0.0).unwrap(),
        modes: vec![2, 3],
        max_separation_rad: arcsec(60.0),
        // 1×1 sensor: x-slope = (2/D)·2·tip, y-slope = (2/D)·2·tilt (slope 4a/D)
        sensor: SensorSpec {
            detector,
            slope_matrix: vec![2.0, 0.0, 0.0, 2.0],
            background_e_per_s: 0.0,
            snr_min: SNR_MIN,
            snr_min_per_rate: Vec::new(),
        },
        reconstructor,
        control: LoopSpec {
            frame_rates_hz: RATES_HZ.to_vec(),
            delay_frames: DELAY_FRAMES,
            mirrors: None,
            min_gain_margin_db: 6.0,
            min_phase_margin_deg: 30.0,
            noise_min: 1e-4,
            noise_max: 1e4,
            n_noise: 16,
        },
        f_hz,
        axes: [axis.clone(), axis],
        open_loop: OPEN_LOOP,
        horizon,
        predict: false,
        // the pinned tests of the horizon bookkeeping; loop_filtered.rs tests the exact one
        tomography: super::TomographyBooking::Horizon,
    }
}

/// The fixture system with the given reconstructor, prepared from [`spec`].
pub(crate) fn system(reconstructor: Reconstructor, horizon: bool) -> PreparedSystem {
    PreparedSystem::prepare(&spec(reconstructor, horizon), &crate::cancel::never).unwrap()
}
