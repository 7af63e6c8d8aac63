"""The polnav command: help, outputs, and one clear line with exit 2 for bad input."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from polnav.camera.presets import default_fisheye_spec
from polnav.camera import PolarizerSpec
from polnav.cli import build_parser, main
from polnav.geometry import euler_zyx_to_matrix
from polnav.io import write_camera
from polnav.io.frames import read_frame
from polnav.sun import solar_position

TRUTH_KEYS = {"time", "lat_deg", "lon_deg", "sun_zenith_deg", "sun_azimuth_deg", "sun_ned", "sun_body",
              "sun_camera", "roll_deg", "pitch_deg", "yaw_deg"}
RENDER = ["--time", "2012-07-05T11:00:00+01:00", "--lat", "66", "--lon", "18",
          "--roll", "5", "--pitch", "-3", "--yaw", "40"]


@pytest.fixture
def small_camera(tmp_path):
    path = tmp_path / "cam.json"
    write_camera(default_fisheye_spec(612, 512), path)
    return path


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_every_subcommand_explains_itself():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= {"sun", "render", "demo", "bench"}
    for name, p in sub.choices.items():
        text = p.format_help()
        assert p.description and len(text) > 200, name
        for action in p._actions:
            assert action.help, f"{name} {action.dest} has no help"


def test_python_m_polnav_help_runs():
    r = subprocess.run([sys.executable, "-m", "polnav", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "render" in r.stdout and "demo" in r.stdout


def test_sun_json_matches_the_library(capsys):
    code, out, _ = run(["sun", "--time", "2003-10-17T12:30:30-07:00", "--lat", "39.742476",
                        "--lon", "-105.1786", "--alt", "1830.14", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    pos = solar_position("2003-10-17T12:30:30-07:00", 39.742476, -105.1786, alt_m=1830.14)
    assert d["zenith_deg"] == pytest.approx(float(pos.zenith_deg))
    assert d["azimuth_deg"] == pytest.approx(float(pos.azimuth_deg))
    assert np.linalg.norm(d["sun_ned"]) == pytest.approx(1.0)


@pytest.mark.parametrize("argv, words", [
    (["sun", "--lat", "10", "--lon", "10"], "--time"),
    (["sun", "--time", "2012-07-05T11:00:00", "--lat", "10", "--lon", "10"], "zone"),
    (["sun", "--time", "2012-07-05T11:00:00Z", "--lat", "95", "--lon", "10"], "lat"),
    (["sun", "--time", "yesterday", "--lat", "10", "--lon", "10"], "time"),
    (["sun", "--time", "2012-07-05T11:00:00Z", "--lat", "ten", "--lon", "10"], "--lat"),
    (["render", "--camera", "missing.json", *RENDER, "--out", "x.png"], "missing.json"),
    (["frobnicate"], "invalid choice"),
    (["bench", "speed"], "unknown benchmark"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(argv))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and words in err


def test_render_bad_options_are_clear(small_camera, tmp_path, capsys):
    for extra, words in ((["--noise", "loud"], "noise"), (["--clouds", "2"], "cloud"),
                         (["--dop-max", "1.5"], "--dop-max"), (["--roll", "nan"], "--roll"),
                         (["--pitch", "95"], "--pitch"), (["--lat", "1e6"], "--lat"), (["--seed", "-1"], "--seed")):
        code, _, err = run(["render", "--camera", str(small_camera), *RENDER, *extra,
                            "--out", str(tmp_path / "f.png")], capsys)
        assert code == 2 and words in err and err.count("\n") == 1
    bad = tmp_path / "bad.json"
    bad.write_text('{"model": "fisheye", "focal": 3}')
    code, _, err = run(["render", "--camera", str(bad), *RENDER, "--out", str(tmp_path / "f.png")], capsys)
    assert code == 2 and "bad.json" in err and "focal" in err


def test_render_writes_the_frame_and_its_truth(small_camera, tmp_path, capsys):
    out, truth = tmp_path / "f.png", tmp_path / "t.json"
    code, _, _ = run(["render", "--camera", str(small_camera), *RENDER, "--noise", "none",
                      "--out", str(out), "--truth", str(truth)], capsys)
    assert code == 0
    frame = read_frame(out, 612, 512, 8)
    assert frame.dtype == np.uint8 and frame.max() > 100
    t = json.loads(truth.read_text())
    assert TRUTH_KEYS <= set(t)
    R_nb = euler_zyx_to_matrix(*np.deg2rad([5.0, -3.0, 40.0]))
    R_bc = default_fisheye_spec(612, 512).R_body_camera
    assert np.allclose(t["sun_body"], R_nb.T @ t["sun_ned"]) and np.allclose(t["sun_camera"], R_bc.T @ t["sun_body"])
    pos = solar_position("2012-07-05T10:00:00Z", 66, 18)
    assert t["sun_zenith_deg"] == pytest.approx(float(pos.zenith_deg))
    # deterministic without noise
    out2 = tmp_path / "g.png"
    run(["render", "--camera", str(small_camera), *RENDER, "--noise", "none", "--out", str(out2)], capsys)
    assert out.read_bytes() == out2.read_bytes()


def test_render_a_stack_camera_writes_one_file_per_angle(tmp_path, capsys):
    cam = tmp_path / "stack.json"
    spec = replace(default_fisheye_spec(612, 512), bit_depth=12,
                   polarizer=PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=(0.0, 60.0, 120.0)))
    write_camera(spec, cam)
    code, out, _ = run(["render", "--camera", str(cam), *RENDER, "--sky", "berry", "--clouds", "0.3",
                        "--noise", "gaussian:0,0.0001", "--out", str(tmp_path / "s.png")], capsys)
    assert code == 0
    for a in ("0", "60", "120"):
        f = read_frame(tmp_path / f"s_{a}deg.png", 612, 512, 12)
        assert f.dtype == np.uint16 and f.max() <= 4095


def test_demo_flies_renders_estimates_and_fuses(tmp_path, capsys):
    code, out, err = run(["demo", "--out", str(tmp_path / "d"), "--frames", "3"], capsys)
    assert code == 0
    d = tmp_path / "d"
    for name in ("camera.json", "demo.json", "filter.npz", "preview.png", "frame_000.png", "frame_002.json"):
        assert (d / name).is_file(), name
    index = json.loads((d / "demo.json").read_text())
    assert len(index["frames"]) == 3
    for k, fr in enumerate(index["frames"]):  # the compass ran on every frame, blind to the truth
        truth = json.loads((d / fr["truth"]).read_text())
        assert TRUTH_KEYS <= set(truth)
        assert fr["estimate"]["valid"] and fr["sun_body_error_deg"] < 0.1 and abs(fr["heading_error_deg"]) < 0.5
    f = index["filter"]
    assert f["sun_accepted"] >= 2 and f["sun_rejected"] == 0 and f["realignments"] == 0
    assert np.isfinite(f["heading_rmse_deg"]) and f["heading_rmse_deg"] < 1.0
    hist = np.load(d / "filter.npz")
    assert hist["q_nb"].shape == hist["q_nb_true"].shape and hist["t"][-1] > 2.9
    assert "[3/3]" in err and "compass: sun vector on 3 of 3 frames" in out and "filter (ekf" in out


def test_render_a_catadioptric_camera_file(tmp_path, capsys):
    from polnav.camera.presets import default_catadioptric_spec

    cam = tmp_path / "cata.json"
    write_camera(default_catadioptric_spec(128, 128), cam)
    code, _, _ = run(["render", "--camera", str(cam), *RENDER, "--noise", "none", "--out", str(tmp_path / "m.png"),
                      "--truth", str(tmp_path / "m.json")], capsys)
    assert code == 0
    frames = [read_frame(tmp_path / f"m_{a}deg.png", 128, 128, 8) for a in ("0", "45", "90")]
    assert all(f.max() > 50 for f in frames)
    t = json.loads((tmp_path / "m.json").read_text())
    assert np.allclose(t["sun_camera"], t["sun_body"])  # catadioptric files default to R_body_camera = I


def test_bench_sun_prints_its_figures(capsys, monkeypatch):
    """The wording of ``polnav bench sun``, on a thousand positions instead of a million."""
    import functools

    import polnav.bench

    monkeypatch.setitem(polnav.bench.BENCHES, "sun", functools.partial(polnav.bench.bench_sun, n=1000))
    code, out, _ = run(["bench", "sun", "--repeat", "1"], capsys)
    assert code == 0 and out.startswith("polnav bench on ") and "best of 1" in out
    assert "sun: 1e3 random times" in out and "M positions/s" in out and "latency" in out


def test_bench_filter_prints_the_step_speed(capsys, monkeypatch):
    """``polnav bench filter``: the EKF and UKF step in microseconds (a short run)."""
    import functools

    import polnav.bench

    fast = functools.partial(polnav.bench.bench_filter_speed, n=20)
    monkeypatch.setattr(polnav.bench, "bench_filter_speed", fast)
    code, out, _ = run(["bench", "filter", "--repeat", "1"], capsys)
    assert code == 0
    for kind in ("ekf", "ukf"):
        assert f"filter {kind}: predict + update_sun, alternating (a step)" in out and "% of one core" in out


def test_a_night_render_says_so_and_file_errors_read_as_sentences(small_camera, tmp_path, capsys):
    night = ["--time", "2012-12-21T23:00:00Z", "--lat", "66", "--lon", "18", "--roll", "0", "--pitch", "0",
             "--yaw", "0"]
    code, _, err = run(["render", "--camera", str(small_camera), *night, "--out", str(tmp_path / "n.png")], capsys)
    assert code == 0 and "warning" in err and "night" in err
    (tmp_path / "x.png").mkdir()
    code, out, _ = run(["estimate", str(tmp_path / "x.png"), "--camera", str(small_camera), "--json"], capsys)
    assert code == 1 and "is a folder" in json.loads(out)["reason"]
    (tmp_path / "file").write_text("")
    code, _, err = run(["render", "--camera", str(small_camera), *RENDER, "--out", str(tmp_path / "file" / "f.png")],
                       capsys)
    assert code == 2 and "Errno" not in err and err.count("\n") == 1
    code, _, err = run(["demo", "--out", str(tmp_path / "file"), "--frames", "1"], capsys)
    assert code == 2 and "not a folder" in err


def test_every_command_documents_its_exit_codes(capsys):
    for cmd in ("sun", "render", "estimate", "demo", "bench"):
        code, out, _ = run([cmd, "--help"], capsys)
        assert code == 0 and "exit codes: 0" in out.replace("\n", " ")
    code, _, err = run(["bench", "--repeat", "0"], capsys)
    assert code == 2 and "--repeat" in err


def test_the_issues_bad_arguments_are_refused_by_name_before_anything_is_written(small_camera, tmp_path, capsys):
    frame = str(tmp_path / "none.png")
    for extra, word in ((["--roll", "1e6", "--pitch", "0"], "--roll"), (["--roll", "nan", "--pitch", "0"], "--roll"),
                        (["--roll", "0", "--pitch", "95"], "--pitch"), (["--prior-sun-camera", "0,0,0"], "zero vector")):
        code, _, err = run(["estimate", frame, "--camera", str(small_camera), *extra], capsys)
        assert code == 2 and word in err and err.count("\n") == 1
    out = tmp_path / "demo-out"
    code, _, err = run(["demo", "--frames", "100000", "--out", str(out)], capsys)
    assert code == 2 and "--frames" in err and "duration_s" not in err and not out.exists()
