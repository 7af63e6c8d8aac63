"""Attitude filters: gyro propagation with sun-compass, heading, horizon, gravity and
magnetometer updates (an error-state EKF and an USQUE unscented filter on filterpy).

Frames (docs/conventions.md): ``q_nb`` scalar-first Hamilton, body FRD to NED; ZYX Euler
angles; SI units. :class:`AttitudeFilter` is the front; :class:`FilterConfig` its options.
"""

from polnav.filter.attitude import AttitudeFilter
from polnav.filter.config import FilterConfig
from polnav.filter.history import FilterHistory
from polnav.filter.imu_noise import DEFAULT_IMU, IMU_PRESETS, ImuNoise
from polnav.filter.initializer import triad

__all__ = [
    "DEFAULT_IMU",
    "IMU_PRESETS",
    "AttitudeFilter",
    "FilterConfig",
    "FilterHistory",
    "ImuNoise",
    "triad",
]
