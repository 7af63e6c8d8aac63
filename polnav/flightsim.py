"""Simulated UAV flights for the attitude filter: truth, IMU samples and camera observations.

* :func:`simulate_flight` -- a coordinated-flight generator (straight legs, coordinated turns
  banked up to ``max_bank_deg``, climbs and descents up to ~15 deg of pitch, smooth transitions)
  with its exact truth (attitude, body rates, specific force, velocity, position) and the
  samples of an IMU (:class:`ImuSpec`, presets from MEMS datasheets) shaken by airframe
  vibration.
* :func:`sun_observations`, :func:`heading_observations`, :func:`roll_pitch_observations` --
  the fast path: camera-rate :class:`~polnav.observations.Observation` drawn from the
  observation model with the compass' sigma, optional outliers and latency.
* :func:`rendered_observations` -- the full path: each camera frame rendered at the true
  attitude and run through the compass (:func:`polnav.estimate.observe`).

Frames and conventions (CONVENTIONS.md): NED world, FRD body, ``R_nb`` body to NED, ZYX Euler
``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``, quaternions scalar-first Hamilton ``[w, x, y, z]``
(``q_nb``). Times ``t`` are seconds on the IMU clock from the flight's start; the flight's
absolute start is ``Flight.start_time_s`` (POSIX, UTC), used for the ephemeris.

**Body rate definition.** ``omega_body[k]`` (and ``gyro_meas[k]``) is the rate over the
interval ``(t[k - 1], t[k]]`` that ENDS at its timestamp: the constant body rate that carries
``q_nb[k - 1]`` exactly to ``q_nb[k]`` (``R_nb[k] = R_nb[k - 1] expm([omega_body[k] dt]x)``), the
sample's delta angle over ``dt`` divided by ``dt``. This is how delta-angle IMUs stamp their
samples (PX4 ``sensor_combined`` / ``vehicle_imu``, ArduPilot: at the end of the interval
integrated) and how the filter consumes them (:meth:`polnav.filter.attitude.AttitudeFilter.predict`
holds a sample over ``(t_previous, t]``). The time origin is the first sample: ``t[0] = 0`` and
``omega_body[0]`` covers ``(-dt, 0]`` (the trajectory is also generated at ``t = -dt`` for it).
Integrating the true rates with ``q[k + 1] = q[k] (x) exp(omega_body[k + 1] dt)`` reproduces the
attitude to rounding (1e-12 rad over a minute), and :meth:`Flight.q_at` interpolates the attitude
between samples ``k`` and ``k + 1`` at the constant rate ``omega_body[k + 1]``, consistently with
it. The delta-angle rate differs from the instantaneous rate at ``t[k]`` by about ``-dt / 2``
times the angular acceleration (it is the instantaneous rate at the interval's midpoint, to
``O(dt^2)``). The specific force ``f_body[k]`` is the instantaneous one at ``t[k]``.

**Kinematics.** The airframe flies at constant airspeed ``speed_m_s`` along its body x axis
(no angle of attack, no sideslip, no wind), so ``v_ned = V R_nb e_x`` and
``a_ned = R_nb (omega x V e_x)``. The yaw rate is the one of a coordinated turn, which makes
the lateral specific force exactly zero: from
``f_y = V omega_z - g sin(roll) cos(pitch) = 0`` and the ZYX kinematics
``omega_z = psi' cos(roll) cos(pitch) - theta' sin(roll)``,
``psi' = g tan(roll) / V + theta' tan(roll) / cos(pitch)`` (``g tan(roll) / V`` in a level turn).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.filter.imu_noise import IMU_PRESETS as IMU_NOISE
from polnav.observations import Observation, SunObservation, make_observation
from polnav.sun import solar_position
from polnav.timeconv import to_posix_seconds

__all__ = [
    "BMI088",
    "GRAVITY_M_S2",
    "G_NED",
    "ICM42688P",
    "IMU_PRESETS",
    "Flight",
    "ImuSpec",
    "SimObservations",
    "heading_observations",
    "rendered_observations",
    "roll_pitch_observations",
    "simulate_flight",
    "sun_observations",
]

#: Standard gravity (m/s^2) and its NED vector (down).
GRAVITY_M_S2 = 9.80665
G_NED = np.array([0.0, 0.0, GRAVITY_M_S2])
_DEG = np.pi / 180.0
_UG = 1e-6 * GRAVITY_M_S2  # one micro-g in m/s^2
_MG = 1e-3 * GRAVITY_M_S2

#: Default place and start: Le Creusot (the thesis' site), a July morning (sun ~54 deg high),
#: the same as the ``polnav demo`` flight.
DEFAULT_START = "2012-07-03T09:30:00Z"
DEFAULT_LAT_DEG = 46.8
DEFAULT_LON_DEG = 4.42
DEFAULT_ALT_M = 300.0

#: Default compass sun-direction sigma (deg per tangent axis). The compass bench measured a
#: median heading error of 0.006 deg on clear skies at 1224x1024 and 0.27 deg under a Berry sky
#: with 30 % cloud; 0.1 deg is a conservative middle for a filter bench, not a clear-sky best.
DEFAULT_SUN_SIGMA_DEG = 0.1
#: Default roll/pitch sigma of a horizon fix (deg): conservative, for the fast path only.
DEFAULT_ROLL_PITCH_SIGMA_DEG = 1.0


# ------------------------------------------------------------------------------------------
# IMU model

@dataclass(frozen=True)
class ImuSpec:
    """A MEMS IMU's error model, SI units (rad/s, m/s^2).

    * white noise: ``*_noise_density`` (per sqrt(Hz), the datasheet's noise spectral density),
      discretized as ``sigma = density * sqrt(rate)`` per sample (the continuous-time white
      noise whose integral is the datasheet's angle / velocity random walk);
    * turn-on bias: each axis uniform in ``[-turn_on, +turn_on]`` (the datasheet's zero-rate /
      zero-g offset tolerance), drawn once per flight;
    * bias random walk ``*_bias_rw`` (per sqrt(s)): ``b[k+1] = b[k] + rw sqrt(dt) n``.
      Datasheets do not give it; the figures are assumptions typical of the part class;
    * gyro sensitivity error: ``omega_meas = (I + S) omega + ...`` with the scale-factor errors
      ``S_ii`` uniform in ``[-gyro_scale_error, +gyro_scale_error]`` and the cross-axis terms
      ``S_ij`` (i != j) uniform in ``[-gyro_cross_axis, +gyro_cross_axis]``, drawn once per
      flight (the datasheet's sensitivity tolerance and cross-axis sensitivity);
    * ``*_range``: full scale, samples are clipped to it.
    """

    name: str
    gyro_noise_density: float      # rad/s/sqrt(Hz)
    accel_noise_density: float     # m/s^2/sqrt(Hz)
    gyro_turn_on_bias: float       # rad/s, half-range
    accel_turn_on_bias: float      # m/s^2, half-range
    gyro_bias_rw: float            # rad/s/sqrt(s)
    accel_bias_rw: float           # m/s^2/sqrt(s)
    gyro_range: float              # rad/s
    accel_range: float             # m/s^2
    gyro_scale_error: float = 0.0  # fraction, half-range per axis
    gyro_cross_axis: float = 0.0   # fraction, half-range per off-diagonal term
    source: str = ""
    #: the attitude filter's noise preset for this part (:data:`polnav.filter.imu_noise.IMU_PRESETS`)
    filter_preset: str = ""

    def __post_init__(self) -> None:
        for name in ("gyro_noise_density", "accel_noise_density", "gyro_turn_on_bias", "accel_turn_on_bias",
                     "gyro_bias_rw", "accel_bias_rw", "gyro_range", "accel_range", "gyro_scale_error",
                     "gyro_cross_axis"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v) or v < 0:
                raise PolnavError(f"ImuSpec.{name} must be a finite number >= 0, got {v!r}")
        if self.gyro_range <= 0 or self.accel_range <= 0:
            raise PolnavError("ImuSpec ranges must be > 0")
        if self.gyro_scale_error >= 0.5 or self.gyro_cross_axis >= 0.5:
            raise PolnavError("ImuSpec gyro_scale_error and gyro_cross_axis are fractions below 0.5")

    def gyro_sigma(self, rate_hz: float) -> float:
        """Per-sample gyro white-noise standard deviation at ``rate_hz`` (rad/s)."""
        return self.gyro_noise_density * float(np.sqrt(rate_hz))

    def accel_sigma(self, rate_hz: float) -> float:
        """Per-sample accelerometer white-noise standard deviation at ``rate_hz`` (m/s^2)."""
        return self.accel_noise_density * float(np.sqrt(rate_hz))

    def ideal(self) -> ImuSpec:
        """The same part with no noise, no bias and no sensitivity error (truth through the
        sensor's ranges)."""
        return replace(self, name=self.name + " (ideal)", gyro_noise_density=0.0, accel_noise_density=0.0,
                       gyro_turn_on_bias=0.0, accel_turn_on_bias=0.0, gyro_bias_rw=0.0, accel_bias_rw=0.0,
                       gyro_scale_error=0.0, gyro_cross_axis=0.0)

    def summary(self) -> str:
        return (f"{self.name}: gyro {self.gyro_noise_density / _DEG:.4f} deg/s/sqrt(Hz), turn-on bias "
                f"+-{self.gyro_turn_on_bias / _DEG:.2f} deg/s, bias RW {self.gyro_bias_rw / _DEG:.1e} deg/s/sqrt(s); "
                f"accel {self.accel_noise_density / _UG:.0f} ug/sqrt(Hz), turn-on bias "
                f"+-{self.accel_turn_on_bias / _MG:.0f} mg, bias RW {self.accel_bias_rw:.1e} m/s^2/sqrt(s); "
                f"gyro sensitivity +-{100 * self.gyro_scale_error:g} %, cross-axis +-{100 * self.gyro_cross_axis:g} %")


#: The noise densities and the gyro bias random walks are the filter's presets
#: (:data:`polnav.filter.imu_noise.IMU_PRESETS`, where their sources are), one source for both;
#: the rest of the sensor model is here.
#:
#: TDK InvenSense ICM-42688-P (datasheet DS-000347, rev 1.x, electrical characteristics):
#: gyro rate noise spectral density 0.0028 deg/s/sqrt(Hz), zero-rate output offset +-0.5 deg/s
#: (board level), full scale +-2000 deg/s; accelerometer noise spectral density 70 ug/sqrt(Hz)
#: (low-noise mode), zero-g offset +-20 mg (board level), full scale +-16 g. The accelerometer's
#: bias random walk (1e-4 m/s^2/sqrt(s)) is not in the datasheet: assumed, typical of consumer
#: MEMS over a minute. Gyro sensitivity: scale factor
#: +-0.5 %, cross-axis +-1 % (assumed: the range of the class's datasheets, before the autopilot's
#: calibration; the tables were not at hand to quote).
ICM42688P = ImuSpec(
    name="ICM-42688-P",
    gyro_noise_density=IMU_NOISE["icm-42688-p"].gyro_noise, accel_noise_density=IMU_NOISE["icm-42688-p"].acc_noise,
    gyro_turn_on_bias=0.5 * _DEG, accel_turn_on_bias=20.0 * _MG,
    gyro_bias_rw=IMU_NOISE["icm-42688-p"].gyro_bias_walk, accel_bias_rw=1e-4,
    gyro_range=2000.0 * _DEG, accel_range=16.0 * GRAVITY_M_S2,
    gyro_scale_error=0.005, gyro_cross_axis=0.01,
    source="TDK InvenSense ICM-42688-P datasheet DS-000347: gyro 0.0028 dps/rtHz, ZRO +-0.5 dps; "
           "accel 70 ug/rtHz, zero-g +-20 mg; bias random walks and sensitivity +-0.5 % / cross-axis +-1 % assumed",
    filter_preset="icm-42688-p",
)

#: Bosch Sensortec BMI088 (datasheet BST-BMI088-DS001, rev 1.3 / 1.4, table of gyroscope and
#: accelerometer specifications): gyro rate noise density 0.014 deg/s/sqrt(Hz), zero-rate offset
#: +-1 deg/s, full scale +-2000 deg/s; accelerometer noise density 175 ug/sqrt(Hz) (the figure
#: used here, as recalled from the datasheet's typical value; the stored copies consulted did not
#: show the table), zero-g offset +-20 mg, full scale +-24 g. Accelerometer bias random walk
#: assumed (2e-4 m/s^2/sqrt(s)); gyro sensitivity +-1 %, cross-axis +-1 % (assumed, as for the
#: ICM-42688-P).
BMI088 = ImuSpec(
    name="BMI088",
    gyro_noise_density=IMU_NOISE["bmi088"].gyro_noise, accel_noise_density=IMU_NOISE["bmi088"].acc_noise,
    gyro_turn_on_bias=1.0 * _DEG, accel_turn_on_bias=20.0 * _MG,
    gyro_bias_rw=IMU_NOISE["bmi088"].gyro_bias_walk, accel_bias_rw=2e-4,
    gyro_range=2000.0 * _DEG, accel_range=24.0 * GRAVITY_M_S2,
    gyro_scale_error=0.01, gyro_cross_axis=0.01,
    source="Bosch BMI088 datasheet BST-BMI088-DS001: gyro 0.014 dps/rtHz, ZRO +-1 dps; "
           "accel 175 ug/rtHz, zero-g +-20 mg; bias random walks and sensitivity +-1 % / cross-axis +-1 % assumed",
    filter_preset="bmi088",
)

IMU_PRESETS: dict[str, ImuSpec] = {"icm42688p": ICM42688P, "bmi088": BMI088}


# ------------------------------------------------------------------------------------------
# Flight

@dataclass(frozen=True)
class Segment:
    """One leg of the flight plan: ``kind`` (straight, turn, climb, descent, climbing_turn,
    descending_turn), its start
    and end (s), and the commanded roll and pitch it settles to (deg)."""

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
    imu: ImuSpec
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
        return len(self.t)

    @property
    def dt(self) -> float:
        return 1.0 / self.imu_rate_hz

    @property
    def duration_s(self) -> float:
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
            "max_specific_force_g": float(np.linalg.norm(self.f_body, axis=1).max() / GRAVITY_M_S2),
            "vibration_rms_m_s2": float(np.sqrt(np.mean(self.vibration_body**2))),
            "segments": [f"{s.kind}({s.t_start:.1f}-{s.t_end:.1f} s, roll {s.roll_deg:+.1f}, pitch {s.pitch_deg:+.1f})"
                         for s in self.segments],
        }


def _smootherstep(x: NDArray) -> tuple[NDArray, NDArray]:
    """``S(x) = 6x^5 - 15x^4 + 10x^3`` on [0, 1] (0 before, 1 after) and ``dS/dx``: a C2 ramp."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (x * (6.0 * x - 15.0) + 10.0), 30.0 * x**2 * (x - 1.0) ** 2


def _number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PolnavError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
        raise PolnavError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {value!r}")
    return v


def _plan(duration: float, rng: np.random.Generator, max_bank: float, max_pitch: float,
          level_start_s: float) -> list[Segment]:
    """Random legs: a level start, then straight / turn / climb-or-descent /
    climbing-or-descending-turn legs of 4 to 12 s; the longest turn is set to the full
    ``max_bank``."""
    segs = [Segment("straight", 0.0, min(level_start_s, duration), 0.0, 0.0)] if level_start_s > 0 else []
    t = segs[-1].t_end if segs else 0.0
    kinds = ("straight", "turn", "climb", "climbing_turn")
    while t < duration:
        kind = kinds[rng.choice(4, p=[0.2, 0.4, 0.15, 0.25])]
        d = float(rng.uniform(4.0, 12.0))
        sign = float(rng.choice([-1.0, 1.0]))
        roll = pitch = 0.0
        if kind in ("turn", "climbing_turn") and max_bank > 0:
            roll = sign * float(rng.uniform(0.3, 1.0)) * max_bank
        if kind in ("climb", "climbing_turn"):
            pitch = float(rng.choice([-1.0, 1.0])) * float(rng.uniform(0.3, 1.0)) * max_pitch
        if kind == "climbing_turn" and max_bank == 0:
            kind = "climb"
        if kind == "turn" and max_bank == 0:
            kind = "straight"
        if pitch < 0:
            kind = {"climb": "descent", "climbing_turn": "descending_turn"}[kind]
        segs.append(Segment(kind, t, min(t + d, duration), roll, pitch))
        t += d
    turns = [i for i, s in enumerate(segs) if s.roll_deg != 0.0]
    if max_bank > 0:
        if not turns:  # a flight too short to draw one: its last leg turns
            i = len(segs) - 1
            segs[i] = replace(segs[i], kind="turn", roll_deg=max_bank)
        else:
            i = max(turns, key=lambda j: segs[j].t_end - segs[j].t_start)
            segs[i] = replace(segs[i], roll_deg=float(np.copysign(max_bank, segs[i].roll_deg)))
    return segs


def _profile(t: NDArray, segs: list[Segment], attr: str, max_rate: float) -> tuple[NDArray, NDArray]:
    """The commanded angle (rad) and its rate along ``t``: each leg's value reached by a
    smootherstep ramp at the leg's start, lasting ``1.875 |change| / max_rate`` (its peak rate
    is ``max_rate``), at least 0.5 s, at most 80 % of the leg. Ramps never overlap, so the angle
    stays between the commands (the largest is reached, none exceeded)."""
    val = np.zeros_like(t)
    rate = np.zeros_like(t)
    prev = 0.0
    for s in segs:  # a loop over the legs (a dozen), vectorized over the samples
        target = np.deg2rad(getattr(s, attr))
        delta = target - prev
        if delta != 0.0:
            length = s.t_end - s.t_start
            tau = min(max(1.875 * abs(delta) / max_rate, 0.5), 0.8 * length) if length > 0 else 1e-9
            S, dS = _smootherstep((t - s.t_start) / tau)
            val += delta * S
            rate += delta * dS / tau
        prev = target
    return val, rate


def _vibration(n: int, rate_hz: float, rms: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """``(n, 3)`` band-limited airframe vibration: half its power in the propeller's tones
    (a fundamental 60-120 Hz and its second harmonic where below 0.45 rate), half in broadband
    noise band-passed to 50-200 Hz (capped at 0.45 rate) by an FFT mask; each axis scaled to
    ``rms`` m/s^2."""
    if rms == 0.0 or n < 4:
        return np.zeros((n, 3))
    t = np.arange(n) / rate_hz
    f_hi = min(200.0, 0.45 * rate_hz)
    f_lo = min(50.0, 0.5 * f_hi)
    f0 = float(rng.uniform(min(60.0, f_hi), min(120.0, f_hi)))
    tones = [f for f in (f0, 2.0 * f0) if f <= f_hi]
    amp = rng.uniform(0.5, 1.0, (len(tones), 3))
    phase = rng.uniform(0.0, 2 * np.pi, (len(tones), 3))
    tone = np.zeros((n, 3))
    for f, a, p in zip(tones, amp, phase):
        tone += a * np.sin(2 * np.pi * f * t[:, None] + p)
    spec = np.fft.rfft(rng.standard_normal((n, 3)), axis=0)
    freqs = np.fft.rfftfreq(n, 1.0 / rate_hz)
    spec[(freqs < f_lo) | (freqs > f_hi)] = 0.0
    broad = np.fft.irfft(spec, n=n, axis=0)

    def scaled(x: NDArray, target: float) -> NDArray:
        r = np.sqrt(np.mean(x**2, axis=0))
        return x * np.where(r > 0, target / np.where(r > 0, r, 1.0), 0.0)

    return scaled(scaled(tone, 1.0) + scaled(broad, 1.0), rms)


def simulate_flight(duration_s: float = 60.0, imu_rate_hz: float = 400.0, seed: int = 0, *,
                    max_bank_deg: float = 45.0, max_pitch_deg: float = 15.0,
                    vibration_m_s2: float = 1.0, imu: ImuSpec = ICM42688P,
                    speed_m_s: float = 15.0, level_start_s: float = 5.0,
                    max_roll_rate_deg_s: float = 60.0, max_pitch_rate_deg_s: float = 20.0,
                    initial_yaw_deg: float | None = None,
                    start_time: Any = DEFAULT_START, lat_deg: float = DEFAULT_LAT_DEG,
                    lon_deg: float = DEFAULT_LON_DEG, alt_m: float = DEFAULT_ALT_M) -> Flight:
    """A random coordinated flight of ``duration_s`` sampled at ``imu_rate_hz``.

    The plan (:class:`Segment`) starts with ``level_start_s`` of straight and level flight, then
    draws straight legs, coordinated turns (bank 30 to 100 % of ``max_bank_deg``, the longest
    turn at exactly ``max_bank_deg``), climbs / descents (pitch 30 to 100 % of ``max_pitch_deg``)
    and climbing turns, 4 to 12 s each. Roll and pitch follow the commands through C2 ramps
    (peak rates ``max_roll_rate_deg_s``, ``max_pitch_rate_deg_s``); the yaw rate is the
    coordinated-turn rate (module docstring), integrated by the trapezoidal rule. The random
    draws come from four independent streams of ``seed`` (plan, vibration, IMU noise and biases,
    gyro sensitivity), so the same
    seed with another ``imu`` flies the same trajectory. ``vibration_m_s2``: RMS per axis of the
    accelerometer vibration (the gyro sees none). ``start_time``: UTC (any form
    :func:`polnav.timeconv.to_posix_seconds` takes) of ``t = 0``; ``lat_deg``, ``lon_deg``
    (east), ``alt_m``: where, for the ephemeris.
    """
    duration = _number("duration_s", duration_s, 0.0, 86400.0, lo_open=True)
    rate = _number("imu_rate_hz", imu_rate_hz, 0.0, 100000.0, lo_open=True)
    max_bank = _number("max_bank_deg", max_bank_deg, 0.0, 70.0)
    max_pitch = _number("max_pitch_deg", max_pitch_deg, 0.0, 45.0)
    vib = _number("vibration_m_s2", vibration_m_s2, 0.0, 1000.0)
    speed = _number("speed_m_s", speed_m_s, 0.0, 1000.0, lo_open=True)
    level_start = _number("level_start_s", level_start_s, 0.0, 86400.0)
    roll_rate = _number("max_roll_rate_deg_s", max_roll_rate_deg_s, 0.0, 1000.0, lo_open=True) * _DEG
    pitch_rate = _number("max_pitch_rate_deg_s", max_pitch_rate_deg_s, 0.0, 1000.0, lo_open=True) * _DEG
    if not isinstance(imu, ImuSpec):
        raise PolnavError(f"imu must be an ImuSpec (e.g. one of {', '.join(IMU_PRESETS)}), got {imu!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PolnavError(f"seed must be an integer >= 0, got {seed!r}")
    lat = _number("lat_deg", lat_deg, -90.0, 90.0)
    lon = _number("lon_deg", lon_deg, -180.0, 180.0)
    alt = _number("alt_m", alt_m, -500.0, 20000.0)
    t0 = float(np.asarray(to_posix_seconds(start_time), dtype=np.float64).reshape(-1)[0])
    n = round(duration * rate)
    if n < 2:
        raise PolnavError(f"a flight needs at least 2 IMU samples, got {n} ({duration} s at {rate} Hz)")

    # a fourth stream for the gyro's sensitivity errors leaves the first three as they were
    plan_rng, vib_rng, imu_rng, sens_rng = (np.random.default_rng(s)
                                            for s in np.random.SeedSequence(int(seed)).spawn(4))
    yaw0 = (float(plan_rng.uniform(-180.0, 180.0)) if initial_yaw_deg is None
            else _number("initial_yaw_deg", initial_yaw_deg, -360.0, 360.0)) * _DEG
    segs = _plan(n / rate, plan_rng, max_bank, max_pitch, level_start)

    # n + 1 attitude points tt = -dt, 0, dt, ..., (n - 1) dt: the samples are tt[1:] (t[0] = 0)
    # and the point at -dt opens the first sample's delta angle, over (-dt, 0] (module docstring)
    tt = (np.arange(n + 1) - 1.0) / rate
    roll, roll_dot = _profile(tt, segs, "roll_deg", roll_rate)
    pitch, pitch_dot = _profile(tt, segs, "pitch_deg", pitch_rate)
    tr, cp = np.tan(roll), np.cos(pitch)
    yaw_dot = GRAVITY_M_S2 * tr / speed + pitch_dot * tr / cp
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (yaw_dot[1:] + yaw_dot[:-1]) / rate)])
    yaw = yaw0 + yaw - yaw[1]  # initial_yaw_deg is the yaw at t = 0

    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]))
    omega = (rot[:-1].inv() * rot[1:]).as_rotvec() * rate  # omega[k]: tt[k] -> tt[k + 1] = t[k]
    rot = rot[1:]
    roll, pitch, yaw = roll[1:], pitch[1:], yaw[1:]
    roll_dot, pitch_dot, yaw_dot = roll_dot[1:], pitch_dot[1:], yaw_dot[1:]
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    # instantaneous body rate (ZYX kinematics) for the specific force at t[k]
    w_inst = np.column_stack([roll_dot - yaw_dot * sp, pitch_dot * cr + yaw_dot * sr * cp,
                              -pitch_dot * sr + yaw_dot * cr * cp])
    R = rot.as_matrix()
    ex = R[:, :, 0]
    vel = speed * ex
    a_body = speed * np.column_stack([np.zeros(n), w_inst[:, 2], -w_inst[:, 1]])  # omega x (V e_x)
    acc_ned = np.einsum("nij,nj->ni", R, a_body)
    g_body = GRAVITY_M_S2 * np.column_stack([-sp, sr * cp, cr * cp])  # R^T g_ned
    f_body = a_body - g_body
    dt = 1.0 / rate
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])

    vibration = _vibration(n, rate, vib, vib_rng)

    def bias(turn_on: float, rw: float) -> NDArray:
        b0 = imu_rng.uniform(-turn_on, turn_on, 3)
        steps = imu_rng.standard_normal((n, 3)) * (rw * np.sqrt(dt))
        steps[0] = 0.0
        return b0 + np.cumsum(steps, axis=0)

    gb = bias(imu.gyro_turn_on_bias, imu.gyro_bias_rw)
    ab = bias(imu.accel_turn_on_bias, imu.accel_bias_rw)
    S = sens_rng.uniform(-imu.gyro_cross_axis, imu.gyro_cross_axis, (3, 3))
    S[np.diag_indices(3)] = sens_rng.uniform(-imu.gyro_scale_error, imu.gyro_scale_error, 3)
    gyro = np.clip(omega + omega @ S.T + gb + imu.gyro_sigma(rate) * imu_rng.standard_normal((n, 3)),
                   -imu.gyro_range, imu.gyro_range)
    acc = np.clip(f_body + vibration + ab + imu.accel_sigma(rate) * imu_rng.standard_normal((n, 3)),
                  -imu.accel_range, imu.accel_range)
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return Flight(t=tt[1:], q_nb=q, roll=roll, pitch=pitch, yaw=yaw, omega_body=omega, f_body=f_body,
                  vibration_body=vibration, vel_ned=vel, pos_ned=pos, acc_ned=acc_ned, gyro_meas=gyro,
                  acc_meas=acc, gyro_bias_true=gb, acc_bias_true=ab, gyro_sensitivity_true=S, imu=imu, imu_rate_hz=rate, speed_m_s=speed,
                  start_time_s=t0, lat_deg=lat, lon_deg=lon, alt_m=alt, seed=int(seed), segments=tuple(segs))


# ------------------------------------------------------------------------------------------
# Observations

class SimObservations(list):
    """A ``list[Observation]`` with parallel arrays about it (a slice is a plain list):

    * ``outlier`` (m,) bool: the observation was replaced by a wrong value (fast path), or its
      error exceeds ``outlier_sigmas`` of its own sigma (full path);
    * ``truth`` (m, k): the noise-free measurement (sun in body, yaw, roll/pitch);
    * ``error_rad`` (m,): angle between measurement and truth (rad);
    * ``frames``, ``skipped``, ``reasons``: frames attempted, frames with no observation, and
      why (full path; ``frames == len(self) + skipped``);
    * ``horizon``: the compass' horizon roll/pitch observations of the same frames (full path).
    """

    def __init__(self, obs: list[Observation], *, outlier: NDArray, truth: NDArray, error_rad: NDArray,
                 frames: int | None = None, skipped: int = 0, reasons: dict[str, int] | None = None,
                 horizon: list[Observation] | None = None) -> None:
        super().__init__(obs)
        self.horizon = list(horizon or [])
        self.outlier = np.asarray(outlier, dtype=bool)
        self.truth = np.asarray(truth, dtype=np.float64)
        self.error_rad = np.asarray(error_rad, dtype=np.float64)
        self.frames = len(obs) if frames is None else int(frames)
        self.skipped = int(skipped)
        self.reasons = dict(reasons or {})


def _frame_times(flight: Flight, rate_hz: float, t0_s: float = 0.0) -> NDArray[np.float64]:
    r = _number("rate_hz", rate_hz, 0.0, flight.imu_rate_hz, lo_open=True)
    start = _number("t0_s", t0_s, 0.0, float(flight.t[-1]))
    k = np.arange(int(np.floor((flight.t[-1] - start) * r + 1e-9)) + 1)
    return flight.t[0] + start + k / r


def _common(sigma_deg: float, outlier_fraction: float, latency_s: float, seed: int) -> tuple[float, float, float]:
    sigma = _number("sigma_deg", sigma_deg, 0.0, 90.0, lo_open=True) * _DEG
    frac = _number("outlier_fraction", outlier_fraction, 0.0, 1.0)
    lat = _number("latency_s", latency_s, 0.0, 3600.0)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PolnavError(f"seed must be an integer >= 0, got {seed!r}")
    return sigma, frac, lat


def _outlier_mask(m: int, frac: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Exactly ``round(frac m)`` outliers at random positions."""
    mask = np.zeros(m, dtype=bool)
    mask[rng.choice(m, size=round(frac * m), replace=False)] = True
    return mask


def _tangent_basis(z: NDArray) -> tuple[NDArray, NDArray]:
    """Two unit vectors spanning the plane perpendicular to each unit row of ``z``."""
    helper = np.where(np.abs(z[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(z, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(z, e1)


def _perturb(s: NDArray, angle: NDArray, rng: np.random.Generator) -> NDArray:
    """Rotate unit rows of ``s`` by ``angle`` (rad) toward a uniformly random tangent direction."""
    e1, e2 = _tangent_basis(s)
    phi = rng.uniform(0.0, 2 * np.pi, len(s))
    u = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    return np.cos(angle)[:, None] * s + np.sin(angle)[:, None] * u


def sun_observations(flight: Flight, rate_hz: float = 10.0, sigma_deg: float = DEFAULT_SUN_SIGMA_DEG, *,
                     seed: int = 0, outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                     latency_s: float = 0.0, t0_s: float = 0.0, sun_ned: ArrayLike | None = None) -> SimObservations:
    """Fast-path ``sun`` observations at ``rate_hz`` (exposures at ``t0_s + k / rate_hz``).

    ``ref`` is the ephemeris sun (unit NED) at each exposure (``sun_ned`` fixes it instead);
    ``z`` the true body sun ``R_nb^T ref`` rotated by an isotropic tangent-plane error,
    ``sigma_deg`` per tangent axis (so the angular error is Rayleigh: RMS ``sigma sqrt 2``,
    median ``sigma sqrt(2 ln 2)``); ``cov = sigma^2 (I - z z^T)`` (rank 2, the compass' form).
    A fraction ``outlier_fraction`` (exactly ``round(f m)`` of the ``m`` observations) is instead
    a direction ``outlier_range_deg`` away from the truth with the nominal covariance (a gate
    must reject them); ``.outlier`` marks them. ``t`` is the exposure, ``t_arrival = t +
    latency_s``. Raises :class:`PolnavError` when the sun is below the night limit (-6 deg).
    """
    sigma, frac, lat = _common(sigma_deg, outlier_fraction, latency_s, seed)
    lo, hi = (_number("outlier_range_deg", x, 0.0, 180.0) for x in outlier_range_deg)
    if lo > hi:
        raise PolnavError(f"outlier_range_deg must be (low, high) with low <= high, got {outlier_range_deg}")
    t = _frame_times(flight, rate_hz, t0_s)
    if sun_ned is None:
        s_ned, elev = flight.sun_ned_at(t)
        if np.rad2deg(elev.min()) < -6.0:
            raise PolnavError(f"the sun is below -6 deg elevation ({np.rad2deg(elev.min()):.1f} deg) during the "
                              "flight: the compass sees no sun; pick another start_time or pass sun_ned")
    else:
        s = np.asarray(sun_ned, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
            raise PolnavError(f"sun_ned must be a finite non-zero 3-vector, got {np.asarray(sun_ned).tolist()}")
        s_ned = np.tile(s / np.linalg.norm(s), (len(t), 1))
    rng = np.random.default_rng(seed)
    truth = np.einsum("nji,nj->ni", flight.R_nb_at(t), s_ned)  # R^T s
    angle = sigma * np.sqrt(rng.standard_normal(len(t)) ** 2 + rng.standard_normal(len(t)) ** 2)  # Rayleigh
    z = _perturb(truth, angle, rng)
    mask = _outlier_mask(len(t), frac, rng)
    if mask.any():
        z[mask] = _perturb(truth[mask], rng.uniform(lo * _DEG, hi * _DEG, mask.sum()), rng)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    cov = sigma**2 * (np.eye(3) - z[:, :, None] * z[:, None, :])
    err = np.arccos(np.clip(np.sum(z * truth, axis=1), -1.0, 1.0))
    obs = [SunObservation(t=float(t[i]), sun_body=z[i], cov_body=cov[i], sun_ned=s_ned[i], t_arrival=float(t[i]) + lat)
           for i in range(len(t))]
    return SimObservations(obs, outlier=mask, truth=truth, error_rad=err)


def _wrap(a: NDArray) -> NDArray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def heading_observations(flight: Flight, rate_hz: float = 10.0, sigma_deg: float | None = None, *,
                         sun_sigma_deg: float = DEFAULT_SUN_SIGMA_DEG, seed: int = 0,
                         outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                         latency_s: float = 0.0, t0_s: float = 0.0) -> SimObservations:
    """Fast-path ``heading`` observations: ``z = [yaw]`` (ZYX, from north toward east, in
    [0, 2 pi)) plus Gaussian noise. ``sigma_deg`` None: the compass' heading sigma from the sun
    sigma and the geometry, ``sun_sigma_deg / cos(sun elevation)`` (the first-order propagation
    of :func:`polnav.compass.heading.heading_from_sun` for an isotropic sun error and known
    roll/pitch), per exposure. Outliers: off by ``outlier_range_deg`` with a random sign."""
    if sigma_deg is None:
        sun_sigma = _number("sun_sigma_deg", sun_sigma_deg, 0.0, 90.0, lo_open=True)
        _, frac, lat = _common(sun_sigma, outlier_fraction, latency_s, seed)
        t = _frame_times(flight, rate_hz, t0_s)
        _, elev = flight.sun_ned_at(t)
        if np.rad2deg(elev.min()) < -6.0:
            raise PolnavError("the sun is below -6 deg elevation during the flight: no compass heading")
        sig = sun_sigma * _DEG / np.cos(elev)
    else:
        s, frac, lat = _common(sigma_deg, outlier_fraction, latency_s, seed)
        t = _frame_times(flight, rate_hz, t0_s)
        sig = np.full(len(t), s)
    truth = np.mod(flight.euler_at(t)[:, 2], 2 * np.pi)
    return _scalar_like(t, truth[:, None], sig[:, None], "heading", frac, outlier_range_deg, lat, seed)


def roll_pitch_observations(flight: Flight, rate_hz: float = 10.0,
                            sigma_deg: float = DEFAULT_ROLL_PITCH_SIGMA_DEG, *, seed: int = 0,
                            outlier_fraction: float = 0.0, outlier_range_deg: tuple[float, float] = (5.0, 90.0),
                            latency_s: float = 0.0, t0_s: float = 0.0, terrain_sigma_deg: float = 0.0,
                            terrain_corr_s: float = 10.0) -> SimObservations:
    """Fast-path ``roll_pitch`` observations (a horizon fix): ``z = [roll, pitch]`` (ZYX, rad)
    plus independent Gaussian noise of ``sigma_deg`` each (default 1 deg, conservative), the
    covariance they state; outliers: both angles off by ``outlier_range_deg`` with random signs.

    ``terrain_sigma_deg``: an error the horizon does not report, a first-order Gauss-Markov
    process per angle of that standard deviation and correlation time ``terrain_corr_s`` (a
    skyline of trees, buildings and hills, slowly changing as the vehicle flies and turns),
    added to the white noise."""
    s, frac, lat = _common(sigma_deg, outlier_fraction, latency_s, seed)
    ts = _number("terrain_sigma_deg", terrain_sigma_deg, 0.0, 90.0) * _DEG
    tc = _number("terrain_corr_s", terrain_corr_s, 0.0, 1e6, lo_open=True)
    t = _frame_times(flight, rate_hz, t0_s)
    truth = flight.euler_at(t)[:, :2]
    obs = _scalar_like(t, truth, np.full(truth.shape, s), "roll_pitch", frac, outlier_range_deg, lat, seed)
    if ts == 0.0:
        return obs
    # x[k] = a x[k-1] + sqrt(1 - a^2) ts n[k], a = exp(-dt / tc) (frames evenly spaced),
    # stationary from the start: x[0] ~ N(0, ts^2)
    from scipy.signal import lfilter

    rng = np.random.default_rng([seed, 1])
    a = float(np.exp(-1.0 / (rate_hz * tc)))
    n = rng.standard_normal(truth.shape)
    x0 = ts * n[0]
    x = lfilter([np.sqrt(1.0 - a * a) * ts], [1.0, -a], n[1:], axis=0, zi=(a * x0)[None, :])[0]
    x = np.concatenate([x0[None, :], x])
    out = [make_observation(o.kind, o.t, o.z + x[i], o.cov, o.ref, o.t_arrival) for i, o in enumerate(obs)]
    return SimObservations(out, outlier=obs.outlier, truth=obs.truth, error_rad=np.linalg.norm(_wrap(
        np.array([o.z for o in out]) - obs.truth), axis=1))


def _scalar_like(t: NDArray, truth: NDArray, sig: NDArray, kind: str, frac: float,
                 outlier_range_deg: tuple[float, float], lat: float, seed: int) -> SimObservations:
    lo, hi = (_number("outlier_range_deg", x, 0.0, 180.0) for x in outlier_range_deg)
    if lo > hi:
        raise PolnavError(f"outlier_range_deg must be (low, high) with low <= high, got {outlier_range_deg}")
    rng = np.random.default_rng(seed)
    z = truth + sig * rng.standard_normal(truth.shape)
    mask = _outlier_mask(len(t), frac, rng)
    if mask.any():
        off = rng.uniform(lo * _DEG, hi * _DEG, (mask.sum(), truth.shape[1])) * rng.choice([-1.0, 1.0], (mask.sum(), truth.shape[1]))
        z[mask] = truth[mask] + off
    if kind == "heading":
        z = np.mod(z, 2 * np.pi)
    err = np.linalg.norm(_wrap(z - truth), axis=1)
    obs = [make_observation(kind, float(t[i]), z[i], np.diag(sig[i] ** 2), t_arrival=float(t[i]) + lat)
           for i in range(len(t))]
    return SimObservations(obs, outlier=mask, truth=truth, error_rad=err)


def rendered_observations(flight: Flight, camera: Any, rate_hz: float = 10.0, *, sky: Any = None,
                          noise: Any = None, seed: int = 0, max_frames: int | None = None,
                          latency_s: float = 0.0, t0_s: float = 0.0, outlier_sigmas: float = 5.0,
                          blind: bool = False,
                          progress: Callable[[int, int], None] | None = None) -> SimObservations:
    """Full-path ``sun`` observations: each exposure at ``t0_s + k / rate_hz`` (the first
    ``max_frames``) rendered at the true attitude (:func:`polnav.camera.render.render_frames`,
    ``sky`` default a clear :class:`~polnav.sky.rayleigh.RayleighSky`, ``noise`` default
    ``NoiseSpec("sensor")``) and run through the compass (:func:`polnav.estimate.observe`) with
    the ephemeris and the true roll/pitch (as the attitude filter would supply them), or with
    ``blind`` its own horizon's (:func:`polnav.estimate.observe` with ``roll_rad=None``).

    Each fix gives ``z = sun_body`` with ``cov = R_body_camera C_camera R_body_camera^T``
    (the record's ``sun_cov_camera``, rank 2) and ``ref`` the ephemeris sun. Frames with no
    fix, or whose sun/anti-sun choice stayed ambiguous, are skipped and counted
    (``.skipped``, ``.reasons``). ``.outlier`` marks fixes off by more than ``outlier_sigmas``
    of their own sigma (``sqrt(trace(cov) / 2)``). ``.horizon``: the horizon's roll/pitch
    observations where it was found. ``progress(done, total)`` after each frame.
    """
    from polnav.camera.camera import Camera
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.estimate import (
        Ephemeris,
        observe,
        roll_pitch_observation,
        sun_observation,
    )
    from polnav.sky.rayleigh import RayleighSky

    if not isinstance(camera, Camera):
        raise PolnavError(f"camera must be a polnav Camera, got {type(camera).__name__}")
    _, _, lat = _common(1.0, 0.0, latency_s, seed)
    k_out = _number("outlier_sigmas", outlier_sigmas, 0.0, 1e6, lo_open=True)
    t = _frame_times(flight, rate_hz, t0_s)
    if max_frames is not None:
        if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
            raise PolnavError(f"max_frames must be a positive integer or None, got {max_frames!r}")
        t = t[:max_frames]
    sky = RayleighSky() if sky is None else sky
    noise = NoiseSpec("sensor") if noise is None else noise
    s_ned, elev = flight.sun_ned_at(t)
    R_all = flight.R_nb_at(t)
    eul = flight.euler_at(t)
    rng = np.random.default_rng(seed)
    obs, truth, err, outl, horizon = [], [], [], [], []
    reasons: dict[str, int] = {}
    for i in range(len(t)):  # one render + compass per frame: the expensive part, not vectorizable
        rendered = render_frames(camera, Scene(sky, s_ned[i], R_all[i]), noise, rng=rng)
        rp = (None, None) if blind else (float(eul[i, 0]), float(eul[i, 1]))
        rec = observe(camera, rendered.frames, ephemeris=Ephemeris(s_ned[i], float(elev[i])),
                      roll_rad=rp[0], pitch_rad=rp[1])
        if progress is not None:
            progress(i + 1, len(t))
        h = roll_pitch_observation(rec, float(t[i]), float(t[i]) + lat)
        if h is not None:
            horizon.append(h)
        o = sun_observation(rec, camera, float(t[i]), s_ned[i], float(t[i]) + lat)
        if o is None:
            why = rec["reason"] or ("ambiguous sun/anti-sun" if rec["valid"] else "no fix")
            reasons[why] = reasons.get(why, 0) + 1
            continue
        s_true = R_all[i].T @ s_ned[i]
        e = float(np.arccos(np.clip(o.z @ s_true, -1.0, 1.0)))
        sig = float(np.sqrt(max(np.trace(o.cov), 0.0) / 2.0))
        obs.append(o)
        truth.append(s_true)
        err.append(e)
        outl.append(e > k_out * sig)
    return SimObservations(obs, outlier=np.array(outl, dtype=bool), truth=np.array(truth).reshape(-1, 3),
                           error_rad=np.array(err), frames=len(t), skipped=len(t) - len(obs), reasons=reasons,
                           horizon=horizon)
