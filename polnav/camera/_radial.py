"""Radial-polynomial helpers of the OpenCV lens models: evaluation, the fold where a
distortion polynomial stops increasing, and its vectorized inverse."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["MAX_ITER", "cap_theta", "first_fold", "horner", "invert_increasing"]

#: Iteration cap of the Newton solvers of the lens models.
MAX_ITER = 100


def cap_theta(limit: float, max_theta_rad: float | None, hi: float) -> float:
    """The valid off-axis angle: ``limit``, capped by a given ``max_theta_rad`` in (0, hi]."""
    if max_theta_rad is None:
        return float(limit)
    m = float(max_theta_rad)
    if not (np.isfinite(m) and 0 < m <= hi):
        raise PolnavError(f"max_theta_rad must be an angle in (0, {hi:.6g}] radians, got {max_theta_rad!r}")
    return float(min(limit, m))


def horner(t: NDArray, c: NDArray) -> NDArray:
    """``c[0] + c[1] t + c[2] t^2 + ...``."""
    out = np.full_like(np.asarray(t, dtype=np.float64), c[-1])
    for ck in c[-2::-1]:
        out = out * t + ck
    return out


def first_fold(deriv: Callable[[NDArray], NDArray], hi: float) -> float:
    """Smallest ``x`` in ``(0, hi]`` where ``deriv(x) <= 0`` (``deriv(0) = 1 > 0``), else ``hi``."""
    x = np.linspace(0.0, hi, 20001)
    g = deriv(x)
    bad = np.flatnonzero(~(g > 0))
    if bad.size == 0:
        return float(hi)
    lo, up = float(x[bad[0] - 1]), float(x[bad[0]])
    for _ in range(200):  # bisection to the last representable float
        mid = 0.5 * (lo + up)
        if mid <= lo or mid >= up:
            break
        if deriv(np.array(mid)) > 0:
            lo = mid
        else:
            up = mid
    return lo


def invert_increasing(f: Callable[[NDArray], NDArray], df: Callable[[NDArray], NDArray], y: NDArray, x_max: float, y_max: float, table: NDArray | None = None) -> NDArray:
    """Solve ``f(x) = y`` for ``x`` in ``[0, x_max]``, ``f`` increasing there with ``f(0) = 0``
    and ``f(x_max) = y_max``: vectorized Newton, bisection whenever a step leaves the bracket;
    each pass works only on the points not yet converged. NaN for ``y`` outside ``[0, y_max]``
    (or non-finite) and where the residual did not reach ~1e-12. ``table``: increasing
    abscissae from 0 to ``x_max`` for the starting guess (default: 4097 evenly spaced)."""
    y = np.asarray(y, dtype=np.float64)
    valid = (y >= 0) & (y <= y_max)
    yy = np.where(valid, y, 0.0)
    # Start from a dense table of f (f is increasing, so the table inverts by interpolation).
    xt = np.linspace(0.0, x_max, 4097) if table is None else table
    x = np.interp(yy, f(xt), xt)
    idx = np.arange(yy.size)
    xa, ya = x.copy(), yy.copy()
    lo, hi = np.zeros_like(ya), np.full_like(ya, x_max)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(MAX_ITER):
            r = f(xa) - ya
            lo = np.where(r <= 0, xa, lo)
            hi = np.where(r >= 0, xa, hi)
            xn = xa - r / df(xa)
            xn = np.where((xn >= lo) & (xn <= hi), xn, 0.5 * (lo + hi))
            done = (np.abs(xn - xa) <= 4e-16 * (1.0 + xa)) | (r == 0)
            x[idx] = xn
            keep = ~done
            if not keep.any():
                break
            idx, xa, ya, lo, hi = idx[keep], xn[keep], ya[keep], lo[keep], hi[keep]
        valid &= np.abs(f(x) - yy) <= 1e-12 * (1.0 + yy)
    return np.where(valid, x, np.nan)
