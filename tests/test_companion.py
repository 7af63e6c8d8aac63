"""polnav companion end to end against the autopilot stand-in (polnav.mavlink.standin) on a UDP
loopback, ArduPilot and PX4: the yaw each would fuse against the flight's truth and the sigma sent,
every sample accepted, nothing state-changing sent; the link dropped and back and the autopilot
rebooting mid-flight; bad input (foreign and malformed traffic, NaN, a second autopilot, the IMU
stopping) through the command line."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.cli import main
from polnav.companion import Companion, CompanionOptions
from polnav.companion.runtime import STATE_AGE_MS
from polnav.io import write_camera
from polnav.mavlink.params import required_params
from polnav.mavlink.standin import StandIn
from polnav.sim import simulate_flight

CAMERA_RATE_HZ = 3.0  # a 306x256 frame renders in about 0.1 s here, and the stand-in shares the cores


@pytest.fixture(scope="module")
def flight():
    return simulate_flight(60.0, 400.0, seed=0)


@pytest.fixture(scope="module")
def camera():
    return Camera(default_fisheye_spec(306, 256))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stand_in(flavour: str, flight, port: int) -> StandIn:
    """The stand-in sending to the companion's ``udpin`` port, set up as --print-params says."""
    params = {p.name: p.value for p in required_params(flavour, camera_delay_ms=STATE_AGE_MS, send="odometry")}
    return StandIn(flavour, flight=flight, peer=("127.0.0.1", port), params=params)


def _run(flavour: str, flight, camera, duration_s: float, faults=None) -> tuple[Companion, StandIn, dict]:
    port = _free_port()
    comp = Companion(CompanionOptions(mavlink=f"udpin:127.0.0.1:{port}", camera_rate_hz=CAMERA_RATE_HZ,
                                      duration_s=duration_s), camera=camera)
    with _stand_in(flavour, flight, port) as ap:
        if faults is not None:
            threading.Thread(target=faults, args=(ap,), daemon=True).start()
        summary = comp.run()
    return comp, ap, summary


def _errors_vs_sigma_sent(comp: Companion, ap: StandIn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each sample the autopilot fused: its time (flight s), its yaw's error against the truth
    (rad) and the yaw sigma the companion sent with it (rad), matched by time (the companion's
    clock and the stand-in's are the same monotonic clock)."""
    fused = np.array(ap.fused)
    sent = np.array(comp.sent_log)
    t_sent = sent[:, 0] - ap._t0
    k = np.abs(t_sent[None, :] - fused[:, 0][:, None]).argmin(axis=1)
    assert np.all(np.abs(t_sent[k] - fused[:, 0]) < 0.05)  # the autopilot's time for each, near ours
    err = np.angle(np.exp(1j * (fused[:, 1] - fused[:, 3])))
    return fused[:, 0], err, sent[k, 3]


def _check_accepted_within_sigma(comp, ap, summary, allowed_rejections=None):
    assert not ap.forbidden
    assert ap.heartbeats == {(1, 197): (18, 8)}
    assert dict(ap.rejected) == (allowed_rejections or {})
    assert ap.accepted == comp.link.sent["ODOMETRY"] - sum(ap.rejected.values())
    _, err, sigma = _errors_vs_sigma_sent(comp, ap)
    assert len(err) >= 25
    assert np.all(np.abs(err) <= 3 * sigma), np.degrees(np.c_[err, sigma][np.abs(err) > 3 * sigma])
    return err, sigma


def test_ardupilot_fuses_every_sample_within_its_sigma(flight, camera):
    comp, ap, summary = _run("ardupilot", flight, camera, 10.0)
    err, sigma = _check_accepted_within_sigma(comp, ap, summary)
    assert summary["autopilot"] == {"kind": "ardupilot", "system": 1}
    assert summary["streams"]["RAW_IMU"] == "accepted"
    assert ap.summary()["streams_hz"][27] == pytest.approx(200.0)
    assert summary["counts"]["sent"] == ap.received["ODOMETRY"]
    assert any("PN_HDG_SIG" in n for n, _ in ap.named_values) and ap.statustexts
    print(f"ardupilot: {ap.accepted} accepted, yaw error rms {np.degrees(np.sqrt(np.mean(err**2))):.2f} deg, "
          f"sigma sent p50 {np.degrees(np.median(sigma)):.2f} deg, latency p50/p99 "
          f"{summary['latency_p50_s'] * 1e3:.0f}/{summary['latency_p99_s'] * 1e3:.0f} ms")


def test_px4_fuses_every_sample_within_its_sigma(flight, camera):
    comp, ap, summary = _run("px4", flight, camera, 10.0)
    # PX4 starts its EV yaw on the second of two samples within 200 ms (EV_MAX_INTERVAL): the first
    # one is refused by design
    err, sigma = _check_accepted_within_sigma(comp, ap, summary, {"ev_yaw_not_started": 1})
    assert summary["autopilot"]["kind"] == "px4" and summary["streams"]["HIGHRES_IMU"] == "accepted"
    print(f"px4: {ap.accepted} accepted, yaw error rms {np.degrees(np.sqrt(np.mean(err**2))):.2f} deg, "
          f"sigma sent p50 {np.degrees(np.median(sigma)):.2f} deg")


def test_link_drop_and_reboot_resume_with_fresh_samples(flight, camera):
    marks = {}

    def faults(ap: StandIn) -> None:
        time.sleep(4.0)
        marks["drop"] = time.monotonic()
        ap.drop_link(4.5)
        time.sleep(4.5)
        marks["back"] = time.monotonic()
        time.sleep(4.0)
        marks["reboot"] = time.monotonic()
        ap.reboot()

    comp, ap, summary = _run("ardupilot", flight, camera, 17.0, faults)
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
    assert not ap.forbidden and dict(ap.rejected) == {}
    t, err, sigma = _errors_vs_sigma_sent(comp, ap)
    assert np.all(np.abs(err) <= 3 * sigma)
    assert any(s.startswith("polnav: link back") for s in ap.statustexts)
    assert ap.summary()["streams_hz"][27] == pytest.approx(200.0)  # asked for again after the reboot


def test_bad_input_is_survived_and_said(flight, tmp_path, capsys):
    cam = tmp_path / "cam.json"
    write_camera(default_fisheye_spec(306, 256), cam)
    port = _free_port()

    def faults(ap: StandIn) -> None:
        time.sleep(3.0)
        for _ in range(3):
            ap.send_foreign()
        ap.inject_nan(0.5)
        ap.add_second_autopilot(2)
        time.sleep(1.0)
        ap.stop_imu(2.0)

    with _stand_in("px4", flight, port) as ap:
        threading.Thread(target=faults, args=(ap,), daemon=True).start()
        code = main(["companion", "--mavlink", f"udpin:127.0.0.1:{port}", "--camera", str(cam), "--camera-rate",
                     str(CAMERA_RATE_HZ), "--duration", "10"])
    out = capsys.readouterr()
    summary = json.loads(out.out.strip().splitlines()[-1])
    assert code == 0 and summary["counts"]["sent"] > 0 and not summary["interrupted"]
    link = summary["link"]
    assert link["malformed"] > 0 and link["foreign"] > 0 and link["second_autopilot"] > 0 and link["non_finite"] > 0
    assert summary["autopilot"] == {"kind": "px4", "system": 1}
    assert "second autopilot, system 2" in out.err and "IMU stream stopped" in out.err
    assert "filter restarted" in out.err  # the IMU's 2 s gap is not bridged
    assert any("IMU stream stopped" in s for s in ap.statustexts)
    assert not ap.forbidden and ap.accepted > 0
    assert math.isfinite(summary["latency_p50_s"])
