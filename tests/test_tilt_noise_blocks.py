"""The core's per-star tip/tilt-estimate noise blocks (``PreparedSystem.tilt_noise_blocks``,
budget/star.rs through budget/sensor.rs) against the Python formula the studies used before
(python/skycov/studies.py ``_tilt_noise`` until 2026-12-22), written out here: the star's
radial/tangential slope variances from ``_core.slope_noise`` rotated by its position angle with
trigonometry, R(φ) diag(σ_r², σ_t²) R(φ)ᵀ, through the least-squares tip/tilt E of the slopes,
E (Σ ⊗ I) Eᵀ."""

import math

import numpy as np

from skycov import _core
from skycov.asterism import kernel_stars
from skycov.units import RAD_TO_MAS
from skycov.wfs import slope_matrix


def _window(arrays, i):
    if len(arrays) < 7:
        return None
    row = tuple(float(v) for v in arrays[6][i])
    return None if any(math.isnan(v) for v in row) else row


def _python_blocks(system, arrays):
    prep = system.prepared()
    w = system.lowfs
    rate = float(prep.frame_rates_hz[0])
    du = slope_matrix(system.telescope, w.n_subapertures, (2, 3), w.fill_threshold)
    extract, shape = _core.least_squares_tilt(np.ascontiguousarray(du), system.telescope.diameter_m)
    e = np.asarray(extract, dtype=float).reshape(2, -1)
    half = e.shape[1] // 2
    blocks = []
    for i in range(arrays[0].size):
        var_r, var_t, _ = _core.slope_noise(
            w.centroider, int(w.window_px), w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e, w.excess_noise,
            prep.aliasing_var, arrays[2][i:i + 1] / (rate * prep.n_valid), prep.background_e_per_s / rate,
            float(arrays[3][i]), float(arrays[4][i]), float(arrays[5][i]), window_response=_window(arrays, i),
            per_axis=True)
        vr, vt = float(var_r[0]), float(var_t[0])
        phi = math.atan2(float(arrays[1][i]), float(arrays[0][i]))
        c, s = math.cos(phi), math.sin(phi)
        sxx, syy, sxy = vr * c * c + vt * s * s, vr * s * s + vt * c * c, (vr - vt) * s * c
        ex, ey = e[:, :half], e[:, half:]
        blocks.append(sxx * ex @ ex.T + syy * ey @ ey.T + sxy * (ex @ ey.T + ey @ ex.T))
    return np.array(blocks), np.asarray(shape).reshape(2, 2)


def test_core_tilt_noise_blocks_equal_the_rotated_python_formula(harmoni):
    # Three stars of the HARMONI preset (physical per-axis response): one on axis (σ_r = σ_t by
    # symmetry: the block is σ² times the isotropic shape), two off axis at 30″ / 0° and 45″ /
    # 120° (anisotropic, rotated). Tolerance 1e-12 relative to the block's largest entry: the same
    # variances, the rotation by cos/sin of atan2 here against cos 2φ, sin 2φ from x, y there,
    # and the extraction's products summed in another order — rounding only.
    x = np.array([0.0, 30.0, 45.0 * math.cos(math.radians(120.0))])
    y = np.array([0.0, 0.0, 45.0 * math.sin(math.radians(120.0))])
    arrays = kernel_stars(harmoni, x, y, {"H": np.array([15.0, 16.0, 17.0])})
    core = np.asarray(harmoni.prepared().core.tilt_noise_blocks(arrays, 0))
    want, shape = _python_blocks(harmoni, arrays)
    assert core.shape == (3, 2, 2)
    for i in range(3):
        scale = np.abs(want[i]).max()
        assert np.abs(core[i] - want[i]).max() <= 1e-12 * scale, (i, core[i], want[i])
    # the off-axis stars are anisotropic (else the rotation would not be tested): their blocks
    # are not multiples of the isotropic shape
    for i in (1, 2):
        rx, ry = core[i][0, 0] / shape[0, 0], core[i][1, 1] / shape[1, 1]
        assert abs(rx - ry) > 1e-3 * abs(rx), (i, rx, ry)
    assert abs(core[2][0, 1]) > 1e-6 * abs(core[2][0, 0])
