"""The hardware limits of the low-order sensor's pick-off arms (``[pickoff]``): how many natural
stars it can track at once, the shape of the technical field they patrol (a disk, or an annulus
with an inner radius) and how close two arms can come. The asterism search honours them
(core ``search::SearchConfig``: asterisms beyond them are not evaluated), the coverage run takes
its defaults from them and :func:`skycov.evaluate_asterism` refuses an asterism that breaks them.
Sources and assumptions: docs/system.md "Hardware limits"."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import bad, number, whole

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
    ``snr_threshold_per_rate``: moved to ``lowfs.snr_min_per_rate`` (the threshold is the
    sensor's, beside ``lowfs.snr_min``); kept here only to name the new key when given."""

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
            raise bad(f"{prefix}.snr_threshold_per_rate", self.snr_threshold_per_rate,
                      "moved to lowfs.snr_min_per_rate, the sensor's {frame rate Hz: SNR threshold} table "
                      "beside lowfs.snr_min (rates it does not list keep snr_min)")

    def check_system(self, field_radius_arcsec: float) -> None:
        """Rules across [pickoff] and the rest: the inner radius below the field's."""
        if self.field_inner_radius_arcsec >= field_radius_arcsec:
            raise bad("pickoff.field_inner_radius_arcsec", self.field_inner_radius_arcsec,
                      f"below the technical field's radius field_radius_arcsec = {field_radius_arcsec:g} arcsec")

    @property
    def min_separation_rad(self) -> float:
        return self.min_separation_arcsec / (180.0 * 3600.0 / math.pi)

    @classmethod
    def none(cls) -> Pickoff:
        """No hardware limit beyond the search's own (up to 4 stars, any separation, a disk)."""
        return cls(max_ngs=MAX_NGS, field_inner_radius_arcsec=0.0, min_separation_arcsec=0.0)
