"""A random coordinated flight: the plan, the attitude profile, the kinematics and the IMU.

The airframe flies at constant airspeed ``V`` along its body x axis (no angle of attack, no
sideslip, no wind), so ``v_ned = V R_nb e_x`` and ``a_ned = R_nb (omega x V e_x)``. The yaw rate
is the coordinated turn's, which makes the lateral specific force zero: from
``f_y = V omega_z - g sin(roll) cos(pitch) = 0`` and the ZYX kinematics
``omega_z = psi' cos(roll) cos(pitch) - theta' sin(roll)``::

    psi' = g tan(roll) / V + theta' tan(roll) / cos(pitch)                                  (1)

(``g tan(roll) / V`` in a level turn). Conventions and the body rate's definition:
:mod:`polnav.sim.flight`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2
from polnav.imu import ICM42688P, IMU_DATASHEETS, ImuDatasheet
from polnav.checks import number, seed as check_seed
from polnav.sim.flight import DEFAULT_ALT_M, DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_START, Flight, Segment
from polnav.sim.imu_model import sample_imu, vibration
from polnav.timeconv import to_posix_seconds

__all__ = ["simulate_flight"]

_DEG = np.pi / 180.0


def _smootherstep(x: NDArray) -> tuple[NDArray, NDArray]:
    """``S(x) = 6x^5 - 15x^4 + 10x^3`` on [0, 1] (0 before, 1 after) and ``dS/dx``: a C2 ramp."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (x * (6.0 * x - 15.0) + 10.0), 30.0 * x**2 * (x - 1.0) ** 2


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



def simulate_flight(duration_s: float = 60.0, imu_rate_hz: float = 400.0, seed: int = 0, *,
                    max_bank_deg: float = 45.0, max_pitch_deg: float = 15.0,
                    vibration_m_s2: float = 1.0, imu: ImuDatasheet = ICM42688P,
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
    coordinated-turn rate (module docstring, eq. 1), integrated by the trapezoidal rule. The random
    draws come from four independent streams of ``seed`` (plan, vibration, IMU noise and biases,
    gyro sensitivity), so the same
    seed with another ``imu`` flies the same trajectory. ``vibration_m_s2``: RMS per axis of the
    accelerometer vibration (the gyro sees none). ``start_time``: UTC (any form
    :func:`polnav.timeconv.to_posix_seconds` takes) of ``t = 0``; ``lat_deg``, ``lon_deg``
    (east), ``alt_m``: where, for the ephemeris.
    """
    duration = number(duration_s, "duration_s", 0.0, 86400.0, lo_open=True)
    rate = number(imu_rate_hz, "imu_rate_hz", 0.0, 100000.0, lo_open=True)
    max_bank = number(max_bank_deg, "max_bank_deg", 0.0, 70.0)
    max_pitch = number(max_pitch_deg, "max_pitch_deg", 0.0, 45.0)
    vib = number(vibration_m_s2, "vibration_m_s2", 0.0, 1000.0)
    speed = number(speed_m_s, "speed_m_s", 0.0, 1000.0, lo_open=True)
    level_start = number(level_start_s, "level_start_s", 0.0, 86400.0)
    roll_rate = number(max_roll_rate_deg_s, "max_roll_rate_deg_s", 0.0, 1000.0, lo_open=True) * _DEG
    pitch_rate = number(max_pitch_rate_deg_s, "max_pitch_rate_deg_s", 0.0, 1000.0, lo_open=True) * _DEG
    if not isinstance(imu, ImuDatasheet):
        raise PolnavError(f"imu must be a polnav.imu.ImuDatasheet (e.g. one of {', '.join(IMU_DATASHEETS)}), "
                          f"got {imu!r}")
    seed = check_seed(seed)
    lat = number(lat_deg, "lat_deg", -90.0, 90.0)
    lon = number(lon_deg, "lon_deg", -180.0, 180.0)
    alt = number(alt_m, "alt_m", -500.0, 20000.0)
    t0 = float(np.asarray(to_posix_seconds(start_time), dtype=np.float64).reshape(-1)[0])
    n = round(duration * rate)
    if n < 2:
        raise PolnavError(f"a flight needs at least 2 IMU samples, got {n} ({duration} s at {rate} Hz)")

    plan_rng, vib_rng, imu_rng, sens_rng = (np.random.default_rng(s)
                                            for s in np.random.SeedSequence(int(seed)).spawn(4))
    yaw0 = (float(plan_rng.uniform(-180.0, 180.0)) if initial_yaw_deg is None
            else number(initial_yaw_deg, "initial_yaw_deg", -360.0, 360.0)) * _DEG
    segs = _plan(n / rate, plan_rng, max_bank, max_pitch, level_start)

    # n + 1 attitude points tt = -dt, 0, dt, ..., (n - 1) dt: the samples are tt[1:] (t[0] = 0)
    # and the point at -dt opens the first sample's delta angle, over (-dt, 0] (module docstring)
    tt = (np.arange(n + 1) - 1.0) / rate
    roll, roll_dot = _profile(tt, segs, "roll_deg", roll_rate)
    pitch, pitch_dot = _profile(tt, segs, "pitch_deg", pitch_rate)
    tr, cp = np.tan(roll), np.cos(pitch)
    yaw_dot = STANDARD_GRAVITY_M_S2 * tr / speed + pitch_dot * tr / cp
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
    g_body = STANDARD_GRAVITY_M_S2 * np.column_stack([-sp, sr * cp, cr * cp])  # R^T g_ned
    f_body = a_body - g_body
    dt = 1.0 / rate
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])

    vib_body = vibration(n, rate, vib, vib_rng)
    imu_out = sample_imu(omega, f_body, vib_body, imu, rate, imu_rng, sens_rng)
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return Flight(t=tt[1:], q_nb=q, roll=roll, pitch=pitch, yaw=yaw, omega_body=omega, f_body=f_body,
                  vibration_body=vib_body, vel_ned=vel, pos_ned=pos, acc_ned=acc_ned, gyro_meas=imu_out.gyro,
                  acc_meas=imu_out.acc, gyro_bias_true=imu_out.gyro_bias, acc_bias_true=imu_out.acc_bias,
                  gyro_sensitivity_true=imu_out.S, imu=imu, imu_rate_hz=rate, speed_m_s=speed,
                  start_time_s=t0, lat_deg=lat, lon_deg=lon, alt_m=alt, seed=seed, segments=tuple(segs))


