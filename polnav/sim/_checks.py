"""Argument checks of the simulator: each raises :class:`~polnav.errors.PolnavError` naming the
argument and the range it takes."""

from __future__ import annotations

from typing import Any

import numpy as np

from polnav.errors import PolnavError

__all__ = ["check_seed", "number"]


def number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """``value`` as a float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PolnavError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
        raise PolnavError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {value!r}")
    return v


def check_seed(seed: Any) -> int:
    """``seed`` as an integer >= 0."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PolnavError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)
