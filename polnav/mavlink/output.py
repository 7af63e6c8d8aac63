"""What the companion puts on the wire for each autopilot: ODOMETRY (or a GPS_INPUT yaw) built
from the filter's attitude and its body-frame error covariance, and how often to send it.

Every rule below was read in the autopilots' source (ArduPilot master as stored at
``GCS_Common.cpp`` 0009b323, ``AP_NavEKF3.h`` 0124f308; PX4 ``ev_yaw_control.cpp`` 2e09b289,
``ev_control.cpp`` b5d1e873, ``EKF2.cpp`` and ``mavlink_receiver.cpp`` as cited); docs/companion.md
lists them with what each means for the numbers sent.

ArduPilot (``GCS_MAVLINK::handle_odometry``, ``AP_VisualOdom_MAV::handle_pose_estimate``,
``NavEKF3_core::writeExtNavData``):

* only ``frame_id`` MAV_FRAME_LOCAL_FRD (20) with ``child_frame_id`` MAV_FRAME_BODY_FRD (12) is
  taken; the quaternion goes to the EKF as is and only its 3-2-1 yaw is used (``writeExtNavData``
  extracts ``yaw_rad`` with ``quat.to_euler``), as an absolute heading in the EKF's NED frame
  (``SelectMagFusion``: ``alignYawAngle`` then ``fuseEulerYaw(EXTNAV)``);
* ``angErr = sqrt(cov[15] + cov[18] + cov[20])`` (unless ``cov[0]`` is NaN, then 0), clamped to
  ``[VISO_YAW_M_NSE, 1.5]`` and used as the yaw sigma no better than 5 deg. Roll and pitch are
  not fused, so this module sends their terms as 0 and ``cov[20]`` the yaw variance we mean;
* a NaN position (or position error) drops the whole sample, so the position is a finite
  placeholder (0, 0, 0) with a 100 m sigma; ``EK3_SRCn_POSXY/POSZ`` must not be ExternalNav
  (``NavEKF3_core::readyToUseExtNav`` uses it only then);
* the velocity is rotated by the quaternion and handed to ``writeExtNavVelData``, which drops a
  NaN velocity: it is sent NaN;
* samples closer than ``extNavIntervalMin_ms`` (20 ms) on ArduPilot's jitter-corrected clock
  are dropped.

PX4 (``MavlinkReceiver::handle_message_odometry``, v1.14 form, read in its copies
``SimulatorMavlink::handle_message_odometry`` and ``dsp_hitl``; ``EKF2::UpdateExtVisionSample``;
``Ekf::controlEvYawFusion``):

* ``frame_id`` MAV_FRAME_LOCAL_NED (1) makes the pose frame NED, which EKF2 needs for a
  north-referenced yaw (``ev_yaw_control.cpp``: an FRD frame resets the yaw and clears
  ``yaw_align``, and is refused while GNSS is fused). The pose frame is only set for a finite
  position (``EKF2::UpdateExtVisionSample``; the default is FRD, ``extVisionSample`` in
  ``common.h``), so a NaN position would make the heading relative: the position is the same
  finite placeholder, and ``EKF2_EV_CTRL`` = 8 (yaw only) keeps it out of the EKF;
* ``estimator_type`` MAV_ESTIMATOR_TYPE_VISION; not NAIVE, or the covariance is ignored;
* the quaternion must be finite, non-zero, every element within 1 + 1e-5 and its norm within
  1e-5 of 1 (``EKF2::UpdateExtVisionSample``);
* ``orientation_var = (cov[15], cov[18], cov[20])`` and the yaw observation is
  ``getEulerYaw(q)``: 3-2-1 when ``|R20| < |R21|``, else 3-1-2 (EKF ``utils``), so ``cov[20]``
  is the variance of the yaw in the sequence PX4 will read.

A GPS_INPUT yaw (``--send gps-input``) is fused by neither as read (see
:func:`gps_input_yaw_message`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.checks import covariance, number, vector
from polnav.errors import PolnavError
from polnav.geometry import euler_zyx_rate_matrix

__all__ = [
    "AUTOPILOTS",
    "PLACEHOLDER_POSITION_VAR_M2",
    "SEND_INTERVAL_S",
    "RateLimiter",
    "attitude_covariance",
    "euler_zyx_error_jacobian",
    "gps_input_yaw_message",
    "odometry_message",
    "pose_covariance_urt",
    "px4_yaw_uses_321",
    "yaw_error_gradient",
]

#: the autopilots whose rules this module follows
AUTOPILOTS = ("ardupilot", "px4")

#: variance (m^2) of the placeholder position: "unknown", 100 m sigma (ArduPilot clamps its
#: position error to 100 m anyway, ``AP_VisualOdom_MAV::handle_pose_estimate``)
PLACEHOLDER_POSITION_VAR_M2 = 1.0e4

#: the shortest spacing the bridge sends at (s): ArduPilot drops external-navigation samples
#: under 20 ms apart (``NavEKF3::extNavIntervalMin_ms``) on its jitter-corrected clock, whose
#: offset moves by the transport jitter, so 5 ms of margin; PX4 drops EV samples closer than
#: ``_min_obs_interval_us`` (about 10.5 ms with EKF2's default 200 ms delay horizon,
#: ``EstimatorInterface::setExtVisionData``)
SEND_INTERVAL_S = 0.025

_FRAME_LOCAL_NED = 1  # MAV_FRAME_LOCAL_NED
_FRAME_LOCAL_FRD = 20  # MAV_FRAME_LOCAL_FRD
_FRAME_BODY_FRD = 12  # MAV_FRAME_BODY_FRD
_ESTIMATOR_VISION = 2  # MAV_ESTIMATOR_TYPE_VISION
_GPS_INPUT_IGNORE_ALL = 0xFF  # every GPS_INPUT_IGNORE_FLAG_* (alt, dops, velocities, accuracies)


def _autopilot(autopilot: str) -> str:
    if autopilot not in AUTOPILOTS:
        raise PolnavError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    return autopilot


def _unit_quaternion(q_nb: ArrayLike) -> NDArray[np.float64]:
    """``q_nb`` normalized, scalar part made non-negative (the same rotation)."""
    q = vector(q_nb, 4, "q_nb")
    n = float(np.linalg.norm(q))
    if not 0.5 < n < 2.0:
        raise PolnavError(f"q_nb must be a unit quaternion [w, x, y, z], got norm {n:.6g}")
    q = q / n
    return -q if q[0] < 0 else q


def _rotation(q: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_zyx_error_jacobian(q_nb: ArrayLike) -> NDArray[np.float64]:
    """``W`` (3x3): a small body-frame attitude error ``dtheta`` (the filter's right error,
    ``q = q_hat (x) Exp(dtheta)``) changes the ZYX angles (roll, pitch, yaw) by ``W dtheta``.
    It is the body-rate-to-Euler-rate matrix ``[[1, sr tp, cr tp], [0, cr, -sr], [0, sr/cp,
    cr/cp]]``; singular at pitch +-90 deg (raises within 1e-6 of it)."""
    R = _rotation(_unit_quaternion(q_nb))
    roll = math.atan2(R[2, 1], R[2, 2])
    cp = math.hypot(R[2, 1], R[2, 2])
    if cp < 1e-6:
        raise PolnavError("the ZYX angles are singular at pitch +-90 deg: no Euler covariance there")
    return euler_zyx_rate_matrix(roll, math.atan2(-R[2, 0], cp))


def px4_yaw_uses_321(q_nb: ArrayLike) -> bool:
    """Whether PX4 reads this attitude's yaw as 3-2-1 (else 3-1-2): ``|R20| < |R21|``
    (``shouldUse321RotationSequence``, EKF ``utils.hpp``)."""
    R = _rotation(_unit_quaternion(q_nb))
    return abs(R[2, 0]) < abs(R[2, 1])


def yaw_error_gradient(q_nb: ArrayLike, sequence: str = "321") -> NDArray[np.float64]:
    """The change of the yaw per body-frame error ``dtheta`` (a row, 3): the yaw is
    ``atan2(R10, R00)`` for ``"321"`` (ZYX) and ``atan2(-R01, R11)`` for ``"312"`` (PX4's
    ``getEuler321Yaw`` / ``getEuler312Yaw``); ``dR = R [dtheta]x`` gives
    ``d R_ij = (e_j x R_i) . dtheta``."""
    R = _rotation(_unit_quaternion(q_nb))
    if sequence == "321":
        (ia, ja, sa), (ib, jb) = (1, 0, 1.0), (0, 0)
    elif sequence == "312":
        (ia, ja, sa), (ib, jb) = (0, 1, -1.0), (1, 1)
    else:
        raise PolnavError(f"sequence must be '321' or '312', got {sequence!r}")

    def grad(i: int, j: int) -> NDArray[np.float64]:  # -(R_i [e_j]x) = e_j x R_i, as a row
        return np.cross(np.eye(3)[j], R[i])

    a, b = sa * R[ia, ja], R[ib, jb]
    return (b * sa * grad(ia, ja) - a * grad(ib, jb)) / (a * a + b * b)


def attitude_covariance(q_nb: ArrayLike, att_cov_rad2: ArrayLike, yaw_sequence: str = "321") -> NDArray[np.float64]:
    """The covariance (3x3, rad^2) of (roll, pitch, yaw) ZYX angles from the filter's body-frame
    attitude error covariance ``att_cov_rad2`` (its ``P[:3, :3]``): ``J P J^T`` with ``J`` the
    ZYX :func:`euler_zyx_error_jacobian` (``C_euler = W P W^T``), its yaw row that of
    ``yaw_sequence`` (:func:`yaw_error_gradient`)."""
    P = covariance(att_cov_rad2, 3, "att_cov_rad2")
    J = euler_zyx_error_jacobian(q_nb)
    if yaw_sequence != "321":
        J[2] = yaw_error_gradient(q_nb, yaw_sequence)
    C = J @ P @ J.T
    return 0.5 * (C + C.T)


def pose_covariance_urt(cov6: ArrayLike) -> list[float]:
    """The upper triangle, row-major, of a 6x6 pose covariance (x, y, z, roll, pitch, yaw) as
    MAVLink's ``pose_covariance`` (21 floats: index 0 x-x, 15 roll-roll, 18 pitch-pitch, 20
    yaw-yaw)."""
    C = np.asarray(cov6, dtype=np.float64)
    if C.shape != (6, 6):
        raise PolnavError(f"a pose covariance is 6x6, got shape {C.shape}")
    return [float(C[i, j]) for i in range(6) for j in range(i, 6)]


def odometry_message(mav, autopilot: str, time_usec: int, q_nb: ArrayLike, att_cov_rad2: ArrayLike,
                     quality: int, reset_counter: int):
    """An ODOMETRY message (pymavlink, from ``mav``'s dialect) carrying the attitude ``q_nb``
    (scalar-first, body FRD to NED) with the yaw error of ``att_cov_rad2`` (3x3 rad^2, body
    frame, the filter's ``P[:3, :3]``), as ``autopilot`` (``"ardupilot"`` or ``"px4"``) takes it
    (module docstring).

    ``time_usec``: the time ``q_nb`` is valid at, on the companion's clock (the filter's latest
    IMU sample: an attitude propagated past its fix is not the exposure's). ArduPilot maps it to
    its own clock by the fastest arrival of the last 100 samples
    (``GCS_MAVLINK::correct_offboard_timestamp_usec_to_ms``, ``JitterCorrection``) and dates the
    sample ``VISO_DELAY_MS`` before that (``NavEKF3_core::writeExtNavData``): the delay is the
    attitude's age on arrival. PX4 maps it with its own TIMESYNC once converged, else takes the
    arrival (``Timesync::sync_stamp``), then ``EKF2_EV_DELAY`` earlier
    (``EstimatorInterface::setExtVisionData``): the delay is 0 (:mod:`polnav.mavlink.params`).
    ``quality``: 0-100 (1 worst, 100 best, 0 unknown; MAVLink's int8 field). ``reset_counter``:
    bumped on a realignment (both autopilots then reset their yaw to the sample), sent modulo
    256. Position is the placeholder (0, 0, 0) of variance :data:`PLACEHOLDER_POSITION_VAR_M2`;
    velocity and angular rates NaN (unknown). Raises within 1e-6 of pitch +-90 deg, where the
    yaw (and its variance) are not defined: send nothing there."""
    ap = _autopilot(autopilot)
    if isinstance(time_usec, bool) or not isinstance(time_usec, (int, np.integer)) or time_usec < 0:
        raise PolnavError(f"time_usec must be a non-negative integer (us), got {time_usec!r}")
    if isinstance(quality, bool) or not isinstance(quality, (int, np.integer)) or not 0 <= quality <= 100:
        raise PolnavError(f"quality must be an integer 0-100, got {quality!r}")
    if isinstance(reset_counter, bool) or not isinstance(reset_counter, (int, np.integer)) or reset_counter < 0:
        raise PolnavError(f"reset_counter must be a non-negative integer, got {reset_counter!r}")
    q = _unit_quaternion(q_nb)
    cov6 = np.zeros((6, 6))
    cov6[:3, :3] = np.eye(3) * PLACEHOLDER_POSITION_VAR_M2
    if ap == "ardupilot":
        # ArduPilot sums the three attitude variances into one yaw error: roll and pitch 0
        cov6[5, 5] = attitude_covariance(q, att_cov_rad2)[2, 2]
        frame = _FRAME_LOCAL_FRD
    else:
        cov6[3:, 3:] = attitude_covariance(q, att_cov_rad2, "321" if px4_yaw_uses_321(q) else "312")
        frame = _FRAME_LOCAL_NED
    nan = math.nan
    vel_cov = [nan] + [0.0] * 20  # NaN first: unknown
    return mav.odometry_encode(int(time_usec), frame, _FRAME_BODY_FRD, 0.0, 0.0, 0.0, [float(v) for v in q],
                               nan, nan, nan, nan, nan, nan, pose_covariance_urt(cov6), vel_cov,
                               reset_counter=int(reset_counter) % 256, estimator_type=_ESTIMATOR_VISION,
                               quality=int(quality))


def gps_input_yaw_message(mav, time_usec: int, yaw_rad: float, gps_id: int = 0):
    """A GPS_INPUT carrying only a heading, ``yaw_rad`` (from north toward east): ``yaw`` in
    centidegrees 1-36000 (0 means "no yaw", north is 36000; ``AP_GPS_MAV::handle_msg`` takes
    ``packet.yaw != 0`` and ``wrap_360(yaw * 0.01)``), ``fix_type`` 0 (no GPS) so no position is
    used, every ``ignore_flags`` bit set, latitude and longitude 0, no satellites.

    As read, neither autopilot fuses it: ArduPilot fuses a GPS yaw only from the selected GPS
    with a 3D fix (``NavEKF3_core::readGpsYawData``), which a yaw-only message cannot claim
    without its (zero) position being used, and takes no yaw accuracy from GPS_INPUT (10 deg,
    ``AP_GPS::gps_yaw_deg``); PX4's ``MavlinkReceiver::handle_message`` has no GPS_INPUT case
    (d96ba2d8). Prefer ODOMETRY."""
    if isinstance(time_usec, bool) or not isinstance(time_usec, (int, np.integer)) or time_usec < 0:
        raise PolnavError(f"time_usec must be a non-negative integer (us), got {time_usec!r}")
    yaw = number(yaw_rad, "yaw_rad")
    cdeg = int(round(math.degrees(yaw % (2 * math.pi)) * 100.0)) % 36000
    return mav.gps_input_encode(int(time_usec), int(gps_id), _GPS_INPUT_IGNORE_ALL, 0, 0, 0, 0, 0, 0.0,
                                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, yaw=cdeg or 36000)


class RateLimiter:
    """Lets a sample through when it is at least ``min_interval_s`` after the last one let
    through (times in s on one clock; default :data:`SEND_INTERVAL_S`). A time earlier than
    the last (a clock jump, a restart) is let through and restarts the spacing."""

    def __init__(self, min_interval_s: float = SEND_INTERVAL_S) -> None:
        self.min_interval_s = number(min_interval_s, "min_interval_s", 0.0)
        self._last: float | None = None

    def ready(self, t_s: float) -> bool:
        """Whether a sample at ``t_s`` may be sent now; records it if so."""
        t = number(t_s, "t_s")
        if self._last is not None and self._last <= t < self._last + self.min_interval_s:
            return False
        self._last = t
        return True

    def reset(self) -> None:
        """Forget the last sample (after a reconnect: the next one goes out)."""
        self._last = None
