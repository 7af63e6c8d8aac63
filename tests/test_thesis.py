"""The thesis' algorithms 5.6 to 5.13 (sims.thesis) on noise-free rendered Rayleigh
skies: the truths are the sun and attitude the renderer was given, independent of the
estimators (which see only the rendered frames)."""

from functools import cache

import numpy as np
import pytest

from polnav.camera.inverse import stokes_image
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.errors import PolnavError
from polnav.geometry import (
    direction_ned,
    euler_zyx_to_matrix,
    matrix_to_euler_zyx,
    rotate_about_axis,
    wrap_axial,
)
from polnav.sky.rayleigh import RayleighSky, thesis_aop
from polnav.sky.unpolarized import UnpolarizedSky
import sims.thesis as T
from sims.thesis.attitude import _pattern_cost

SIZE = 128
#: Focal length of the 128 x 128 fisheye (the preset's 520 px scaled to a 512-row sensor, then
#: to 128 rows): 90 deg off axis lands 51 px from the centre.
F_PX = 520.0 / 4 * SIZE / 512
#: 5.6 tolerance from the pixel quantization of the meridian line: the fitted line spans the
#: image circle (radius ``F_PX * pi / 2`` px to the horizon); displacing one end by a whole
#: pixel (its band's edges are quantized to half a pixel on each side) turns it by
#: ``atan(1 / radius)``, ~1.1 deg.
AZIMUTH_TOL_DEG = float(np.rad2deg(np.arctan(1.0 / (F_PX * np.pi / 2))))
#: 5.7 / 5.8: noise-free, the zenith fit is exact with the true azimuth (see
#: test_zenith_with_the_true_azimuth_is_exact); what is left follows from 5.6's azimuth error,
#: which the fit over the whole pattern barely feels. Over 60 random suns: at most 0.005 deg
#: (contours) and 0.0001 deg (pattern), against a 5.6 error of at most 0.11 deg.
ZENITH_TOL_CONTOURS_DEG = 0.05
ZENITH_TOL_PATTERN_DEG = 0.005
N_SUNS = 16
SKY = RayleighSky(dop_max=1.0, luminance="uniform")  # the thesis' simulated sky (p_max = 1)


CAM = T.thesis_simulation_camera(SIZE)  # fisheye, 0/45/90 deg stack, 16 bit


def render(sun_ned, R_nb=None, sky=SKY, ground=True):
    R_nb = np.eye(3) if R_nb is None else R_nb
    scene = Scene(sky, sun_ned, R_nb) if ground else Scene(sky, sun_ned, R_nb, ground=None)
    return stokes_image(CAM, render_frames(CAM, scene, NoiseSpec("none")).frames)


def random_sun(i):
    rng = np.random.default_rng(4000 + i)
    el, az = rng.uniform(10, 80), rng.uniform(0, 360)
    return el, az, direction_ned(np.deg2rad(90 - el), np.deg2rad(az))


@cache
def level_case(i):
    el, az, sun = random_sun(i)
    return el, az, render(sun)


def az_err(a_deg, b_deg):
    return (a_deg - b_deg + 180.0) % 360.0 - 180.0


# -- conventions ---------------------------------------------------------------------------
def test_thesis_azimuth_is_azimuth_from_north_minus_90():
    a = np.array([0.0, 45.0, 90.0, 180.0, 270.0, 359.0])
    t = T.thesis_azimuth_deg(a)
    assert np.allclose(np.mod(t - (a - 90.0), 360.0), 0.0)
    assert np.all((t >= -180) & (t < 180))
    assert T.thesis_azimuth_deg(90.0) == 0.0  # the sun due east is at 0 "from east"
    assert np.allclose(T.azimuth_from_thesis_deg(t), a)
    fix = T.MeridianFix(True, np.deg2rad(200.0))
    assert fix.sun_azimuth_deg == pytest.approx(200.0)
    assert fix.sun_azimuth_thesis_deg == pytest.approx(110.0)


def test_local_frame_aop_of_rayleigh_e_vectors_is_thesis_eq_3_2():
    """E = s x d, seen by a camera at a random orientation: the helper's alpha is the closed
    form eq. 3.2 at the world direction."""
    rng = np.random.default_rng(0)
    R_nc = euler_zyx_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
    d_ned = direction_ned(rng.uniform(0.05, 1.5, 500), rng.uniform(0, 2 * np.pi, 500))
    zs, as_ = 0.7, 2.1
    s = direction_ned(zs, as_)
    e_ned = np.cross(s, d_ned)
    e_ned *= rng.choice([-1.0, 1.0], (500, 1)) / np.linalg.norm(e_ned, axis=1, keepdims=True)  # sign-free
    alpha, z, a = T.local_frame_aop(e_ned @ R_nc, d_ned @ R_nc, R_nc)
    want = thesis_aop(z, a, zs, as_)
    assert np.abs(wrap_axial(alpha - want)).max() < 1e-9
    assert np.allclose(direction_ned(z, a), d_ned)


# -- 5.6 -----------------------------------------------------------------------------------
def test_meridian_azimuth_on_random_skies_within_pixel_quantization():
    errs = []
    for i in range(N_SUNS):
        _el, az, img = level_case(i)
        fix = T.solar_azimuth_from_meridian(img, CAM.R_body_camera)
        assert fix.valid, fix.reason
        assert fix.method in ("lstsq", "ransac") and fix.n_inliers >= T.MIN_MERIDIAN_PIXELS
        errs.append(az_err(fix.sun_azimuth_deg, az))
        assert fix.side_dop[0] < fix.side_dop[1]  # solar half less polarized
    assert np.abs(errs).max() < AZIMUTH_TOL_DEG, errs  # so the sun side is right every time


def test_meridian_least_squares_and_ransac_agree():
    _el, az, img = level_case(0)
    ls = T.solar_azimuth_from_meridian(img, CAM.R_body_camera, min_correlation=0.0)
    rs = T.solar_azimuth_from_meridian(img, CAM.R_body_camera, min_correlation=1.1)
    assert ls.method == "lstsq" and rs.method == "ransac"
    assert abs(az_err(ls.sun_azimuth_deg, az)) < AZIMUTH_TOL_DEG
    assert abs(az_err(rs.sun_azimuth_deg, az)) < AZIMUTH_TOL_DEG


def test_meridian_slope_rule_gives_the_fitted_line():
    _el, _az, img = level_case(3)
    fix = T.solar_azimuth_from_meridian(img, CAM.R_body_camera)
    # the line y = slope x (x north, y east) through the zenith point holds the sun azimuth
    assert np.tan(fix.sun_azimuth_rad) == pytest.approx(fix.slope, rel=1e-9)


def test_yawing_the_vehicle_turns_the_vehicle_frame_azimuth_by_as_much():
    _el, _az, sun = random_sun(5)
    base = T.solar_azimuth_from_meridian(render(sun), CAM.R_body_camera)
    for yaw_deg in (30.0, 137.0, 250.0):
        img = render(sun, euler_zyx_to_matrix(0.0, 0.0, np.deg2rad(yaw_deg)))
        fix = T.solar_azimuth_from_meridian(img, CAM.R_body_camera)
        assert fix.valid
        # the vehicle turned by +yaw toward east: the sun is yaw further anticlockwise in its frame
        assert abs(az_err(base.sun_azimuth_deg - fix.sun_azimuth_deg, yaw_deg)) < 2 * AZIMUTH_TOL_DEG


def test_no_fix_on_an_unpolarized_sky():
    img = render(direction_ned(0.6, 1.0), sky=UnpolarizedSky(), ground=False)
    m = T.solar_azimuth_from_meridian(img, CAM.R_body_camera)
    assert not m.valid and "meridian" in m.reason
    for fix in (T.solar_zenith_from_contours(img, CAM.R_body_camera, 1.0),
                T.solar_zenith_from_pattern(img, CAM.R_body_camera, 1.0),
                T.yaw_from_azimuth(img, CAM.R_body_camera, 1.0),
                T.yaw_from_pattern(img, CAM.R_body_camera, 0.6, 1.0),
                T.attitude_from_pattern(img, CAM.R_body_camera, 0.6, 1.0, [[-5, 5], [-5, 5], [0, 30]])):
        assert not fix.valid and fix.reason


def test_no_fix_when_the_pattern_does_not_fit():
    """The right pattern, the model told a sun on the other side of the sky: the zenith fit
    reports its residual instead of a number."""
    _el, az, img = level_case(1)
    fix = T.solar_zenith_from_pattern(img, CAM.R_body_camera, np.deg2rad(az + 90.0))
    assert not fix.valid and "does not fit" in fix.reason


# -- 5.7 / 5.8 -----------------------------------------------------------------------------
def test_zenith_from_contours_and_pattern_on_random_skies():
    e7, e8 = [], []
    for i in range(N_SUNS):
        el, _az, img = level_case(i)
        cap = T.captured_alpha(img, CAM.R_body_camera)
        m = T.solar_azimuth_from_meridian(img, CAM.R_body_camera, captured=cap)
        z7 = T.solar_zenith_from_contours(img, CAM.R_body_camera, m.sun_azimuth_rad, captured=cap)
        z8 = T.solar_zenith_from_pattern(img, CAM.R_body_camera, m.sun_azimuth_rad, captured=cap)
        assert z7.valid and z8.valid, (z7.reason, z8.reason)
        assert z8.n_pixels > 10 * z7.n_pixels > 0
        e7.append(z7.sun_zenith_deg - (90 - el))
        e8.append(z8.sun_zenith_deg - (90 - el))
    assert np.abs(e7).max() < ZENITH_TOL_CONTOURS_DEG, e7
    assert np.abs(e8).max() < ZENITH_TOL_PATTERN_DEG, e8


def test_zenith_with_the_true_azimuth_is_exact():
    el, az, img = level_case(2)
    z8 = T.solar_zenith_from_pattern(img, CAM.R_body_camera, np.deg2rad(az))
    assert abs(z8.sun_zenith_deg - (90 - el)) < 0.01
    assert z8.rms_residual_rad < np.deg2rad(0.05)


def test_contours_need_a_2d_image():
    _el, _az, img = level_case(0)
    with pytest.raises(PolnavError, match="2-D"):
        T.solar_zenith_from_contours(img.take(np.arange(100)), CAM.R_body_camera, 1.0)


# -- 5.9 to 5.13 ---------------------------------------------------------------------------
SUN_EL, SUN_AZ = 40.0, 130.0
SUN = direction_ned(np.deg2rad(90 - SUN_EL), np.deg2rad(SUN_AZ))
ZS, AS = np.deg2rad(90 - SUN_EL), np.deg2rad(SUN_AZ)


@cache
def attitude_case(roll_deg, pitch_deg, yaw_deg):
    return render(SUN, euler_zyx_to_matrix(*np.deg2rad([roll_deg, pitch_deg, yaw_deg])))


def test_yaw_25_deg_from_azimuth_and_from_the_pattern():
    """Figure 5.9's case: a ground vehicle yawed 25 deg."""
    img = attitude_case(0, 0, 25)
    y9 = T.yaw_from_azimuth(img, CAM.R_body_camera, AS)
    y10 = T.yaw_from_pattern(img, CAM.R_body_camera, ZS, AS, pixels="contours")
    y11 = T.yaw_from_pattern(img, CAM.R_body_camera, ZS, AS, (0.0, 90.0))
    assert y9.valid and y10.valid and y11.valid
    assert abs(az_err(y9.yaw_deg, 25.0)) < AZIMUTH_TOL_DEG
    assert abs(az_err(y10.yaw_deg, 25.0)) < 0.05
    assert abs(az_err(y11.yaw_deg, 25.0)) < 0.01


def test_yaw_from_azimuth_levels_the_rays_by_the_known_roll_and_pitch():
    img = attitude_case(12, -8, 210)
    y9 = T.yaw_from_azimuth(img, CAM.R_body_camera, AS, np.deg2rad(12), np.deg2rad(-8))
    assert y9.valid and abs(az_err(y9.yaw_deg, 210.0)) < AZIMUTH_TOL_DEG
    y11 = T.yaw_from_pattern(img, CAM.R_body_camera, ZS, AS, roll_rad=np.deg2rad(12), pitch_rad=np.deg2rad(-8))
    assert y11.valid and abs(az_err(y11.yaw_deg, 210.0)) < 0.01


def test_roll_and_yaw_with_pitch_pinned():
    """Figure 5.10's case: 10 deg about x, then 20 deg about z (algorithm 5.12)."""
    img = attitude_case(10, 0, 20)
    fix = T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, [[-20, 20], [0, 0], [0, 60]])
    assert fix.valid and not fix.tie_broken
    assert np.allclose(fix.euler_deg, [10, 0, 20], atol=0.01)


def test_three_angles_within_the_given_bounds():
    """Figure 5.11's case: 5, 15, 25 deg (algorithm 5.13) with bounds around it."""
    img = attitude_case(5, 15, 25)
    fix = T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, [[0, 10], [10, 20], [20, 30]])
    assert fix.valid and fix.tie_broken
    assert np.allclose(fix.euler_deg, [5, 15, 25], atol=0.01)
    fix_lb = T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, [[0, 10], [10, 20], [20, 30]],
                                     method="L-BFGS-B")
    assert np.allclose(fix_lb.euler_deg, [5, 15, 25], atol=0.01)


def test_three_angles_leave_the_turn_about_the_sun_free():
    """The pattern fixes the sun in the body and nothing else: off-centre bounds give another
    attitude of the same cost, with the same sun in the body, inside the bounds."""
    img = attitude_case(5, 15, 25)
    b = np.array([[-10, 20], [0, 30], [0, 40]])
    fix = T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, b)
    R_true = euler_zyx_to_matrix(*np.deg2rad([5, 15, 25]))
    assert fix.valid
    assert np.degrees(np.arccos(np.clip(fix.sun_body @ (R_true.T @ SUN), -1, 1))) < 0.01
    assert np.all((fix.euler_deg >= b[:, 0] - 1e-6) & (fix.euler_deg <= b[:, 1] + 1e-6))
    assert fix.rms_residual_rad < np.deg2rad(0.05)
    # the degeneracy itself: the attitude turned about the sun axis has the same cost
    e, d = img.e_vectors()[img.dop > 0.4], img.rays[img.dop > 0.4]
    f = _pattern_cost(e, d, CAM.R_body_camera, ZS, AS)
    R_turned = np.swapaxes(rotate_about_axis(R_true.T, SUN, 0.3), -1, -2)
    assert f(*matrix_to_euler_zyx(R_turned)) == pytest.approx(f(*np.deg2rad([5, 15, 25])), abs=1e-6)
    assert f(*np.deg2rad([5, 15, 30])) > 100 * f(*np.deg2rad([5, 15, 25])) + 1e-3


def test_attitude_arguments_are_checked():
    img = attitude_case(0, 0, 25)
    with pytest.raises(PolnavError, match="bounds_deg"):
        T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, [[0, 10], [10, 0], [0, 1]])
    with pytest.raises(PolnavError, match="method"):
        T.attitude_from_pattern(img, CAM.R_body_camera, ZS, AS, [[0, 1]] * 3, method="BFGS")
    with pytest.raises(PolnavError, match="pixels"):
        T.yaw_from_pattern(img, CAM.R_body_camera, ZS, AS, pixels="all")
    with pytest.raises(PolnavError, match="yaw_bounds_deg"):
        T.yaw_from_pattern(img, CAM.R_body_camera, ZS, AS, (90.0, 0.0))
