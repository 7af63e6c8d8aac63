"""The autopilot parameters a polnav companion setup needs, with their values and the reason
read in the autopilot's source, for ``polnav companion --print-params``. The bridge never sets
them (it sends no PARAM_SET); the user does, then reboots where the parameter says so.

Sources: ArduPilot ``AP_VisualOdom.cpp`` var_info, ``AP_VisualOdom_MAV::handle_pose_estimate``,
``AP_NavEKF_Source.cpp`` var_info (the EK3_SRCn_* values), ``NavEKF3_core::writeExtNavData``,
``NavEKF3_core::use_compass`` (``AP_NavEKF3_Control.cpp``), ``NavEKF3_core::readGpsYawData``;
PX4 ``params_external_vision.yaml``, ``params_magnetometer.yaml``, ``ev_control.cpp``,
``ev_yaw_control.cpp``, ``EKF2::UpdateExtVisionSample``. :mod:`polnav.mavlink.output` has the
rules the values serve.
"""

from __future__ import annotations

from dataclasses import dataclass

from polnav.checks import number
from polnav.errors import PolnavError
from polnav.mavlink.output import AUTOPILOTS

__all__ = ["SENDS", "Param", "required_params"]

#: what ``--send`` may choose
SENDS = ("odometry", "gps-input")


@dataclass(frozen=True)
class Param:
    """One autopilot parameter: its ``name``, the ``value`` to set and ``why``."""

    name: str
    value: float
    why: str


def _ardupilot_odometry(delay_ms: float) -> list[Param]:
    return [
        Param("AHRS_EKF_TYPE", 3, "EKF3: the external-navigation rules followed are NavEKF3's"),
        Param("VISO_TYPE", 1, "MAVLink: AP_VisualOdom::init creates the MAV backend, which passes the attitude "
                              "as sent; not 2 or 3 (IntelT265 / VOXL), whose backend aligns the yaw to the "
                              "AHRS (align_yaw_to_ahrs) (reboot required)"),
        Param("VISO_DELAY_MS", round(min(delay_ms, 250.0)),
              "exposure to send, ms (range 0-250): ArduPilot stamps a sample at its jitter-corrected arrival "
              "minus this (NavEKF3_core::writeExtNavData)"),
        Param("VISO_YAW_M_NSE", 0.05, "the lowest yaw-noise floor (rad, range 0.05-1.0): the bridge's own "
                                      "sigma is used above it; writeExtNavData never goes under 5 deg"),
        Param("VISO_QUAL_MIN", 1, "samples of quality 0 (unknown) are not fused "
                                  "(AP_VisualOdom_MAV::handle_pose_estimate: quality >= VISO_QUAL_MIN)"),
        Param("EK3_SRC1_YAW", 6, "ExternalNav: the yaw comes from ODOMETRY; EKF3 then ignores the compass "
                                 "(NavEKF3_core::use_compass needs a Compass yaw source)"),
        Param("EK3_SRC1_POSXY", 3, "GPS, never ExternalNav (6): the ODOMETRY position is a placeholder"),
        Param("EK3_SRC1_VELXY", 3, "GPS, never ExternalNav (6)"),
        Param("EK3_SRC1_POSZ", 1, "Baro, never ExternalNav (6)"),
        Param("EK3_SRC1_VELZ", 3, "GPS, never ExternalNav (6)"),
        Param("COMPASS_USE", 0, "optional: EKF3 already ignores the compass (EK3_SRC1_YAW=6); 0 also keeps "
                                "it out of the DCM fallback (same for COMPASS_USE2, COMPASS_USE3)"),
    ]


def _px4_odometry(delay_ms: float) -> list[Param]:
    return [
        Param("EKF2_EV_CTRL", 8, "yaw only (bit 3): the ODOMETRY position is a placeholder, velocity NaN"),
        Param("EKF2_MAG_TYPE", 5, "None: no magnetometer heading beside the bridge's (reboot required)"),
        Param("EKF2_EV_DELAY", round(min(delay_ms, 300.0), 1),
              "exposure to send, ms (max 300): PX4 stamps ODOMETRY with its arrival time until its own "
              "TIMESYNC with the companion has converged (Timesync::sync_stamp) (reboot required)"),
        Param("EKF2_EV_NOISE_MD", 0, "use the sample's variance with EKF2_EVA_NOISE as its lower bound"),
        Param("EKF2_EVA_NOISE", 0.05,
              "its minimum (rad): EKF2::UpdateExtVisionSample floors the yaw variance at its square, and "
              "Ekf::controlEvYawFusion again at the parameter itself (a sigma compared with variances, as "
              "written), so PX4's yaw sigma is at least sqrt(0.05) = 0.22 rad"),
        Param("EKF2_EV_QMIN", 1, "samples of quality 0 (unknown) are not fused (ev_control.cpp)"),
        Param("EKF2_HGT_REF", 1, "GNSS (or 0 baro), never 3 (vision): the ODOMETRY position is a placeholder"),
    ]


def required_params(autopilot: str, *, camera_delay_ms: float, send: str) -> list[Param]:
    """The parameters ``autopilot`` (``"ardupilot"`` or ``"px4"``) needs for ``send``
    (``"odometry"`` or ``"gps-input"``), ``camera_delay_ms`` the age of a fix when it is sent
    (exposure to send, ms). For ``gps-input`` they are what the message would need, with the
    reason it is not fused as read (:func:`polnav.mavlink.output.gps_input_yaw_message`)."""
    if autopilot not in AUTOPILOTS:
        raise PolnavError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    if send not in SENDS:
        raise PolnavError(f"send must be one of {', '.join(SENDS)}, got {send!r}")
    delay = number(camera_delay_ms, "camera_delay_ms", 0.0)
    if send == "odometry":
        return _ardupilot_odometry(delay) if autopilot == "ardupilot" else _px4_odometry(delay)
    if autopilot == "ardupilot":
        return [
            Param("GPS2_TYPE", 14, "MAV (AP_GPS.h GPS_TYPE_MAV): a GPS instance fed by GPS_INPUT (AP_GPS_MAV::handle_msg)"),
            Param("EK3_SRC1_YAW", 2, "GPS yaw. Not fused as sent: NavEKF3_core::readGpsYawData takes the "
                                     "yaw of the selected GPS with a 3D fix only, and a yaw-only GPS_INPUT "
                                     "has none (use --send odometry)"),
        ]
    return [Param("EKF2_GPS_CTRL", 15, "GNSS yaw (bit 3). Not fused as sent: PX4's MavlinkReceiver has no "
                                       "GPS_INPUT handler (d96ba2d8) (use --send odometry)")]
