"""The hardware limits of the low-order sensor's pick-off arms (``[pickoff]``): how many natural
stars it can track at once, the shape of the technical field they patrol (a disk, or an annulus
with an inner radius) and how close two arms can come. The asterism search honours them
(core ``search::SearchConfig``: asterisms beyond them are not evaluated), the coverage run takes
its defaults from them and :func:`skycov.evaluate_asterism` refuses an asterism that breaks them.
Sources and assumptions: docs/system.md "Hardware limits"."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import bad, number, table, whole

#: the core search enumerates asterisms of up to 4 stars (search.rs SearchConfig::check)
MAX_NGS = 4


@dataclass
class Pickoff:
    """``max_ngs``: the most stars tracked at once — HARMONI's LOWFS "tracks two objects"
    (Dohlen, SPIE profile abstract; data/elt_harmoni_parameters.csv), so 2.
    ``field_inner_radius_arcsec``: the inner radius of the patrolled annulus (0: a disk); the
    outer radius is the system's ``field_radius_arcsec``.
    ``min_separation_arcsec``: two arms cannot patrol closer than this; no public HARMONI value
    was found — ASSUMPTION 5″ (a pick-off head of ≈ 18 mm at the 3.604 mm/″ plate scale),
    its effect measured in docs/validation.md "Residual floor and hardware limits".
    ``snr_threshold_per_rate``: optional {frame rate Hz: SNR threshold}, documented for a sensor
    whose usability threshold depends on the rate; the kernel applies one threshold
    (``lowfs.snr_min``), so a table must give every candidate rate the same value (checked by
    :meth:`check_system`)."""

    max_ngs: int = 2
    field_inner_radius_arcsec: float = 0.0
    min_separation_arcsec: float = 5.0
    snr_threshold_per_rate: dict | None = None

    def validate(self, prefix: str = "pickoff") -> None:
        self.max_ngs = whole(f"{prefix}.max_ngs", self.max_ngs, lo=1, hi=MAX_NGS,
                             what=f"the number of pick-off arms, 1 to {MAX_NGS} (the search's largest asterism)")
        self.field_inner_radius_arcsec = number(f"{prefix}.field_inner_radius_arcsec", self.field_inner_radius_arcsec,
                                                lo=0.0, unit="arcsec")
        self.min_separation_arcsec = number(f"{prefix}.min_separation_arcsec", self.min_separation_arcsec, lo=0.0,
                                            unit="arcsec")
        if self.snr_threshold_per_rate is not None:
            t = table(f"{prefix}.snr_threshold_per_rate", self.snr_threshold_per_rate,
                      "a table {frame rate in Hz: SNR threshold}")
            out = {}
            for k, v in t.items():
                try:
                    rate = float(k)
                except (TypeError, ValueError):
                    raise bad(f"{prefix}.snr_threshold_per_rate", k, "keys are frame rates in Hz") from None
                if not (math.isfinite(rate) and rate > 0):
                    raise bad(f"{prefix}.snr_threshold_per_rate", k, "keys are frame rates in Hz, > 0")
                out[f"{rate:g}"] = number(f"{prefix}.snr_threshold_per_rate.{k}", v, lo=0.0)
            self.snr_threshold_per_rate = out

    def check_system(self, field_radius_arcsec: float, frame_rates_hz, snr_min: float) -> None:
        """Rules across [pickoff] and the rest: the inner radius below the field's, and a
        per-rate SNR table the single-threshold kernel can honour."""
        if self.field_inner_radius_arcsec >= field_radius_arcsec:
            raise bad("pickoff.field_inner_radius_arcsec", self.field_inner_radius_arcsec,
                      f"below the technical field's radius field_radius_arcsec = {field_radius_arcsec:g} arcsec")
        if self.snr_threshold_per_rate:
            t = self.snr_threshold_per_rate
            for r in frame_rates_hz:
                key = f"{float(r):g}"
                if key not in t:
                    raise bad("pickoff.snr_threshold_per_rate", sorted(t),
                              f"a threshold for every candidate rate lowfs.frame_rates_hz; {key} Hz is missing")
            values = {t[f"{float(r):g}"] for r in frame_rates_hz}
            if len(values) > 1 or not math.isclose(values.pop(), snr_min, rel_tol=1e-12):
                raise bad("pickoff.snr_threshold_per_rate", t,
                          f"one threshold for every rate, equal to lowfs.snr_min = {snr_min:g} (the kernel "
                          "applies one SNR threshold; a per-rate threshold is not modelled yet)")

    @property
    def min_separation_rad(self) -> float:
        return self.min_separation_arcsec / (180.0 * 3600.0 / math.pi)

    @classmethod
    def none(cls) -> Pickoff:
        """No hardware limit beyond the search's own (up to 4 stars, any separation, a disk)."""
        return cls(max_ngs=MAX_NGS, field_inner_radius_arcsec=0.0, min_separation_arcsec=0.0)
