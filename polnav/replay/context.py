"""What a log must give before it is replayed, and what the replay takes from it: the IMU the
filter runs on, the boot clock's UTC and the vehicle's position, and the autopilot's attitude at
any time. Anything missing or too thin is a :class:`ReplayRefused` whose message is the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from polnav.errors import PolnavError
from polnav.geometry import euler_zyx_from_quat
from polnav.io.logs.model import Attitude, FlightLog

__all__ = ["MAX_IMU_GAP_S", "MIN_IMU_RATE_HZ", "AutopilotAttitude", "ImuStream", "ReplayRefused", "TimePlace",
           "imu_stream", "time_place"]

#: The slowest IMU the filter propagates on. From 20 Hz up a replay is as accurate and as
#: consistent as at 400 Hz; at 5 Hz the roll error triples and the sigma no longer covers the
#: heading error (sims/replay_imu_rate.py, docs/replay.md). Telemetry logs thinned to a few hertz
#: fall below it.
MIN_IMU_RATE_HZ = 20.0
#: The longest gap in the IMU stream replayed through (s); a longer one is an IMU that stopped.
MAX_IMU_GAP_S = 0.5


class ReplayRefused(PolnavError):
    """The log cannot be replayed; the message says why."""


@dataclass(frozen=True)
class ImuStream:
    """The IMU the filter runs on: ``t`` (N,) boot s, ``gyro_rad_s`` and ``acc_m_s2`` (N, 3),
    body FRD (the accelerometer interpolated to the gyro's times when it has its own)."""

    name: str
    reason: str
    t: NDArray[np.float64]
    gyro_rad_s: NDArray[np.float64]
    acc_m_s2: NDArray[np.float64]
    rate_hz: float
    max_gap_s: float


def imu_stream(log: FlightLog) -> ImuStream:
    """The primary IMU of ``log``, checked dense and continuous enough for gyro propagation
    (:data:`MIN_IMU_RATE_HZ`, :data:`MAX_IMU_GAP_S`)."""
    imu = log.primary
    if imu is None or imu.samples < 2:
        raise ReplayRefused("the log has no IMU samples: nothing to propagate the attitude with")
    rate = imu.rate_hz
    if rate < MIN_IMU_RATE_HZ:
        raise ReplayRefused(f"the IMU ({imu.name}) is logged at {rate:.1f} Hz; gyro propagation needs at least "
                            f"{MIN_IMU_RATE_HZ:g} Hz (the log was thinned: log the IMU at full rate, e.g. "
                            f"ArduPilot INS_LOG_BAT_* or a DataFlash log instead of telemetry)")
    gaps = np.diff(imu.t)
    k = int(np.argmax(gaps))
    if gaps[k] > MAX_IMU_GAP_S:
        raise ReplayRefused(f"the IMU ({imu.name}) stops for {gaps[k]:.2f} s at boot time {imu.t[k]:.3f} s "
                            f"(at most {MAX_IMU_GAP_S:g} s is replayed through)")
    if imu.t_accel.size < 2:
        raise ReplayRefused(f"the IMU ({imu.name}) has no accelerometer samples: the filter needs gravity for roll and pitch")
    if imu.t_accel.shape == imu.t.shape and np.array_equal(imu.t_accel, imu.t):
        acc = np.array(imu.accel)
    else:
        acc = np.column_stack([np.interp(imu.t, imu.t_accel, imu.accel[:, i]) for i in range(3)])
    return ImuStream(imu.name, log.primary_reason, np.array(imu.t), np.array(imu.gyro), acc, rate, float(gaps[k]))


@dataclass(frozen=True)
class TimePlace:
    """UTC and position along the log's boot clock. ``source`` says where they came from."""

    source: str
    utc_offset_s: float
    utc_drift: float
    t_ref_s: float
    t_fix: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]

    def utc(self, t: ArrayLike) -> NDArray[np.float64]:
        """POSIX seconds (UTC) at boot times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        return t + self.utc_offset_s + self.utc_drift * (t - self.t_ref_s)

    def position(self, t: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Latitude, longitude (deg) and altitude (m) at boot times ``t`` (held beyond the fixes)."""
        t = np.asarray(t, dtype=np.float64)
        if self.t_fix.size == 1:
            return (np.full(t.shape, self.lat_deg[0]), np.full(t.shape, self.lon_deg[0]),
                    np.full(t.shape, self.alt_m[0]))
        lon = np.rad2deg(np.unwrap(np.deg2rad(self.lon_deg)))
        return (np.interp(t, self.t_fix, self.lat_deg), (np.interp(t, self.t_fix, lon) + 180.0) % 360.0 - 180.0,
                np.interp(t, self.t_fix, self.alt_m))

    def describe(self, t: float) -> dict[str, float]:
        lat, lon, alt = self.position(t)
        return {"utc_start": float(self.utc(t)), "lat_deg": float(lat), "lon_deg": float(lon), "alt_m": float(alt)}


def time_place(log: FlightLog, utc_start: float | None = None, lat_deg: float | None = None,
               lon_deg: float | None = None, alt_m: float = 0.0) -> TimePlace:
    """The log's GPS time and track, or the given UTC at the log's start and place (they
    override the log's when given: all three of ``utc_start``, ``lat_deg``, ``lon_deg``)."""
    given = [x is not None for x in (utc_start, lat_deg, lon_deg)]
    if any(given) and not all(given):
        raise ReplayRefused("--time, --lat and --lon go together (the UTC at the log's start and the place)")
    if all(given):
        t0 = log.t_start
        return TimePlace("given (--time, --lat, --lon)", float(utc_start) - t0, 0.0, t0, np.array([t0]),
                         np.array([float(lat_deg)]), np.array([float(lon_deg)]), np.array([float(alt_m)]))
    gps, tm = log.gps, log.time_mapping
    if not log.has_gps:
        raise ReplayRefused("the log has no GPS fix: give the time and place with --time ISO --lat DEG --lon DEG")
    if tm is None:
        raise ReplayRefused("nothing in the log gives UTC (no GPS time): give it with --time ISO --lat DEG --lon DEG")
    ok = (gps.fix_type >= 2) & np.isfinite(gps.lat_deg) & np.isfinite(gps.lon_deg)
    alt = np.where(np.isfinite(gps.alt_m), gps.alt_m, 0.0)
    return TimePlace(f"{gps.source} position, {tm.source} time", tm.offset_s, tm.drift, tm.t_ref_s,
                     np.array(gps.t[ok]), np.array(gps.lat_deg[ok]), np.array(gps.lon_deg[ok]), np.array(alt[ok]))


class AutopilotAttitude:
    """The log's attitude at any boot time: slerp between its samples, NaN outside their span."""

    def __init__(self, att: Attitude | None) -> None:
        if att is None or att.t.size < 2:
            raise ReplayRefused("the log has no attitude of the autopilot's (ATT, ATTITUDE, vehicle_attitude) to "
                                "synthesize the camera along and to compare with")
        self.source = att.source
        self.t = np.array(att.t)
        q = np.asarray(att.q_nb)
        self._slerp = Slerp(self.t, Rotation.from_quat(q[:, [1, 2, 3, 0]]))

    def q_nb(self, t: ArrayLike) -> NDArray[np.float64]:
        """``(n, 4)`` scalar-first ``q_nb`` at ``t``, NaN rows outside the log's attitude."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.full((t.size, 4), np.nan)
        inside = (t >= self.t[0]) & (t <= self.t[-1])
        if inside.any():
            out[inside] = self._slerp(t[inside]).as_quat()[:, [3, 0, 1, 2]]
        return out

    def euler_rad(self, t: ArrayLike) -> NDArray[np.float64]:
        """``(n, 3)`` ZYX roll, pitch, yaw at ``t`` (NaN outside)."""
        q = self.q_nb(t)
        out = np.full((q.shape[0], 3), np.nan)
        ok = np.isfinite(q[:, 0])
        if ok.any():
            out[ok] = np.column_stack(euler_zyx_from_quat(q[ok]))
        return out
