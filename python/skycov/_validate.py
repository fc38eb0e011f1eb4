"""Validation of user input, one rule in one place: every Python module of skycov checks numbers,
ranges, integers, lists and sections with these helpers, and every error has the one form
``invalid <key> = <value>: <what is allowed>`` (a ValueError; the CLI prints it on one line).

Numeric domains of the physics are checked again by the core; the keys, file formats and units
are Python's to name.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np


def bad(key: str, value, allowed: str) -> ValueError:
    """The ValueError naming the key, the value given and what is allowed."""
    if isinstance(value, np.generic):  # show 1.5, not np.float64(1.5)
        value = value.item()
    return ValueError(f"invalid {key} = {value!r}: {allowed}")


def number(key: str, value, *, lo=None, hi=None, lo_open=False, hi_open=False, integer=False, unit: str = ""):
    """A finite number (a bool is not one), optionally in [lo, hi] (open ends with ``lo_open`` /
    ``hi_open``) and whole (returned as int); ``unit`` is named in the message."""
    u = f" {unit}" if unit else ""
    if isinstance(value, bool):
        raise bad(key, value, "a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise bad(key, value, f"a number{u}") from None
    if not math.isfinite(v):
        raise bad(key, value, f"a finite number{u}")
    if integer and not v.is_integer():
        raise bad(key, value, "a whole number")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise bad(key, value, f"must be {'>' if lo_open else '≥'} {lo}{u}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise bad(key, value, f"must be {'<' if hi_open else '≤'} {hi}{u}")
    return int(v) if integer else v


def whole(key: str, value, *, lo=None, hi=None, what: str | None = None) -> int:
    """A whole number given as an integer (or an integral float), exactly: no truncation of 2.5,
    no bool, no string, no rounding of large integers through a float. ``what`` (naming the
    allowed range itself) replaces "a whole number ≥ lo / ≤ hi" in the message."""
    ranged = what
    if what is None:
        what = "a whole number"
        ranged = what + (f" ≥ {lo}" if lo is not None else "") + (f" ≤ {hi}" if hi is not None else "")
        ranged = ranged.replace(f"≥ {lo} ≤ {hi}", f"{lo} … {hi}")
    if isinstance(value, bool | np.bool_ | str | bytes) or value is None:
        raise bad(key, value, what)
    if isinstance(value, int | np.integer):
        v = int(value)
    else:
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise bad(key, value, what) from None
        if not (math.isfinite(f) and f.is_integer()):
            raise bad(key, value, what)
        v = int(f)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise bad(key, value, ranged)
    return v


#: seeds are 64-bit keys of the field hash (skycov.starfield.uniforms)
SEED_MAX = 2**64 - 1


def seed(key: str, value) -> int:
    """A random seed: a whole number 0 … 2⁶⁴ − 1. Negative seeds are refused rather than
    wrapped (−1 would otherwise alias 2⁶⁴ − 1)."""
    return whole(key, value, lo=0, hi=SEED_MAX, what="a whole number 0 … 2**64 − 1 (a negative seed is refused, "
                 "not wrapped)")


def positive(key: str, value, unit: str = "") -> float:
    """A finite number > 0."""
    return number(key, value, lo=0.0, lo_open=True, unit=unit)


def scalar(key: str, value) -> float:
    """Any float, ±inf and NaN included (the core checks the domain): only "is it a number"."""
    if isinstance(value, bool):
        raise bad(key, value, "expected a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"invalid {key} = {value!r}: expected a number") from None


def floats(key: str, values) -> list[float]:
    """A flat list of floats from a sequence of numbers (the core checks the domain)."""
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"invalid {key}: expected a sequence of numbers ({exc})") from None
    return arr.tolist()


def number_list(key: str, values) -> list[float]:
    """A list (or tuple, or a single number) of finite numbers, strings refused by name."""
    seq = values if isinstance(values, list | tuple | np.ndarray) else [values]
    out = []
    for i, v in enumerate(seq):
        if isinstance(v, bool | str) or v is None:
            raise bad(f"{key}[{i}]", v, "a number")
        out.append(number(f"{key}[{i}]", v))
    return out


def pair(key: str, value, allowed: str) -> tuple[float, float]:
    """Exactly two finite numbers."""
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__") or len(value) != 2:
        raise bad(key, value, allowed)
    return number(f"{key}[0]", value[0]), number(f"{key}[1]", value[1])


def frequencies(key: str, f_hz, *, allow_zero: bool = False) -> np.ndarray:
    """A non-empty contiguous float array of finite frequencies > 0 Hz (≥ 0 with ``allow_zero``)."""
    f = np.ascontiguousarray(np.ravel(f_hz), dtype=float)
    low = f < 0 if allow_zero else f <= 0
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(low):
        raise ValueError(f"invalid {key}: frequencies must be finite and {'≥' if allow_zero else '>'} 0 Hz")
    return f


def table(key: str, value, what: str = "a table of keys") -> dict:
    """A TOML section/inline table (dict)."""
    if not isinstance(value, dict):
        raise bad(key, value, f"{what} (a [section] or {{ … }} table), not a {type(value).__name__}")
    return value


def table_list(key: str, value, what: str) -> list[dict]:
    """A list of tables (TOML ``[[key]]`` or ``key = [{…}, …]``)."""
    if not isinstance(value, list | tuple):
        raise bad(key, value, f"a list of tables {what}, not a {type(value).__name__}")
    for i, v in enumerate(value):
        if not isinstance(v, dict):
            raise bad(f"{key}[{i}]", v, f"a table {what}")
    return list(value)


def boolean(key: str, value) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise bad(key, value, "true or false")
    return bool(value)


def indices(key: str, values, n: int) -> list[int]:
    """Row indices into a table of ``n`` rows: whole numbers 0 … n − 1 (1.5 is refused, not
    truncated)."""
    if isinstance(values, str | bytes | dict) or not hasattr(values, "__iter__"):
        raise bad(key, values, "a list of star row indices")
    out = []
    for i, v in enumerate(values):
        out.append(whole(f"{key}[{i}]", v, lo=0, hi=max(n - 1, 0),
                         what=f"a star row index (whole number 0 … {n - 1})"))
    return out


def noll_modes(modes) -> list[int]:
    """Noll indices: whole numbers ≥ 1, at least one."""
    out = []
    for j in modes:
        if isinstance(j, bool) or not float(j).is_integer():
            raise ValueError(f"invalid modes entry {j!r}: Noll indices are integers ≥ 1")
        j = int(j)
        if j < 1:
            raise ValueError(f"invalid modes entry {j}: Noll indices start at 1 (piston)")
        out.append(j)
    if not out:
        raise ValueError("invalid modes = []: at least one Noll index is needed")
    return out


def directory(key: str, path) -> Path:
    """The directory an option or argument ``key`` writes into, created if missing; a file there,
    or a place that cannot be written, is refused naming the key (checked before any computation)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise bad(key, str(path), "an existing file; give a directory (it is created if missing)")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise bad(key, str(path), f"cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise bad(key, str(path), "a directory you cannot write into")
    return p
