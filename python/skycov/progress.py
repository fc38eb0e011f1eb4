"""The one-line progress bar of the long runs on stderr (``skycov coverage``, ``sweep``,
``sensitivity``, ``jitter-table``; no tqdm dependency):
``[####------] 12/80 cells  40 s  eta 60 s  <label>``, or with ``rate`` the throughput
(``2,000/s``) in place of the elapsed time."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, enabled: bool, unit: str = "cells", *, rate: bool = False):
        self.total, self.done, self.unit, self.rate = total, 0, unit, rate
        self.enabled, self.t0 = enabled and total > 0, time.perf_counter()

    def update(self, label: str = "", n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        frac = self.done / self.total
        el = time.perf_counter() - self.t0
        eta = el / frac * (1 - frac) if frac > 0 else 0.0
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        pace = f"{self.done / max(el, 1e-9):,.0f}/s" if self.rate else f"{el:,.0f} s"
        sys.stderr.write(f"\r  [{bar}] {self.done:,}/{self.total:,} {self.unit}  {pace}  eta {eta:,.0f} s  "
                         f"{label:<40.40}")
        sys.stderr.flush()
        if self.done >= self.total:
            sys.stderr.write("\n")
