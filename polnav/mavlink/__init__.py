"""The companion computer's MAVLink edge: what goes on the wire for ArduPilot and PX4
(:mod:`polnav.mavlink.output`) and the autopilot parameters a setup needs
(:mod:`polnav.mavlink.params`). The live link and its runtime are :mod:`polnav.companion`."""

from polnav.mavlink.output import (
    AUTOPILOTS,
    PLACEHOLDER_POSITION_VAR_M2,
    SEND_INTERVAL_S,
    RateLimiter,
    attitude_covariance,
    euler_zyx_error_jacobian,
    gps_input_yaw_message,
    odometry_message,
    pose_covariance_urt,
    px4_yaw_uses_321,
    yaw_error_gradient,
)
from polnav.mavlink.params import SENDS, Param, required_params

__all__ = [
    "AUTOPILOTS",
    "PLACEHOLDER_POSITION_VAR_M2",
    "SENDS",
    "SEND_INTERVAL_S",
    "Param",
    "RateLimiter",
    "attitude_covariance",
    "euler_zyx_error_jacobian",
    "gps_input_yaw_message",
    "odometry_message",
    "pose_covariance_urt",
    "px4_yaw_uses_321",
    "required_params",
    "yaw_error_gradient",
]
