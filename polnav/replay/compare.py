"""polnav against the autopilot on one log: the attitude difference over time, its RMS and
maximum over the whole flight and during turns, and polnav's own sigma beside it.

The autopilot is not the truth: a difference is both estimators' errors. The statistics use the
rows after the filter's start plus :data:`SETTLE_S` (the heading needs a few observations and
the gyro bias a few seconds), where the autopilot has an attitude.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from polnav.geometry import euler_zyx_from_quat, euler_zyx_rate_matrix, wrap_angle_deg
from polnav.replay.context import AutopilotAttitude
from polnav.replay.result import ReplaySeries

__all__ = ["SETTLE_S", "TURN_RATE_DEG_S", "euler_sigma_deg", "series_vs_autopilot", "statistics"]

#: Rows scored from this long (s) after the filter's start (or half a shorter flight).
SETTLE_S = 10.0
#: A turn: the autopilot's yaw rate, averaged over :data:`_TURN_WINDOW_S`, above this (deg/s).
TURN_RATE_DEG_S = 10.0
_TURN_WINDOW_S = 1.0


def euler_sigma_deg(euler_rad: NDArray, P: NDArray) -> NDArray[np.float64]:
    """1-sigma (deg) of ZYX roll, pitch, yaw for body attitude errors of covariance ``P[:, :3, :3]``:
    ``sqrt(diag(W P W^T))``, ``W`` :func:`polnav.geometry.euler_zyx_rate_matrix`."""
    W = euler_zyx_rate_matrix(euler_rad[:, 0], euler_rad[:, 1])
    C = np.einsum("nij,njk,nlk->nil", W, P[:, :3, :3], W)
    return np.rad2deg(np.sqrt(np.clip(np.diagonal(C, axis1=1, axis2=2), 0.0, None)))


def _turning(t: NDArray, yaw_deg: NDArray) -> NDArray[np.bool_]:
    ok = np.isfinite(yaw_deg)
    out = np.zeros(t.size, bool)
    if ok.sum() < 3:
        return out
    tt, y = t[ok], np.rad2deg(np.unwrap(np.deg2rad(yaw_deg[ok])))
    # the mean rate over a window: the yaw change across it over its length
    lo = np.interp(tt - _TURN_WINDOW_S / 2, tt, y)
    hi = np.interp(tt + _TURN_WINDOW_S / 2, tt, y)
    span = np.minimum(tt + _TURN_WINDOW_S / 2, tt[-1]) - np.maximum(tt - _TURN_WINDOW_S / 2, tt[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(span > 0, (hi - lo) / span, 0.0)
    out[ok] = np.abs(rate) > TURN_RATE_DEG_S
    return out


def series_vs_autopilot(t: NDArray, q_nb: NDArray, P: NDArray, gyro_bias: NDArray, autopilot: AutopilotAttitude,
                        t_filter_start: float | None) -> ReplaySeries:
    """The filter's recorded rows beside the autopilot's attitude at the same times."""
    euler = np.column_stack(euler_zyx_from_quat(q_nb)) if len(t) else np.zeros((0, 3))
    sigma = euler_sigma_deg(euler, P) if len(t) else np.zeros((0, 3))
    q_ap = autopilot.q_nb(t) if len(t) else np.zeros((0, 4))
    e_ap = np.rad2deg(autopilot.euler_rad(t)) if len(t) else np.zeros((0, 3))
    diff = wrap_angle_deg(np.rad2deg(euler) - e_ap)
    scored = np.isfinite(diff).all(axis=1)
    if t_filter_start is not None and len(t):
        settle = min(SETTLE_S, 0.5 * (t[-1] - t_filter_start))
        scored &= t >= t_filter_start + settle
    else:
        scored[:] = False
    return ReplaySeries(t=t, q_nb=q_nb, euler_deg=np.rad2deg(euler), sigma_deg=sigma, gyro_bias_rad_s=gyro_bias,
                        P=P[:, :6, :6], autopilot_q_nb=q_ap, autopilot_euler_deg=e_ap, diff_deg=diff,
                        turning=_turning(t, e_ap[:, 2]) if len(t) else np.zeros(0, bool), scored=scored)


def _rms(x: NDArray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def _max(x: NDArray) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def statistics(s: ReplaySeries) -> dict[str, float | None]:
    """``heading|roll|pitch_rms_deg`` and ``_max_deg`` over the scored rows, the same RMS
    ``_turns`` during turns, ``turn_fraction``, polnav's median ``heading_sigma_deg``, the
    fraction of scored rows whose heading difference is within polnav's 2 sigma
    (``heading_within_2sigma``; the autopilot's own error makes it an underestimate), and the
    ``scored_s`` seconds."""
    m = s.scored
    d = s.diff_deg[m]
    turn = s.turning[m]
    names = ("roll", "pitch", "heading")
    out: dict[str, float | None] = {}
    for i, n in enumerate(names):
        out[f"{n}_rms_deg"] = _rms(d[:, i])
        out[f"{n}_max_deg"] = _max(d[:, i])
    for i, n in enumerate(names):
        out[f"{n}_rms_turns_deg"] = _rms(d[turn, i])
    out["turn_fraction"] = float(turn.mean()) if turn.size else None
    out["heading_sigma_deg"] = float(np.median(s.sigma_deg[m, 2])) if m.any() else None
    out["heading_within_2sigma"] = float(np.mean(np.abs(d[:, 2]) <= 2 * s.sigma_deg[m, 2])) if m.any() else None
    dt = np.diff(s.t, append=s.t[-1]) if s.t.size else s.t
    out["scored_s"] = float(dt[m].sum()) if m.any() else 0.0
    return out
