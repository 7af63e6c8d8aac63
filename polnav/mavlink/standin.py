"""An autopilot stand-in to test a companion integration on a bench, before a real autopilot or
SITL: ArduPilot or PX4 on pymavlink over UDP, flying a :func:`polnav.sim.simulate_flight` with
known truth in real time, and judging every ODOMETRY or GPS_INPUT it receives by that autopilot's
acceptance rules as its source states them (docs/companion.md, "The autopilot stand-in").
Imported on its own (``from polnav.mavlink.standin import StandIn``): it loads the simulator.

API (stable; polnav's end-to-end tests and ``polnav bench pipeline`` use it)::

    with StandIn("ardupilot", flight=simulate_flight(30.0, 400.0)) as ap:   # or "px4"
        run_bridge(ap.uri)                   # "udpout:127.0.0.1:<port>"; the bridge speaks first
        ap.fused                             # [Fused(t_s, yaw_rad, sigma_rad, truth_rad, sigma_sent_rad)]
        ap.accepted, ap.rejected             # int, Counter(reason -> n)
        ap.forbidden                         # [(message type, str(message))]: must stay empty
        ap.summary()                         # all counters as a dict

    out = free_udp_port()                    # a free port: a companion's udpin (peer=), or MAVProxy's --out
    with StandIn("px4") as ap, mavproxy(ap.port, out, state_dir):
        run_bridge(f"udpout:127.0.0.1:{out}")    # through MAVProxy, as on a vehicle

* ``StandIn(flavour, port=0, flight=None, *, system_id=1, component_id=1, host="127.0.0.1",
  peer=None, params=None, vehicle=None)``: binds ``host:port`` (0: a free port, see ``.port``)
  and answers whoever sent to it last, as MAVProxy's ``udpin`` does; with ``peer=(host, port)``
  it sends there from the start (the bridge then listens with ``udpin:``). ``flight`` defaults to
  a 60 s, 400 Hz flight of seed 0; its time 0 is the stand-in's start, its UTC the flight's
  ``start_time_s``. ``params`` overrides the autopilot parameters the rules read (default:
  :func:`polnav.mavlink.params.required_params` for ODOMETRY, attitudes 60 ms old, over the defaults in
  :data:`ARDUPILOT_DEFAULTS` / :data:`PX4_DEFAULTS`). ``start()`` / ``stop()`` or ``with``.
* It sends HEARTBEAT at 1 Hz (ArduPilot: autopilot 3, type quadrotor (2) or ``vehicle``; PX4:
  autopilot 12), answers COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL with COMMAND_ACK by the
  autopilot's rules (:meth:`_set_interval`) and then streams the message at that rate (nothing
  is streamed unrequested: a real autopilot also streams its SRn_ / MAV_n defaults), answers
  TIMESYNC requests (``tc1`` 0) with its boot clock in ns. Streams: ArduPilot SCALED_IMU (26),
  RAW_IMU (27); PX4 HIGHRES_IMU (105) and TIMESYNC (111: its own requests, whose answers drive
  :class:`PX4Timesync`); both ATTITUDE (30), ATTITUDE_QUATERNION (31), GLOBAL_POSITION_INT (33),
  GPS_RAW_INT (24), SYSTEM_TIME (2). Its boot clock starts at 0 (``time_boot_ms`` /
  ``time_usec`` since its start); flight data stop when the flight ends.
* Faults: :meth:`reboot` (boot clock back to 0, streams and estimator state forgotten),
  :meth:`drop_link` (neither sends nor hears for S s), :meth:`inject_nan` (NaN in the float
  fields for S s), :meth:`stop_imu`, :meth:`add_second_autopilot` (another system id's
  HEARTBEAT and a wrong ATTITUDE), :meth:`send_foreign` (garbage, MAVLink 1, a bad CRC, another
  vehicle, a truncated frame).
* Records: ``accepted`` / ``rejected`` (every ODOMETRY and GPS_INPUT, reasons below), ``fused``
  (:class:`Fused`: the flight time (s) the autopilot dates the sample at, the yaw and sigma it
  fuses after its floor, the true yaw then in the same Euler sequence, and the yaw sigma the
  message carried as the autopilot reads it), ``last_received`` (the last message of each type),
  ``forbidden`` (state-changing messages: COMMAND_LONG/INT other than SET_MESSAGE_INTERVAL,
  GET_MESSAGE_INTERVAL, REQUEST_MESSAGE; SET_MODE, PARAM_SET, MISSION_*, setpoints, RC override,
  origin/home),
  ``received`` (Counter of message types), ``heartbeats`` ({(sysid, compid): (type,
  autopilot)}), ``odometry_sources`` (Counter of (sysid, compid)), ``interval_requests``
  ([(msg_id, interval_us, result)]), ``statustexts``, ``named_values``, ``bad_data``,
  ``timesync_answered``, ``resets``; ``summary()`` also says whether PX4's own Timesync has
  converged (it then dates ODOMETRY by its ``time_usec``).

The rules (:class:`ArduPilotRules`, :class:`PX4Rules`) model what the source does with a
message up to the EKF's buffer and fusion control; not the EKF state itself (no innovation
gates).
"""

from __future__ import annotations

import math
import select
import shutil
import socket
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2

from polnav.errors import PolnavError
from polnav.mavlink.params import required_params
from polnav.sim import Flight, simulate_flight

__all__ = ["ARDUPILOT_DEFAULTS", "FLAVOURS", "PX4_DEFAULTS", "ArduPilotRules", "Fused", "PX4Rules", "PX4Timesync",
           "StandIn", "Verdict", "euler_yaw", "free_udp_port", "mavproxy"]

FLAVOURS = ("ardupilot", "px4")

#: ArduPilot parameters the rules read, at the values of their var_info (AP_VisualOdom.cpp,
#: AP_NavEKF_Source.cpp), plus EKF3's filter step (s; 400 Hz loop)
ARDUPILOT_DEFAULTS = {"VISO_TYPE": 0, "VISO_DELAY_MS": 10, "VISO_POS_M_NSE": 0.2, "VISO_YAW_M_NSE": 0.2,
                      "VISO_QUAL_MIN": 0, "EK3_SRC1_YAW": 1, "EK3_SRC1_POSXY": 3, "GPS2_TYPE": 0,
                      "EKF_DT_S": 0.0025}
#: PX4 parameters the rules read (params_external_vision.yaml, params_magnetometer.yaml), plus
#: EKF2's step (s, EKF2_PREDICT_US 10 ms), its minimum observation spacing (s, about the
#: 200 ms delay horizon over the observation buffer's 19 intervals,
#: EstimatorInterface::setExtVisionData) and the exchanges its Timesync needs to converge
#: (``CONVERGENCE_WINDOW``, Timesync.hpp; lower it to see the converged dating in a short test)
PX4_DEFAULTS = {"EKF2_EV_CTRL": 0, "EKF2_EV_DELAY": 0.0, "EKF2_EV_NOISE_MD": 0, "EKF2_EVA_NOISE": 0.1,
                "EKF2_EV_QMIN": 0, "EKF2_MAG_TYPE": 0, "EKF_DT_S": 0.01, "MIN_OBS_INTERVAL_S": 0.010,
                "TIMESYNC_CONVERGENCE": 500}

_DEG = math.pi / 180.0
G = 9.80665
_MAG_NED_GAUSS = np.array([0.21, 0.0, 0.43])  # a mid-latitude field, for the IMU messages' magnetometer
_STREAMS = {"ardupilot": (26, 27, 30, 31, 33, 24, 2), "px4": (105, 111, 30, 31, 33, 24, 2)}
_IMU_IDS = frozenset((26, 27, 105))
_HARMLESS_COMMANDS = frozenset((mav2.MAV_CMD_SET_MESSAGE_INTERVAL, mav2.MAV_CMD_GET_MESSAGE_INTERVAL,
                                mav2.MAV_CMD_REQUEST_MESSAGE))
_FORBIDDEN_TYPES = frozenset((
    "SET_MODE", "PARAM_SET", "PARAM_EXT_SET", "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT",
    "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST", "SET_POSITION_TARGET_LOCAL_NED",
    "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET", "RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL",
    "SET_GPS_GLOBAL_ORIGIN", "SET_HOME_POSITION"))


@dataclass(frozen=True)
class Verdict:
    """What the autopilot does with one sample: ``accepted`` into its yaw fusion or not and why
    (``reason``, "" when accepted); the yaw (rad) and its sigma (rad, after the floor) it fuses
    and the time on its boot clock (s) it assigns the sample; the Euler ``sequence`` of the yaw;
    the yaw sigma the message carried as the autopilot reads it, before its floor (rad)."""

    accepted: bool
    reason: str = ""
    yaw_rad: float = math.nan
    yaw_sigma_rad: float = math.nan
    t_boot_s: float = math.nan
    sequence: str = "321"
    sigma_sent_rad: float = math.nan


class Fused(NamedTuple):
    """A sample fused: the flight time (s) the autopilot dates it at, its yaw and the sigma fused
    (rad, after the floor), the true yaw at that time in the same sequence, and the yaw sigma the
    message carried (rad, :attr:`Verdict.sigma_sent_rad`)."""

    t_s: float
    yaw_rad: float
    sigma_rad: float
    truth_rad: float
    sigma_sent_rad: float


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` now, for a companion to listen on (``udpin:HOST:PORT``) with
    the stand-in's ``peer=(host, port)``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@contextmanager
def mavproxy(stand_in_port: int, out_port: int, state_dir: str | Path) -> Iterator[subprocess.Popen]:
    """MAVProxy routing between the stand-in listening on ``stand_in_port`` (its ``--master``,
    which the stand-in answers as whoever sent to it last) and a companion sending to
    ``out_port`` (``--out=udpin``: the companion's ``udpout:127.0.0.1:<out_port>``), as a router
    does on a vehicle: headless, no modules, its state files in ``state_dir``; stopped on exit.
    MAVProxy (``mavproxy.py``) is in polnav's test extra."""
    if shutil.which("mavproxy.py") is None:
        raise PolnavError("mavproxy.py is not installed (pip install 'polnav[test]')")
    proxy = subprocess.Popen(
        ["mavproxy.py", f"--master=udpout:127.0.0.1:{stand_in_port}", f"--out=udpin:127.0.0.1:{out_port}", "--daemon",
         "--non-interactive", "--nowait", "--default-modules=", f"--state-basedir={state_dir}"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=state_dir)
    try:
        yield proxy
    finally:
        proxy.terminate()
        proxy.wait(timeout=10)


def _rejected(reason: str) -> Verdict:
    return Verdict(False, reason)


def euler_yaw(q, sequence: str) -> float:
    """The yaw of ``q`` (w, x, y, z) in ``sequence``: 3-2-1 ``atan2(R10, R00)``, 3-1-2
    ``atan2(-R01, R11)`` (PX4 EKF ``utils.hpp``; ArduPilot ``Quaternion::to_euler``'s yaw is the
    3-2-1 one, ``atan2(2(q0q3 + q1q2), 1 - 2(q2^2 + q3^2))``)."""
    w, x, y, z = (float(v) for v in q)
    if sequence == "321":
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return math.atan2(2.0 * (w * z - x * y), w * w - x * x + y * y - z * z)


def _px4_sequence(q) -> str:
    """``shouldUse321RotationSequence``: 3-2-1 when ``|R20| < |R21|`` (PX4 EKF ``utils.hpp``)."""
    w, x, y, z = (float(v) for v in q)
    return "321" if abs(2.0 * (x * z - w * y)) < abs(2.0 * (y * z + w * x)) else "312"


class JitterCorrection:
    """ArduPilot's ``JitterCorrection::correct_offboard_timestamp_usec`` (AP_RTC, defaults
    ``max_lag_ms`` 500 and ``convergence_loops`` 100 of JitterCorrection.h): an offboard time
    to the local clock by the smallest transport lag seen."""

    def __init__(self, max_lag_ms: int = 500, convergence_loops: int = 100) -> None:
        self.max_lag_us = max_lag_ms * 1000
        self.loops = convergence_loops
        self.offset_us = 0
        self.initialised = False
        self.min_sample_us = 0
        self.counter = 0

    def correct(self, offboard_us: int, local_us: int) -> int:
        diff = local_us - offboard_us
        if not self.initialised or diff < self.offset_us:
            self.offset_us, self.initialised = diff, True
        estimate = offboard_us + self.offset_us
        if estimate + self.max_lag_us < local_us:
            estimate = local_us - self.max_lag_us
            self.offset_us = estimate - offboard_us
        if self.counter == 0:
            self.min_sample_us = diff
        self.counter += 1
        self.min_sample_us = min(self.min_sample_us, diff)
        if self.counter == self.loops:
            self.offset_us, self.counter = self.min_sample_us, 0
        return estimate


class ArduPilotRules:
    """ArduPilot's path for ODOMETRY (``GCS_MAVLINK::handle_odometry`` ->
    ``AP_VisualOdom_MAV::handle_pose_estimate`` -> ``NavEKF3_core::writeExtNavData``; the
    yaw fused by ``SelectMagFusion`` with ``EK3_SRC1_YAW`` = 6) and GPS_INPUT
    (``AP_GPS_MAV::handle_msg``, ``NavEKF3_core::readGpsYawData``)."""

    def __init__(self, params: dict) -> None:
        self.p = params
        self.jitter = JitterCorrection()
        self.last_extnav_ms: int | None = None
        self.last_update_s = -math.inf

    def odometry(self, m, arrival_us: int) -> Verdict:
        p = self.p
        if m.frame_id != mav2.MAV_FRAME_LOCAL_FRD or m.child_frame_id != mav2.MAV_FRAME_BODY_FRD:
            return _rejected("frame")  # handle_odometry: "only support local FRD frame data"
        if p["VISO_TYPE"] != 1:
            return _rejected("viso_type")  # no MAV backend
        c = m.pose_covariance
        pos_err = ang_err = 0.0
        if not math.isnan(c[0]):
            pos_err = math.sqrt(c[0] + c[6] + c[11]) if c[0] + c[6] + c[11] >= 0 else math.nan
            ang_err = math.sqrt(c[15] + c[18] + c[20]) if c[15] + c[18] + c[20] >= 0 else math.nan
        time_ms = (self.jitter.correct(int(m.time_usec), arrival_us) // 1000) & 0xFFFFFFFF
        # handle_pose_estimate: constrain_float(angErr, VISO_YAW_M_NSE, 1.5) (NaN: refused here)
        if math.isnan(ang_err) or math.isnan(pos_err):
            return _rejected("nan_covariance")
        sent = ang_err
        pos_err = min(max(pos_err, p["VISO_POS_M_NSE"]), 100.0)
        ang_err = min(max(ang_err, p["VISO_YAW_M_NSE"]), 1.5)
        self.last_update_s = arrival_us * 1e-6
        if m.quality < p["VISO_QUAL_MIN"]:
            return _rejected("quality")
        # writeExtNavData: NaN position drops the sample; then the 20 ms rate limit (uint32 ms)
        if not all(math.isfinite(v) for v in (m.x, m.y, m.z, pos_err)):
            return _rejected("nan_position")
        if self.last_extnav_ms is not None and ((time_ms - self.last_extnav_ms) & 0xFFFFFFFF) < 20:
            return _rejected("too_soon")
        self.last_extnav_ms = time_ms
        if not all(math.isfinite(v) for v in m.q):
            return _rejected("nan_quaternion")
        if p["EK3_SRC1_YAW"] != 6:
            return _rejected("yaw_source")
        t_ms = time_ms - p["VISO_DELAY_MS"] - int(p["EKF_DT_S"] * 1000) // 2
        return Verdict(True, "", euler_yaw(m.q, "321"), max(ang_err, math.radians(5.0)), t_ms * 1e-3, "321", sent)

    def gps_input(self, m, arrival_us: int) -> Verdict:
        if self.p["GPS2_TYPE"] != 14:
            return _rejected("gps_type")
        if m.yaw == 0:
            return _rejected("no_yaw")  # AP_GPS_MAV: have_yaw = (packet.yaw != 0)
        if m.fix_type < 3:
            return _rejected("fix_below_3d")  # readGpsYawData: status >= GPS_OK_FIX_3D
        if self.p["EK3_SRC1_YAW"] != 2:
            return _rejected("yaw_source")
        # no yaw accuracy in GPS_INPUT: 10 deg (AP_GPS::gps_yaw_deg), at least 5 (readGpsYawData)
        return Verdict(True, "", math.radians((m.yaw * 0.01) % 360.0), math.radians(10.0), arrival_us * 1e-6)

    def healthy(self, now_s: float) -> bool:
        """``AP_VisualOdom_MAV::healthy``: a pose within ``AP_VISUALODOM_TIMEOUT_MS`` (300 ms)."""
        return now_s - self.last_update_s < 0.3


class PX4Timesync:
    """PX4's ``Timesync`` (``src/lib/timesync/Timesync.cpp``): the companion's clock on PX4's,
    from the answers to the TIMESYNC requests PX4 streams (``MavlinkStreamTimesync``: ``tc1`` 0,
    ``ts1`` its boot time in ns). ``update`` takes an answer (``tc1`` the companion's time):
    round trips of 10 ms or more are not used (``MAX_RTT_SAMPLE``); the offset goes through a
    double exponential smoothing whose gains move from 0.05 to 0.003 along a sigmoid over
    ``convergence`` exchanges (``CONVERGENCE_WINDOW``, 500); once converged, more than 10 samples
    in a row over 100 ms from the estimate reset it (``MAX_DEVIATION_SAMPLE``,
    ``MAX_CONSECUTIVE_HIGH_DEVIATION``: a time jump on the companion). ``stamp`` is
    ``sync_stamp``: a companion time on PX4's clock once converged, the arrival before."""

    def __init__(self, convergence: int = 500) -> None:
        self.convergence = int(convergence)
        self.reset()

    def reset(self) -> None:
        """``reset_filter``."""
        self.sequence = 0
        self.offset_us = self.skew_us = 0.0
        self.high_deviation = 0

    @property
    def converged(self) -> bool:
        return self.sequence >= self.convergence

    def update(self, now_us: int, tc1_ns: int, ts1_ns: int) -> None:
        offset = int((ts1_ns // 1000 + now_us - (tc1_ns // 1000) * 2) / 2)  # PX4 minus companion (us)
        if now_us - ts1_ns // 1000 >= 10_000:
            return
        if self.converged and abs(self.offset_us - offset) > 100_000:
            self.high_deviation += 1
            if self.high_deviation > 10:
                self.reset()
            return
        gain = 0.003
        if not self.converged:
            p = 1.0 - math.exp(0.5 * (1.0 - 1.0 / (1.0 - self.sequence / self.convergence)))
            gain = p * 0.003 + (1.0 - p) * 0.05
        if self.sequence == 0:
            self.offset_us = float(offset)
        else:
            prev = self.offset_us
            self.offset_us = gain * offset + (1.0 - gain) * (self.offset_us + self.skew_us)
            self.skew_us = gain * (self.offset_us - prev) + (1.0 - gain) * self.skew_us
        self.sequence += 1
        self.high_deviation = 0

    def stamp(self, time_usec: int, now_us: int) -> int:
        """The sample's time on PX4's clock (us)."""
        return int(time_usec + self.offset_us) if self.converged else now_us


class PX4Rules:
    """PX4's path for ODOMETRY (``MavlinkReceiver::handle_message_odometry``,
    ``EKF2::UpdateExtVisionSample``, ``EstimatorInterface::setExtVisionData``,
    ``Ekf::controlExternalVisionFusion`` and ``Ekf::controlEvYawFusion``); GPS_INPUT has no
    handler. ODOMETRY is dated by ``Timesync::sync_stamp(time_usec)`` (:class:`PX4Timesync`):
    its arrival until PX4's own TIMESYNC with the companion has converged, its ``time_usec`` on
    PX4's clock after; then ``EKF2_EV_DELAY`` earlier."""

    EV_MAX_INTERVAL_S = 0.2  # EV_MAX_INTERVAL (EKF common.h)

    def __init__(self, params: dict) -> None:
        self.p = params
        self.newest_s: float | None = None
        self.prev_s = -math.inf
        self.prev_reset: int | None = None
        self.active = False
        self.last_fuse_s = -math.inf
        self.resets = 0
        self.timesync = PX4Timesync(params["TIMESYNC_CONVERGENCE"])

    def odometry(self, m, arrival_us: int) -> Verdict:
        p = self.p
        if m.estimator_type not in (mav2.MAV_ESTIMATOR_TYPE_UNKNOWN, mav2.MAV_ESTIMATOR_TYPE_NAIVE,
                                    mav2.MAV_ESTIMATOR_TYPE_VISION, mav2.MAV_ESTIMATOR_TYPE_VIO):
            return _rejected("estimator_type")  # MOCAP goes to another topic, others are refused
        finite_pos = all(math.isfinite(v) for v in (m.x, m.y, m.z))
        ned = finite_pos and m.frame_id in (mav2.MAV_FRAME_LOCAL_NED, mav2.MAV_FRAME_LOCAL_ENU)
        q = np.array(m.q, dtype=np.float32)
        norm = float(np.linalg.norm(q))
        if not (np.all(np.isfinite(q)) and np.any(q != 0) and np.all(np.abs(q) <= 1 + 1e-5)
                and abs(1.0 - norm) <= 1e-5):
            return _rejected("quaternion")  # EKF2::UpdateExtVisionSample orientation_valid
        var = math.nan if m.estimator_type == mav2.MAV_ESTIMATOR_TYPE_NAIVE else float(m.pose_covariance[20])
        sent = math.sqrt(var) if var >= 0 else math.nan
        eva = p["EKF2_EVA_NOISE"]
        var = max(eva * eva, var) if p["EKF2_EV_NOISE_MD"] == 0 and math.isfinite(var) else eva * eva
        t = self.timesync.stamp(int(m.time_usec), arrival_us) * 1e-6 - p["EKF2_EV_DELAY"] * 1e-3 - p["EKF_DT_S"] / 2
        if self.newest_s is not None and t < self.newest_s + p["MIN_OBS_INTERVAL_S"]:
            return _rejected("too_soon")  # setExtVisionData
        self.newest_s = t
        return self._fuse(m, q, var, t, ned, sent)

    def _fuse(self, m, q, var: float, t: float, ned: bool, sent: float) -> Verdict:
        p = self.p
        quality_ok = p["EKF2_EV_QMIN"] <= 0 or m.quality >= p["EKF2_EV_QMIN"]
        if self.active and t - self.prev_s > 2 * self.EV_MAX_INTERVAL_S:
            self.active = False  # controlExternalVisionFusion: "vision data stopped"
        starting = quality_ok and t - self.prev_s < self.EV_MAX_INTERVAL_S
        reset = self.prev_reset is not None and m.reset_counter != self.prev_reset
        if quality_ok:
            self.prev_s, self.prev_reset = t, m.reset_counter
        if not p["EKF2_EV_CTRL"] & 8:
            return _rejected("ev_ctrl")
        if not ned:
            return _rejected("pose_frame_not_ned")  # FRD: a relative yaw, refused while GNSS is fused
        if not quality_ok:
            return _rejected("quality")
        if not self.active:
            if not (starting and t - self.last_fuse_s > 1.0):
                return _rejected("ev_yaw_not_started")
            self.active = True
        elif reset:
            self.resets += 1
        seq = _px4_sequence(q)
        obs_var = max(var, p["EKF2_EVA_NOISE"], 0.01**2)  # ev_yaw_control.cpp, as written
        self.last_fuse_s = t
        return Verdict(True, "", euler_yaw(q, seq), math.sqrt(obs_var), t, seq, sent)

    def gps_input(self, m, arrival_us: int) -> Verdict:
        return _rejected("no_gps_input_handler")  # MavlinkReceiver::handle_message (d96ba2d8)


class _Out:
    """pymavlink's file: datagrams to the peer, none while the link is down."""

    def __init__(self, stand_in: StandIn) -> None:
        self.s = stand_in

    def write(self, buf: bytes) -> None:
        s = self.s
        if s.peer is not None and not s.link_down():
            try:
                s.sock.sendto(bytes(buf), s.peer)
            except OSError:
                pass


class StandIn:
    """An ArduPilot or PX4 stand-in on UDP (module docstring)."""

    def __init__(self, flavour: str, port: int = 0, flight: Flight | None = None, *, system_id: int = 1,
                 component_id: int = 1, host: str = "127.0.0.1", peer: tuple[str, int] | None = None,
                 params: dict | None = None, vehicle: int | None = None) -> None:
        if flavour not in FLAVOURS:
            raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")
        self.flavour = flavour
        self.flight = flight if flight is not None else simulate_flight(60.0, 400.0, seed=0)
        self.system_id, self.component_id = system_id, component_id
        base = dict(ARDUPILOT_DEFAULTS if flavour == "ardupilot" else PX4_DEFAULTS)
        base.update({q.name: q.value for q in required_params(flavour, attitude_age_ms=60.0, send="odometry")})
        base.update(params or {})
        self.params = base
        self.vehicle = vehicle if vehicle is not None else mav2.MAV_TYPE_QUADROTOR
        self.autopilot = mav2.MAV_AUTOPILOT_ARDUPILOTMEGA if flavour == "ardupilot" else mav2.MAV_AUTOPILOT_PX4
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.host, self.port = self.sock.getsockname()
        self.peer = peer
        self._mav = mav2.MAVLink(_Out(self), system_id, component_id)
        self._mav.robust_parsing = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._boot0 = self._t0
        self._drop_until = -math.inf
        self._nan_until = -math.inf
        self._imu_stopped_until = -math.inf
        self._second: list[tuple[int, mav2.MAVLink]] = []
        self.streams: dict[int, float] = {}
        self._due: dict[int, float] = {}
        self._next_heartbeat = self._t0
        self._rules = self._new_rules()
        self.accepted = 0
        self.rejected: Counter = Counter()
        self.fused: list[Fused] = []
        self.last_received: dict[str, Any] = {}
        self.forbidden: list[tuple[str, str]] = []
        self.received: Counter = Counter()
        self.heartbeats: dict[tuple[int, int], tuple[int, int]] = {}
        self.odometry_sources: Counter = Counter()
        self.interval_requests: list[tuple[int, int, int]] = []
        self.statustexts: list[str] = []
        self.named_values: list[tuple[str, float]] = []
        self.bad_data = 0
        self.timesync_answered = 0
        self.reboots = 0

    # -- life -----------------------------------------------------------------------------------
    @property
    def uri(self) -> str:
        """The pymavlink URI a bridge uses to reach this stand-in."""
        return f"udpout:{self.host}:{self.port}"

    def start(self) -> StandIn:
        self._t0 = self._boot0 = time.monotonic()
        self._next_heartbeat = self._t0
        self._thread = threading.Thread(target=self._run, name=f"standin-{self.flavour}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.sock.close()

    def __enter__(self) -> StandIn:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- clocks ---------------------------------------------------------------------------------
    def boot_s(self, now: float | None = None) -> float:
        """The autopilot's boot clock (s since its start or last reboot)."""
        return (time.monotonic() if now is None else now) - self._boot0

    def flight_s(self, now: float | None = None) -> float:
        """Flight time (s) now: 0 at the stand-in's start."""
        return (time.monotonic() if now is None else now) - self._t0

    def link_down(self) -> bool:
        return time.monotonic() < self._drop_until

    # -- faults ---------------------------------------------------------------------------------
    def reboot(self) -> None:
        """Boot clock back to 0; requested streams, estimator and time-sync state forgotten."""
        with self._lock:
            self._boot0 = time.monotonic()
            self.streams.clear()
            self._due.clear()
            self._rules = self._new_rules()
            self.reboots += 1

    def drop_link(self, seconds: float) -> None:
        """Neither send nor hear anything for ``seconds`` (returns at once)."""
        self._drop_until = time.monotonic() + seconds

    def inject_nan(self, seconds: float) -> None:
        """NaN in the float fields of ATTITUDE, ATTITUDE_QUATERNION and HIGHRES_IMU for
        ``seconds``."""
        self._nan_until = time.monotonic() + seconds

    def stop_imu(self, seconds: float = math.inf) -> None:
        """The IMU stream stops for ``seconds`` (requested or not)."""
        self._imu_stopped_until = time.monotonic() + seconds

    def add_second_autopilot(self, system_id: int = 2) -> None:
        """Another autopilot on the link: its HEARTBEAT at 1 Hz and an ATTITUDE 90 deg off."""
        self._second.append((system_id, mav2.MAVLink(_Out(self), system_id, 1)))

    def send_foreign(self) -> None:
        """Foreign and malformed traffic, once: garbage bytes, a MAVLink 1 HEARTBEAT from a GCS
        (sysid 255), an ATTITUDE with a broken CRC, an ATTITUDE from another vehicle (sysid 42),
        a truncated frame. The garbage holds no MAVLink start byte (0xFD, 0xFE), so that it cannot
        swallow the messages after it: each kind reaches the peer every time."""
        out = _Out(self)
        out.write(b"this is not MAVLink, " + bytes(range(0x21, 0x7F))[:40])
        out.write(mav1.MAVLink_heartbeat_message(mav1.MAV_TYPE_GCS, mav1.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
                  .pack(mav1.MAVLink(None, 255, 190)))
        att = mav2.MAVLink_attitude_message(0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav2.MAVLink(None, self.system_id, 1))
        out.write(att[:-1] + bytes([att[-1] ^ 0xFF]))
        out.write(mav2.MAVLink_attitude_message(0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0).pack(mav2.MAVLink(None, 42, 1)))
        out.write(att[: len(att) // 2])

    # -- what it saw ----------------------------------------------------------------------------
    @property
    def resets(self) -> int:
        """Yaw resets to a sample (a new reset_counter, PX4)."""
        return getattr(self._rules, "resets", 0)

    def summary(self) -> dict:
        """The counters as a plain dict."""
        with self._lock:
            return {"flavour": self.flavour, "accepted": self.accepted, "rejected": dict(self.rejected),
                    "fused": len(self.fused), "forbidden": [t for t, _ in self.forbidden],
                    "received": dict(self.received), "heartbeats": dict(self.heartbeats),
                    "odometry_sources": dict(self.odometry_sources), "streams_hz": {
                        k: 1.0 / v for k, v in self.streams.items() if v > 0},
                    "bad_data": self.bad_data, "timesync_answered": self.timesync_answered,
                    "reboots": self.reboots, "resets": self.resets,
                    "px4_timesync_converged": self._rules.timesync.converged if self.flavour == "px4" else None}

    # -- the loop -------------------------------------------------------------------------------
    def _new_rules(self):
        return ArduPilotRules(self.params) if self.flavour == "ardupilot" else PX4Rules(self.params)

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                wake = self._send_due(now)
            timeout = max(0.0, min(wake - time.monotonic(), 0.05))
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if ready:
                self._receive()

    def _send_due(self, now: float) -> float:
        """Send what is due; the time of the next thing to send."""
        if now >= self._next_heartbeat:
            self._next_heartbeat += 1.0
            self._mav.heartbeat_send(self.vehicle, self.autopilot, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                     mav2.MAV_STATE_ACTIVE)
            for sysid, mav in self._second:
                mav.heartbeat_send(self.vehicle, self.autopilot, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                   mav2.MAV_STATE_ACTIVE)
                mav.attitude_send(int(self.boot_s(now) * 1000), 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0)
        wake = self._next_heartbeat
        for msg_id, interval in self.streams.items():
            due = self._due.get(msg_id, now)
            if now >= due:
                # keep the phase; after a stall (a dropped link) do not burst
                self._due[msg_id] = due + interval if due + interval > now else now + interval
                self._stream(msg_id, now)
            wake = min(wake, self._due[msg_id])
        return wake

    def _stream(self, msg_id: int, now: float) -> None:
        f = self.flight
        tf = self.flight_s(now)
        if msg_id == 2:
            self._mav.system_time_send(int((f.start_time_s + tf) * 1e6), int(self.boot_s(now) * 1000) & 0xFFFFFFFF)
            return
        if msg_id == 111:  # PX4's own request (MavlinkStreamTimesync)
            self._mav.timesync_send(0, int(self.boot_s(now) * 1e9))
            return
        if not 0.0 <= tf <= f.t[-1] or (msg_id in _IMU_IDS and now < self._imu_stopped_until):
            return
        nan = now < self._nan_until
        boot_ms = int(self.boot_s(now) * 1000) & 0xFFFFFFFF
        boot_us = int(self.boot_s(now) * 1e6)
        k = min(int(tf * f.imu_rate_hz), f.n - 1)
        if msg_id in _IMU_IDS:
            gyro, acc = f.gyro_meas[k], f.acc_meas[k]
            mag = f.R_nb_at(tf)[0].T @ _MAG_NED_GAUSS
            if msg_id == 105:
                vals = [math.nan] * 9 if nan else [*acc, *gyro, *mag]
                self._mav.highres_imu_send(boot_us, *vals, 1013.25, 0.0, 0.0, 20.0, 0x1FF)
            else:
                ints = [int(round(v)) for v in (*(acc / G * 1000.0), *(gyro * 1000.0), *(mag * 1000.0))]
                if msg_id == 26:
                    self._mav.scaled_imu_send(boot_ms, *ints)
                else:
                    self._mav.raw_imu_send(boot_us, *ints)
            return
        q = f.q_at(tf)[0]
        roll, pitch, yaw = f.euler_at(tf)[0]
        if msg_id == 30:
            vals = [math.nan] * 3 if nan else [roll, pitch, yaw]
            self._mav.attitude_send(boot_ms, *vals, *f.omega_body[k])
        elif msg_id == 31:
            self._mav.attitude_quaternion_send(boot_ms, *([math.nan] * 4 if nan else q), *f.omega_body[k])
        else:
            n, e, d = f.pos_ned[k]
            vn, ve, vd = f.vel_ned[k]
            lat = int(round((f.lat_deg + n / 111320.0) * 1e7))
            lon = int(round((f.lon_deg + e / (111320.0 * math.cos(math.radians(f.lat_deg)))) * 1e7))
            alt_mm = int(round((f.alt_m - d) * 1000))
            if msg_id == 33:
                self._mav.global_position_int_send(boot_ms, lat, lon, alt_mm, int(round(-d * 1000)),
                                                   int(round(vn * 100)), int(round(ve * 100)), int(round(vd * 100)),
                                                   int(round(math.degrees(yaw) * 100)) % 36000)
            else:
                cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000
                self._mav.gps_raw_int_send(boot_us, 3, lat, lon, alt_mm, 100, 150, int(round(math.hypot(vn, ve) * 100)),
                                           cog, 12)

    def _receive(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, OSError):
                return
            if self.link_down():
                continue
            arrival_us = int(self.boot_s() * 1e6)
            try:
                msgs = self._mav.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed input even when robust
                msgs = []
                self.bad_data += 1
            with self._lock:
                if self.peer is None:
                    self._next_heartbeat = time.monotonic()  # say who it is at once
                if self.peer is None or msgs:
                    self.peer = addr
                for m in msgs:
                    self._handle(m, arrival_us)

    def _handle(self, m, arrival_us: int) -> None:
        kind = m.get_type()
        self.received[kind] += 1
        self.last_received[kind] = m
        if kind == "BAD_DATA":
            self.bad_data += 1
        elif kind == "HEARTBEAT":
            self.heartbeats[(m.get_srcSystem(), m.get_srcComponent())] = (m.type, m.autopilot)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if m.command not in _HARMLESS_COMMANDS:
                self.forbidden.append((kind, str(m)))
            elif m.command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
                self._set_interval(m)
        elif kind in _FORBIDDEN_TYPES:
            self.forbidden.append((kind, str(m)))
        elif kind == "TIMESYNC" and m.tc1 == 0:
            self._mav.timesync_send(arrival_us * 1000, m.ts1)
            self.timesync_answered += 1
        elif kind == "TIMESYNC" and self.flavour == "px4":  # an answer to its own (MavlinkTimesync)
            self._rules.timesync.update(arrival_us, m.tc1, m.ts1)
        elif kind == "STATUSTEXT":
            self.statustexts.append(m.text)
        elif kind == "NAMED_VALUE_FLOAT":
            self.named_values.append((m.name, m.value))
        elif kind in ("ODOMETRY", "GPS_INPUT"):
            if kind == "ODOMETRY":
                self.odometry_sources[(m.get_srcSystem(), m.get_srcComponent())] += 1
                verdict = self._rules.odometry(m, arrival_us)
            else:
                verdict = self._rules.gps_input(m, arrival_us)
            self._record(verdict)

    def _record(self, v: Verdict) -> None:
        if not v.accepted:
            self.rejected[v.reason] += 1
            return
        self.accepted += 1
        tf = v.t_boot_s + (self._boot0 - self._t0)
        truth = math.nan
        if self.flight.t[0] <= tf <= self.flight.t[-1]:
            truth = euler_yaw(self.flight.q_at(tf)[0], v.sequence)
        self.fused.append(Fused(tf, v.yaw_rad, v.yaw_sigma_rad, truth, v.sigma_sent_rad))

    def _set_interval(self, m) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL as each autopilot answers it: ArduPilot
        ``GCS_MAVLINK::handle_command_set_message_interval`` / ``set_message_interval`` (param3
        must be 0; unknown id DENIED; -1 stops, 0 default (none here), < 1 ms is 1 ms, ms
        truncated, at most 60 s); PX4 ``MavlinkReceiver::set_message_interval`` (interval < 0
        stops, > 0 sets, 0 default; unknown stream or HEARTBEAT FAILED; the target must be this
        system and component or all, else FAILED)."""
        msg_id, interval_us = int(round(m.param1)), m.param2
        ours = m.target_system == self.system_id and m.target_component in (0, self.component_id)
        if self.flavour == "ardupilot":
            if m.target_system not in (0, self.system_id):
                return  # routed elsewhere, no answer
            if m.param3 != 0 or msg_id not in _STREAMS["ardupilot"] or (interval_us < 0 and interval_us != -1):
                result = mav2.MAV_RESULT_DENIED
            else:
                ms = 0 if interval_us <= 0 else 1 if interval_us < 1000 else min(int(interval_us) // 1000, 60000)
                self._set_stream(msg_id, ms * 1e-3)
                result = mav2.MAV_RESULT_ACCEPTED
        elif not ours or msg_id not in _STREAMS["px4"]:
            result = mav2.MAV_RESULT_FAILED
        else:
            self._set_stream(msg_id, interval_us * 1e-6 if interval_us > 1e-5 else 0.0)
            result = mav2.MAV_RESULT_ACCEPTED
        self.interval_requests.append((msg_id, int(interval_us), result))
        self._mav.command_ack_send(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())

    def _set_stream(self, msg_id: int, interval_s: float) -> None:
        if interval_s > 0:
            self.streams[msg_id] = interval_s
            self._due.setdefault(msg_id, time.monotonic())
        else:
            self.streams.pop(msg_id, None)
            self._due.pop(msg_id, None)
