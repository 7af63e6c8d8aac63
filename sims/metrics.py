"""Attitude error metrics of the benchmarks.

BROAD's (Laidig et al., Data 6(7), 2021), computed exactly as BROAD's
``example_code/broad_utils.py`` does: the error quaternion in the world frame
``q_diff = q_est (x) inv(q_true)``, total error ``2 acos|w|``, heading error ``2 atan|z/w|``,
inclination error ``2 acos sqrt(w^2 + z^2)``, RMSE over the ``movement`` samples with
``nanmean`` (samples with NaN truth drop out). The split is about the world z axis; polnav's NED
world (:mod:`sims.broad_io` maps BROAD's z-up world by ``diag(1,-1,-1)``) has its vertical on z
as well, and the map changes the error quaternion to ``[w, x, -y, -z]``, so the three figures
are the same number in either frame.

Also the attitude error vector of the NEES and :func:`on_grid`, a filter history taken at the
truth's samples. Quaternions are scalar-first Hamilton ``[w, x, y, z]`` (docs/conventions.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from sims.quaternion import conjugate, from_rotvec, multiply, normalize, to_rotvec

__all__ = ["attitude_error_vector", "broad_error_angles", "broad_errors", "check_quats", "error_quat_earth",
           "on_grid", "remove_mean_heading_offset"]


def check_quats(q: ArrayLike, name: str) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        raise PolnavError(f"{name} must be quaternions of shape (n, 4), got {q.shape}")
    return q


def error_quat_earth(q_est: ArrayLike, q_true: ArrayLike) -> NDArray[np.float64]:
    """BROAD's error quaternion in the world frame: ``q_est (x) inv(q_true)``, both normalised
    first and the result normalised (BROAD ``calculateErrorQuatEarth``), shape ``(n, 4)``."""
    q_est, q_true = check_quats(q_est, "q_est"), check_quats(q_true, "q_true")
    if q_est.shape != q_true.shape:
        raise PolnavError(f"q_est {q_est.shape} and q_true {q_true.shape} differ in length")
    with np.errstate(invalid="ignore", divide="ignore"):
        return normalize(multiply(normalize(q_est), conjugate(normalize(q_true))))


def broad_error_angles(q_est: ArrayLike, q_true: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Per-sample ``(total, heading, inclination)`` errors in radians, BROAD's definitions:
    ``2 acos|w|``, ``2 atan|z/w|``, ``2 acos sqrt(w^2 + z^2)`` of :func:`error_quat_earth`.
    The heading/inclination split is about the world z axis (vertical in BROAD's z-up world and
    in NED alike). NaN where either quaternion is NaN."""
    d = error_quat_earth(q_est, q_true)
    w, z = d[:, 0], d[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        total = 2 * np.arccos(np.clip(np.abs(w), 0.0, 1.0))
        heading = 2 * np.arctan(np.abs(z / w))
        incl = 2 * np.arccos(np.clip(np.sqrt(w**2 + z**2), 0.0, 1.0))
    nan = ~np.isfinite(d).all(axis=1)
    for a in (total, heading, incl):
        a[nan] = np.nan
    return total, heading, incl


def _movement_mask(movement: ArrayLike | None, n: int) -> NDArray[np.bool_]:
    if movement is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(movement)
    if m.shape != (n,):
        raise PolnavError(f"movement must be a mask of shape ({n},), got {m.shape}")
    return m.astype(bool)


def remove_mean_heading_offset(q_est: ArrayLike, q_true: ArrayLike,
                               movement: ArrayLike | None = None) -> tuple[NDArray[np.float64], float]:
    """For estimators whose heading is unobservable (6D): rotate ``q_est`` about the world z axis
    by minus the circular mean of the signed heading error ``2 atan2(z, w)`` of
    :func:`error_quat_earth` over the ``movement`` samples with finite truth. Returns the
    corrected quaternions and the offset removed (rad). Inclination errors are unchanged."""
    d = error_quat_earth(q_est, q_true)
    m = _movement_mask(movement, len(d)) & np.isfinite(d).all(axis=1)
    if not m.any():
        raise PolnavError("no movement sample with a finite truth to estimate the heading offset from")
    delta = 2 * np.arctan2(d[m, 3], d[m, 0])  # signed heading error (d has w >= 0)
    offset = float(np.arctan2(np.mean(np.sin(delta)), np.mean(np.cos(delta))))
    with np.errstate(invalid="ignore", divide="ignore"):
        return multiply(from_rotvec([0.0, 0.0, -offset]), normalize(q_est)), offset


def broad_errors(q_est: ArrayLike, q_true: ArrayLike, movement: ArrayLike | None = None) -> dict[str, float]:
    """BROAD's RMSE figures in degrees over the ``movement`` samples (all if None):
    ``{"total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"}``. As in BROAD's
    ``calculateRMSE``, the mean is a ``nanmean``: samples with NaN truth (or a NaN estimate) drop
    out. Works the same in BROAD's z-up frame and in NED."""
    q_est, q_true = check_quats(q_est, "q_est"), check_quats(q_true, "q_true")
    m = _movement_mask(movement, len(q_true))
    total, heading, incl = broad_error_angles(q_est, q_true)
    if not np.isfinite(total[m]).any():
        raise PolnavError("no movement sample with finite estimate and truth: the RMSE is undefined")

    def rmse(e: NDArray) -> float:
        return float(np.rad2deg(np.sqrt(np.nanmean(e[m] ** 2))))

    return {"total_rmse_deg": rmse(total), "heading_rmse_deg": rmse(heading), "inclination_rmse_deg": rmse(incl)}


def on_grid(t_src: NDArray, values: NDArray, t: NDArray) -> NDArray:
    """Values recorded at ``t_src`` (a :class:`~polnav.filter.FilterHistory` column: a row per IMU
    sample once the filter is initialized) taken at the samples ``t`` (the last record at or
    before each; NaN before the first record)."""
    if len(t_src) == 0:
        return np.full((len(t),) + np.shape(values)[1:], np.nan)
    if len(t_src) == len(t) and np.allclose(t_src, t):
        return values
    i = np.searchsorted(t_src, t + 1e-9, side="right") - 1
    out = values[np.clip(i, 0, None)].astype(np.float64, copy=True)
    out[i < 0] = np.nan
    return out


def attitude_error_vector(q_est: NDArray, q_true: NDArray, frame: str) -> NDArray:
    """Rotation vector of the attitude error: ``body``: ``q_est = q_true (x) Exp(e)``;
    ``world``: ``q_est = Exp(e) (x) q_true``. Shape ``(n, 3)``, radians."""
    d = multiply(conjugate(q_true), q_est) if frame == "body" else multiply(q_est, conjugate(q_true))
    return to_rotvec(normalize(d))

