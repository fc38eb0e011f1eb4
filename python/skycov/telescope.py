"""The telescope pupil: outer diameter and linear central obstruction."""

from __future__ import annotations

from . import _core
from ._validate import scalar


class Telescope:
    """Telescope pupil: outer diameter (m) and linear central-obstruction ratio."""

    def __init__(self, diameter_m: float = 39.0, obstruction: float = 0.28):
        self._core = _core.Telescope(scalar("diameter_m", diameter_m), scalar("obstruction", obstruction))

    @classmethod
    def elt(cls) -> Telescope:
        """ELT: D = 39 m, obstruction 0.28 (data/elt_harmoni_parameters.csv: ESO public pages, TIPTOP)."""
        return cls(39.0, 0.28)

    @property
    def diameter_m(self) -> float:
        return self._core.diameter_m

    @property
    def obstruction(self) -> float:
        return self._core.obstruction

    def __reduce__(self):
        return (Telescope, (self.diameter_m, self.obstruction))

    def __repr__(self) -> str:
        return f"Telescope(diameter_m={self.diameter_m}, obstruction={self.obstruction})"
