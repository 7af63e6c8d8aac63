"""The autopilot stand-in itself (polnav.mavlink.standin): a scripted pymavlink client on localhost
UDP requests streams and gets them acknowledged and at the requested rates, round-trips TIMESYNC
(and answers PX4's own, whose Timesync then dates ODOMETRY at its time_usec), and sees its
ODOMETRY counted accepted or rejected for the reasons the autopilots' source gives; the same
through MAVProxy, with a link drop in the middle."""

from __future__ import annotations

import math
import shutil
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from polnav.mavlink import gps_input_yaw_message, odometry_message
from polnav.mavlink.standin import StandIn, free_udp_port, mavproxy
from polnav.sim import simulate_flight

FLIGHT = simulate_flight(30.0, 400.0, seed=3)
IMU = {"ardupilot": 26, "px4": 105}
SIGMA = math.radians(15.0)
P_BODY = np.diag([1e-4, 1e-4, SIGMA**2])


@pytest.fixture(params=["ardupilot", "px4"])
def flavour(request):
    return request.param


@pytest.fixture
def stand_in(flavour):
    with StandIn(flavour, flight=FLIGHT) as s:
        yield s


@pytest.fixture
def ardupilot():
    """For what both flavours do alike."""
    with StandIn("ardupilot", flight=FLIGHT) as s:
        yield s


@pytest.fixture
def px4():
    with StandIn("px4", flight=FLIGHT) as s:
        yield s


def connect(uri: str):
    c = mavutil.mavlink_connection(uri, source_system=1, source_component=197, dialect="ardupilotmega")
    c.mav.heartbeat_send(mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID, 0, 0, mav2.MAV_STATE_ACTIVE)
    return c


def client(s: StandIn):
    """A client that has heard the stand-in's HEARTBEAT."""
    c = connect(s.uri)
    wait(c, "HEARTBEAT")
    return c


def wait(c, kind: str, timeout: float = 3.0, **fields):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = c.recv_match(type=kind, blocking=True, timeout=end - time.monotonic())
        if m is not None and all(getattr(m, k) == v for k, v in fields.items()):
            return m
    raise AssertionError(f"no {kind} {fields} within {timeout} s")


def request(c, msg_id: int, hz: float, param3: float = 0.0, target: int = 1) -> int:
    c.mav.command_long_send(target, 1, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, param3, 0, 0, 0, 0)
    return wait(c, "COMMAND_ACK", command=mav2.MAV_CMD_SET_MESSAGE_INTERVAL).result


def count(c, seconds: float) -> dict:
    seen: dict = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = c.recv_match(blocking=True, timeout=max(0.0, end - time.monotonic()))
        if m is not None:
            seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    return seen


def send_odometry(c, s: StandIn, n: int, hz: float = 20.0, **kw) -> None:
    """``n`` true-attitude ODOMETRY samples at ``hz``, stamped now on the client's clock (from
    0.1 s into the flight: the stand-in dates a sample VISO_DELAY_MS / EKF2_EV_DELAY back)."""
    time.sleep(max(0.0, 0.1 - s.flight_s()))
    for _ in range(n):
        q = FLIGHT.q_at(s.flight_s())[0]
        args = dict(autopilot=s.flavour, time_usec=int(time.monotonic() * 1e6), q_nb=q, att_cov_rad2=P_BODY,
                    quality=80, reset_counter=0)
        args.update(kw)
        c.mav.send(odometry_message(c.mav, **args))
        time.sleep(1.0 / hz)


def settle(s: StandIn, n: int, timeout: float = 2.0) -> None:
    end = time.monotonic() + timeout
    while s.accepted + sum(s.rejected.values()) < n and time.monotonic() < end:
        time.sleep(0.02)


def test_heartbeat_names_the_autopilot(stand_in, flavour):
    c = connect(stand_in.uri)
    hb = wait(c, "HEARTBEAT")
    assert hb.autopilot == {"ardupilot": mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mav2.MAV_AUTOPILOT_PX4}[flavour]
    assert hb.type == mav2.MAV_TYPE_QUADROTOR and hb.get_srcSystem() == 1
    time.sleep(0.2)
    assert stand_in.heartbeats[(1, 197)] == (mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID)


def test_requested_streams_are_acknowledged_and_come_at_their_rates(stand_in, flavour):
    c = client(stand_in)
    assert request(c, IMU[flavour], 100.0) == mav2.MAV_RESULT_ACCEPTED
    assert request(c, 30, 10.0) == mav2.MAV_RESULT_ACCEPTED
    assert request(c, 2, 2.0) == mav2.MAV_RESULT_ACCEPTED
    count(c, 0.2)  # the streams' first phase
    seen = count(c, 1.0)
    imu = {"ardupilot": "SCALED_IMU", "px4": "HIGHRES_IMU"}[flavour]
    assert 80 <= seen[imu] <= 110 and 8 <= seen["ATTITUDE"] <= 12 and 1 <= seen["SYSTEM_TIME"] <= 3
    m = wait(c, "SYSTEM_TIME")
    assert abs(m.time_unix_usec * 1e-6 - (FLIGHT.start_time_s + stand_in.flight_s())) < 0.5
    assert abs(m.time_boot_ms * 1e-3 - stand_in.boot_s()) < 0.5
    a = wait(c, "ATTITUDE")
    assert abs(a.yaw - FLIGHT.euler_at(a.time_boot_ms * 1e-3)[0, 2]) < 0.05


def test_refused_interval_requests_follow_each_autopilot(stand_in, flavour):
    c = client(stand_in)
    other_imu = IMU["px4" if flavour == "ardupilot" else "ardupilot"]
    refused = mav2.MAV_RESULT_DENIED if flavour == "ardupilot" else mav2.MAV_RESULT_FAILED
    assert request(c, other_imu, 50.0) == refused
    if flavour == "ardupilot":  # handle_command_set_message_interval: param3 must be 0
        assert request(c, 30, 10.0, param3=1.0) == mav2.MAV_RESULT_DENIED
    else:  # evaluate_target_ok: another system's command fails
        assert request(c, 30, 10.0, target=7) == mav2.MAV_RESULT_FAILED
    assert stand_in.streams == {}


def test_timesync_request_is_answered_with_the_boot_clock_in_ns(px4):
    stand_in = px4
    c = client(stand_in)
    c.mav.timesync_send(0, 123456789)
    m = wait(c, "TIMESYNC", ts1=123456789)
    assert abs(m.tc1 * 1e-9 - stand_in.boot_s()) < 0.2


def test_good_odometry_is_accepted_with_the_sigma_after_the_floor(stand_in, flavour):
    c = client(stand_in)
    send_odometry(c, stand_in, 12)
    settle(stand_in, 12)
    if flavour == "ardupilot":
        assert stand_in.accepted == 12 and not stand_in.rejected
        sigma = SIGMA  # above VISO_YAW_M_NSE 0.05 and 5 deg
    else:  # the first EV sample has no predecessor within EV_MAX_INTERVAL: fusion starts with the second
        assert stand_in.accepted == 11 and stand_in.rejected == {"ev_yaw_not_started": 1}
        sigma = max(SIGMA, math.sqrt(0.05))  # EKF2_EVA_NOISE compared with the variance (controlEvYawFusion)
    for f in stand_in.fused:
        assert f.sigma_rad == pytest.approx(sigma, rel=1e-5) and f.sigma_sent_rad == pytest.approx(SIGMA, rel=1e-5)
        assert abs(math.remainder(f.yaw_rad - f.truth_rad, 2 * math.pi)) < 0.05
    assert stand_in.odometry_sources == {(1, 197): 12}
    assert stand_in.forbidden == []


TURNING = simulate_flight(10.0, 400.0, seed=5, level_start_s=0.0)
TURN_RATE = np.abs(np.diff(TURNING.yaw)).max() * TURNING.imu_rate_hz


def send_old_attitudes(c, s: StandIn, n: int = 16, age_s: float = 0.060) -> list[float]:
    """``n`` ODOMETRY at 20 Hz carrying the attitude of ``age_s`` ago, stamped with that time on
    the client's clock (as the companion stamps the attitude's time); the yaw errors fused."""
    for _ in range(n):
        q = TURNING.q_at(s.flight_s() - age_s)[0]
        c.mav.send(odometry_message(c.mav, s.flavour, int((time.monotonic() - age_s) * 1e6), q, P_BODY, 80, 0))
        time.sleep(0.05)
    settle(s, n)
    return [abs(math.remainder(f.yaw_rad - f.truth_rad, 2 * math.pi)) for f in s.fused]


@pytest.mark.parametrize("flavour,params", [("ardupilot", None), ("px4", {"EKF2_EV_DELAY": 60.0})])
def test_fused_yaw_is_dated_by_the_delay_parameter_in_a_turn(flavour, params):
    """An attitude 60 ms old when sent is dated back by VISO_DELAY_MS (ArduPilot: from its
    jitter-corrected arrival) or, before PX4's own TIMESYNC has converged, by EKF2_EV_DELAY from
    its arrival: its yaw agrees with the truth there even in a turn."""
    with StandIn(flavour, flight=TURNING, params=params) as s:
        c = client(s)
        time.sleep(0.2)
        errors = send_old_attitudes(c, s)
        assert len(errors) >= 15 and TURN_RATE > math.radians(5.0)
        assert max(errors) < TURN_RATE * 0.012  # the transport's few ms, not the 60 ms
        assert s.summary()["px4_timesync_converged"] in (None, False)


def test_px4_dates_odometry_by_its_time_usec_once_its_timesync_has_converged():
    """PX4 streams TIMESYNC requests; answered, its Timesync converges and ODOMETRY is dated at
    its ``time_usec`` on PX4's clock: with EKF2_EV_DELAY 0 as printed, right even in a turn."""
    with StandIn("px4", flight=TURNING, params={"TIMESYNC_CONVERGENCE": 15}) as s:
        c = client(s)
        assert request(c, 111, 20.0) == mav2.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 1.2
        while time.monotonic() < end:  # answer PX4's requests as the companion's link does
            m = c.recv_match(type="TIMESYNC", blocking=True, timeout=0.1)
            if m is not None and m.tc1 == 0:
                c.mav.timesync_send(time.monotonic_ns(), m.ts1)
        assert s.summary()["px4_timesync_converged"] and s.params["EKF2_EV_DELAY"] == 0
        errors = send_old_attitudes(c, s)
        assert len(errors) >= 15 and max(errors) < TURN_RATE * 0.012


ARDUPILOT_BAD = [
    ("frame", dict(frame_id=mav2.MAV_FRAME_LOCAL_NED)),
    ("nan_position", dict(x=math.nan)),
    ("nan_quaternion", dict(q=[math.nan] * 4)),
    ("quality", dict(quality=0)),
    ("nan_covariance", dict(pose_covariance=[0.0] * 15 + [-1.0] + [0.0] * 5)),
]
PX4_BAD = [
    ("quaternion", dict(q=[0.9, 0.1, 0.0, 0.0])),
    ("pose_frame_not_ned", dict(x=math.nan)),
    ("pose_frame_not_ned", dict(frame_id=mav2.MAV_FRAME_LOCAL_FRD)),
    ("estimator_type", dict(estimator_type=mav2.MAV_ESTIMATOR_TYPE_GPS)),
    ("quality", dict(quality=0)),
]


def test_bad_odometry_is_rejected_for_the_reason_the_source_gives(stand_in, flavour):
    c = client(stand_in)
    send_odometry(c, stand_in, 3)  # fusion running
    good = odometry_message(c.mav, flavour, 0, FLIGHT.q_at(0.0)[0], P_BODY, 80, 0)
    cases = ARDUPILOT_BAD if flavour == "ardupilot" else PX4_BAD
    for _, change in cases:
        fields = {k: getattr(good, k) for k in good.get_fieldnames()}
        fields.update(change, time_usec=int(time.monotonic() * 1e6))
        c.mav.send(mav2.MAVLink_odometry_message(**fields))
        time.sleep(0.05)
    # two samples 2 ms apart: the second is under 20 ms (ArduPilot) / the EKF2 spacing (PX4)
    send_odometry(c, stand_in, 2, hz=500.0)
    settle(stand_in, 3 + len(cases) + 2)
    want = {}
    for reason, _ in cases:
        want[reason] = want.get(reason, 0) + 1
    want["too_soon"] = 1
    if flavour == "px4":
        want["ev_yaw_not_started"] = 1
    assert dict(stand_in.rejected) == want
    assert stand_in.accepted == 3 + 1 - (flavour == "px4")


def test_gps_input_yaw_is_not_fused_by_either_autopilot(stand_in, flavour):
    c = client(stand_in)
    c.mav.send(gps_input_yaw_message(c.mav, int(time.monotonic() * 1e6), 1.0))
    settle(stand_in, 1)
    reason = {"ardupilot": "gps_type", "px4": "no_gps_input_handler"}[flavour]
    assert stand_in.rejected == {reason: 1} and stand_in.accepted == 0


def test_gps_input_without_a_3d_fix_gives_ardupilot_no_yaw():
    with StandIn("ardupilot", flight=FLIGHT, params={"GPS2_TYPE": 14, "EK3_SRC1_YAW": 2}) as s:
        c = client(s)
        c.mav.send(gps_input_yaw_message(c.mav, int(time.monotonic() * 1e6), 1.0))
        settle(s, 1)
        assert s.rejected == {"fix_below_3d": 1}


def test_state_changing_messages_are_recorded_as_forbidden(px4):
    stand_in = px4
    c = client(stand_in)
    request(c, 30, 5.0)
    c.mav.command_long_send(1, 1, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    c.mav.param_set_send(1, 1, b"EK3_SRC1_YAW", 6, mav2.MAV_PARAM_TYPE_INT8)
    c.mav.set_mode_send(1, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    c.mav.mission_count_send(1, 1, 3)
    time.sleep(0.3)
    assert [kind for kind, _ in stand_in.forbidden] == ["COMMAND_LONG", "PARAM_SET", "SET_MODE", "MISSION_COUNT"]


def test_reboot_restarts_the_boot_clock_and_forgets_the_streams(ardupilot):
    stand_in = ardupilot
    c = client(stand_in)
    request(c, 2, 10.0)
    count(c, 0.6)
    before = wait(c, "SYSTEM_TIME").time_boot_ms
    stand_in.reboot()
    count(c, 0.1)
    assert "SYSTEM_TIME" not in count(c, 0.3)
    request(c, 2, 10.0)
    after = wait(c, "SYSTEM_TIME").time_boot_ms
    assert before >= 500 and after < before - 100 and stand_in.reboots == 1


def test_dropped_link_goes_silent_both_ways_then_resumes(px4):
    stand_in = px4
    c = client(stand_in)
    request(c, 30, 20.0)
    stand_in.drop_link(0.6)
    count(c, 0.1)  # what was on its way
    c.mav.timesync_send(0, 1)
    assert count(c, 0.4) == {}
    time.sleep(0.15)
    assert stand_in.timesync_answered == 0
    assert count(c, 0.5).get("ATTITUDE", 0) >= 8


def test_nan_injection_second_autopilot_and_foreign_traffic_reach_the_client(ardupilot):
    stand_in = ardupilot
    c = client(stand_in)
    request(c, 30, 20.0)
    stand_in.inject_nan(0.5)
    count(c, 0.1)  # what was on its way
    assert math.isnan(wait(c, "ATTITUDE").roll)
    stand_in.add_second_autopilot(2)
    assert wait(c, "HEARTBEAT", timeout=2.5).get_srcSystem() in (1, 2)
    wait(c, "ATTITUDE", timeout=2.5, yaw=pytest.approx(math.pi / 2))
    stand_in.send_foreign()
    seen = count(c, 0.3)
    assert seen.get("BAD_DATA", 0) >= 1
    c.write(b"hello, this is not MAVLink")
    time.sleep(0.2)
    assert stand_in.bad_data >= 1


def test_imu_stream_stops_on_demand(px4):
    stand_in = px4
    c = client(stand_in)
    request(c, 105, 50.0)
    stand_in.stop_imu(0.4)
    count(c, 0.1)
    assert "HIGHRES_IMU" not in count(c, 0.2)
    time.sleep(0.15)
    assert count(c, 0.3).get("HIGHRES_IMU", 0) >= 10


@pytest.mark.skipif(shutil.which("mavproxy.py") is None, reason="MAVProxy (the test extra) is not installed")
def test_through_mavproxy_with_a_link_drop(tmp_path):
    """MAVProxy routes between the client and the stand-in as on a vehicle; the stand-in's link
    drops for 2 s in the middle and ODOMETRY is accepted again after it."""
    out = free_udp_port()
    with StandIn("ardupilot", flight=FLIGHT) as s, mavproxy(s.port, out, tmp_path):
        c = connect(f"udpout:127.0.0.1:{out}")
        end = time.monotonic() + 10.0
        hb = None
        while hb is None and time.monotonic() < end:  # MAVProxy takes a moment to start
            c.mav.heartbeat_send(mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = c.recv_match(type="HEARTBEAT", condition="HEARTBEAT.get_srcSystem() == 1 and "
                              "HEARTBEAT.autopilot == 3", blocking=True, timeout=0.5)
        assert hb is not None, "no autopilot HEARTBEAT through MAVProxy"
        assert request(c, 30, 10.0) == mav2.MAV_RESULT_ACCEPTED
        send_odometry(c, s, 20)
        settle(s, 20)  # every sample through MAVProxy before the drop (none still in flight)
        before = s.accepted
        s.drop_link(2.0)
        send_odometry(c, s, 30)  # 1.5 s of the 2 s drop (a margin for MAVProxy's latency): all lost
        time.sleep(0.6)
        assert s.accepted == before
        send_odometry(c, s, 20)
        settle(s, before + 20)
        assert before == 20 and s.accepted == 40 and not s.rejected
        assert wait(c, "ATTITUDE") is not None and s.forbidden == []
