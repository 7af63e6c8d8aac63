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

__all__ = ["GPS_INPUT_NOT_FUSED", "SENDS", "Param", "required_params"]

#: what ``--send`` may choose
SENDS = ("odometry", "gps-input")

#: what a person is told of ``--send gps-input`` (:func:`polnav.mavlink.output.gps_input_yaw_message`)
GPS_INPUT_NOT_FUSED = ("neither ArduPilot nor PX4 fuses a yaw-only GPS_INPUT as read in their source "
                       "(ArduPilot's EKF3 takes a GPS yaw only with a 3D fix, NavEKF3_core::readGpsYawData; PX4 "
                       "has no GPS_INPUT handler): the heading is sent but not used; use --send odometry")


@dataclass(frozen=True)
class Param:
    """One autopilot parameter: its ``name``, the ``value`` to set and ``why``."""

    name: str
    value: float
    why: str


def _ardupilot_odometry(age_ms: float) -> list[Param]:
    return [
        Param("AHRS_EKF_TYPE", 3, "EKF3: the external-navigation rules followed are NavEKF3's"),
        Param("VISO_TYPE", 1, "MAVLink: AP_VisualOdom::init creates the MAV backend, which passes the attitude "
                              "as sent; not 2 or 3 (IntelT265 / VOXL), whose backend aligns the yaw to the "
                              "AHRS (align_yaw_to_ahrs) (reboot required)"),
        Param("VISO_DELAY_MS", round(min(age_ms, 250.0)),
              "the age of the attitude sent when it arrives, ms (range 0-250): ArduPilot maps time_usec (the "
              "attitude's time) to its clock by the fastest arrival of the last 100 samples "
              "(JitterCorrection::correct_offboard_timestamp_usec) and dates the sample this much earlier "
              "(NavEKF3_core::writeExtNavData)"),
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


def _px4_odometry() -> list[Param]:
    return [
        Param("EKF2_EV_CTRL", 8, "yaw only (bit 3): the ODOMETRY position is a placeholder, velocity NaN"),
        Param("EKF2_MAG_TYPE", 5, "None: no magnetometer heading beside the bridge's (reboot required)"),
        Param("EKF2_EV_DELAY", 0,
              "ms: time_usec is the attitude's own time, which PX4 maps onto its clock once its TIMESYNC with "
              "the companion has converged (Timesync::sync_stamp, 500 exchanges: the companion asks for "
              "them at 10 Hz, so about 50 s); before that PX4 dates a sample at its arrival, a few ms late "
              "(reboot required)"),
        Param("EKF2_EV_NOISE_MD", 0, "use the sample's variance with EKF2_EVA_NOISE as its lower bound"),
        Param("EKF2_EVA_NOISE", 0.05,
              "its minimum (rad): EKF2::UpdateExtVisionSample floors the yaw variance at its square, and "
              "Ekf::controlEvYawFusion again at the parameter itself (a sigma compared with variances, as "
              "written), so PX4's yaw sigma is at least sqrt(0.05) = 0.22 rad"),
        Param("EKF2_EV_QMIN", 1, "samples of quality 0 (unknown) are not fused (ev_control.cpp)"),
        Param("EKF2_HGT_REF", 1, "GNSS (or 0 baro), never 3 (vision): the ODOMETRY position is a placeholder"),
    ]


def required_params(autopilot: str, *, attitude_age_ms: float, send: str) -> list[Param]:
    """The parameters ``autopilot`` (``"ardupilot"`` or ``"px4"``) needs for ``send``
    (``"odometry"`` or ``"gps-input"``), ``attitude_age_ms`` the age of the attitude sent when the
    autopilot receives it (ms, from the time it is valid at, ODOMETRY's ``time_usec``: ArduPilot's
    ``VISO_DELAY_MS``; PX4 needs none, its TIMESYNC maps ``time_usec``). For ``gps-input`` they are
    what the message would need, with the reason it is not fused as read
    (:data:`GPS_INPUT_NOT_FUSED`)."""
    if autopilot not in AUTOPILOTS:
        raise PolnavError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    if send not in SENDS:
        raise PolnavError(f"send must be one of {', '.join(SENDS)}, got {send!r}")
    age = number(attitude_age_ms, "attitude_age_ms", 0.0)
    if send == "odometry":
        return _ardupilot_odometry(age) if autopilot == "ardupilot" else _px4_odometry()
    if autopilot == "ardupilot":
        return [
            Param("GPS2_TYPE", 14, "MAV (AP_GPS.h GPS_TYPE_MAV): a GPS instance fed by GPS_INPUT (AP_GPS_MAV::handle_msg)"),
            Param("EK3_SRC1_YAW", 2, "GPS yaw. Not fused as sent: NavEKF3_core::readGpsYawData takes the "
                                     "yaw of the selected GPS with a 3D fix only, and a yaw-only GPS_INPUT "
                                     "has none (use --send odometry)"),
        ]
    return [Param("EKF2_GPS_CTRL", 15, "GNSS yaw (bit 3). Not fused as sent: PX4's MavlinkReceiver has no "
                                       "GPS_INPUT handler (d96ba2d8) (use --send odometry)")]
