"""Argument checks shared by every layer: each returns the value in its checked form or raises
:class:`~polnav.errors.PolnavError` naming the argument and what it takes. (The filter's per-step
path has its own allocation-free 3-vector check, :mod:`polnav.filter.checks`.)"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError

__all__ = ["array", "covariance", "number", "seed", "vector"]


def number(value: Any, name: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False) -> float:
    """``value`` as a finite float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PolnavError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:
        raise PolnavError(f"{name} must be finite, got a number too large for a float") from None
    if not math.isfinite(v):
        raise PolnavError(f"{name} must be finite, got {value!r}")
    if v < lo or v > hi or (lo_open and v == lo):
        raise PolnavError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {value!r}")
    return v


def seed(value: Any, name: str = "seed") -> int:
    """``value`` as an integer >= 0 (a random seed)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
        raise PolnavError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def array(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float64 array (any shape); numbers only: not ragged, no objects, no overflow."""
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise PolnavError(f"{name} must be an array of numbers, got {x!r}"[:200]) from None


def vector(v: ArrayLike, n: int, name: str, *, unit: bool = False) -> NDArray[np.float64]:
    """``v`` as ``n`` finite floats; with ``unit``, non-zero and normalized."""
    a = np.atleast_1d(array(v, name))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise PolnavError(f"{name} must be {n} finite numbers, got {a.tolist()}")
    if unit:
        scale = float(np.abs(a).max()) if a.size else 0.0
        if scale == 0.0:
            raise PolnavError(f"{name} must be a non-zero vector")
        a = a / scale  # first into [-1, 1]: the norm of a vector of 1e308s would overflow
        a = a / float(np.linalg.norm(a))
    return a


def covariance(c: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """``c`` as a finite, symmetric (symmetrized) positive semi-definite ``n x n`` matrix."""
    a = np.atleast_2d(array(c, name))
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise PolnavError(f"{name} must be a finite {n}x{n} matrix, got shape {a.shape}")
    a = 0.5 * (a + a.T)
    if np.linalg.eigvalsh(a)[0] < -1e-12 * max(1.0, float(np.abs(a).max())):
        raise PolnavError(f"{name} must be positive semi-definite")
    return a
