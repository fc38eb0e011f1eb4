"""The system description (seed §2–5) in four rooms: :mod:`.sections` (the validated
dataclasses of each TOML section), :mod:`.schema` (:class:`System`), :mod:`.toml_io` (reading
and writing TOML), :mod:`.physics` (star flux, NGS spot, background, aliasing, disturbance)
and :mod:`.prepared` (:class:`PreparedSystem`, the Rust kernel's preparation in one core call)."""

from .pickoff import Pickoff
from .prepared import Prepared, PreparedSystem, virtual_dm_layer
from .schema import System
from .science import ScienceConfig
from .sections import (
    CENTROIDERS,
    CONTROLLERS,
    PARANAL_SKY_MAG,
    RECONSTRUCTORS,
    HighOrderLoopConfig,
    LoopConfig,
    LowOrderWFS,
    NgsSpot,
    Reconstruction,
)

__all__ = ["CENTROIDERS", "CONTROLLERS", "PARANAL_SKY_MAG", "RECONSTRUCTORS", "HighOrderLoopConfig", "LoopConfig",
           "LowOrderWFS", "NgsSpot", "Pickoff", "Prepared", "PreparedSystem", "Reconstruction", "ScienceConfig",
           "System", "virtual_dm_layer"]
