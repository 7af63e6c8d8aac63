"""The production sun-vector estimator on rendered skies: accurate, consistent with its own
covariance, robust to clouds, and "no fix" rather than a confident wrong answer."""

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image, stokes_lattice
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass import SunFix, estimate_sun_vector
from polnav.compass.sun_vector import sample_step
from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix, rotate_about_axis
from polnav.sky.clouds import CloudySky
from polnav.sky.rayleigh import RayleighSky
from polnav.sky.unpolarized import UnpolarizedSky

N_CASES = 30
#: chi2 with 2 degrees of freedom: mean 2, variance 4; its 99.99 % point is -2 ln(1e-4).
CHI2_2_9999 = -2.0 * np.log(1e-4)
CAM = Camera(replace(default_fisheye_spec(612, 512), bit_depth=12))


def random_case(i):
    """Sun elevation 5..75 deg, any azimuth; roll and pitch within +-30 deg, any yaw."""
    rng = np.random.default_rng(1000 + i)
    el, az = rng.uniform(5, 75), rng.uniform(0, 360)
    sun = direction_ned(np.deg2rad(90 - el), np.deg2rad(az))
    R_nb = euler_zyx_to_matrix(*np.deg2rad([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(0, 360)]))
    return sun, R_nb


def true_sun_camera(scene):
    return CAM.R_body_camera.T @ scene.R_nb.T @ scene.sun_ned


@cache
def rendered(i, luminance="uniform", cloud_cover=0.0):
    sun, R_nb = random_case(i)
    sky = RayleighSky(luminance=luminance)
    if cloud_cover:
        sky = CloudySky(sky, cover=cloud_cover, seed=i)
    scene = Scene(sky, sun, R_nb)
    img = stokes_image(CAM, render_frames(CAM, scene, NoiseSpec("sensor"), rng=i).frames)
    return scene, img


def error_stats(fix: SunFix, s_true):
    """Angular error (deg) and the squared Mahalanobis distance in the tangent plane, up to sign."""
    s = fix.sun_camera * np.sign(fix.sun_camera @ s_true)
    e = s - s_true
    m2 = e @ np.linalg.pinv(fix.cov_camera, rcond=1e-10, hermitian=True) @ e
    return np.rad2deg(np.arccos(np.clip(s @ s_true, -1.0, 1.0))), m2


def test_error_is_consistent_with_the_reported_covariance():
    """Uniform sky luminance isolates the sensor noise the covariance models (see the next test
    for the CIE sky): over 30 random suns and attitudes the squared Mahalanobis error is chi2(2),
    mean 2 with a standard error of 2 / sqrt(30); every case within its 99.99 % point."""
    m2s, errs = [], []
    for i in range(N_CASES):
        scene, img = rendered(i)
        fix = estimate_sun_vector(img)
        assert fix.valid, fix.reason
        assert fix.ambiguous and fix.reason is None
        s = fix.sun_camera
        assert abs(np.linalg.norm(s) - 1) < 1e-12
        valid_rays = img.rays[img.valid]
        assert s @ valid_rays.mean(0) > 0  # the half the camera sees
        assert np.allclose(fix.cov_camera, fix.cov_camera.T)
        assert np.abs(fix.cov_camera @ s).max() < 1e-12 * np.trace(fix.cov_camera) + 1e-300  # tangent plane
        assert np.linalg.matrix_rank(fix.cov_camera, tol=1e-6 * np.trace(fix.cov_camera)) == 2
        q = fix.quality
        assert q.n_used == q.n_usable and 0 <= q.outlier_fraction < 0.1
        assert 0.8 < q.residual_rms < 1.3  # the noise model holds (about 1)
        err, m2 = error_stats(fix, true_sun_camera(scene))
        errs.append(err)
        m2s.append(m2)
    assert abs(np.mean(m2s) - 2.0) < 4 * 2.0 / np.sqrt(N_CASES)
    assert max(m2s) < CHI2_2_9999
    # measured: mean m2 2.04, max m2 9.5; error median 0.0053 deg, max 0.014 deg (sigma 0.005 deg)
    assert np.median(errs) < 0.02


@pytest.mark.parametrize("max_pixels", [50_000, 5_000])
def test_a_lattice_of_the_candidates_gives_the_fix_of_the_full_image(max_pixels):
    """The estimator reads every ``sample_step``-th row and column of an interpolated image
    (3, or 6 for the small budget); the lattice of those pixels alone gives the same fix: the
    same samples in the same order, so the same sun to the Gauss-Newton tolerance (1e-6 rad
    steps; measured 3e-8 rad) and the same covariance to rounding. The counts of the full image
    stand for its candidates times the area each one covers; the lattice's are its own."""
    for i in range(4):
        sun, R_nb = random_case(i)
        frames = render_frames(CAM, Scene(RayleighSky(), sun, R_nb), NoiseSpec("sensor"), rng=i).frames
        step = sample_step(CAM.height, CAM.width, 3, max_pixels)
        assert step == (3 if max_pixels == 50_000 else 6)
        full = estimate_sun_vector(stokes_image(CAM, frames, "interpolate"), max_pixels=max_pixels)
        fast = estimate_sun_vector(stokes_lattice(CAM, frames, step), max_pixels=max_pixels)
        assert full.valid and fast.valid
        assert np.linalg.norm(fast.sun_camera - full.sun_camera) < 1e-6
        scale = np.abs(full.cov_camera).max()
        np.testing.assert_allclose(fast.cov_camera, full.cov_camera, rtol=1e-6, atol=1e-6 * scale)
        q, r = fast.quality, full.quality
        assert (q.n_used, q.n_inliers) == (r.n_used, r.n_inliers)
        area = (step // 3) ** 2
        assert (q.n_valid * area, q.n_usable * area) == (r.n_valid, r.n_usable)


def test_the_robust_start_stops_when_it_has_converged():
    """The reweighting stops once the fix turns by less than INIT_TOL_RAD (a few rounds on a
    clear sky), not after max_iterations."""
    for i in range(5):
        fix = estimate_sun_vector(rendered(i)[1])
        assert fix.valid and fix.quality.iterations < 15


def test_cie_clear_sky_accuracy():
    """With the CIE clear-sky luminance the DoFP superpixel's four analyzers see four rays across
    the brightness gradient: a spatially coherent AoP error the sensor-noise covariance does not
    contain, and the main error at 612 x 512 (noise-free it alone gives a median 0.1 deg).
    Measured over these 20 cases: median 0.089 deg, max 0.31 deg; bounds about 1.6 x that."""
    errs = []
    for i in range(20):
        scene, img = rendered(i, "cie_clear")
        fix = estimate_sun_vector(img)
        assert fix.valid, fix.reason
        errs.append(error_stats(fix, true_sun_camera(scene))[0])
    assert np.median(errs) < 0.15
    assert max(errs) < 0.5


def test_clouds_degrade_the_fix_gracefully():
    """30 % cloud cover (low DoP, AoP perturbed by 15 deg): the fix stays within a fraction of a
    degree (measured median 0.23 deg, max 0.61 deg), and the outliers it rejected are reported."""
    for i in range(6):
        scene, img = rendered(i, "cie_clear", 0.3)
        fix = estimate_sun_vector(img)
        assert fix.valid, fix.reason
        err, _ = error_stats(fix, true_sun_camera(scene))
        assert err < 1.5
        assert fix.quality.outlier_fraction > 0.01
        clear = estimate_sun_vector(rendered(i)[1])
        assert fix.quality.residual_rms > clear.quality.residual_rms


def test_rotation_about_the_optical_axis_rotates_the_sun_vector():
    """Turning the body about the camera's optical axis by t turns the camera-frame sun by -t
    about camera z; the two fixes agree within their combined covariance."""
    sun, R_nb = random_case(3)
    axis_body = CAM.R_body_camera[:, 2]
    fixes = []
    for t in (0.0, 30.0, 100.0, 250.0):
        Rt = np.stack([rotate_about_axis(e, axis_body, np.deg2rad(t)) for e in np.eye(3)], axis=1)
        scene = Scene(RayleighSky(luminance="uniform"), sun, R_nb @ Rt)
        img = stokes_image(CAM, render_frames(CAM, scene, NoiseSpec("sensor"), rng=7).frames)
        fixes.append((t, estimate_sun_vector(img)))
    _, f0 = fixes[0]
    for t, f in fixes[1:]:
        c, s = np.cos(np.deg2rad(-t)), np.sin(np.deg2rad(-t))
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pred = Rz @ f0.sun_camera
        got = f.sun_camera * np.sign(f.sun_camera @ pred)
        e = got - pred
        m2 = e @ np.linalg.pinv(f.cov_camera + Rz @ f0.cov_camera @ Rz.T, rcond=1e-10, hermitian=True) @ e
        assert m2 < CHI2_2_9999


def test_prior_picks_the_sign():
    scene, img = rendered(0)
    s_true = true_sun_camera(scene)
    for sign in (1.0, -1.0):
        fix = estimate_sun_vector(img, prior_sun_camera=sign * s_true)
        assert fix.valid and not fix.ambiguous
        assert sign * fix.sun_camera @ s_true > 0.999


def test_thinning_is_deterministic_and_consistent():
    scene, img = rendered(1)
    full = estimate_sun_vector(img)
    a = estimate_sun_vector(img, max_pixels=4000)
    b = estimate_sun_vector(img, max_pixels=4000)
    assert a.valid and a.quality.n_used <= 4000 < a.quality.n_usable
    assert np.array_equal(a.sun_camera, b.sun_camera)
    # fewer samples, larger sigma, roughly as sqrt(n)
    ratio = a.quality.sigma_deg / full.quality.sigma_deg
    assert 0.7 * np.sqrt(full.quality.n_used / a.quality.n_used) < ratio < 1.4 * np.sqrt(full.quality.n_used / a.quality.n_used)
    assert error_stats(a, true_sun_camera(scene))[1] < CHI2_2_9999


def _render(sky, ground=True, **kw):
    sun, R_nb = random_case(0)
    scene = Scene(sky, sun, R_nb) if ground else Scene(sky, sun, R_nb, ground=None)
    return stokes_image(CAM, render_frames(CAM, scene, NoiseSpec("sensor"), rng=0, **kw).frames)


@pytest.mark.parametrize("sky,ground", [(UnpolarizedSky(), False), (RayleighSky(dop_max=0.02), True)])
def test_no_usable_polarization_is_no_fix(sky, ground):
    fix = estimate_sun_vector(_render(sky, ground))
    assert not fix.valid and fix.reason.startswith("no usable polarization")
    assert np.all(np.isnan(fix.sun_camera)) and np.all(np.isnan(fix.cov_camera))


def test_tiny_mask_and_saturated_frame_are_no_fix():
    _, img = rendered(0)
    mask = np.zeros_like(img.valid)
    mask[128:135, 150:160] = True
    fix = estimate_sun_vector(replace(img, valid=img.valid & mask))
    assert not fix.valid and fix.reason.startswith("too few pixels")
    saturated = _render(RayleighSky(), exposure_e_per_unit=1e9)
    fix = estimate_sun_vector(saturated)
    assert not fix.valid and fix.reason.startswith("too few pixels")


def test_scrambled_polarization_is_no_fix():
    """Polarized samples whose E-vectors belong to no single sun (the Stokes shuffled over the
    image) give no fix, not a confident wrong one."""
    _, img = rendered(2)
    perm = np.random.default_rng(0).permutation(img.stokes.shape[0] * img.stokes.shape[1])
    shuffled = replace(img, stokes=img.stokes.reshape(-1, 3)[perm].reshape(img.stokes.shape),
                       valid=img.valid.reshape(-1)[perm].reshape(img.valid.shape) & img.valid)
    fix = estimate_sun_vector(shuffled)
    assert not fix.valid, fix.quality


def test_bad_arguments_raise_polnav_error():
    _, img = rendered(0)
    with pytest.raises(PolnavError):
        estimate_sun_vector(img.stokes)
    for kw in ({"min_dop": -0.1}, {"min_dop": 1.0}, {"min_pixels": True}, {"min_pixels": 2},
               {"max_pixels": 100}, {"prior_sun_camera": [0, 0, 0]}, {"prior_sun_camera": [1, 0]},
               {"outlier_threshold": 0}):
        with pytest.raises(PolnavError):
            estimate_sun_vector(img, **kw)


def test_interpolated_dofp_under_a_cie_sky_is_accurate_and_its_covariance_honest():
    """Bilinear demosaicing removes the superpixel's gradient bias; the estimator keeps only
    independent samples, so the covariance holds: chi2(2) per case, mean near 2."""
    rng = np.random.default_rng(44)
    cam = Camera(default_fisheye_spec(612, 512, bit_depth=12))
    m2, errs = [], []
    n = 8
    for k in range(n):
        sun = direction_ned(np.deg2rad(rng.uniform(15, 85)), rng.uniform(0, 2 * np.pi))
        R = euler_zyx_to_matrix(*rng.uniform(-0.5, 0.5, 2), rng.uniform(0, 2 * np.pi))
        frames = render_frames(cam, Scene(RayleighSky(), sun, R), NoiseSpec("sensor"), rng=k).frames
        fix = estimate_sun_vector(stokes_image(cam, frames, "interpolate"))
        truth = cam.R_body_camera.T @ R.T @ sun
        s = fix.sun_camera * np.sign(fix.sun_camera @ truth)
        e = s - truth
        m2.append(e @ np.linalg.pinv(fix.cov_camera) @ e)
        errs.append(np.rad2deg(np.arccos(min(1.0, abs(fix.sun_camera @ truth)))))
    assert max(m2) < 18.42  # chi2(2) 99.99 %
    assert abs(np.mean(m2) - 2.0) < 4 * 2.0 / np.sqrt(n)
    assert np.median(errs) < 0.05


def test_a_mirror_flipped_sky_gives_the_mirrored_sun():
    """Level camera looking up: mirroring the world east <-> west (NED y -> -y) mirrors the
    camera's y axis (default mounting: camera y = -body y), so the sun estimate mirrors too."""
    M = np.diag([1.0, -1.0, 1.0])
    sun = direction_ned(np.deg2rad(35.0), np.deg2rad(70.0))
    fixes = []
    for k, s in enumerate((sun, M @ sun)):
        scene = Scene(RayleighSky(luminance="uniform"), s, np.eye(3))
        fixes.append(estimate_sun_vector(stokes_image(CAM, render_frames(CAM, scene, NoiseSpec("sensor"),
                                                                         rng=70 + k).frames)))
    a, b = fixes
    e = (M @ a.sun_camera) * np.sign((M @ a.sun_camera) @ b.sun_camera) - b.sun_camera
    cov = M @ a.cov_camera @ M + b.cov_camera  # independent noise in the two renders
    assert e @ np.linalg.pinv(cov, rcond=1e-10, hermitian=True) @ e < CHI2_2_9999


def test_a_pinhole_camera_gives_a_fix_consistent_with_its_covariance():
    from polnav.camera.presets import default_pinhole_spec

    cam = Camera(replace(default_pinhole_spec(612, 512), bit_depth=12))
    m2 = []
    for k in range(6):
        rng = np.random.default_rng(90 + k)
        sun = direction_ned(np.deg2rad(rng.uniform(20, 60)), rng.uniform(0, 2 * np.pi))
        R = euler_zyx_to_matrix(*np.deg2rad([rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(0, 360)]))
        scene = Scene(RayleighSky(luminance="uniform"), sun, R)
        fix = estimate_sun_vector(stokes_image(cam, render_frames(cam, scene, NoiseSpec("sensor"), rng=k).frames))
        assert fix.valid
        m2.append(error_stats(fix, cam.R_body_camera.T @ R.T @ sun)[1])
    assert max(m2) < CHI2_2_9999
