"""polnav companion end to end against the autopilot stand-in (polnav.mavlink.standin) on a UDP
loopback, ArduPilot and PX4: the yaw each would fuse against the flight's truth and the sigma sent,
every sample accepted and dated at the time its attitude is valid at, nothing state-changing
sent; the link dropped and back, the autopilot rebooting and the companion's clock jumping
mid-flight; bad input (foreign and malformed traffic, NaN, a second autopilot, the IMU stopping)
through the command line. The helpers here serve the other tests/test_companion_*.py too."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.cli import main
from polnav.companion import Companion, CompanionOptions
from polnav.companion.runtime import STATE_AGE_MS
from polnav.io import write_camera
from polnav.mavlink.link import Link
from polnav.mavlink.params import required_params
from polnav.mavlink.standin import StandIn, free_udp_port
from polnav.sim import simulate_flight

#: the camera of the tests: a 612x512 frame renders in about 30 ms here and the compass takes 20 ms
#: (at 306x256 the compass' lattice loses the polarization horizon within ~1 deg of level)
CAMERA_SPEC = default_fisheye_spec(612, 512)
CAMERA_RATE_HZ = 3.0  # the stand-in and the companion share two cores with the rest of the suite
#: how far (s) from the time its attitude is valid at an autopilot may date a sample: the
#: attitude's age on arrival less the delay printed, the EKF's half step (a sample stamped at its
#: exposure would be off by the compass' latency, 0.1 s and more)
DATING_TOLERANCE_S = 0.015


@pytest.fixture(scope="module")
def flight():
    return simulate_flight(60.0, 400.0, seed=0)


@pytest.fixture(scope="module")
def camera():
    return Camera(CAMERA_SPEC)


def stand_in(flavour: str, flight, port: int | None, **params) -> StandIn:
    """The stand-in sending to the companion's ``udpin`` port (None: answering whoever sent to it
    last, a router), set up as --print-params says (``params`` over that)."""
    printed = {p.name: p.value for p in required_params(flavour, attitude_age_ms=STATE_AGE_MS, send="odometry")}
    return StandIn(flavour, flight=flight, peer=None if port is None else ("127.0.0.1", port),
                   params={**printed, **params})


def run(flavour: str, flight, camera, duration_s: float, faults: Callable[[StandIn], None] | None = None, *,
        clock: Callable[[], int] | None = None, kind: str = "ekf", **params) -> tuple[Companion, StandIn, dict]:
    """The companion in this process (``clock``: its link's, ns) against the stand-in."""
    port = free_udp_port()
    uri = f"udpin:127.0.0.1:{port}"
    link = None if clock is None else Link(uri, clock=clock)
    comp = Companion(CompanionOptions(mavlink=uri, camera_rate_hz=CAMERA_RATE_HZ, duration_s=duration_s, kind=kind),
                     camera=camera, link=link)
    with stand_in(flavour, flight, port, **params) as ap:
        if faults is not None:
            threading.Thread(target=faults, args=(ap,), daemon=True).start()
        summary = comp.run()
    return comp, ap, summary


def cli(argv: list[str], capsys) -> tuple[int, dict | None, str]:
    """``polnav`` run in this process: its exit code, the JSON summary (None without one) and stderr."""
    code = main(argv)
    out = capsys.readouterr()
    lines = out.out.strip().splitlines()
    return code, json.loads(lines[-1]) if lines and lines[-1].startswith("{") else None, out.err


def fused_errors(ap: StandIn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each sample the autopilot fused: the time it dates it at (flight s), its yaw's error
    against the truth then (rad) and the yaw sigma the message carried (rad)."""
    f = np.array(ap.fused)
    return f[:, 0], np.angle(np.exp(1j * (f[:, 1] - f[:, 3]))), f[:, 4]


def check_dated_at_the_attitudes_time(comp: Companion, ap: StandIn, shift_s: np.ndarray | float = 0.0) -> None:
    """Each fused sample is dated within :data:`DATING_TOLERANCE_S` of the time its attitude was
    valid at (the companion's clock minus ``shift_s`` is the stand-in's)."""
    t_sent = np.array(comp.sent_log)[:, 0] - shift_s - ap._t0
    t_fused = fused_errors(ap)[0]
    gap = np.abs(t_sent[None, :] - t_fused[:, None]).min(axis=1)
    assert np.all(gap < DATING_TOLERANCE_S), np.sort(gap)[-5:]


def check_accepted_within_sigma(ap: StandIn, sent: int, allowed_rejections: dict | None = None,
                                min_fused: int = 25) -> tuple[np.ndarray, np.ndarray]:
    """Every sample sent was judged and accepted (but ``allowed_rejections``), fused within 3 of
    the sigma it carried of the truth; the companion said who it is and sent nothing
    state-changing. The errors and sigmas."""
    assert not ap.forbidden
    assert ap.heartbeats[(1, 197)] == (18, 8)
    assert dict(ap.rejected) == (allowed_rejections or {})
    assert ap.accepted == sent - sum(ap.rejected.values())
    _, err, sigma = fused_errors(ap)
    assert len(err) >= min_fused
    assert np.all(np.abs(err) <= 3 * sigma), np.degrees(np.c_[err, sigma][np.abs(err) > 3 * sigma])
    return err, sigma


def report(name: str, ap: StandIn, err: np.ndarray, sigma: np.ndarray, summary: dict | None = None) -> None:
    """One line of what the stand-in saw (``pytest -s`` shows it)."""
    lat = "" if not summary or summary["latency_p50_s"] is None else (
        f", latency p50/p99 {summary['latency_p50_s'] * 1e3:.0f}/{summary['latency_p99_s'] * 1e3:.0f} ms")
    print(f"{name}: {ap.accepted} accepted, rejected {dict(ap.rejected)}, |error|/sigma max "
          f"{np.max(np.abs(err) / sigma):.2f}, yaw error rms {np.degrees(np.sqrt(np.mean(err**2))):.2f} deg, sigma "
          f"sent p50 {np.degrees(np.median(sigma)):.2f} deg, {len(ap.interval_requests)} interval requests, "
          f"{len(ap.forbidden)} forbidden{lat}")


def test_ardupilot_fuses_every_sample_within_its_sigma(flight, camera):
    comp, ap, summary = run("ardupilot", flight, camera, 7.0)
    err, sigma = check_accepted_within_sigma(ap, comp.link.sent["ODOMETRY"])
    check_dated_at_the_attitudes_time(comp, ap)
    assert summary["autopilot"] == {"kind": "ardupilot", "system": 1} and summary["filter"] == "ekf"
    assert summary["streams"]["RAW_IMU"] == "accepted" and "TIMESYNC" not in summary["streams"]
    assert ap.summary()["streams_hz"][27] == pytest.approx(200.0)
    assert summary["counts"]["sent"] == ap.received["ODOMETRY"]
    assert any("PN_HDG_SIG" in n for n, _ in ap.named_values) and ap.statustexts
    report("ardupilot", ap, err, sigma, summary)


def test_px4_fuses_every_sample_within_its_sigma_dated_by_its_own_timesync(flight, camera):
    """PX4 is asked for its TIMESYNC requests; answered, its Timesync converges (within the run:
    20 exchanges here, 500 on a vehicle) and it dates each sample at its ``time_usec``, the
    attitude's own time (EKF2_EV_DELAY 0, as printed)."""
    comp, ap, summary = run("px4", flight, camera, 7.0, TIMESYNC_CONVERGENCE=20)
    # PX4 starts its EV yaw on the second of two samples within 200 ms (EV_MAX_INTERVAL): the first
    # one is refused by design
    err, sigma = check_accepted_within_sigma(ap, comp.link.sent["ODOMETRY"], {"ev_yaw_not_started": 1})
    check_dated_at_the_attitudes_time(comp, ap)
    assert summary["autopilot"]["kind"] == "px4" and summary["streams"]["HIGHRES_IMU"] == "accepted"
    assert summary["streams"]["TIMESYNC"] == "accepted" and ap.summary()["px4_timesync_converged"]
    assert ap.summary()["streams_hz"][111] == pytest.approx(10.0)
    report("px4", ap, err, sigma, summary)


def test_link_drop_and_reboot_resume_with_fresh_samples(flight, camera):
    marks = {}

    def faults(ap: StandIn) -> None:
        time.sleep(3.5)
        marks["drop"] = time.monotonic()
        ap.drop_link(3.6)  # the companion sees it lost after 3 s
        time.sleep(3.6)
        marks["back"] = time.monotonic()
        time.sleep(3.4)
        marks["reboot"] = time.monotonic()
        ap.reboot()

    comp, ap, summary = run("ardupilot", flight, camera, 13.5, faults)
    log = "\n".join(comp.log)
    assert "link lost" in log and "link back" in log and "rebooted" in log
    assert summary["link"]["lost"] == 1 and summary["link"]["reboots"] >= 1
    assert summary["sessions"] >= 3 and summary["reset_counter"] >= 2
    sent = np.array(comp.sent_log)
    t_sent, t_fix = sent[:, 0], sent[:, 1]
    # nothing sent while the link was down; after each restart only what the new filter fused,
    # from exposures made after it
    assert not np.any((t_sent > marks["drop"] + 0.05) & (t_sent < marks["back"]))
    restarts = np.array([t for t, _ in comp.restarts])
    assert restarts.size >= 2 and np.any(restarts > marks["reboot"])
    latest = np.array([restarts[restarts < t].max(initial=-np.inf) for t in t_sent])
    assert np.all(t_fix > latest)
    assert np.any(t_sent > marks["back"]) and np.any(t_sent > marks["reboot"])
    # what was sent during the drop before the companion saw it lost never arrived
    err, sigma = check_accepted_within_sigma(ap, ap.received["ODOMETRY"])
    check_dated_at_the_attitudes_time(comp, ap)
    assert any(s.startswith("polnav: link back") for s in ap.statustexts)
    assert ap.summary()["streams_hz"][27] == pytest.approx(200.0)  # asked for again after the reboot
    report("ardupilot, link drop and reboot", ap, err, sigma)


def test_a_companion_clock_jump_restarts_the_sync_and_sends_nothing_stale(flight, camera):
    """The companion's clock steps 2 s forward mid-flight: the time sync sees the offset step and
    starts again, the filter restarts, and every sample sent after it carries an attitude and a
    fix of the new session; ArduPilot, whose jitter correction follows a forward step at once,
    accepts and dates each within its sigma."""
    step = [0]
    jump_ns = 2_000_000_000

    def faults(ap: StandIn) -> None:
        time.sleep(4.0)
        step[0] = jump_ns

    comp, ap, summary = run("ardupilot", flight, camera, 10.0, faults, clock=lambda: time.monotonic_ns() + step[0])
    assert summary["timesync"]["clock jump"] >= 1 and summary["link"]["clock_jumps"] >= 1
    jumps = [t for t, why in comp.restarts if "clock jumped" in why]
    assert len(jumps) == 1 and "time sync restarted" in "\n".join(comp.log)
    after = jumps[0] - 0.05  # the first IMU sample of the new session may be a little older than the restart
    sent = np.array(comp.sent_log)
    new = sent[:, 0] >= after
    assert new.any() and (~new).any()
    assert np.all(sent[new, 1] >= after)  # no fix of the old session after the restart
    assert np.all(sent[~new, 0] < after - 1.5)  # what went before was all on the old clock
    err, sigma = check_accepted_within_sigma(ap, comp.link.sent["ODOMETRY"])
    check_dated_at_the_attitudes_time(comp, ap, np.where(new, jump_ns * 1e-9, 0.0))
    assert fused_errors(ap)[0].max() > jumps[0] - jump_ns * 1e-9 - ap._t0 + 1.0  # fused after the jump too
    report("ardupilot, companion clock jump", ap, err, sigma)


def test_bad_input_is_survived_and_said(flight, tmp_path, capsys):
    cam = tmp_path / "cam.json"
    write_camera(CAMERA_SPEC, cam)
    port = free_udp_port()

    def faults(ap: StandIn) -> None:
        time.sleep(3.0)
        for _ in range(3):
            ap.send_foreign()
        ap.inject_nan(0.5)
        ap.add_second_autopilot(2)
        time.sleep(1.0)
        ap.stop_imu(2.0)

    with stand_in("px4", flight, port) as ap:
        threading.Thread(target=faults, args=(ap,), daemon=True).start()
        code, summary, err = cli(["companion", "--mavlink", f"udpin:127.0.0.1:{port}", "--camera", str(cam),
                                  "--camera-rate", str(CAMERA_RATE_HZ), "--duration", "8"], capsys)
    assert code == 0 and summary["counts"]["sent"] > 0 and not summary["interrupted"]
    link = summary["link"]
    assert link["malformed"] > 0 and link["foreign"] > 0 and link["second_autopilot"] > 0 and link["non_finite"] > 0
    assert summary["autopilot"] == {"kind": "px4", "system": 1}
    assert "second autopilot, system 2" in err and "IMU stream stopped" in err
    assert "filter restarted" in err  # the IMU's 2 s gap is not bridged
    assert any("IMU stream stopped" in s for s in ap.statustexts)
    assert not ap.forbidden and ap.accepted > 0
    assert math.isfinite(summary["latency_p50_s"])
