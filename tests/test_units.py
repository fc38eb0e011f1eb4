"""skycov.units: the one home of the angle conversions (docs/conventions.md)."""

import math

import pytest

from skycov import units


def test_conversions_against_their_definitions():
    """1 rad = 180/π · 3600″ (206 264.806…″, exact to the last bit of the definition), 1″ = 1000
    mas, and the 4a/D tilt angle: a Z2 coefficient of 1 nm on the 39 m ELT is 4e-9/39 rad =
    0.0211554 mas (hand value 4e-9/39 · 206 264 806.247)."""
    assert units.RAD_TO_ARCSEC == 180.0 / math.pi * 3600.0
    assert units.RAD_TO_MAS == units.RAD_TO_ARCSEC * 1e3
    assert units.RAD_TO_ARCSEC == pytest.approx(206264.80624709636, rel=1e-15)
    assert units.arcsec_to_rad(units.rad_to_arcsec(0.123)) == pytest.approx(0.123, rel=1e-15)
    assert units.mas_to_rad(units.rad_to_mas(1e-7)) == pytest.approx(1e-7, rel=1e-15)
    assert units.tilt_mas_per_m(39.0) * 1e-9 == pytest.approx(0.0211554, rel=1e-5)
    assert units.tilt_rms_mas(1e-18, 39.0) == pytest.approx(0.0211554, rel=1e-5)
    assert units.LAMBDA_REF_M == 500e-9
