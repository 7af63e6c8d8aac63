"""The filter's input checks, written for the per-step path (no numpy call when the input is
already a float64 array or a float)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["time_s", "vec3"]


def vec3(v, label: str, *, finite: bool = True) -> NDArray[np.float64]:
    """``v`` as a float64 array of shape (3,) (as given when it is one), finite unless
    ``finite=False`` (for a caller that checks a norm of it anyway); errors name ``label``."""
    if type(v) is not np.ndarray or v.dtype != np.float64:
        try:
            v = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise PolnavError(f"{label} must be a 3-vector of numbers, got {v!r}") from None
    if v.shape != (3,):
        raise PolnavError(f"{label} must be a 3-vector, got shape {v.shape}")
    if not finite:
        return v
    x, y, z = v.tolist()
    # x - x is 0.0 for a finite x and NaN for an infinite or NaN one
    if (x - x) + (y - y) + (z - z) != 0.0:
        raise PolnavError(f"{label} must be finite, got {v.tolist()}")
    return v


def time_s(t, name: str = "t") -> float:
    """``t`` as a finite float of seconds; errors name ``name``."""
    if type(t) is float:
        if t - t != 0.0:
            raise PolnavError(f"{name} must be finite, got {t}")
        return t
    try:
        t = float(t)
    except (TypeError, ValueError, OverflowError):
        raise PolnavError(f"{name} must be a number of seconds, got {t!r}") from None
    if not math.isfinite(t):
        raise PolnavError(f"{name} must be finite, got {t}")
    return t
