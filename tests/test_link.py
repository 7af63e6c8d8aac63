"""The companion's MAVLink link against a scripted autopilot on a UDP loopback: identity, stream
requests checked in COMMAND_ACK, TIMESYNC both ways, bad traffic counted, a second autopilot
ignored, the link lost and back, a reboot, and nothing state-changing ever sent."""

from __future__ import annotations

import math
import os
import time

import pytest

from polnav.errors import PolnavError
from polnav.mavlink import link as link_mod
from polnav.mavlink.link import COMPONENT_ID, SENDABLE, Link
from polnav.mavlink.standin import free_udp_port

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


class Peer:
    """A scripted autopilot: a pymavlink connection sending what the test says, answering
    TIMESYNC and (when ``ack`` is not None) COMMAND_LONG with that result, keeping what it got."""

    def __init__(self, port: int, system: int = 7, autopilot: int = 3, ack: int | None = 0) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=system, source_component=1,
                                               dialect="ardupilotmega")
        self.autopilot, self.ack = autopilot, ack
        self.boot = time.monotonic()
        self.got: list = []

    @property
    def mav(self):
        return self.conn.mav

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(2, self.autopilot, 0, 0, 4)

    def serve(self) -> None:
        while (m := self.conn.recv_msg()) is not None:
            self.got.append(m)
            if m.get_type() == "TIMESYNC" and m.tc1 == 0:
                self.mav.timesync_send(int((time.monotonic() - self.boot) * 1e9), m.ts1)
            elif m.get_type() == "COMMAND_LONG" and self.ack is not None:
                self.mav.command_ack_send(m.command, self.ack)

    def of(self, kind: str) -> list:
        return [m for m in self.got if m.get_type() == kind]


def pump(link: Link, peer: Peer, seconds: float, *, beat: bool = True, each=None) -> list:
    """Run both ends for ``seconds``: the peer's HEARTBEAT at 10 Hz (if ``beat``), ``each()``
    every round; the data messages the link handed back."""
    out, t_end, next_beat = [], time.monotonic() + seconds, 0.0
    while time.monotonic() < t_end:
        if beat and time.monotonic() >= next_beat:
            peer.heartbeat()
            next_beat = time.monotonic() + 0.1
        if each is not None:
            each()
        out += link.poll(0.005)
        peer.serve()
    return out


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def link(port):
    lk = Link(f"udpin:127.0.0.1:{port}", lost_after_s=0.5)
    yield lk
    lk.close()


def test_it_waits_for_the_autopilot_then_says_who_it_is(link, port):
    peer = Peer(port, system=7, autopilot=3)
    assert link.state == "waiting" and link.autopilot is None
    pump(link, peer, 1.3)
    assert link.autopilot.kind == "ardupilot" and link.autopilot.system == 7
    hb = peer.of("HEARTBEAT")
    assert hb and all((m.type, m.autopilot) == (18, 8) for m in hb)
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in peer.got} == {(7, COMPONENT_ID)}
    assert all(m.get_msgbuf()[0] == 0xFD for m in peer.got)  # MAVLink 2
    asked = {int(m.param1): m.param2 for m in peer.of("COMMAND_LONG")}
    ml = mavutil.mavlink
    assert all(m.command == ml.MAV_CMD_SET_MESSAGE_INTERVAL for m in peer.of("COMMAND_LONG"))
    assert asked[ml.MAVLINK_MSG_ID_RAW_IMU] == pytest.approx(5000.0)  # 200 Hz, in microseconds
    assert {ml.MAVLINK_MSG_ID_ATTITUDE, ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, ml.MAVLINK_MSG_ID_GPS_RAW_INT,
            ml.MAVLINK_MSG_ID_SYSTEM_TIME} <= set(asked)
    assert set(link.streams.values()) == {"accepted"}
    assert link.sync.synced and abs(link.sync.rtt_s) < 0.05
    assert [e.kind for e in link.events] == ["found"]


def test_px4_is_asked_for_highres_imu(link, port):
    peer = Peer(port, autopilot=12)
    pump(link, peer, 1.0)
    assert link.autopilot.kind == "px4"
    assert "HIGHRES_IMU" in link.streams and "RAW_IMU" not in link.streams


def test_an_unanswered_interval_is_retried_then_reported(link, port, monkeypatch):
    monkeypatch.setattr(link_mod, "ACK_TIMEOUT_S", 0.05)
    peer = Peer(port, ack=None)
    pump(link, peer, 1.5)
    assert set(link.streams.values()) == {"no answer"}
    assert len(peer.of("COMMAND_LONG")) == link_mod.INTERVAL_TRIES * len(link.streams)
    assert sum(e.kind == "stream" for e in link.events) == len(link.streams)


def test_a_refused_interval_is_reported(link, port):
    peer = Peer(port, ack=4)  # MAV_RESULT_FAILED
    pump(link, peer, 1.0)
    assert set(link.streams.values()) == {"refused (result 4)"}


def test_the_autopilots_timesync_request_is_answered(link, port):
    peer = Peer(port)
    pump(link, peer, 0.3)
    peer.mav.timesync_send(0, 123456789)
    pump(link, peer, 0.3)
    answers = [m for m in peer.of("TIMESYNC") if m.ts1 == 123456789]
    assert len(answers) == 1 and answers[0].tc1 > 0


def test_bad_traffic_is_counted_and_survived(link, port):
    peer = Peer(port, system=7)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                     dialect="ardupilotmega")
    other = Peer(port, system=9, autopilot=12)
    pump(link, peer, 0.3)

    def bad() -> None:
        peer.conn.write(b"\xfd\x09\x00\x00\x00\x07\x01\x1e\x00\x00garbage!!\x00\x00")  # a bad checksum
        gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
        other.heartbeat()
        other.mav.attitude_send(1000, 0.1, 0.2, 0.3, 0, 0, 0)
        peer.mav.attitude_send(2000, math.nan, 0.0, 0.0, 0, 0, 0)
        peer.mav.attitude_send(3000, 0.0, 0.0, 1.0, 0, 0, 0)

    got = pump(link, peer, 0.5, each=bad)
    c = link.counts
    assert c["malformed"] > 0 and c["foreign"] > 0 and c["second_autopilot"] > 0 and c["non_finite"] > 0
    assert got and all(m.get_srcSystem() == 7 and math.isfinite(m.roll) for _, m in got)
    assert link.autopilot.system == 7
    second = [e for e in link.events if e.kind == "second autopilot"]
    assert len(second) == 1 and "system 9" in second[0].text
    gcs.close()


def test_lost_and_back(link, port):
    peer = Peer(port)
    pump(link, peer, 0.5)
    asked = len(peer.of("COMMAND_LONG"))
    pump(link, peer, 0.8, beat=False)
    assert link.state == "lost" and not link.sync.synced
    assert link.send(link.mav.statustext_encode(6, b"x")) is False  # nothing goes to a lost autopilot
    pump(link, peer, 0.8)
    assert link.state == "up" and link.sync.synced
    assert [e.kind for e in link.events] == ["found", "lost", "back"]
    assert len(peer.of("COMMAND_LONG")) > asked  # the streams asked for again


def test_a_reboot_is_seen_in_the_boot_time(link, port):
    peer = Peer(port)
    pump(link, peer, 0.3)
    peer.mav.raw_imu_send(50_000_000, 0, 0, -1000, 0, 0, 0, 0, 0, 0)
    pump(link, peer, 0.1)
    peer.mav.raw_imu_send(1_000_000, 0, 0, -1000, 0, 0, 0, 0, 0, 0)
    pump(link, peer, 0.3)
    assert link.counts["reboots"] == 1 and any(e.kind == "reboot" for e in link.events)


def test_it_refuses_to_send_anything_state_changing(link, port):
    peer = Peer(port)
    pump(link, peer, 0.3)
    mav = link.mav
    ml = mavutil.mavlink
    for msg in (mav.command_long_encode(7, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
                mav.command_long_encode(7, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0),
                mav.set_mode_encode(7, 1, 4), mav.param_set_encode(7, 1, b"VISO_TYPE", 1, 9),
                mav.mission_count_encode(7, 1, 1)):
        with pytest.raises(PolnavError):
            link.send(msg)
    pump(link, peer, 0.2)
    assert {m.get_type() for m in peer.got} <= SENDABLE
    assert all(m.command == ml.MAV_CMD_SET_MESSAGE_INTERVAL for m in peer.of("COMMAND_LONG"))


@pytest.mark.parametrize("uri", ["", "foo.tlog", "udpin:127.0.0.1", "udpin:127.0.0.1:99999", "tcp::5760",
                                 "/dev/ttyACM0,fast", "udpin:no.such.host.invalid:14550"])
def test_a_bad_uri_is_one_line(uri):
    with pytest.raises(PolnavError) as e:
        Link(uri)
    assert "\n" not in str(e.value)
