"""``polnav companion`` on the command line: ``--send gps-input`` (what goes out, the stand-in's
verdict as docs/companion.md reads the autopilots' source: neither fuses it, and the command says
so), ``--print-params``, and bad input (a URI, a port in use, a camera file, a source, a
recording) as one line and exit 2, before any warm-up."""

from __future__ import annotations

import math
import socket

import cv2
import numpy as np
import pytest

from polnav.cli import main
from polnav.companion.runtime import STATE_AGE_MS
from polnav.io import write_camera
from polnav.mavlink.params import GPS_INPUT_NOT_FUSED, required_params
from polnav.mavlink.standin import StandIn, euler_yaw, free_udp_port
from polnav.sim import simulate_flight
from test_companion import CAMERA_RATE_HZ, CAMERA_SPEC, cli

#: what the stand-in says of a yaw-only GPS_INPUT, set up as --print-params --send gps-input
#: says (docs/companion.md, "GPS_INPUT"): ArduPilot's EKF3 takes a GPS yaw only with a 3D fix,
#: PX4 has no handler
GPS_INPUT_VERDICT = {"ardupilot": "fix_below_3d", "px4": "no_gps_input_handler"}


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("camera") / "cam.json"
    write_camera(CAMERA_SPEC, path)
    return path


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_gps_input_carries_the_heading_and_neither_autopilot_fuses_it(flavour, camera_file, capsys):
    flight = simulate_flight(30.0, 400.0, seed=0)
    params = {p.name: p.value for p in required_params(flavour, attitude_age_ms=STATE_AGE_MS, send="gps-input")}
    port = free_udp_port()
    with StandIn(flavour, flight=flight, peer=("127.0.0.1", port), params=params) as ap:
        code, summary, err = cli(["companion", "--mavlink", f"udpin:127.0.0.1:{port}", "--camera", str(camera_file),
                                  "--camera-rate", str(CAMERA_RATE_HZ), "--send", "gps-input", "--duration", "4"],
                                 capsys)
        last = ap.last_received["GPS_INPUT"]
        truth = euler_yaw(flight.q_at(ap.flight_s())[0], "321")
    assert code == 0 and summary["send"] == "gps-input"
    assert f"polnav companion: warning: {GPS_INPUT_NOT_FUSED}" in err.splitlines()
    n = summary["sent"]["GPS_INPUT"]
    assert n >= 3 and "ODOMETRY" not in summary["sent"] and ap.received["GPS_INPUT"] == n
    assert ap.accepted == 0 and dict(ap.rejected) == {GPS_INPUT_VERDICT[flavour]: n} and not ap.forbidden
    # only a heading: centidegrees 1-36000 near the truth (the last one sent, the flight still turning
    # slowly), no fix, no position, every ignore flag
    assert (last.fix_type, last.lat, last.lon, last.satellites_visible, last.ignore_flags) == (0, 0, 0, 0, 0xFF)
    assert 1 <= last.yaw <= 36000 and abs(math.remainder(math.radians(last.yaw / 100) - truth, 2 * math.pi)) < 0.05
    with capsys.disabled():
        print(f"{flavour}, --send gps-input: {n} sent, 0 accepted, rejected {dict(ap.rejected)}, "
              f"{len(ap.interval_requests)} interval requests, {len(ap.forbidden)} forbidden")


def test_print_params_says_gps_input_is_not_fused(capsys):
    assert main(["companion", "--print-params", "--send", "gps-input"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"# --send gps-input: {GPS_INPUT_NOT_FUSED}"
    assert "GPS2_TYPE = 14" in out and out.count("Not fused") == 2


def test_print_params_gives_the_delay_each_autopilot_needs(capsys):
    assert main(["companion", "--print-params"]) == 0
    out = capsys.readouterr().out
    assert f"VISO_DELAY_MS = {round(STATE_AGE_MS)} " in out and "EKF2_EV_DELAY = 0 " in out
    assert not out.startswith("#")  # no GPS_INPUT warning for ODOMETRY


def free_tcp_port() -> int:
    """A TCP port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bad_video(tmp_path) -> str:
    """A video of another size than the camera file's."""
    path = tmp_path / "small.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 5.0, (64, 48), isColor=False)
    w.write(np.zeros((48, 64), np.uint8))
    w.release()
    return f"video:{path}"


BAD = [
    (["--mavlink", "serial:fast"], "not a MAVLink link"),
    (["--mavlink", "udpin:127.0.0.1:70000"], "a port 1..65535"),
    (["--mavlink", "udpin:127.0.0.1:{busy}"], "address already in use"),
    (["--mavlink", "tcp:127.0.0.1:{closed}"], "connection refused"),
    (["--camera", "{tmp}/no_such_camera.json"], "no_such_camera.json"),
    (["--source", "frames:{tmp}/no_such_folder"], "needs the folder of recorded frames"),
    (["--source", "video:{tmp}/no_such_video.avi"], "OpenCV cannot open it"),
    (["--source", "{bad_video}"], "the video's frames are 64x48"),
    (["--source", "webcam"], "expected sim, frames:DIR or video:PATH_OR_INDEX"),
    (["--rerun", "{tmp}/live.txt"], "a Rerun recording is an .rrd file"),
]


@pytest.mark.parametrize("args,said", BAD, ids=["uri", "port-range", "port-in-use", "tcp-refused", "camera-file",
                                                "frames-dir", "video-file", "video-size", "source-kind",
                                                "recording-file"])
def test_bad_input_is_one_line_and_exit_2(args, said, camera_file, tmp_path, capfd):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        fill = {"busy": busy.getsockname()[1], "closed": free_tcp_port(), "tmp": tmp_path,
                "bad_video": _bad_video(tmp_path) if "{bad_video}" in args else ""}
        argv = ["companion", "--mavlink", f"udpin:127.0.0.1:{free_udp_port()}", "--camera", str(camera_file),
                "--duration", "1"]
        for a in args:
            a = a.format(**fill)
            if a.startswith("--") and a in argv:  # an option given again replaces the default above
                i = argv.index(a)
                del argv[i:i + 2]
            argv.append(a)
        code = main(argv)
    out, err = capfd.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("polnav companion: error: ") and said in lines[0], err
