"""Array helpers shared by the camera models: shape and number checks, read-only views, row
blocks."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError

__all__ = ["chunked", "last_axis", "readonly"]


def last_axis(a: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """``a`` as float64 with ``n`` components on its last axis; PolnavError naming ``name``."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != n:
        raise PolnavError(f"{name} must have shape (..., {n}), got {a.shape}")
    return a


def readonly(a: NDArray) -> NDArray:
    """``a`` itself, made read-only."""
    a.flags.writeable = False
    return a


def chunked(fn: Callable[[NDArray], NDArray], a: NDArray, n_out: int, chunk: int = 1 << 15) -> NDArray:
    """``fn`` on row blocks of ``a`` (cache-sized blocks run several times faster in numpy)."""
    if a.shape[0] <= chunk:
        return fn(a)
    out = np.empty((a.shape[0], n_out))
    for i in range(0, a.shape[0], chunk):
        out[i : i + chunk] = fn(a[i : i + chunk])
    return out
