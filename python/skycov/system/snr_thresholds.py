"""The low-order sensor's SNR threshold per frame rate (``lowfs.snr_min_per_rate``, issue #13): a
star is usable at a rate when its SNR per sub-aperture and frame reaches that rate's threshold
(core ``budget::Sensor::usable``). A {frame rate Hz: SNR threshold} table overrides
``lowfs.snr_min`` at the rates it lists; the other rates keep ``snr_min``. Sources and the
search's use of it: docs/system.md "Hardware limits"."""

from __future__ import annotations

import math

from .._validate import bad, number, table


def _rate_key(rate: float) -> str:
    """The TOML key of a rate: 800.0 → "800", 12.5 → "12.5" (round-trips through float)."""
    return f"{rate:.15g}"


def per_rate_table(key: str, value, rates) -> dict[str, float]:
    """The validated table ``value`` ({rate Hz: threshold}, keys numbers or their strings) for
    the candidate ``rates``: every key one of them, every threshold finite and ≥ 0 (0: any star
    with signal, as ``snr_min``). Returns {rate key: threshold} in the order of ``rates``."""
    t = table(key, value, "a table {frame rate in Hz: SNR threshold}")
    allowed = ", ".join(_rate_key(r) for r in rates)
    out = {}
    for k, v in t.items():
        try:
            rate = float(k)
        except (TypeError, ValueError):
            raise bad(key, k, f"keys are candidate frame rates in Hz (lowfs.frame_rates_hz: {allowed})") from None
        if not (math.isfinite(rate) and rate in rates):
            raise bad(key, k, f"keys are candidate frame rates in Hz (lowfs.frame_rates_hz: {allowed})")
        if _rate_key(rate) in out:
            raise bad(key, k, f"one threshold per rate; {_rate_key(rate)} Hz is given twice")
        out[_rate_key(rate)] = number(f"{key}.{k}", v, lo=0.0)
    return {_rate_key(r): out[_rate_key(r)] for r in rates if _rate_key(r) in out}


def thresholds(snr_min: float, per_rate: dict[str, float] | None, rates) -> list[float] | None:
    """The threshold at each of ``rates`` (the core's ``snr_min_per_rate``), or None without a
    table (the core then applies ``snr_min`` at every rate: the same numbers bit for bit)."""
    if not per_rate:
        return None
    return [float(per_rate.get(_rate_key(r), snr_min)) for r in rates]
