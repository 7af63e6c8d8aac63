"""The common types every log reader returns: :class:`FlightLog` and its parts.

Frames and units follow docs/conventions.md: body FRD, NED, quaternions scalar-first ``q_nb``
(body -> NED), angles in radians, gyro rad/s, accelerometer m/s^2 (specific force: at rest
``[0, 0, -g]`` in body), magnetic field in microtesla, positions in degrees and metres. Every
time is seconds on the autopilot's boot clock (ArduPilot ``TimeUS``, MAVLink ``time_boot_ms`` /
``time_usec``, PX4 ``timestamp``); :class:`TimeMapping` takes it to UTC POSIX seconds.
All arrays are ``float64`` (counts and flags ``int64``) and read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Attitude", "FlightLog", "GpsTrack", "Identity", "ImuInstance", "LogEvent", "MagInstance",
    "TimeMapping",
]

FORMATS = ("dataflash", "tlog", "ulog")


def _frozen(a, dtype=np.float64) -> NDArray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def _median_rate(t: NDArray) -> float:
    """Median sample rate (Hz) of increasing times ``t``; 0 with fewer than two samples."""
    if t.size < 2:
        return 0.0
    dt = np.median(np.diff(t))
    return float(1.0 / dt) if dt > 0 else 0.0


@dataclass(frozen=True)
class ImuInstance:
    """One IMU: gyro and accelerometer in body FRD with their own times (strictly increasing).

    ``t``/``gyro`` (N, 3) rad/s; ``t_accel``/``accel`` (M, 3) m/s^2. For most sources both come
    in one message and ``t_accel`` equals ``t``; PX4's per-sensor topics have their own.
    ``name`` is how polnav calls it (``"IMU[1]"``, ``"SCALED_IMU2"``, ``"sensor_combined"``),
    ``index`` the autopilot's instance number, ``source`` the message(s) it came from.
    """

    name: str
    index: int
    source: str
    t: NDArray[np.float64]
    gyro: NDArray[np.float64]
    t_accel: NDArray[np.float64]
    accel: NDArray[np.float64]

    def __post_init__(self) -> None:
        for k in ("t", "gyro", "t_accel", "accel"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))

    @property
    def rate_hz(self) -> float:
        """Median gyro rate (Hz)."""
        return _median_rate(self.t)

    @property
    def mean_rate_hz(self) -> float:
        """Samples per second over the whole span (lower than the median rate when the
        logger dropped samples)."""
        span = float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0
        return (self.t.size - 1) / span if span > 0 else 0.0

    @property
    def accel_rate_hz(self) -> float:
        """Median accelerometer rate (Hz)."""
        return _median_rate(self.t_accel)

    @property
    def samples(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class MagInstance:
    """One magnetometer: ``field_ut`` (N, 3), body FRD, microtesla, at ``t``; ``logged_units``
    says what the log stored (``"mGauss"``, ``"gauss"``) before conversion."""

    name: str
    index: int
    source: str
    t: NDArray[np.float64]
    field_ut: NDArray[np.float64]
    logged_units: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _frozen(self.t))
        object.__setattr__(self, "field_ut", _frozen(self.field_ut))


@dataclass(frozen=True)
class Attitude:
    """The autopilot's attitude: ``q_nb`` (N, 4, unit, scalar first, ``w >= 0``) and ZYX Euler
    ``roll``, ``pitch``, ``yaw`` (rad; yaw in [-pi, pi)). ``logged`` says which of the two the
    log carried (``"euler"``, ``"quaternion"`` or ``"both"`` when the message has both); the
    other is derived exactly."""

    source: str
    t: NDArray[np.float64]
    q_nb: NDArray[np.float64]
    roll: NDArray[np.float64]
    pitch: NDArray[np.float64]
    yaw: NDArray[np.float64]
    logged: str

    def __post_init__(self) -> None:
        for k in ("t", "q_nb", "roll", "pitch", "yaw"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))

    @property
    def rate_hz(self) -> float:
        return _median_rate(self.t)


@dataclass(frozen=True)
class GpsTrack:
    """GPS fixes: boot time ``t``, ``utc`` (POSIX seconds, NaN where the receiver gave no time),
    ``lat_deg``, ``lon_deg``, ``alt_m`` (above mean sea level; NaN where there is no fix),
    ``fix_type`` (0-1 none, 2 2D, 3 3D, 4+ DGPS/RTK). ``leap_seconds`` is the
    GPS - UTC offset subtracted (None when the log's time was UTC already), ``time_source``
    says where UTC came from."""

    source: str
    t: NDArray[np.float64]
    utc: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]
    fix_type: NDArray[np.int64]
    leap_seconds: int | None
    time_source: str

    def __post_init__(self) -> None:
        for k in ("t", "utc", "lat_deg", "lon_deg", "alt_m"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))
        object.__setattr__(self, "fix_type", _frozen(self.fix_type, np.int64))

    @property
    def has_fix(self) -> bool:
        return bool(np.any(self.fix_type >= 2) and np.any(np.isfinite(self.lat_deg)))


@dataclass(frozen=True)
class TimeMapping:
    """Boot clock -> UTC: ``utc = t + offset_s + drift * (t - t_ref_s)``.

    Fitted on ``samples`` pairs from ``source``; ``residual_s`` is the RMS of the pairs about
    the fit and ``max_residual_s`` the worst (GPS messages are logged some tens of ms after the
    fix they carry, so expect that much)."""

    source: str
    offset_s: float
    drift: float
    t_ref_s: float
    samples: int
    residual_s: float
    max_residual_s: float

    def to_utc(self, t) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=np.float64)
        return t + self.offset_s + self.drift * (t - self.t_ref_s)

    def to_boot(self, utc) -> NDArray[np.float64]:
        utc = np.asarray(utc, dtype=np.float64)
        return (utc - self.offset_s + self.drift * self.t_ref_s) / (1.0 + self.drift)


@dataclass(frozen=True)
class LogEvent:
    """A text message or a mode change at boot time ``t`` (seconds). ``severity`` is the
    MAVLink / syslog level (0 emergency .. 7 debug) where the log gives one."""

    t: float
    text: str
    severity: int | None = None


@dataclass(frozen=True)
class Identity:
    """Who wrote the log, as far as it says: ``autopilot`` (``"ArduPilot"``, ``"PX4"``, ...),
    ``vehicle`` (``"ArduPlane"``, ``"fixed wing"``...), ``firmware`` (version text), ``board``;
    ``details`` holds the raw fields (HEARTBEAT type/autopilot, ULog info keys, VER fields)."""

    autopilot: str | None = None
    vehicle: str | None = None
    firmware: str | None = None
    board: str | None = None
    details: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))

    def describe(self) -> str:
        parts = [p for p in (self.autopilot, self.vehicle, self.firmware, self.board) if p]
        return " / ".join(parts) if parts else "unknown"


@dataclass(frozen=True)
class FlightLog:
    """Everything polnav takes from one flight log.

    ``imu`` lists every IMU instance; ``primary_imu`` indexes the one the autopilot's estimator
    used (``primary_reason`` says how that is known), None when the log has no IMU.
    ``attitude`` is the autopilot's own estimate (``attitudes`` every attitude source, the
    primary first). ``gps`` is None when the log has no GPS; ``time_mapping`` is None when
    nothing in the log gives UTC. ``notes`` lists, in words, everything dropped or assumed.
    """

    path: str
    format: str
    identity: Identity
    imu: tuple[ImuInstance, ...]
    primary_imu: int | None
    primary_reason: str
    attitudes: tuple[Attitude, ...]
    mag: tuple[MagInstance, ...]
    gps: GpsTrack | None
    time_mapping: TimeMapping | None
    messages: tuple[LogEvent, ...]
    modes: tuple[LogEvent, ...]
    params: Mapping[str, float]
    notes: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def primary(self) -> ImuInstance | None:
        return None if self.primary_imu is None else self.imu[self.primary_imu]

    @property
    def imu_rate_hz(self) -> float:
        """Median gyro rate of the primary IMU (Hz); 0 without IMU."""
        p = self.primary
        return 0.0 if p is None else p.rate_hz

    @property
    def attitude(self) -> Attitude | None:
        return self.attitudes[0] if self.attitudes else None

    @property
    def has_gps(self) -> bool:
        return self.gps is not None and self.gps.has_fix

    @property
    def t_start(self) -> float:
        return self._span()[0]

    @property
    def t_end(self) -> float:
        return self._span()[1]

    @property
    def duration_s(self) -> float:
        a, b = self._span()
        return max(0.0, b - a)

    def _span(self) -> tuple[float, float]:
        """First and last time of the IMU and attitude samples (the flight as replay sees it);
        of any stream when there are neither."""
        main = [s.t for s in self.imu] + [a.t for a in self.attitudes]
        if not any(x.size for x in main):
            main = [m.t for m in self.mag] + ([self.gps.t] if self.gps is not None else [])
        main = [x for x in main if x.size]
        if not main:
            return (float("nan"), float("nan"))
        return (float(min(x[0] for x in main)), float(max(x[-1] for x in main)))

    def summary(self) -> str:
        """A few lines a person can read."""
        p = self.primary
        lines = [
            f"{self.path}: {self.format}, {self.identity.describe()}, "
            f"{self.duration_s:.1f} s",
            "IMU: " + (", ".join(f"{s.name} {s.rate_hz:.1f} Hz ({s.samples})" for s in self.imu)
                       or "none")
            + (f"; primary {p.name} ({self.primary_reason})" if p is not None else ""),
            "attitude: " + (", ".join(f"{a.source} {a.rate_hz:.1f} Hz" for a in self.attitudes)
                            or "none"),
            "GPS: " + ("none" if not self.has_gps else
                       f"{self.gps.source}, {self.gps.t.size} fixes, UTC from "
                       f"{self.gps.time_source}"),
        ]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)
