"""What the autopilot reports, on the companion's clock: its IMU as pipeline samples, and its
attitude, position and time for the frame sources and the ephemeris.

Units (MAVLink common.xml): ``HIGHRES_IMU`` (PX4) is SI; ``RAW_IMU`` and ``SCALED_IMU`` from
ArduPilot are in milli-g and milli-rad/s (ArduPilot's ``GCS_MAVLINK::send_raw_imu`` and
``send_scaled_imu`` scale both the same way), in the body FRD frame, level and at rest
``z = -1000`` mG. Times on the autopilot's boot clock go through the link's
:class:`~polnav.mavlink.clock.TimeSync`; UTC is the autopilot's ``SYSTEM_TIME`` (its GPS time)
once it has given one, else the companion's wall clock. :class:`Telemetry` is shared between the link's
loop (which writes) and the frame and compass threads (which read), under a lock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from polnav.compass.exposure import Ephemeris
from polnav.errors import PolnavError
from polnav.filter.attitude import MAX_RATE_RAD_S
from polnav.geometry import STANDARD_GRAVITY_M_S2, quat_from_euler_zyx
from polnav.mavlink.clock import TimeSync
from polnav.pipeline import ImuSample

__all__ = ["IMU_MESSAGES", "Telemetry", "imu_sample"]

#: the IMU messages, by preference: a stream of the first one seen is followed
IMU_MESSAGES = ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU")
_MILLI_G = STANDARD_GRAVITY_M_S2 / 1000.0
#: an attitude this far (s) from the time asked for is too old to render along
ATTITUDE_MAX_AGE_S = 0.2


def imu_sample(msg: Any, t: float) -> ImuSample | None:
    """An IMU message as a pipeline sample at companion time ``t`` (s), or None when its rate is
    beyond what a gyro measures."""
    kind = msg.get_type()
    gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=np.float64)
    acc = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=np.float64)
    if kind != "HIGHRES_IMU":
        gyro *= 1e-3
        acc *= _MILLI_G
    if not np.all(np.abs(gyro) < MAX_RATE_RAD_S):
        return None
    return ImuSample(t, gyro, acc)


def boot_time_s(msg: Any) -> float:
    """The message's time on the autopilot's boot clock (s)."""
    return msg.time_usec * 1e-6 if hasattr(msg, "time_usec") else msg.time_boot_ms * 1e-3


class Telemetry:
    """The autopilot's latest reports (module docstring); :meth:`update` takes each message."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._attitude: deque[tuple[float, NDArray[np.float64]]] = deque(maxlen=1)
        self._position: tuple[float, float, float] | None = None
        self._utc_minus_companion: float | None = None
        self.imu_kind: str | None = None
        #: IMU messages of another kind than the one followed, and unusable ones
        self.counts = {"imu_other_kind": 0, "imu_unusable": 0}

    def reset(self) -> None:
        """Forget the clock-dependent reports (after a reboot or a lost link)."""
        with self._lock:
            self._attitude.clear()
            self.imu_kind = None

    def update(self, msg: Any, sync: TimeSync) -> ImuSample | None:
        """Take one of the link's data messages; an IMU message comes back as a sample on the
        companion clock (None before a time sync, or for another IMU stream than the one followed)."""
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            pos = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            if (msg.lat, msg.lon) != (0, 0) and abs(pos[0]) <= 90 and abs(pos[1]) <= 180:
                self._position = pos
            return None
        if kind == "GPS_RAW_INT":
            if msg.fix_type >= 3 and self._position is None:
                self._position = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            return None
        t = sync.to_companion(boot_time_s(msg))
        if t is None:
            return None
        if kind == "SYSTEM_TIME":
            if msg.time_unix_usec > 0:
                self._utc_minus_companion = msg.time_unix_usec * 1e-6 - t
            return None
        if kind == "ATTITUDE":
            with self._lock:
                self._attitude.append((t, np.array(quat_from_euler_zyx(msg.roll, msg.pitch, msg.yaw))))
            return None
        if kind not in IMU_MESSAGES:
            return None
        if self.imu_kind is None:
            self.imu_kind = kind
        if kind != self.imu_kind:
            self.counts["imu_other_kind"] += 1
            return None
        s = imu_sample(msg, t)
        if s is None:
            self.counts["imu_unusable"] += 1
        return s

    # -- readers (any thread) --------------------------------------------------------------------
    def attitude(self, now: float) -> tuple[float, NDArray[np.float64]] | None:
        """The autopilot's latest reported attitude: its time (companion s) and ``q_nb``, or None
        when it is older than :data:`ATTITUDE_MAX_AGE_S` at ``now``."""
        with self._lock:
            if not self._attitude:
                return None
            tk, q = self._attitude[-1]
        return (tk, q) if abs(now - tk) <= ATTITUDE_MAX_AGE_S else None

    def position(self) -> tuple[float, float, float] | None:
        """Latitude, longitude (deg) and altitude (m) last reported, or None."""
        return self._position

    def utc(self, t: float) -> float:
        """UTC (POSIX s) at companion time ``t``: by the autopilot's GPS time once it has given
        one (kept through reboots: it maps UTC to the companion's clock), else the wall clock."""
        d = self._utc_minus_companion
        return d + t if d is not None else time.time() - (time.monotonic() - t)

    def ephemeris(self, t: float) -> Ephemeris | None:
        """The sun at companion time ``t`` over the reported position, or None without one."""
        pos = self.position()
        if pos is None:
            return None
        try:
            return Ephemeris.at(self.utc(t), *pos)
        except PolnavError:
            return None
