"""The prepared tables shared by systems with the same inputs (issue #13): a process-wide cache of
the Fourier NGS spot table (:func:`skycov.system.fourier_spot.tabulate`: the HO residual PSDs over
the field, the sub-aperture images and the physical window response: 9.1 CPU-s for HARMONI at load
≈ 5, the PSDs 0.8 of it) and of the science tables (:func:`skycov.system.science.tabulate`, ≈ 0.5
CPU-s a direction).

Every :meth:`skycov.System.with_` copy is a new system; without this cache each recomputed both
tables even when the change (a read noise, a controller, the pick-off arms...) leaves their inputs
alone. A table is keyed on exactly what its computation reads, as a value (a canonical tuple of
the inputs, floats by their exact ``float.hex``), never on an object's identity, so two equal
systems share a table and any change of an input is a new entry:

- both tables: the ``[ho]`` loop as :class:`skycov.fourier.HighOrderLoop` receives it
  (:meth:`skycov.System.high_order_loop_kwargs`: the DM pitch included), the PSD grid
  (``ho.psd_n``, ``ho.psd_dk_per_m``), the whole atmosphere (layer heights, renormalised weights,
  wind speeds and directions, r0, L0, zenith angle; not its name) and the telescope (diameter,
  obstruction);
- the spot table also: its off-axis distances (from ``field_radius_arcsec``), the low-order
  sensor's ``n_subapertures`` and sensed bands, the resolved noise model
  (:func:`skycov.system.physics.noise_model`) and, for "physical", the window response's inputs:
  ``pixel_scale_mas``, ``window_px``, ``centroider`` and the response's frames, seed, crop and
  calibration screens (the values :func:`~skycov.system.fourier_spot.window_response` uses);
- a science table also: its direction and ``[science]`` (bands, spaxel).

Nothing else enters those functions (read noise, QE, throughput, sky, delay, SNR thresholds, the
loop, the reconstruction, the pick-off, ``ho.n_subapertures``, ``fill_threshold``, the system's
name: tests/test_table_cache.py checks that each listed input misses and the others hit). A new
input read by either ``tabulate`` must be added to its key here.

Bounded LRU: :data:`MAX_SPOT_TABLES` spot tables (a list of ≤ 100 rows of floats: ≤ 0.1 MB each)
and :data:`MAX_SCIENCE_TABLES` science tables (the n² PSD, 2 MB at n = 512, and 4 jitter grids of
64² per band: ≈ 2.4 MB each for two bands, ≤ 20 MB in all). A caller never receives the cached
object: the spot rows are copied on every hand-out, the science tables' arrays are frozen
(read-only) and their containers copied, so no system can alter another's table. Thread-safe:
one lock over the entries; a table being computed is computed once, the other threads wait for
it (Dask's threaded workers, a user's threads). :func:`clear` empties it (also
``skycov.system.clear_table_cache()``); :func:`info` counts hits and misses."""

from __future__ import annotations

import copy
import threading
from collections import OrderedDict

import numpy as np

__all__ = ["MAX_SCIENCE_TABLES", "MAX_SPOT_TABLES", "clear", "info", "science_key", "science_table", "spot_key",
           "spot_table"]

#: the spot tables kept (≤ 0.1 MB each, ≤ 6.4 MB in all): a HARMONI table costs ≈ 35 CPU-s since
#: the response's floor target (docs/performance.md), and a sweep prepares 20 systems, `skycov
#: sensitivity` 31, the test suite more — an eviction would pay it again
MAX_SPOT_TABLES = 64
#: the science tables kept (≈ 2.4 MB each at psd_n = 512, two bands)
MAX_SCIENCE_TABLES = 8


def _canon(v):
    """A hashable value of ``v`` that two equal inputs share: floats by their exact hex form
    (−0.0 and 0.0 apart, NaN equal to itself), sequences and arrays as tuples, dicts sorted."""
    if v is None or isinstance(v, bool | str):
        return v
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return float(v).hex()
    if isinstance(v, dict):
        return tuple(sorted((str(k), _canon(x)) for k, x in v.items()))
    if isinstance(v, np.ndarray):
        return tuple(_canon(x) for x in v.tolist())
    if isinstance(v, list | tuple):
        return tuple(_canon(x) for x in v)
    raise TypeError(f"table_cache: no canonical form for {type(v).__name__}")


def _psd_inputs(system) -> tuple:
    """What the residual PSDs of skycov.fourier read: the loop, the grid, atmosphere, telescope."""
    a, t = system.atmosphere, system.telescope
    atmosphere = {"heights_m": a.heights_m, "weights": a.weights, "wind_speed_mps": a.wind_speed_mps,
                  "wind_dir_deg": a.wind_dir_deg, "r0_m": a.r0_m, "L0_m": a.L0_m, "zenith_deg": a.zenith_deg}
    return (("ho", _canon(system.high_order_loop_kwargs())), ("grid", _canon(system.psd_grid())),
            ("atmosphere", _canon(atmosphere)), ("telescope", _canon((t.diameter_m, t.obstruction))))


def spot_key(system) -> tuple:
    """The Fourier spot table's key: every input of :func:`skycov.system.fourier_spot.tabulate`."""
    from . import fourier_spot
    from .physics import noise_model

    w = system.lowfs
    model = noise_model(system)
    key = ["spot", *_psd_inputs(system),
           ("distances", _canon(fourier_spot.distances_arcsec(system.field_radius_arcsec))),
           ("n_subapertures", _canon(w.n_subapertures)), ("bands", _canon(w.sensed_bands)), ("noise_model", model)]
    if model == "physical":
        response = {**(fourier_spot.window_response.__kwdefaults__ or {}), "seed": fourier_spot.RESPONSE_SEED}
        key += [("pixel_scale_mas", _canon(w.pixel_scale_mas)), ("window_px", _canon(w.window_px)),
                ("centroider", _canon(w.centroider)), ("response", _canon(response))]
    return tuple(key)


def science_key(system, direction) -> tuple:
    """A science table's key: every input of :func:`skycov.system.science.tabulate`."""
    c = system.science
    return ("science", *_psd_inputs(system), ("direction", _canon(tuple(float(v) for v in direction))),
            ("bands", _canon(c.bands)), ("spaxel_mas", _canon(c.spaxel_mas)))


class _Lru:
    """A bounded LRU of computed tables; a key being computed is computed by one thread."""

    def __init__(self, size: int):
        self.size = size
        self.entries: OrderedDict = OrderedDict()
        self.pending: dict = {}
        self.hits = 0
        self.misses = 0

    def get(self, key, compute):
        """(value, hit): the entry of ``key``, or ``compute()`` stored under it."""
        while True:
            with _LOCK:
                if key in self.entries:
                    self.entries.move_to_end(key)
                    self.hits += 1
                    return self.entries[key], True
                event = self.pending.get(key)
                if event is None:
                    event = self.pending[key] = threading.Event()
                    break
            event.wait()  # another thread computes it; then it is an entry (or it failed: retry)
        try:
            value = compute()
            with _LOCK:
                self.misses += 1
                self.entries[key] = value
                while len(self.entries) > self.size:
                    self.entries.popitem(last=False)
            return value, False
        finally:
            with _LOCK:
                del self.pending[key]
            event.set()


_LOCK = threading.Lock()
_SPOT = _Lru(MAX_SPOT_TABLES)
_SCIENCE = _Lru(MAX_SCIENCE_TABLES)


def spot_table(system) -> list[dict]:
    """The Fourier spot rows of ``system`` (a fresh list of fresh dicts: the caller's own)."""
    from . import fourier_spot

    rows, _ = _SPOT.get(spot_key(system), lambda: tuple(dict(r) for r in fourier_spot.tabulate(system)))
    return [dict(r) for r in rows]  # rows of floats and strings: a shallow copy is a copy


def _freeze(tables):
    """The science tables with every array read-only (shared between systems)."""
    for a in (tables.psd, *(a for t in tables.values() for a in (t.strehl_table, t.energy_table, t._u, *t._inv2))):
        a.flags.writeable = False
    return tables


def _hand_out(tables):
    """A caller's science tables: new containers around the frozen arrays (the jitter nodes are
    skycov.psf.JITTER_NODES_MAS, which every table shares anyway)."""
    out = type(tables)({band: copy.copy(t) for band, t in tables.items()})
    out.psd, out.dk = tables.psd, tables.dk
    return out


def science_table(system, direction):
    """The science tables of ``system`` in ``direction`` (arcsec)."""
    from . import science

    tables, hit = _SCIENCE.get(science_key(system, direction), lambda: _freeze(science.tabulate(system, direction)))
    if hit and tuple(direction) == (0.0, 0.0):
        system._on_axis_psd = None  # a spot table's on-axis PSD left for this table: not needed
    return _hand_out(tables)


def clear() -> None:
    """Forget every shared table (and the counts): the next preparation computes them again."""
    with _LOCK:
        for c in (_SPOT, _SCIENCE):
            c.entries.clear()
            c.hits = c.misses = 0


def info() -> dict:
    """{"spot"/"science": {"hits", "misses", "entries", "max_entries"}} since the last :func:`clear`."""
    with _LOCK:
        return {name: {"hits": c.hits, "misses": c.misses, "entries": len(c.entries), "max_entries": c.size}
                for name, c in (("spot", _SPOT), ("science", _SCIENCE))}
