"""Attitude filters: gyro propagation with sun-compass, heading, horizon, gravity and
magnetometer updates (an error-state EKF and an USQUE unscented filter on filterpy).

Frames (CONVENTIONS.md): ``q_nb`` scalar-first Hamilton, body FRD to NED; ZYX Euler angles; SI
units. See :mod:`polnav.filter.attitude` for the behaviour (gating, realignment, delays).
"""

from polnav.filter.attitude import AttitudeFilter, run_filter, triad
from polnav.filter.history import FilterHistory
from polnav.filter.imu_noise import DEFAULT_IMU, IMU_PRESETS, ImuNoise

__all__ = [
    "DEFAULT_IMU",
    "IMU_PRESETS",
    "AttitudeFilter",
    "FilterHistory",
    "ImuNoise",
    "run_filter",
    "triad",
]
