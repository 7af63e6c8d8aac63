"""polnav companion behind MAVProxy, as on a vehicle where a router shares the autopilot's link:
MAVProxy routes between the companion (``udpout`` to MAVProxy's ``--out=udpin``) and the
ArduPilot stand-in (its ``--master``); the stand-in's link drops for 4.5 s in the middle (the
companion sees it lost) and comes back. Every sample that reached the stand-in is accepted and
within its sigma, nothing stale is sent after the return, no command but the stream intervals."""

from __future__ import annotations

import shutil
import threading
import time

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.companion import Companion, CompanionOptions
from polnav.mavlink.standin import StandIn, free_udp_port, mavproxy
from polnav.sim import simulate_flight
from test_companion import (
    CAMERA_RATE_HZ,
    CAMERA_SPEC,
    check_accepted_within_sigma,
    check_dated_at_the_attitudes_time,
    fused_errors,
    report,
    stand_in,
)

pytestmark = pytest.mark.skipif(shutil.which("mavproxy.py") is None,
                                reason="MAVProxy (the test extra) is not installed")

DROP_S = 4.5  # past the companion's 3 s without a HEARTBEAT


def _wait_for(cond, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        time.sleep(0.05)


def test_through_mavproxy_with_a_link_drop_and_return(tmp_path):
    flight = simulate_flight(60.0, 400.0, seed=0)
    marks: dict[str, float] = {}
    stop = threading.Event()

    def faults(ap: StandIn) -> None:
        _wait_for(lambda: ap.accepted >= 10, 20.0)  # MAVProxy takes a moment to start
        marks["drop"] = time.monotonic()
        ap.drop_link(DROP_S)
        time.sleep(DROP_S)
        marks["back"] = time.monotonic()
        _wait_for(lambda: sum(f.t_s > marks["back"] - ap._t0 for f in ap.fused) >= 10, 15.0)
        stop.set()

    out = free_udp_port()
    comp = Companion(CompanionOptions(mavlink=f"udpout:127.0.0.1:{out}", camera_rate_hz=CAMERA_RATE_HZ),
                     camera=Camera(CAMERA_SPEC))
    with stand_in("ardupilot", flight, None) as ap, mavproxy(ap.port, out, tmp_path):
        threading.Thread(target=faults, args=(ap,), daemon=True).start()
        bound = threading.Timer(40.0, stop.set)  # should MAVProxy never route
        bound.start()
        summary = comp.run(stop)
        bound.cancel()
    assert "drop" in marks and "back" in marks, "the stand-in never accepted 10 samples through MAVProxy"
    log = "\n".join(comp.log)
    assert "link lost" in log and "link back" in log and summary["link"]["lost"] == 1
    sent = np.array(comp.sent_log)
    t_sent, t_fix = sent[:, 0], sent[:, 1]
    assert not np.any((t_sent > marks["drop"] + 0.05) & (t_sent < marks["back"]))  # nothing while down
    lost = max(t for t, why in comp.restarts if "link lost" in why)
    after = t_sent > marks["back"]
    assert after.sum() >= 10 and np.all(t_fix[after] > lost)  # after the return, only the new session's fixes
    err, sigma = check_accepted_within_sigma(ap, ap.received["ODOMETRY"], min_fused=20)
    check_dated_at_the_attitudes_time(comp, ap)
    t_fused = fused_errors(ap)[0]
    assert np.sum(t_fused > marks["back"] - ap._t0) >= 10  # fused again after the return
    assert ap.odometry_sources == {(1, 197): ap.received["ODOMETRY"]}
    assert ap.interval_requests and all(r[2] == 0 for r in ap.interval_requests)  # each asked, each accepted
    # the only commands received (those sent while the link was down before the companion saw it are lost)
    assert ap.received["COMMAND_LONG"] == len(ap.interval_requests) <= comp.link.sent["COMMAND_LONG"]
    report("ardupilot through MAVProxy, link drop", ap, err, sigma, summary)
