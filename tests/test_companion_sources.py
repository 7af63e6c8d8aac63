"""polnav companion's frame sources end to end through the command line, against the autopilot
stand-in: recorded frames (``frames:DIR``, written with polnav.io.write_frame and named by their
exposure in microseconds) recorded live to a Rerun file (``--rerun FILE.rrd``, read back), and a
video file (``video:``, lossless FFV1 written with cv2.VideoWriter) through the UKF (``--filter
ukf``); the frames of a still vehicle, rendered once. Their bad input is in
tests/test_companion_cli.py."""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np
import pytest
from rerun.chunk import RrdReader

from polnav.camera.camera import Camera
from polnav.companion.latency import still_flight, still_sky_frames, write_recorded_frames
from polnav.io import write_camera
from polnav.mavlink.standin import free_udp_port
from polnav.recording import TIMELINE
from test_companion import CAMERA_SPEC, check_accepted_within_sigma, cli, report, stand_in

RATE_HZ = 5.0
N_FRAMES = 30  # 6 s of frames in a 7 s run


@pytest.fixture(scope="module")
def flight():
    return still_flight(30.0)


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("camera") / "cam.json"
    write_camera(CAMERA_SPEC, path)
    return path


@pytest.fixture(scope="module")
def shots(flight):
    return still_sky_frames(Camera(CAMERA_SPEC), flight)


def _rrd_rows(path) -> Counter:
    """Rows per temporal entity of a recording (each on the boot-time timeline)."""
    rows: Counter = Counter()
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            assert chunk.timeline_names == [TIMELINE], chunk.entity_path
            rows[chunk.entity_path] += chunk.num_rows
    return rows


def test_recorded_frames_are_fused_and_recorded_live(flight, camera_file, shots, tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    write_recorded_frames(folder, shots, N_FRAMES, RATE_HZ)
    rrd = tmp_path / "live.rrd"
    port = free_udp_port()
    with stand_in("ardupilot", flight, port) as ap:
        code, summary, err = cli(["companion", "--mavlink", f"udpin:127.0.0.1:{port}", "--camera", str(camera_file),
                                  "--source", f"frames:{folder}", "--rerun", str(rrd), "--duration", "7"], capsys)
    assert code == 0, err
    assert summary["counts"]["frames"] == N_FRAMES and "frame source ended" in err  # every frame played, then the end
    err_, sigma = check_accepted_within_sigma(ap, summary["sent"]["ODOMETRY"], min_fused=15)
    with capsys.disabled():
        report("ardupilot, frames:DIR and --rerun", ap, err_, sigma, summary)
    rows = _rrd_rows(rrd)
    sent = summary["counts"]["sent"]
    # every attitude sent, with its sigma band; the patterns of the exposures once synced; the
    # link's health once a second; the status changes
    assert rows["/world/polnav/body"] == rows["/series/yaw_deg/polnav"] == rows["/series/yaw_deg/polnav_sigma"] == sent
    assert 10 <= rows["/images/aop_dop"] == rows["/images/dop"] <= summary["compass"]["done"]
    # the sun as seen (an exposure may give none) and as the ephemeris has it (none before a position)
    assert rows["/images/aop_dop"] >= rows["/world/polnav/body/sun"] >= 10 and rows["/world/sun"] >= 10
    assert 4 <= rows["/series/link"] <= 8 and rows["/events"] >= 2


def test_a_video_file_through_the_ukf_is_fused_within_its_sigma(flight, camera_file, shots, tmp_path, capsys):
    video = tmp_path / "sky.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), RATE_HZ, (CAMERA_SPEC.width, CAMERA_SPEC.height),
                             isColor=False)
    assert writer.isOpened(), "no FFV1 encoder in this OpenCV"
    for k in range(N_FRAMES):
        writer.write(shots[k % len(shots)])
    writer.release()
    port = free_udp_port()
    with stand_in("ardupilot", flight, port) as ap:
        code, summary, err = cli(["companion", "--mavlink", f"udpin:127.0.0.1:{port}", "--camera", str(camera_file),
                                  "--source", f"video:{video}", "--filter", "ukf", "--duration", "7"], capsys)
    assert code == 0, err
    assert summary["filter"] == "ukf" and summary["counts"]["frames"] == N_FRAMES and "frame source ended" in err
    err_, sigma = check_accepted_within_sigma(ap, summary["sent"]["ODOMETRY"], min_fused=15)
    with capsys.disabled():
        report("ardupilot, video: and --filter ukf", ap, err_, sigma, summary)
    assert np.degrees(np.median(sigma)) < 2.0  # the UKF's heading as tight as the EKF's
