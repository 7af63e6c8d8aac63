"""Roll and pitch from the horizon segmented by polarization (polnav.compass.horizon)."""

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.presets import default_fisheye_spec, default_pinhole_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.ambiguity import up_in_camera
from polnav.compass.horizon import HorizonFix, estimate_roll_pitch, roll_pitch_from_up, sky_mask
from polnav.errors import PolnavError
from polnav.geometry import R_BODY_CAMERA_UP, direction_ned, euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky

#: chi2(2) 99.9 % quantile.
CHI2_2_999 = 13.8155


@pytest.fixture(scope="module")
def fisheye():
    return Camera(default_fisheye_spec(612, 512, bit_depth=12))


def render(cam, roll, pitch, yaw, sun, seed):
    scene = Scene(RayleighSky(), sun, euler_zyx_to_matrix(roll, pitch, yaw))
    return stokes_image(cam, render_frames(cam, scene, NoiseSpec("sensor"), rng=seed).frames)


def test_forward_inverse_signs_match_up_in_camera():
    rng = np.random.default_rng(3)
    R_bc = euler_zyx_to_matrix(0.2, -0.1, 0.7) @ R_BODY_CAMERA_UP
    for _ in range(50):
        r, p = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)
        up_cam = up_in_camera(r, p, R_bc)
        r2, p2, _ = roll_pitch_from_up(R_bc @ up_cam)
        assert r2 == pytest.approx(r, abs=1e-12) and p2 == pytest.approx(p, abs=1e-12)


def test_covariance_jacobian_matches_finite_differences():
    R_bc = R_BODY_CAMERA_UP
    u = R_bc @ up_in_camera(0.3, -0.2, R_bc)
    T = np.linalg.svd(u[None])[2][1:].T  # tangent basis
    C = T @ np.diag([1e-4, 4e-4]) @ T.T
    _, _, cov = roll_pitch_from_up(u, C)
    eps = 1e-6
    J = np.array([(np.array(roll_pitch_from_up(u + eps * e)[:2]) - np.array(roll_pitch_from_up(u - eps * e)[:2]))
                  / (2 * eps) for e in np.eye(3)]).T
    np.testing.assert_allclose(cov, J @ C @ J.T, rtol=1e-5, atol=1e-14)


def test_roll_pitch_within_reported_covariance(fisheye):
    """Random roll/pitch within +-25 deg, random yaw and sun: every fix within chi2(2) 99.9 %.
    Measured (12 cases, seed 11): median |error| about 0.2 deg per axis."""
    rng = np.random.default_rng(11)
    errs = []
    for k in range(12):
        r, p = np.deg2rad(rng.uniform(-25, 25, 2))
        yaw = rng.uniform(0, 2 * np.pi)
        sun = direction_ned(np.deg2rad(rng.uniform(20, 70)), rng.uniform(0, 2 * np.pi))
        fix = estimate_roll_pitch(render(fisheye, r, p, yaw, sun, k), fisheye.R_body_camera)
        assert isinstance(fix, HorizonFix) and fix.valid, fix.reason
        assert fix.n_points >= 100 and fix.inlier_fraction > 0.5
        e = np.array([fix.roll_rad - r, fix.pitch_rad - p])
        assert e @ np.linalg.solve(fix.cov, e) < CHI2_2_999
        np.testing.assert_allclose(fix.up_camera, up_in_camera(r, p, fisheye.R_body_camera), atol=np.deg2rad(1.0))
        errs.append(np.abs(e))
    assert np.rad2deg(np.median(errs)) < 0.4


def test_yaw_does_not_change_roll_pitch(fisheye):
    r, p = np.deg2rad(12.0), np.deg2rad(-8.0)
    sun_b = np.array([0.5, 0.3, -0.8])  # same sun relative to the body: yaw alone changes
    fixes = []
    for yaw in (0.0, 1.3, 3.9):
        sun = euler_zyx_to_matrix(0.0, 0.0, yaw) @ sun_b
        fixes.append(estimate_roll_pitch(render(fisheye, r, p, yaw, sun / np.linalg.norm(sun), 5), fisheye.R_body_camera))
    assert all(f.valid for f in fixes)
    rp = np.array([[f.roll_rad, f.pitch_rad] for f in fixes])
    sig = np.sqrt(np.diag(fixes[0].cov))
    # the scene is the same in the body frame; only the (noise) draw and the sky's yaw change
    assert np.all(np.abs(rp - rp[0]) < 3 * sig)
    # and the same image with the sun fixed in NED, at another yaw: still the true attitude
    sun = direction_ned(np.deg2rad(45.0), 0.4)
    for yaw in (0.5, 2.5):
        f = estimate_roll_pitch(render(fisheye, r, p, yaw, sun, 9), fisheye.R_body_camera)
        e = np.array([f.roll_rad - r, f.pitch_rad - p])
        assert f.valid and e @ np.linalg.solve(f.cov, e) < CHI2_2_999


def box_mean(x, w, window):
    """The ``window x window`` mean of ``x`` over the samples of weight ``w`` (zero outside the
    image), by a padded sum of shifted copies: the definition, in float64."""
    r = window // 2
    xp, wp = (np.pad(a, r) for a in (x * w, w))
    h, v = x.shape
    num = sum(xp[i:i + h, j:j + v] for i in range(window) for j in range(window))
    den = sum(wp[i:i + h, j:j + v] for i in range(window) for j in range(window))
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def test_sky_mask_is_its_definition(fisheye):
    """Sky: the local mean DoP >= dop_min and the mean resultant length of (cos 2 AoP, sin 2 AoP)
    >= coherence_min over the valid samples of each 5 x 5 box; ground: the other valid samples.
    Computed in float32 by box sums, so only samples within 1e-5 of a threshold may differ."""
    img = render(fisheye, 0.2, -0.1, 0.3, direction_ned(np.deg2rad(40.0), 1.0), 4)
    sky, ground = sky_mask(img)
    valid = img.valid & np.isfinite(img.rays[..., 0])
    s = np.where(valid[..., None], img.stokes, 0.0)
    p = np.hypot(s[..., 1], s[..., 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        dop = np.where(s[..., 0] > 0, p / s[..., 0], 0.0)
        c, n = np.where(p > 0, s[..., 1] / p, 0.0), np.where(p > 0, s[..., 2] / p, 0.0)
    w = valid.astype(float)
    dop_m = box_mean(dop, w, 5)
    coh = np.hypot(box_mean(c, w, 5), box_mean(n, w, 5))
    want = valid & (dop_m >= 0.1) & (coh >= 0.8)
    near = (np.abs(dop_m - 0.1) < 1e-5) | (np.abs(coh - 0.8) < 1e-5)
    assert np.array_equal(sky & ~near, want & ~near) and np.array_equal(ground, valid & ~sky)
    assert sky.sum() > 1000 and ground.sum() > 1000


def test_no_fix_when_the_horizon_is_not_in_view():
    cam = Camera(default_pinhole_spec(612, 512, bit_depth=12))
    img = render(cam, 0.0, 0.0, 0.4, direction_ned(np.deg2rad(40.0), 1.0), 2)
    fix = estimate_roll_pitch(img, cam.R_body_camera)
    assert not fix.valid and "horizon" in fix.reason
    assert np.all(np.isnan(fix.cov)) and np.all(np.isnan(fix.up_camera)) and np.isnan(fix.roll_rad)


def test_bad_input_raises(fisheye):
    img = render(fisheye, 0.1, 0.1, 0.0, direction_ned(0.7, 1.0), 0)
    with pytest.raises(PolnavError):
        estimate_roll_pitch(img, np.eye(3) * 2)
    with pytest.raises(PolnavError):
        estimate_roll_pitch(img.take(np.arange(10)), fisheye.R_body_camera)
    with pytest.raises(PolnavError):
        estimate_roll_pitch(img, fisheye.R_body_camera, window=4)
    with pytest.raises(PolnavError):
        estimate_roll_pitch("not an image", fisheye.R_body_camera)
    with pytest.raises(PolnavError):
        roll_pitch_from_up([0.0, 0.0, 0.0])
