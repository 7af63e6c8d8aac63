"""The MAVLink encoders (polnav.mavlink.output) against the autopilots' rules with exact inputs:
covariance indices, quaternion order, frames, NaN handling, the yaw sigma each autopilot derives
(its rules as polnav.mavlink.standin models them from the source), the rate limiter, and the printed
parameters (polnav.mavlink.params)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.geometry import euler_zyx_from_quat, quat_from_euler_zyx
from polnav.mavlink import (
    PLACEHOLDER_POSITION_VAR_M2,
    SEND_INTERVAL_S,
    RateLimiter,
    attitude_covariance,
    euler_zyx_error_jacobian,
    gps_input_yaw_message,
    odometry_message,
    pose_covariance_urt,
    px4_yaw_uses_321,
    required_params,
    yaw_error_gradient,
)
from polnav.mavlink.standin import ARDUPILOT_DEFAULTS, PX4_DEFAULTS, ArduPilotRules, PX4Rules, euler_yaw

MAV = mav2.MAVLink(None, 1, 197)


def wire(msg):
    """``msg`` as the autopilot decodes it (float32 fields)."""
    return MAV.decode(bytearray(msg.pack(MAV)))


def rules(autopilot: str, **over):
    base = dict(ARDUPILOT_DEFAULTS if autopilot == "ardupilot" else PX4_DEFAULTS)
    base.update({p.name: p.value for p in required_params(autopilot, attitude_age_ms=60.0, send="odometry")})
    base.update(over)
    return ArduPilotRules(base) if autopilot == "ardupilot" else PX4Rules(base)


def body_cov(sig_deg) -> np.ndarray:
    return np.diag(np.radians(sig_deg) ** 2)


def q_body_error(q, dtheta) -> np.ndarray:
    """``q (x) Exp(dtheta)``, scalar first."""
    r = Rotation.from_quat(np.asarray(q)[[1, 2, 3, 0]]) * Rotation.from_rotvec(dtheta)
    return r.as_quat()[[3, 0, 1, 2]]


angles = st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi))


def test_pose_covariance_is_the_upper_triangle_row_major():
    C = np.array([[10.0 * i + j for j in range(6)] for i in range(6)])
    urt = pose_covariance_urt(C)
    assert len(urt) == 21
    assert (urt[0], urt[6], urt[11], urt[15], urt[18], urt[20]) == (0.0, 11.0, 22.0, 33.0, 44.0, 55.0)
    assert urt[1] == 1.0 and urt[5] == 5.0 and urt[16] == 34.0 and urt[19] == 45.0
    with pytest.raises(PolnavError):
        pose_covariance_urt(np.eye(3))


@given(angles)
@settings(max_examples=60, deadline=None)
def test_the_zyx_error_jacobian_is_the_derivative_of_the_angles(rpy):
    q = quat_from_euler_zyx(*rpy)
    W = euler_zyx_error_jacobian(q)
    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        plus = np.array(euler_zyx_from_quat(q_body_error(q, d)))
        minus = np.array(euler_zyx_from_quat(q_body_error(q, -d)))
        diff = (plus - minus + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(diff / (2 * h), W[:, k], atol=1e-6)
    np.testing.assert_allclose(yaw_error_gradient(q, "321"), W[2], atol=1e-12)


@given(angles)
@settings(max_examples=60, deadline=None)
def test_the_312_yaw_gradient_is_the_derivative_of_px4s_312_yaw(rpy):
    q = quat_from_euler_zyx(*rpy)
    g = yaw_error_gradient(q, "312")
    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        diff = math.remainder(euler_yaw(q_body_error(q, d), "312") - euler_yaw(q_body_error(q, -d), "312"),
                              2 * math.pi)
        assert diff / (2 * h) == pytest.approx(g[k], abs=1e-6)


def test_euler_covariance_is_w_p_w_transpose_and_refuses_the_singularity():
    q = quat_from_euler_zyx(0.4, -0.3, 2.0)
    P = np.array([[4e-4, 1e-5, 0.0], [1e-5, 2e-4, -3e-5], [0.0, -3e-5, 9e-4]])
    W = euler_zyx_error_jacobian(q)
    np.testing.assert_allclose(attitude_covariance(q, P), W @ P @ W.T, rtol=1e-12)
    level = quat_from_euler_zyx(0.0, 0.0, 1.0)
    np.testing.assert_allclose(attitude_covariance(level, P), P, atol=1e-15)  # level: body errors are Euler errors
    with pytest.raises(PolnavError, match="pitch"):
        euler_zyx_error_jacobian(quat_from_euler_zyx(0.0, math.pi / 2, 0.0))
    with pytest.raises(PolnavError):
        attitude_covariance(q, -P)


@pytest.mark.parametrize("autopilot,frame", [("ardupilot", 20), ("px4", 1)])
def test_frames_quaternion_order_and_placeholder_position(autopilot, frame):
    q = quat_from_euler_zyx(0.2, 0.1, -2.5)
    m = wire(odometry_message(MAV, autopilot, 1_234_567, -1.5 * q, body_cov([1, 1, 3]), 77, 3))
    assert (m.frame_id, m.child_frame_id, m.estimator_type) == (frame, 12, mav2.MAV_ESTIMATOR_TYPE_VISION)
    np.testing.assert_allclose(m.q, q, atol=1e-7)  # [w, x, y, z], normalized, w >= 0
    assert m.q[0] > 0 and (m.x, m.y, m.z) == (0.0, 0.0, 0.0)
    assert all(math.isnan(v) for v in (m.vx, m.vy, m.vz, m.rollspeed, m.pitchspeed, m.yawspeed))
    assert math.isnan(m.velocity_covariance[0])
    assert m.pose_covariance[0] == m.pose_covariance[6] == m.pose_covariance[11] == PLACEHOLDER_POSITION_VAR_M2
    assert (m.time_usec, m.quality, m.reset_counter) == (1_234_567, 77, 3)


@pytest.mark.parametrize("sig_deg", [[1, 1, 0.5], [2, 3, 4], [0.5, 0.5, 20], [5, 5, 8]])
@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.3), (0.5, 0.1, -2.0), (-0.3, 0.6, 1.0), (0.9, -0.2, 3.0)])
def test_ardupilot_derives_the_yaw_sigma_we_mean_up_to_its_floor(rpy, sig_deg):
    q = quat_from_euler_zyx(*rpy)
    P = body_cov(sig_deg)
    m = wire(odometry_message(MAV, "ardupilot", 10**6, q, P, 80, 0))
    meant = math.sqrt(attitude_covariance(q, P)[2, 2])
    c = m.pose_covariance
    assert c[15] == c[18] == 0.0 and math.sqrt(c[15] + c[18] + c[20]) == pytest.approx(meant, rel=1e-6)
    v = rules("ardupilot").odometry(m, 10**6 + 30_000)
    assert v.accepted
    floor = max(0.05, math.radians(5.0))  # VISO_YAW_M_NSE as printed, writeExtNavData's 5 deg
    assert v.yaw_sigma_rad == pytest.approx(max(meant, floor), rel=1e-6)
    assert v.yaw_rad == pytest.approx(rpy[2], abs=1e-6)


@pytest.mark.parametrize("rpy", [(0.4, 0.05, 0.3), (0.05, 0.6, -2.0), (-0.6, -0.3, 1.0), (0.1, -0.8, 3.0)])
def test_px4_reads_the_yaw_variance_of_the_sequence_it_uses(rpy):
    q = quat_from_euler_zyx(*rpy)
    P = body_cov([3, 4, 25])
    seq = "321" if px4_yaw_uses_321(q) else "312"
    assert seq == ("321" if abs(rpy[0]) > abs(rpy[1]) else "312")  # near level: more roll than pitch
    m = wire(odometry_message(MAV, "px4", 10**6, q, P, 80, 0))
    g = yaw_error_gradient(q, seq)
    assert m.pose_covariance[20] == pytest.approx(g @ P @ g, rel=1e-6)
    r = rules("px4")
    r.odometry(m, 10**6)  # the first EV sample only starts the clock
    m2 = wire(odometry_message(MAV, "px4", 10**6 + 50_000, q, P, 80, 0))
    v = r.odometry(m2, 10**6 + 50_000)
    assert v.accepted and v.sequence == seq
    assert v.yaw_sigma_rad == pytest.approx(max(math.sqrt(g @ P @ g), math.sqrt(0.05)), rel=1e-6)
    assert v.yaw_rad == pytest.approx(euler_yaw(q, seq), abs=1e-6)


def _tilted(v) -> bool:
    """Norm in the encoder's range and pitch off +-90 deg (the ZYX angles' singularity)."""
    n = float(np.linalg.norm(v))
    w, x, y, z = np.asarray(v) / max(n, 1e-9)
    return 0.6 < n < 1.8 and abs(2 * (x * z - w * y)) < 0.999


@given(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(_tilted))
@settings(max_examples=200, deadline=None)
def test_px4_takes_every_quaternion_sent(v):
    m = wire(odometry_message(MAV, "px4", 10**6, np.array(v), body_cov([1, 1, 20]), 80, 0))
    q = np.array(m.q, dtype=np.float32)
    assert abs(1.0 - float(np.linalg.norm(q))) <= 1e-5 and np.all(np.abs(q) <= 1 + 1e-5)


def test_refused_inputs():
    q = quat_from_euler_zyx(0.0, 0.0, 0.0)
    P = body_cov([1, 1, 1])
    for bad in (dict(q_nb=[np.nan, 0, 0, 1]), dict(q_nb=[0, 0, 0, 0]), dict(att_cov_rad2=np.full((3, 3), np.nan)),
                dict(att_cov_rad2=-P), dict(quality=101), dict(quality=-1), dict(reset_counter=-1),
                dict(time_usec=-5), dict(time_usec=1.5), dict(autopilot="inav")):
        args = dict(mav=MAV, autopilot="px4", time_usec=0, q_nb=q, att_cov_rad2=P, quality=50, reset_counter=0)
        args.update(bad)
        with pytest.raises(PolnavError):
            odometry_message(**args)
    assert wire(odometry_message(MAV, "px4", 0, q, P, 50, 300)).reset_counter == 44  # modulo 256


@pytest.mark.parametrize("yaw,cdeg", [(0.0, 36000), (math.pi / 2, 9000), (-math.pi / 2, 27000), (2 * math.pi, 36000),
                                      (math.radians(0.004), 36000), (math.radians(359.996), 36000), (math.radians(359.994), 35999),
                                      (math.radians(0.006), 1)])
def test_gps_input_carries_only_the_yaw_in_centidegrees(yaw, cdeg):
    m = wire(gps_input_yaw_message(MAV, 5_000_000, yaw))
    assert m.yaw == cdeg  # 0 would mean "no yaw": north is 36000
    assert (m.fix_type, m.lat, m.lon, m.satellites_visible, m.ignore_flags) == (0, 0, 0, 0, 0xFF)
    ignored = (mav2.GPS_INPUT_IGNORE_FLAG_ALT | mav2.GPS_INPUT_IGNORE_FLAG_HDOP | mav2.GPS_INPUT_IGNORE_FLAG_VDOP
               | mav2.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | mav2.GPS_INPUT_IGNORE_FLAG_VEL_VERT
               | mav2.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY | mav2.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
               | mav2.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY)
    assert m.ignore_flags == ignored
    with pytest.raises(PolnavError):
        gps_input_yaw_message(MAV, 0, math.nan)


def test_rate_limiter_spacing_clock_jumps_and_reset():
    r = RateLimiter()
    assert r.min_interval_s == SEND_INTERVAL_S
    t = np.arange(0.0, 1.0, 0.01)
    sent = [x for x in t if r.ready(float(x))]
    assert np.all(np.diff(sent) >= SEND_INTERVAL_S - 1e-12) and len(sent) == 34
    assert r.ready(0.5)  # earlier than the last: a clock jump, let through
    assert not r.ready(0.51)
    r.reset()
    assert r.ready(0.51)
    with pytest.raises(PolnavError):
        RateLimiter(-1.0)


@pytest.mark.parametrize("camera_hz", [30.0, 50.0, 100.0])
def test_rate_limited_samples_pass_ardupilots_20_ms_rule_despite_jitter(camera_hz):
    rng = np.random.default_rng(1)
    r, ap = RateLimiter(), rules("ardupilot")
    q, P = quat_from_euler_zyx(0.1, 0.0, 1.0), body_cov([1, 1, 10])
    reasons = []
    for t in np.arange(0.0, 20.0, 1.0 / camera_hz):
        if r.ready(float(t)):
            arrival_us = int((t + 0.060 + rng.uniform(0.0, 0.008)) * 1e6) + 3_000_000  # latency, jitter, clock offset
            v = ap.odometry(wire(odometry_message(MAV, "ardupilot", int(t * 1e6), q, P, 80, 0)), arrival_us)
            reasons.append(v.reason)
    assert reasons and set(reasons) == {""}


def test_required_params_for_odometry():
    ap = {p.name: p.value for p in required_params("ardupilot", attitude_age_ms=72.4, send="odometry")}
    assert ap["VISO_TYPE"] == 1 and ap["EK3_SRC1_YAW"] == 6 and ap["VISO_DELAY_MS"] == 72
    assert all(ap[k] != 6 for k in ("EK3_SRC1_POSXY", "EK3_SRC1_VELXY", "EK3_SRC1_POSZ", "EK3_SRC1_VELZ"))
    assert ap["VISO_YAW_M_NSE"] == 0.05 and ap["AHRS_EKF_TYPE"] == 3 and ap["COMPASS_USE"] == 0
    px = {p.name: p.value for p in required_params("px4", attitude_age_ms=72.4, send="odometry")}
    # PX4 maps time_usec, the attitude's own time, through its TIMESYNC: no delay to add
    assert px["EKF2_EV_CTRL"] == 8 and px["EKF2_MAG_TYPE"] == 5 and px["EKF2_EV_DELAY"] == 0
    assert px["EKF2_EV_NOISE_MD"] == 0 and px["EKF2_HGT_REF"] != 3
    assert required_params("ardupilot", attitude_age_ms=400, send="odometry")[2].value == 250  # its range
    for p in required_params("px4", attitude_age_ms=10, send="odometry"):
        assert p.why and p.name.isupper()


def test_required_params_for_gps_input_say_it_is_not_fused():
    ap = {p.name: p for p in required_params("ardupilot", attitude_age_ms=50, send="gps-input")}
    assert ap["GPS2_TYPE"].value == 14 and ap["EK3_SRC1_YAW"].value == 2 and "Not fused" in ap["EK3_SRC1_YAW"].why
    assert all("Not fused" in p.why for p in required_params("px4", attitude_age_ms=50, send="gps-input"))
    for bad in (dict(autopilot="inav"), dict(send="vision"), dict(attitude_age_ms=-1)):
        args = dict(autopilot="px4", attitude_age_ms=50, send="odometry")
        args.update(bad)
        with pytest.raises(PolnavError):
            required_params(args.pop("autopilot"), **args)
