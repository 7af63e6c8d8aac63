"""Sun or anti-sun, and the polnav estimate command end to end."""

import json

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.cli import main
from polnav.compass.ambiguity import resolve_sun, up_in_camera
from polnav.geometry import R_BODY_CAMERA_UP, direction_ned, euler_zyx_to_matrix
from polnav.io import write_camera
from polnav.io.frames import write_frame
from polnav.sky.rayleigh import RayleighSky


def test_prior_and_horizon_and_ephemeris_pick_the_sign():
    s = np.array([0.3, 0.2, 0.93])
    s /= np.linalg.norm(s)
    assert np.allclose(resolve_sun(-s, prior_camera=s).sun_camera, s)
    up = up_in_camera(0.0, 0.0, R_BODY_CAMERA_UP)
    assert np.allclose(up, [0, 0, 1])  # looking up: the zenith is the optical axis
    c = resolve_sun(-s, up_camera=up)
    assert c.cue == "horizon" and np.allclose(c.sun_camera, s) and not c.ambiguous
    c = resolve_sun(s, up_camera=up, sun_elevation_rad=-np.arcsin(s[2]))  # the ephemeris says below
    assert c.cue == "ephemeris" and np.allclose(c.sun_camera, -s)
    flat = np.array([1.0, 0.0, 0.01])
    assert resolve_sun(flat / np.linalg.norm(flat), up_camera=up).ambiguous  # at the horizon, no other cue


def test_brightness_picks_the_sun_when_nothing_else_can():
    cam = Camera(default_fisheye_spec(612, 512, bit_depth=12))
    sun = direction_ned(np.deg2rad(88.0), 1.0)  # 2 deg high: the horizon cue cannot decide
    scene = Scene(RayleighSky(), sun, np.eye(3))
    img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames)
    s_cam = cam.R_body_camera.T @ sun
    c = resolve_sun(-s_cam, img, up_camera=up_in_camera(0, 0, cam.R_body_camera))
    assert c.cue == "brightness" and c.sun_camera @ s_cam > 0.99


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    d = tmp_path_factory.mktemp("est")
    spec = default_fisheye_spec(612, 512, bit_depth=12)
    write_camera(spec, d / "cam.json")
    cam = Camera(spec)
    from polnav.sun import solar_position

    time = "2012-07-05T10:00:00Z"
    sun = np.asarray(solar_position(time, 66.0, 18.0).sun_ned).reshape(3)
    truths = []
    for k, (r, p, y) in enumerate([(5.0, -3.0, 40.0), (-12.0, 8.0, 250.0)]):
        R = euler_zyx_to_matrix(*np.deg2rad([r, p, y]))
        frame = render_frames(cam, Scene(RayleighSky(), sun, R), NoiseSpec("sensor"), rng=k).frames[0]
        write_frame(d / f"f{k}.png", frame)
        truths.append((r, p, y))
    return d, time, truths


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_estimate_gives_the_heading_without_a_180_degree_error(rendered, capsys):
    d, time, truths = rendered
    for k, (r, p, y) in enumerate(truths):
        code, out, _ = run(["estimate", str(d / f"f{k}.png"), "--camera", str(d / "cam.json"), "--time", time,
                            "--lat", "66", "--lon", "18", "--roll", str(r), "--pitch", str(p), "--tilt-sigma", "0.05",
                            "--json"], capsys)
        rec = json.loads(out)
        assert code == 0 and rec["valid"] and not rec["ambiguous"]
        err = (rec["heading_deg"] - y + 180) % 360 - 180
        assert abs(err) < 0.5  # plumbing; the estimator's accuracy is tested in test_sun_vector
        assert 0 < rec["heading_sigma_deg"] < 0.5
        assert np.isclose(np.linalg.norm(rec["sun_camera"]), 1) and rec["quality"]["pixels_used"] > 1000
        if rec["roll_deg"] is not None:  # the horizon was found: the body's roll/pitch
            assert abs(rec["roll_deg"] - r) < 5 * rec["roll_pitch_sigma_deg"][0] + 0.5
            assert abs(rec["pitch_deg"] - p) < 5 * rec["roll_pitch_sigma_deg"][1] + 0.5


def test_estimate_goes_on_past_bad_frames_and_rejects_bad_arguments(rendered, tmp_path, capsys):
    d, time, _ = rendered
    write_frame(tmp_path / "small.png", np.zeros((10, 10), np.uint16))
    code, out, _ = run(["estimate", str(tmp_path / "missing.png"), str(tmp_path / "small.png"), str(d / "f0.png"),
                        "--camera", str(d / "cam.json"), "--json"], capsys)
    recs = [json.loads(line) for line in out.splitlines()]
    assert code == 1 and [r["valid"] for r in recs] == [False, False, True]  # 1: some frames gave nothing
    assert "no such frame" in recs[0]["reason"] and "612x512" in recs[1]["reason"]
    assert recs[2]["heading_deg"] is None  # no time and place, no heading
    code, _, err = run(["estimate", str(d / "f0.png"), "--camera", str(d / "cam.json"), "--time", time], capsys)
    assert code == 2 and "go together" in err
    night = "2012-12-21T23:00:00Z"
    code, out, _ = run(["estimate", str(d / "f0.png"), "--camera", str(d / "cam.json"), "--time", night,
                        "--lat", "66", "--lon", "18", "--json"], capsys)
    rec = json.loads(out)
    assert not rec["valid"] and rec["reason"].startswith("night")


def test_estimate_works_unchanged_for_the_catadioptric_sensor(tmp_path, capsys):
    """The mirror's calibration happens in stokes_image; the compass sees incident Stokes."""
    from polnav.camera.presets import default_catadioptric_spec

    spec = default_catadioptric_spec(384, 384, bit_depth=12)
    write_camera(spec, tmp_path / "cata.json")
    argv = ["--time", "2012-07-03T11:00:00Z", "--lat", "46.8", "--lon", "4.42", "--roll", "5", "--pitch", "-3"]
    code, out, _ = run(["render", "--camera", str(tmp_path / "cata.json"), *argv, "--yaw", "40",
                        "--out", str(tmp_path / "c.png")], capsys)
    assert code == 0
    code, out, _ = run(["estimate", str(tmp_path / "c.png"), "--camera", str(tmp_path / "cata.json"), *argv,
                        "--json"], capsys)
    rec = json.loads(out)
    assert code == 0 and rec["valid"] and not rec["ambiguous"]
    assert abs((rec["heading_deg"] - 40.0 + 180) % 360 - 180) < 0.5


def test_a_banked_frame_without_roll_and_pitch_takes_the_horizon_and_its_uncertainty(tmp_path, capsys):
    """The heading of a frame banked 45 deg is levelled by the polarization horizon, and its
    sigma carries the horizon's uncertainty: the error is inside it, not 3000 sigmas out."""
    spec = default_fisheye_spec(612, 512, bit_depth=12)
    write_camera(spec, tmp_path / "cam.json")
    time = "2012-07-03T09:30:08Z"
    argv = ["--time", time, "--lat", "46.8", "--lon", "4.42"]
    code, _, _ = run(["render", "--camera", str(tmp_path / "cam.json"), *argv, "--roll", "-45", "--pitch", "0",
                      "--yaw", "75.45", "--out", str(tmp_path / "bank.png")], capsys)
    assert code == 0
    code, out, _ = run(["estimate", str(tmp_path / "bank.png"), "--camera", str(tmp_path / "cam.json"), *argv,
                        "--json"], capsys)
    rec = json.loads(out)
    assert code == 0 and rec["valid"] and abs(rec["roll_deg"] + 45.0) < 1.0
    err = (rec["heading_deg"] - 75.45 + 180) % 360 - 180
    horizon_sigma = max(rec["roll_pitch_sigma_deg"])
    assert rec["heading_sigma_deg"] > 0.5 * horizon_sigma  # the tilt's uncertainty is in it
    assert abs(err) < 4 * rec["heading_sigma_deg"]
    # --roll without --pitch is refused: a tilt is both angles
    code, _, err_text = run(["estimate", str(tmp_path / "bank.png"), "--camera", str(tmp_path / "cam.json"), *argv,
                             "--roll", "-45"], capsys)
    assert code == 2 and "--roll and --pitch go together" in err_text


def test_records_are_strict_json_with_non_finite_values_as_null_and_said():
    from polnav.estimate import json_line, no_record

    rec = no_record()
    rec["quality"] = {"pixels_used": 0, "mean_dop": float("nan"), "residual_rms": float("inf"), "outlier_fraction": 0.0}
    line = json_line(rec)
    back = json.loads(line)  # strict: the default parser would also take NaN, so check the text too
    assert "NaN" not in line and "Infinity" not in line
    assert back["quality"]["mean_dop"] is None and back["quality"]["residual_rms"] is None
    assert "quality.mean_dop" in back["reason"] and "quality.residual_rms" in back["reason"]
