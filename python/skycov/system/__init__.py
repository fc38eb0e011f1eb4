"""The system description (seed §2–5) in four rooms: :mod:`.sections` (the validated
dataclasses of each TOML section), :mod:`.schema` (:class:`System`), :mod:`.toml_io` (reading
and writing TOML), :mod:`.physics` (star flux, NGS spot, background, aliasing, disturbance)
and :mod:`.prepared` (:class:`PreparedSystem`, the Rust kernel's preparation in one core call);
:mod:`.table_cache` shares the Fourier spot and science tables between systems of equal inputs
(:func:`clear_table_cache` empties it)."""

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
from .table_cache import clear as clear_table_cache
from .table_cache import info as table_cache_info

__all__ = ["CENTROIDERS", "CONTROLLERS", "PARANAL_SKY_MAG", "RECONSTRUCTORS", "HighOrderLoopConfig", "LoopConfig",
           "LowOrderWFS", "NgsSpot", "Pickoff", "Prepared", "PreparedSystem", "Reconstruction", "ScienceConfig",
           "System", "clear_table_cache", "table_cache_info", "virtual_dm_layer"]
