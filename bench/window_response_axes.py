"""Per-axis window response of the low-order sensor off axis (issue #12 item 2, diagnosis): the
budget's measured response (``_core.window_response``, core physical_wfs/response.rs) averages
the x and y axes into one isotropic set of fields; this prints, for the HARMONI preset (1×1, H,
6×6 CoG of 5 mas) with the star at (d, 0) — x radial, y tangential — the photon-drawing
simulation's per-axis numbers (``_core.noise_curve``: Poisson photons only, no background, no
read noise, F² = 1, so σ²(N) − floor = A/(g² N) to first order):

* gain g per axis (the RTC calibration's, raw estimate per rad),
* floor per axis (noise-free images' error, mas²),
* photon coefficient per axis N·(σ²(N) − floor) (mas² per photon), at two fluxes (the first
  order holds where the two agree),

beside the isotropic response's F²⟨A⟩/g² and floor. A second table checks the Fourier residual
PSD under the star's rotation (30″, 0) → (0, 30″): identical arrays mean the position angle is
lost, an array equal to the transpose means the PSD rotates with the star.

    python bench/window_response_axes.py [--frames 1000] [--distances 0,15,30,60] [--seed 2016]

``--scatter 30`` instead prints the seed-to-seed scatter of the budget's response at (30″, 0)
over seeds 2016–2025 (the calibration-scatter table of docs/validation.md "Per-axis physical
response"): the floor (the axes' mean), the gains and the photon term for a finite-screen
calibration (``--screens``, default 128) on the first 64 frames, the exact long-exposure
calibration on 64 frames, and the exact one with the preparation's floor target; with CPU-s per
call.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skycov import _core, fourier, noise_curves, photometry
from skycov.system import System
from skycov.system.fourier_spot import RESPONSE_CROP_N, RESPONSE_FRAMES, RESPONSE_SEED
from skycov.units import RAD_TO_MAS


def per_axis(system, d: float, frames: int, photons: np.ndarray, seed: int = RESPONSE_SEED) -> dict:
    """Per-axis simulated numbers and the isotropic response at (d, 0)."""
    w = system.lowfs
    lam = photometry.band_wavelength_m(w.sensed_bands[0])
    psd, dk = noise_curves.residual_psd(system, d, crop_n=RESPONSE_CROP_N)
    args = (psd, dk, system.telescope._core, w.n_subapertures, lam, w.pixel_scale_mas / RAD_TO_MAS,
            w.window_px, w.centroider)
    # same seed as the budget's response: the same gain calibration (stream 2) and first frames
    c = _core.noise_curve(*args, 0.0, 0.0, 1.0, photons, frames, seed)
    # the noise curves' 32-screen calibration: the same gains as the simulation
    r = _core.window_response(*args, RESPONSE_FRAMES, seed, calibration_screens=32)
    m2 = RAD_TO_MAS ** 2

    def iso(x):
        """The old axis-averaged booking of a per-axis response: ⟨A⟩/ḡ², the floors' mean, ḡ."""
        g = 0.5 * (x["calibrated_gain_r"] + x["calibrated_gain_t"])
        return 0.5 * (x["photon_r"] + x["photon_t"]) / g ** 2 * m2, 0.5 * (x["floor_r"] + x["floor_t"]) * m2, g

    out = {"gain": c["gain"], "floor": tuple(v * m2 for v in c["floor_var"]),
           "floor_se": tuple(v * m2 for v in c["floor_var_se"]),
           "true_tilt": tuple(v * m2 for v in c["true_tilt_var"])}
    out["iso_photon"], out["iso_floor"], out["iso_gain"] = iso(r)
    conv = _core.window_response(*args, frames, seed, calibration_screens=32)
    out["iso_photon_conv"], out["iso_floor_conv"], _ = iso(conv)
    for k, ax in enumerate(("x", "y")):
        v = np.asarray(c[f"var_{ax}"]) * m2
        # SE of σ²(N) − floor over M frames (same frames: the floor's spread cancels): the noise
        # e's own sample variance, √(2/M) s² for near-Gaussian e, and the sample cross term
        # 2⟨e·ε⟩ with the frames' noise-free error ε, 2√(s² floor/M)
        s2 = v - out["floor"][k]
        out[f"photon_{ax}"] = s2 * photons
        out[f"photon_se_{ax}"] = np.sqrt((2.0 * s2 ** 2 + 4.0 * s2 * out["floor"][k]) / frames) * photons
    return out


def psd_rotation(system) -> str:
    """How W(0, d) relates to W(d, 0) on the system's grid."""
    grid = system.psd_grid()
    a, b = (np.asarray(p.total, dtype=float) for p in fourier.field_psds(
        system.high_order_loop(), system.atmosphere, system.telescope, [(30.0, 0.0), (0.0, 30.0)], **grid))
    scale = float(np.abs(a).max())
    same = float(np.abs(a - b).max()) / scale
    trans = float(np.abs(a - b.T).max()) / scale
    aniso = float(np.abs(a - a.T).max()) / scale
    n = a.shape[0]
    c = n // 2
    # power along the radial (fx) vs tangential (fy) frequency axis, |f| in the DM band
    q = n // 8
    along_x = float(a[c, c + 1:c + q].sum())
    along_y = float(a[c + 1:c + q, c].sum())
    return (f"grid n={n} dk={grid.get('dk', float('nan'))}: max|W(30,0) − W(0,30)|/max W = {same:.3g}; "
            f"max|W(30,0) − W(0,30)ᵀ|/max W = {trans:.3g}; max|W(30,0) − W(30,0)ᵀ|/max W = {aniso:.3g}; "
            f"W(30,0) summed along fx/along fy (first {q - 1} bins) = {along_x / along_y:.4g}")


def scatter(system, d: float, screens: int, seeds=range(2016, 2026)) -> None:
    """The calibration-scatter table at (d, 0) (module docstring)."""
    from skycov.system.fourier_spot import window_response

    psd, dk = noise_curves.residual_psd(system, d)
    m2 = RAD_TO_MAS ** 2
    cases = [(f"{screens} screens, 64 frames", {"calibration_screens": screens, "floor_rel_se": None}),
             ("exact, 64 frames", {"calibration_screens": 0, "floor_rel_se": None}),
             ("exact, floor target", {})]
    print(f"({d:g}″, 0), seeds {seeds.start}–{seeds.stop - 1}: floor mean mas², sd % (range) | g_r, g_t mean, sd % | "
          "photon term sd % | frames | CPU-s per call")
    for label, kw in cases:
        rows = []
        for seed in seeds:
            t = time.process_time()
            r = window_response(system, psd, dk, system.lowfs.sensed_bands[0], frames=RESPONSE_FRAMES, seed=seed, **kw)
            cpu = time.process_time() - t
            g = np.array([r["calibrated_gain_r"], r["calibrated_gain_t"]])
            ph = 0.5 * (r["photon_r"] / g[0] ** 2 + r["photon_t"] / g[1] ** 2)
            rows.append((0.5 * (r["floor_r"] + r["floor_t"]) * m2, g[0], g[1], ph, r["frames"], cpu))
        a = np.array(rows)

        def sd(c, a=a):
            return 100 * a[:, c].std(ddof=1) / a[:, c].mean()

        print(f"  {label:<24} | {a[:, 0].mean():.4g}, {sd(0):.1f} % ({a[:, 0].min():.3g}–{a[:, 0].max():.3g}) | "
              f"{a[:, 1].mean():.4f}, {a[:, 2].mean():.4f}, {sd(1):.2f} %, {sd(2):.2f} % | {sd(3):.1f} % | "
              f"{a[:, 4].min():.0f}–{a[:, 4].max():.0f} | {a[:, 5].mean():.2f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scatter", type=float, default=None, help="the seed-scatter table at this distance (arcsec)")
    ap.add_argument("--screens", type=int, default=128, help="--scatter's finite calibration (screens)")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--distances", default="0,15,30,60")
    ap.add_argument("--no-psd-check", action="store_true")
    # the gain calibration (32 screens, stream 2 of the seed) scatters by ~10 % per axis at 30″
    # from seed to seed, and the noise with 1/g²: compare seeds (the preset's node i uses 2016 + i)
    ap.add_argument("--seed", type=int, default=RESPONSE_SEED)
    a = ap.parse_args()
    system = System.harmoni_ltao()
    if a.scatter is not None:
        scatter(system, a.scatter, a.screens)
        return
    ph = np.array([1e2, 1e3])
    t0 = time.perf_counter()
    print(f"HARMONI preset LO sensor {system.lowfs.n_subapertures}x{system.lowfs.n_subapertures} "
          f"{system.lowfs.band}, {system.lowfs.window_px}px window of {system.lowfs.pixel_scale_mas} mas, "
          f"star at (d, 0): x radial, y tangential; {a.frames} frames; PSD cropped to {RESPONSE_CROP_N}²"
          f"; seed {a.seed}")
    print("per-axis: x radial (r), y tangential (t); iso: the budget's axis-averaged response at the preparation's "
          f"{RESPONSE_FRAMES} frames [and at {a.frames}]; photon coefficient N·(σ²(N) − floor) in mas²·photon")
    print("   d″ | gain r, t [iso]        | floor r, t ± SE mas² | iso floor     | photon r, t at N=1e2 | "
          "at N=1e3               | iso F²A/g²    | t/r photon, floor | (r+t)/2 ÷ iso[conv] photon, floor")
    for d in (float(s) for s in a.distances.split(",")):
        o = per_axis(system, d, a.frames, ph, a.seed)
        gx, gy = o["gain"]
        fx, fy = o["floor"]
        sx, sy = o["floor_se"]
        px, py = o["photon_x"], o["photon_y"]
        ex, ey = o["photon_se_x"], o["photon_se_y"]
        ip, ipc, ifl, iflc = o["iso_photon"], o["iso_photon_conv"], o["iso_floor"], o["iso_floor_conv"]
        print(f"  {d:>3.0f} | {gx:.4f}, {gy:.4f} [{o['iso_gain']:.4f}] | {fx:.3g}±{sx:.2g}, {fy:.3g}±{sy:.2g} | "
              f"{ifl:.3g} [{iflc:.3g}] | {px[0]:.4g}, {py[0]:.4g} | "
              f"{px[1]:.4g}±{ex[1]:.2g}, {py[1]:.4g}±{ey[1]:.2g} | {ip:.4g} [{ipc:.4g}] | "
              f"{py[1] / px[1]:.3f}, {fy / fx:.3f} | {0.5 * (px[1] + py[1]) / ipc:.3f}, {0.5 * (fx + fy) / iflc:.3f}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    if not a.no_psd_check:
        print(psd_rotation(system))
        print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
