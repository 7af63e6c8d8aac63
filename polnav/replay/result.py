"""What one log's replay gave: :class:`ReplayResult`, its time series and its one-line record.

Times are seconds on the log's boot clock; angles in degrees in the series (ZYX roll, pitch,
yaw; yaw from north toward east); ``sigma_deg`` is the filter's 1-sigma of the same angles,
``W P_att W^T`` with ``W`` the body-rate-to-Euler-rate matrix (a body error ``dtheta`` moves the
ZYX angles by ``W dtheta``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from polnav.io.logs.model import LogEvent

__all__ = ["ReplayImage", "ReplayResult", "ReplaySeries"]


@dataclass(frozen=True)
class ReplaySeries:
    """polnav beside the autopilot on the filter's recorded times ``t`` (N,).

    ``q_nb`` (N, 4), ``euler_deg`` (N, 3) and ``sigma_deg`` (N, 3): polnav's attitude and its
    1-sigma; ``gyro_bias_rad_s`` (N, 3); ``autopilot_euler_deg`` (N, 3) and ``autopilot_q_nb``
    (N, 4): the log's attitude interpolated to ``t`` (slerp; NaN outside its span);
    ``P`` (N, 6, 6): the filter's covariance of ``[dtheta (rad, body), dbias (rad/s)]``;
    ``diff_deg`` (N, 3): polnav minus autopilot, wrapped to (-180, 180]; ``turning`` (N,): the
    autopilot's yaw rate above the turn threshold; ``scored`` (N,): the rows the statistics use
    (after the filter's start and settling)."""

    t: NDArray[np.float64]
    q_nb: NDArray[np.float64]
    euler_deg: NDArray[np.float64]
    sigma_deg: NDArray[np.float64]
    gyro_bias_rad_s: NDArray[np.float64]
    P: NDArray[np.float64]
    autopilot_q_nb: NDArray[np.float64]
    autopilot_euler_deg: NDArray[np.float64]
    diff_deg: NDArray[np.float64]
    turning: NDArray[np.bool_]
    scored: NDArray[np.bool_]


@dataclass(frozen=True)
class ReplayImage:
    """One exposure's polarization pattern as the compass saw it (downsampled for display):
    ``aop_rad`` and ``dop`` (H, W) float32 in the image frame, NaN where invalid, the estimated
    sun in the camera frame (``sun_camera``) and its pixel ``sun_uv`` in these (H, W) images
    (None without a fix, or for ``sun_uv`` when the sun is outside the image)."""

    t: float
    aop_rad: NDArray[np.float32]
    dop: NDArray[np.float32]
    sun_camera: NDArray[np.float64] | None
    sun_uv: NDArray[np.float64] | None = None


@dataclass
class ReplayResult:
    """One log's replay. ``valid`` False means it was refused, ``reason`` says why (the rest is
    then what was known before the refusal). ``record()`` is the JSON line of ``--json``."""

    log: str
    format: str | None
    valid: bool
    reason: str | None = None
    vehicle: str | None = None
    duration_s: float | None = None
    imu: str | None = None
    imu_reason: str | None = None
    imu_rate_hz: float | None = None
    imu_samples: int | None = None
    observation_mode: str | None = None
    camera_rate_hz: float | None = None
    observations: int = 0
    accepted: int = 0
    rejected: int = 0
    time_source: str | None = None
    place: dict[str, float] | None = None
    vs_autopilot: dict[str, float | None] = field(default_factory=dict)
    magnetometer: dict[str, Any] | None = None
    filter: dict[str, Any] = field(default_factory=dict)
    wall_s: float | None = None
    realtime_factor: float | None = None
    notes: list[str] = field(default_factory=list)
    #: the time series (None when refused)
    series: ReplaySeries | None = None
    #: the filter's innovations: ``t``, ``kind``, ``innov`` (n, 3), ``innov_var`` (n, 3),
    #: ``test_ratio``, ``accepted``
    innovations: dict[str, NDArray] | None = None
    #: the magnetometer's tilt-compensated true heading: ``t``, ``heading_deg``
    mag_heading: dict[str, NDArray] | None = None
    #: sun observations: ``t``, ``sun_body`` (m, 3), ``sun_ned`` (m, 3)
    sun: dict[str, NDArray] | None = None
    #: the compass' patterns (render and frames modes, when kept)
    images: list[ReplayImage] = field(default_factory=list)
    #: the log's messages and mode changes, by time
    events: list[LogEvent] = field(default_factory=list)

    def record(self) -> dict[str, Any]:
        """The per-log summary: ``log``, ``format``, ``valid``, ``reason``, ``vehicle``,
        ``duration_s``, ``imu`` (the primary IMU's name) and ``imu_reason`` (why it is the one the
        autopilot used), ``imu_rate_hz``, ``imu_samples``, ``observation_mode``,
        ``camera_rate_hz``, ``observations``, ``accepted``, ``rejected``, ``time_source``,
        ``place``, ``vs_autopilot``, ``magnetometer``, ``filter``, ``wall_s``,
        ``realtime_factor``, ``notes``."""
        keys = ("log", "format", "valid", "reason", "vehicle", "duration_s", "imu", "imu_reason", "imu_rate_hz", "imu_samples",
                "observation_mode", "camera_rate_hz", "observations", "accepted", "rejected", "time_source",
                "place", "vs_autopilot", "magnetometer", "filter", "wall_s", "realtime_factor", "notes")
        return {k: _plain(getattr(self, k)) for k in keys}


def _plain(x: Any) -> Any:
    """numpy scalars and arrays as Python numbers and lists (JSON-ready)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x
