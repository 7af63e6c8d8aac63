"""A simulated flight's truth and IMU samples, and its attitude between samples.

Frames and conventions (docs/conventions.md): NED world, FRD body, ``R_nb`` body to NED, ZYX
Euler ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``, quaternions scalar-first Hamilton ``[w, x, y, z]``
(``q_nb``). Times ``t`` are seconds on the IMU clock from the flight's start; the flight's
absolute start is ``Flight.start_time_s`` (POSIX, UTC), used for the ephemeris.

**Body rate.** ``omega_body[k]`` (and ``gyro_meas[k]``) is the rate over the interval
``(t[k - 1], t[k]]`` that ends at its timestamp: the constant body rate that carries
``q_nb[k - 1]`` exactly to ``q_nb[k]``, ``R_nb[k] = R_nb[k - 1] expm([omega_body[k] dt]x)`` (the
sample's delta angle over ``dt`` divided by ``dt``, as delta-angle IMUs stamp their samples and
as :meth:`polnav.filter.AttitudeFilter.predict` holds a sample over ``(t_previous, t]``).
``t[0] = 0`` and ``omega_body[0]`` covers ``(-dt, 0]``. Integrating
``q[k + 1] = q[k] (x) exp(omega_body[k + 1] dt)`` reproduces the attitude to rounding, and
:meth:`Flight.q_at` interpolates between samples ``k`` and ``k + 1`` at the constant rate
``omega_body[k + 1]``. This rate is the instantaneous one at the interval's midpoint to
``O(dt^2)``; the specific force ``f_body[k]`` is the instantaneous one at ``t[k]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2
from polnav.imu import ImuDatasheet
from polnav.sun import solar_position

__all__ = ["DEFAULT_ALT_M", "DEFAULT_LAT_DEG", "DEFAULT_LON_DEG", "DEFAULT_START", "Flight", "Segment"]

#: Default place and start: Le Creusot (the thesis' site), a July morning (sun ~54 deg high),
#: the ``polnav demo`` flight's.
DEFAULT_START = "2012-07-03T09:30:00Z"
DEFAULT_LAT_DEG = 46.8
DEFAULT_LON_DEG = 4.42
DEFAULT_ALT_M = 300.0


@dataclass(frozen=True)
class Segment:
    """One leg of the flight plan: ``kind`` (straight, turn, climb, descent, climbing_turn,
    descending_turn), its start and end (s), and the commanded roll and pitch it settles to
    (deg)."""

    kind: str
    t_start: float
    t_end: float
    roll_deg: float
    pitch_deg: float


@dataclass(frozen=True, eq=False)
class Flight:
    """A simulated flight: truth and IMU samples at ``imu_rate_hz``, ``n`` samples.

    Truth: ``t`` (n,) s from the start; ``q_nb`` (n, 4) scalar-first body->NED; ``roll``,
    ``pitch``, ``yaw`` (n,) rad (ZYX, yaw unwrapped, continuous); ``omega_body`` (n, 3) rad/s
    (the delta-angle rate over ``(t[k-1], t[k]]``, stamped at the end of its interval as a PX4 /
    ArduPilot delta-angle IMU does; ``omega_body[0]`` covers ``(-dt, 0]``; see the module
    docstring); ``gyro_meas`` follows the same convention; ``f_body`` (n, 3)
    m/s^2 the rigid-body specific force ``R_nb^T (a_ned - g_ned)`` at ``t[k]``;
    ``vibration_body`` (n, 3) m/s^2 the airframe vibration the accelerometer also feels;
    ``vel_ned``, ``pos_ned``, ``acc_ned`` (n, 3) (position from the start point, m).
    IMU: ``gyro_meas`` (n, 3) rad/s, ``acc_meas`` (n, 3) m/s^2, their true biases
    ``gyro_bias_true``, ``acc_bias_true`` (n, 3), and the gyro's sensitivity error
    ``gyro_sensitivity_true`` (3, 3): ``omega_meas = (I + S) omega + bias + noise``.
    """

    t: NDArray[np.float64]
    q_nb: NDArray[np.float64]
    roll: NDArray[np.float64]
    pitch: NDArray[np.float64]
    yaw: NDArray[np.float64]
    omega_body: NDArray[np.float64]
    f_body: NDArray[np.float64]
    vibration_body: NDArray[np.float64]
    vel_ned: NDArray[np.float64]
    pos_ned: NDArray[np.float64]
    acc_ned: NDArray[np.float64]
    gyro_meas: NDArray[np.float64]
    acc_meas: NDArray[np.float64]
    gyro_bias_true: NDArray[np.float64]
    acc_bias_true: NDArray[np.float64]
    gyro_sensitivity_true: NDArray[np.float64]
    imu: ImuDatasheet
    imu_rate_hz: float
    speed_m_s: float
    start_time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    seed: int
    segments: tuple[Segment, ...] = field(default=())

    @property
    def n(self) -> int:
        """Number of IMU samples."""
        return len(self.t)

    @property
    def dt(self) -> float:
        """IMU sample interval (s)."""
        return 1.0 / self.imu_rate_hz

    @property
    def duration_s(self) -> float:
        """``n dt`` (s)."""
        return self.n * self.dt

    @property
    def R_nb(self) -> NDArray[np.float64]:
        """(n, 3, 3) body-to-NED rotation matrices."""
        return Rotation.from_quat(self.q_nb[:, [1, 2, 3, 0]]).as_matrix()

    def _rotation_at(self, t: ArrayLike) -> Rotation:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if not np.all(np.isfinite(t)) or t.min() < self.t[0] or t.max() > self.t[-1]:
            raise PolnavError(f"times must lie in the flight, [{self.t[0]}, {self.t[-1]}] s")
        # the sample at or before each time (the last interval closes at t[-1]); between samples
        # k and k + 1 the rate is omega_body[k + 1], the delta-angle rate over (t[k], t[k + 1]]
        k = np.clip(np.floor((t - self.t[0]) * self.imu_rate_hz + 1e-9).astype(np.int64), 0, self.n - 2)
        tau = t - self.t[k]
        base = Rotation.from_quat(self.q_nb[k][:, [1, 2, 3, 0]])
        return base * Rotation.from_rotvec(self.omega_body[k + 1] * tau[:, None])

    def q_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Scalar-first ``q_nb`` at times ``t`` (s, within the flight), shape ``(m, 4)``: the
        sample ``k`` at or before each time advanced at the constant rate of the interval it lies
        in, ``omega_body[k + 1]`` (exact for the model)."""
        q = self._rotation_at(t).as_quat()[:, [3, 0, 1, 2]]
        return q * np.where(q[:, :1] < 0, -1.0, 1.0)

    def R_nb_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """``R_nb`` at times ``t``, shape ``(m, 3, 3)``."""
        return self._rotation_at(t).as_matrix()

    def euler_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """ZYX ``(roll, pitch, yaw)`` at times ``t``, rad, shape ``(m, 3)``, yaw in (-pi, pi]."""
        ypr = self._rotation_at(t).as_euler("ZYX")
        return ypr[:, ::-1]

    def sun_ned_at(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Ephemeris sun (unit NED, ``(m, 3)``) and its elevation (rad, ``(m,)``) at flight
        times ``t`` (s), at the flight's place (the start point; a minute's flight moves the
        sun's direction by far less than the compass' sigma)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        pos = solar_position(self.start_time_s + t, self.lat_deg, self.lon_deg, alt_m=self.alt_m)
        return np.asarray(pos.sun_ned, float).reshape(-1, 3), np.deg2rad(np.asarray(pos.elevation_deg, float)).reshape(-1)

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures of the flight."""
        rate = np.linalg.norm(self.omega_body, axis=1)
        return {
            "duration_s": self.duration_s, "imu_rate_hz": self.imu_rate_hz, "samples": self.n,
            "speed_m_s": self.speed_m_s, "imu": self.imu.name,
            "max_bank_deg": float(np.rad2deg(np.abs(self.roll).max())),
            "max_pitch_deg": float(np.rad2deg(np.abs(self.pitch).max())),
            "max_rate_deg_s": float(np.rad2deg(rate.max())),
            "max_roll_rate_deg_s": float(np.rad2deg(np.abs(self.omega_body[:, 0]).max())),
            "heading_change_deg": float(np.rad2deg(self.yaw[-1] - self.yaw[0])),
            "climb_m": float(-(self.pos_ned[-1, 2] - self.pos_ned[0, 2])),
            "max_specific_force_g": float(np.linalg.norm(self.f_body, axis=1).max() / STANDARD_GRAVITY_M_S2),
            "vibration_rms_m_s2": float(np.sqrt(np.mean(self.vibration_body**2))),
            "segments": [f"{s.kind}({s.t_start:.1f}-{s.t_end:.1f} s, roll {s.roll_deg:+.1f}, pitch {s.pitch_deg:+.1f})"
                         for s in self.segments],
        }


