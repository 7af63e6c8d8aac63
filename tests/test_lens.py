"""Lens models (polnav.camera.lens) against OpenCV, round trips, FOV limits and the
polarization-axis rule of CONVENTIONS.md (image AoP = phi + chi for rotationally symmetric lenses)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.camera.fisheye import FisheyeLens
from polnav.camera.lens import LensModel
from polnav.camera.pinhole import PinholeLens
from polnav.camera.presets import default_fisheye_spec, default_pinhole_spec
from polnav.camera.spec import CameraSpec
from polnav.errors import PolnavError

SEEDS = range(8)
W, H = 1224, 1024


# -- random lenses and rays ----------------------------------------------------------------
def random_K(rng: np.random.Generator, f_lo: float, f_hi: float) -> np.ndarray:
    fx = rng.uniform(f_lo, f_hi)
    fy = fx * rng.uniform(0.97, 1.03)
    cx = (W - 1) / 2 + rng.uniform(-20, 20)
    cy = (H - 1) / 2 + rng.uniform(-20, 20)
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def random_fisheye(rng: np.random.Generator) -> FisheyeLens:
    D = rng.uniform([-0.05, -0.01, -0.002, -0.0005], [0.05, 0.01, 0.002, 0.0005])
    return FisheyeLens(random_K(rng, 200, 400), D, W, H)


def random_pinhole(rng: np.random.Generator, n_coeffs: int = 5) -> PinholeLens:
    D = rng.uniform([-0.3, -0.1, -0.003, -0.003, -0.05], [0.1, 0.1, 0.003, 0.003, 0.05])[:n_coeffs]
    return PinholeLens(random_K(rng, 500, 900), D, W, H)


def rays_from_angles(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    st_ = np.sin(theta)
    return np.stack([st_ * np.cos(phi), st_ * np.sin(phi), np.cos(theta)], axis=-1)


def random_rays(rng: np.random.Generator, n: int, theta_max: float, theta_min: float = 0.0) -> np.ndarray:
    """Directions uniform in solid angle between theta_min and theta_max off axis."""
    c = rng.uniform(np.cos(theta_max), np.cos(theta_min), n)
    return rays_from_angles(np.arccos(c), rng.uniform(-np.pi, np.pi, n))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between (unit or not) vectors, accurate for small angles."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


# -- fisheye vs OpenCV ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_fisheye_projection_matches_cv2_fisheye_project_points(seed):
    rng = np.random.default_rng(seed)
    lens = random_fisheye(rng)
    rays = random_rays(rng, 3000, np.radians(89.5)) * rng.uniform(0.01, 100, (3000, 1))  # not unit
    ref, _ = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), lens.K, lens.D)
    uv = lens.ray_to_pixel(rays, inside_image=False)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), rtol=0, atol=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
def test_fisheye_unprojection_matches_cv2_fisheye_undistort_points(seed):
    rng = np.random.default_rng(seed)
    lens = random_fisheye(rng)
    rays = random_rays(rng, 3000, np.radians(85))
    # cv2.fisheye.undistortPoints clamps theta_d to pi/2 and returns x/z: keep to its domain.
    uv = lens.ray_to_pixel(rays, inside_image=False)
    td = np.hypot((uv[:, 0] - lens.K[0, 2]) / lens.K[0, 0], (uv[:, 1] - lens.K[1, 2]) / lens.K[1, 1])
    uv = uv[td < np.pi / 2 - 0.01]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    xy = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), lens.K, lens.D, criteria=crit).reshape(-1, 2)
    ref = np.column_stack([xy, np.ones(len(xy))])
    got = lens.pixel_to_ray(uv)
    assert np.all(np.isfinite(got))
    assert angle_between(got, ref).max() < 1e-9


@pytest.mark.parametrize("seed", SEEDS)
def test_fisheye_beyond_90_deg_matches_the_kannala_brandt_formula(seed):
    """cv2.fisheye.projectPoints takes theta = atan(|(x/z, y/z)|), which folds rays behind the
    camera onto the front hemisphere, so beyond 90 deg the reference is the model formula."""
    rng = np.random.default_rng(seed)
    lens = random_fisheye(rng)
    top = min(lens.max_theta_rad, np.radians(120))
    theta = rng.uniform(np.pi / 2, top, 2000)
    phi = rng.uniform(-np.pi, np.pi, 2000)
    k1, k2, k3, k4 = lens.D
    td = theta * (1 + k1 * theta**2 + k2 * theta**4 + k3 * theta**6 + k4 * theta**8)
    ref = np.column_stack(
        [lens.K[0, 0] * td * np.cos(phi) + lens.K[0, 2], lens.K[1, 1] * td * np.sin(phi) + lens.K[1, 2]]
    )
    rays = rays_from_angles(theta, phi)
    np.testing.assert_allclose(lens.ray_to_pixel(rays, inside_image=False), ref, rtol=0, atol=1e-7)
    assert angle_between(lens.pixel_to_ray(ref), rays).max() < 1e-9


def test_fisheye_does_not_fold_rays_behind_the_camera():
    lens = FisheyeLens([[300.0, 0, 600], [0, 300, 500], [0, 0, 1]], [0, 0, 0, 0], 1200, 1000)
    uv = lens.ray_to_pixel(rays_from_angles(np.radians([80.0, 100.0]), np.zeros(2)))
    np.testing.assert_allclose(uv[:, 0] - 600, 300 * np.radians([80.0, 100.0]), atol=1e-9)


# -- pinhole vs OpenCV ---------------------------------------------------------------------
@pytest.mark.parametrize("n_coeffs", [0, 4, 5])
@pytest.mark.parametrize("seed", SEEDS)
def test_pinhole_projection_matches_cv2_project_points(seed, n_coeffs):
    rng = np.random.default_rng(seed)
    lens = random_pinhole(rng, n_coeffs)
    theta_max = min(lens.max_theta_rad, np.radians(75))
    rays = random_rays(rng, 3000, theta_max) * rng.uniform(0.01, 100, (3000, 1))
    D5 = np.zeros(5)
    D5[:n_coeffs] = lens.D
    ref, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), lens.K, D5)
    uv = lens.ray_to_pixel(rays, inside_image=False)
    # Far-off-axis pixels are large numbers (up to ~1e4 px): compare relative to their size.
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), rtol=1e-12, atol=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
def test_pinhole_unprojection_matches_cv2_undistort_points(seed):
    """OpenCV's undistortPoints is a fixed-point iteration (linear convergence): it is given many
    iterations and compared where it converges well, within 80 percent of the valid angle."""
    rng = np.random.default_rng(seed)
    lens = random_pinhole(rng)
    rays = random_rays(rng, 3000, 0.8 * min(lens.max_theta_rad, np.radians(70)))
    uv = lens.ray_to_pixel(rays, inside_image=False)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-16)
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), lens.K, lens.D, criteria=crit).reshape(-1, 2)
    ref = np.column_stack([xy, np.ones(len(xy))])
    got = lens.pixel_to_ray(uv)
    assert np.all(np.isfinite(got))
    assert angle_between(got, ref).max() < 1e-9
    assert angle_between(got, rays).max() < 1e-9


# -- round trips ---------------------------------------------------------------------------
def lenses(seed: int) -> list[LensModel]:
    rng = np.random.default_rng(1000 + seed)
    return [random_fisheye(rng), random_pinhole(rng), random_pinhole(rng, 4)]


@pytest.mark.parametrize("seed", SEEDS)
def test_pixel_to_ray_to_pixel_round_trip(seed):
    rng = np.random.default_rng(seed)
    for lens in lenses(seed):
        uv = rng.uniform([-0.5, -0.5], [W - 0.5, H - 0.5], (5000, 2))
        rays = lens.pixel_to_ray(uv)
        ok = np.all(np.isfinite(rays), axis=1)
        assert ok.mean() > 0.2  # strong barrel distortion folds inside the frame
        np.testing.assert_allclose(np.linalg.norm(rays[ok], axis=1), 1.0, atol=1e-14)
        back = lens.ray_to_pixel(rays[ok], inside_image=False)
        np.testing.assert_allclose(back, uv[ok], rtol=0, atol=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_ray_to_pixel_to_ray_round_trip(seed):
    """Within 99 percent of the valid angle: at the fold itself the inverse is ill-conditioned
    (and with tangential distortion not unique)."""
    rng = np.random.default_rng(seed)
    for lens in lenses(seed):
        rays = random_rays(rng, 5000, 0.99 * min(lens.max_theta_rad, np.radians(170)))
        back = lens.pixel_to_ray(lens.ray_to_pixel(rays, inside_image=False))
        assert np.all(np.isfinite(back))
        assert angle_between(back, rays).max() < 1e-9


@settings(max_examples=60, deadline=None)
@given(
    k=st.lists(st.floats(-0.05, 0.05), min_size=4, max_size=4),
    theta=st.floats(0.0, 3.0),
    phi=st.floats(-np.pi, np.pi),
)
def test_fisheye_round_trip_property(k, theta, phi):
    lens = FisheyeLens([[250.0, 0, 611.5], [0, 250, 511.5], [0, 0, 1]], np.array(k) * [1, 0.2, 0.04, 0.008], W, H)
    ray = rays_from_angles(np.array([theta]), np.array([phi]))
    uv = lens.ray_to_pixel(ray, inside_image=False)
    if theta > lens.max_theta_rad:
        assert np.all(np.isnan(uv))
        return
    assert np.all(np.isfinite(uv))
    if theta < 0.99 * lens.max_theta_rad:
        assert angle_between(lens.pixel_to_ray(uv), ray)[0] < 1e-9
    np.testing.assert_allclose(lens.ray_to_pixel(lens.pixel_to_ray(uv), inside_image=False), uv, atol=1e-6)


def test_principal_point_is_the_optical_axis():
    for lens in lenses(0):
        c = [lens.K[0, 2], lens.K[1, 2]]
        np.testing.assert_allclose(lens.pixel_to_ray(c), [0, 0, 1], atol=1e-15)
        np.testing.assert_allclose(lens.ray_to_pixel([0, 0, 5.0]), c, atol=1e-12)


# -- field of view and image bounds --------------------------------------------------------
def test_fisheye_max_theta_is_the_fold_of_the_polynomial():
    # d theta_d / d theta = 1 + 3 k1 theta^2 vanishes at theta = 2 rad for k1 = -1/12.
    lens = FisheyeLens([[100.0, 0, 600], [0, 100, 500], [0, 0, 1]], [-1 / 12, 0, 0, 0], 1200, 1000)
    assert lens.max_theta_rad == pytest.approx(2.0, abs=1e-12)
    assert FisheyeLens(lens.K, [0, 0, 0, 0], 1200, 1000).max_theta_rad == np.pi
    limited = FisheyeLens(lens.K, [0, 0, 0, 0], 1200, 1000, max_theta_rad=np.radians(95))
    assert limited.max_theta_rad == pytest.approx(np.radians(95))
    assert FisheyeLens(lens.K, [-1 / 12, 0, 0, 0], 1200, 1000, max_theta_rad=3.0).max_theta_rad == pytest.approx(2.0)


def test_fisheye_outside_the_field_of_view_is_nan():
    K = [[150.0, 0, 600], [0, 150, 500], [0, 0, 1]]
    lens = FisheyeLens(K, [0, 0, 0, 0], 1200, 1000, max_theta_rad=np.radians(95))
    rays = rays_from_angles(np.radians([94.9, 95.1, 180.0]), np.array([0.3, 0.3, 0.0]))
    uv = lens.ray_to_pixel(rays, inside_image=False)
    assert np.all(np.isfinite(uv[0])) and np.all(np.isnan(uv[1:]))
    r95 = 150 * np.radians(95)
    px = lens.pixel_to_ray([[600 + r95 - 1, 500], [600 + r95 + 1, 500], [0, 0]])
    assert np.all(np.isfinite(px[0])) and np.all(np.isnan(px[1:]))
    folded = FisheyeLens(K, [-1 / 12, 0, 0, 0], 1200, 1000)  # theta_d peaks at 2 * 2/3 rad
    px = folded.pixel_to_ray([[600 + 150 * 4 / 3 - 1e-6, 500], [600 + 150 * 4 / 3 + 1e-3, 500]])
    assert np.all(np.isfinite(px[0])) and np.all(np.isnan(px[1]))
    assert angle_between(px[:1], rays_from_angles(np.array([2.0]), np.zeros(1)))[0] < 2e-3
    assert np.all(np.isnan(lens.ray_to_pixel([[0, 0, 0], [np.nan, 0, 1]])))


def test_pinhole_outside_the_field_of_view_is_nan():
    K = [[500.0, 0, 600], [0, 500, 500], [0, 0, 1]]
    lens = PinholeLens(K, [], 1200, 1000)
    assert lens.max_theta_rad == np.pi / 2
    assert np.all(np.isnan(lens.ray_to_pixel([[1, 0, 0], [1, 0, -1], [0, 0, -1]], inside_image=False)))
    assert np.all(np.isfinite(lens.ray_to_pixel([[1, 0, 1e-3]], inside_image=False)))
    # radial factor r (1 + k1 r^2) stops increasing at r = 1 for k1 = -1/3: 45 deg.
    folded = PinholeLens(K, [-1 / 3, 0, 0, 0], 1200, 1000)
    assert folded.max_theta_rad == pytest.approx(np.pi / 4, abs=1e-12)
    uv = folded.ray_to_pixel(rays_from_angles(np.radians([44.9, 45.1]), np.zeros(2)), inside_image=False)
    assert np.all(np.isfinite(uv[0])) and np.all(np.isnan(uv[1]))
    g_max = 500 * (2 / 3)  # r (1 - r^2 / 3) at r = 1, in pixels
    px = folded.pixel_to_ray([[600 + g_max - 0.01, 500], [600 + g_max + 0.01, 500]])
    assert np.all(np.isfinite(px[0])) and np.all(np.isnan(px[1]))


def test_pixels_outside_the_image_are_nan_unless_asked():
    lens = FisheyeLens([[300.0, 0, 599.5], [0, 300, 499.5], [0, 0, 1]], [0, 0, 0, 0], 1200, 1000)
    edges = np.array([[-0.5, 10], [1199.5, 10], [10, -0.5], [10, 999.5]]) + [[1e-9, 0], [-1e-9, 0], [0, 1e-9], [0, -1e-9]]
    outside = edges + [[-1e-6, 0], [1e-6, 0], [0, -1e-6], [0, 1e-6]]  # just beyond the outer pixel edge
    rays = lens.pixel_to_ray(np.vstack([edges, outside]))
    assert np.all(np.isfinite(rays))  # the lens covers them
    uv = lens.ray_to_pixel(rays)
    assert np.all(np.isfinite(uv[:4])) and np.all(np.isnan(uv[4:]))
    np.testing.assert_allclose(lens.ray_to_pixel(rays, inside_image=False), np.vstack([edges, outside]), atol=1e-6)


# -- shapes and grids ----------------------------------------------------------------------
def test_grid_rays_full_frame_and_superpixels():
    lens = default_fisheye_spec(612, 512).lens()
    full = lens.grid_rays()
    assert full.shape == (512, 612, 3)
    np.testing.assert_array_equal(full[7, 11], lens.pixel_to_ray([11.0, 7.0]))
    sp = lens.grid_rays(step=2, offset=0.5)
    assert sp.shape == (256, 306, 3)
    i, j = np.meshgrid(np.arange(256), np.arange(306), indexing="ij")
    np.testing.assert_array_equal(sp, lens.rays_at(2 * j + 0.5, 2 * i + 0.5))
    u, v = lens.grid_pixels(step=2, offset=0.5)
    assert u[0, -1] == 611 - 0.5 and v[-1, 0] == 511 - 0.5


def test_any_leading_shape_and_bad_shapes():
    lens = default_pinhole_spec(612, 512).lens()
    uv = np.random.default_rng(0).uniform(0, 500, (4, 5, 6, 2))
    rays = lens.pixel_to_ray(uv)
    assert rays.shape == (4, 5, 6, 3)
    assert lens.ray_to_pixel(rays).shape == uv.shape
    assert lens.polarization_axes(rays).shape == rays.shape
    assert lens.pixel_to_ray([300.0, 200.0]).shape == (3,)
    with pytest.raises(PolnavError, match="uv"):
        lens.pixel_to_ray(np.zeros((5, 3)))
    with pytest.raises(PolnavError, match="rays"):
        lens.ray_to_pixel(np.zeros((5, 2)))


def test_constructor_rejects_bad_intrinsics():
    K = [[300.0, 0, 600], [0, 300, 500], [0, 0, 1]]
    with pytest.raises(PolnavError, match="skew"):
        FisheyeLens([[300.0, 1.0, 600], [0, 300, 500], [0, 0, 1]], [0, 0, 0, 0], 1200, 1000)
    with pytest.raises(PolnavError, match="positive"):
        PinholeLens([[-300.0, 0, 600], [0, 300, 500], [0, 0, 1]], [], 1200, 1000)
    with pytest.raises(PolnavError, match="fisheye D"):
        FisheyeLens(K, [0, 0, 0], 1200, 1000)
    with pytest.raises(PolnavError, match="pinhole D"):
        PinholeLens(K, [0, 0, 0], 1200, 1000)
    with pytest.raises(PolnavError, match="width"):
        PinholeLens(K, [], 0, 1000)
    with pytest.raises(PolnavError, match="max_theta_rad"):
        FisheyeLens(K, [0, 0, 0, 0], 1200, 1000, max_theta_rad=-1)


def test_each_spec_builds_its_lens_with_the_spec_s_numbers():
    from polnav.camera.catadioptric import CatadioptricLens
    from polnav.camera.presets import default_catadioptric_spec
    from polnav.optics.mirrors import SphericalMirror

    for spec, kind in ((default_fisheye_spec(612, 512), FisheyeLens), (default_pinhole_spec(612, 512), PinholeLens)):
        lens = spec.lens()
        assert type(lens) is kind and (lens.width, lens.height) == (spec.width, spec.height)
        assert np.array_equal(lens.K, spec.K) and np.array_equal(lens.D, spec.D)
    fish = default_fisheye_spec(612, 512).lens()
    assert fish.max_theta_rad == pytest.approx(np.radians(185.0 / 2), abs=1e-15)
    assert default_pinhole_spec(612, 512).lens().max_theta_rad < np.pi / 2
    cata = default_catadioptric_spec(256, 200)
    lens = cata.lens()
    assert type(lens) is CatadioptricLens and lens.mirror == SphericalMirror(0.02)
    assert lens.centre_px == cata.centre_px == (127.5, 99.5)
    assert lens.pixel_scale_m == cata.pixel_scale_m and lens.index == cata.mirror.index == 1.44 + 5.23j
    spec = default_fisheye_spec()
    with pytest.raises(PolnavError, match="abstract"):
        CameraSpec(spec.width, spec.height)


# -- presets -------------------------------------------------------------------------------
def test_default_fisheye_image_circle_fits_the_sensor():
    for w, h in [(2448, 2048), (1224, 1024), (612, 512)]:
        spec = default_fisheye_spec(w, h)
        lens = spec.lens()
        assert (lens.width, lens.height) == (w, h) and lens.max_theta_rad >= np.radians(92.5)
        rim = lens.ray_to_pixel(rays_from_angles(np.full(360, np.radians(92.5)), np.radians(np.arange(360.0))))
        assert np.all(np.isfinite(rim))
        np.testing.assert_allclose(lens.ray_to_pixel([0, 0, 1]), [(w - 1) / 2, (h - 1) / 2], atol=1e-9)


def test_default_presets_scale_with_binning():
    full, half = default_fisheye_spec().lens(), default_fisheye_spec(1224, 1024).lens()
    uv_full = np.random.default_rng(0).uniform(0, 2000, (1000, 2))
    np.testing.assert_allclose(half.pixel_to_ray((uv_full + 0.5) / 2 - 0.5), full.pixel_to_ray(uv_full), atol=1e-12)
    with pytest.raises(PolnavError, match="aspect"):
        default_fisheye_spec(1224, 1000)
    with pytest.raises(PolnavError, match="even"):
        default_pinhole_spec(1223, 1023)


def test_default_pinhole_has_about_90_deg_horizontal_fov():
    lens = default_pinhole_spec().lens()
    left, right = lens.pixel_to_ray([[-0.5, lens.K[1, 2]], [lens.width - 0.5, lens.K[1, 2]]])
    assert np.degrees(angle_between(left, right)) == pytest.approx(90, abs=6)
    assert np.all(np.isfinite(lens.grid_rays(step=8)))


# -- polarization axes ---------------------------------------------------------------------
def spherical_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """theta, phi, e_theta, e_phi of unit rays, from the spherical angles (independent of lens.py)."""
    theta = np.arccos(np.clip(d[:, 2], -1, 1))
    phi = np.arctan2(d[:, 1], d[:, 0])
    e_theta = np.column_stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), -np.sin(theta)])
    e_phi = np.column_stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)])
    return theta, phi, e_theta, e_phi


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angle difference modulo pi, in [-pi/2, pi/2)."""
    return np.mod(a + np.pi / 2, np.pi) - np.pi / 2


@pytest.mark.parametrize("seed", SEEDS)
def test_polarization_axes_are_unit_and_perpendicular(seed):
    rng = np.random.default_rng(seed)
    lens = random_fisheye(rng)
    rays = random_rays(rng, 2000, np.radians(179)) * rng.uniform(0.1, 10, (2000, 1))
    ax = lens.polarization_axes(rays)
    d = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(ax, axis=1), 1, atol=1e-14)
    np.testing.assert_allclose(np.sum(ax * d, axis=1), 0, atol=1e-14)
    _, phi, e_theta, e_phi = spherical_basis(d)
    a_x = np.cos(phi)[:, None] * e_theta - np.sin(phi)[:, None] * e_phi
    a_y = np.sin(phi)[:, None] * e_theta + np.cos(phi)[:, None] * e_phi
    np.testing.assert_allclose(ax, a_x, atol=1e-12)
    np.testing.assert_allclose(np.cross(d, ax), a_y, atol=1e-12)


def test_polarization_axes_on_and_near_the_axis_are_the_camera_axes():
    lens = default_fisheye_spec(612, 512).lens()
    np.testing.assert_array_equal(lens.polarization_axes([0, 0, 1.0]), [1, 0, 0])
    np.testing.assert_array_equal(np.cross([0, 0, 1.0], lens.polarization_axes([0, 0, 1.0])), [0, 1, 0])
    near = rays_from_angles(np.full(64, 1e-7), np.linspace(-np.pi, np.pi, 64))
    np.testing.assert_allclose(lens.polarization_axes(near), np.tile([1.0, 0, 0], (64, 1)), atol=1e-6)
    np.testing.assert_allclose(np.cross(near, lens.polarization_axes(near)), np.tile([0, 1.0, 0], (64, 1)), atol=1e-6)
    assert np.all(np.isnan(lens.polarization_axes([0, 0, -1.0])))


@pytest.mark.parametrize("seed", SEEDS)
def test_image_aop_is_phi_plus_chi_at_random_pixels(seed):
    """CONVENTIONS: at a pixel whose direction from the principal point is phi, AoP = phi + chi,
    chi the angle of E from e_theta toward e_phi. Square pixels (fx = fy) so that the pixel's
    direction equals the ray's azimuth; E gets a component along the ray, which is ignored."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(150, 300)
    cx, cy = 611.5 + rng.uniform(-5, 5), 511.5 + rng.uniform(-5, 5)
    K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]
    for lens in (FisheyeLens(K, rng.uniform(-0.01, 0.01, 4), W, H), PinholeLens([[3 * f, 0, cx], [0, 3 * f, cy], [0, 0, 1]], [-0.1, 0.01, 0, 0], W, H)):
        uv = rng.uniform([-0.5, -0.5], [W - 0.5, H - 0.5], (3000, 2))
        d = lens.pixel_to_ray(uv)
        keep = np.all(np.isfinite(d), axis=1)
        uv, d = uv[keep], d[keep]
        phi_pixel = np.arctan2(uv[:, 1] - lens.K[1, 2], uv[:, 0] - lens.K[0, 2])
        _, _, e_theta, e_phi = spherical_basis(d)
        chi = rng.uniform(-np.pi, np.pi, len(d))
        E = np.cos(chi)[:, None] * e_theta + np.sin(chi)[:, None] * e_phi + rng.normal(size=(len(d), 1)) * d
        aop = lens.image_aop(d, E * rng.uniform(0.1, 10, (len(d), 1)))
        far = np.hypot(uv[:, 0] - lens.K[0, 2], uv[:, 1] - lens.K[1, 2]) > 1  # phi of the pixel well defined
        assert np.abs(wrap_pi(aop - phi_pixel - chi))[far].max() < 1e-9


def test_the_90_degree_trap():
    """Near the axis, an E-vector along camera +x shows as AoP 0 and one along +y as 90 deg
    (not the other way round, and not rotated by phi)."""
    lens = default_fisheye_spec(612, 512).lens()
    rng = np.random.default_rng(3)
    d = rays_from_angles(rng.uniform(0, 1e-3, 500), rng.uniform(-np.pi, np.pi, 500))
    for e, want in (([1.0, 0, 0], 0.0), ([0, 1.0, 0], np.pi / 2), ([1.0, 1.0, 0], np.pi / 4), ([1.0, -1.0, 0], -np.pi / 4)):
        aop = lens.image_aop(d, np.tile(e, (500, 1)))
        assert np.abs(wrap_pi(aop - want)).max() < 1e-6
    # Exactly on the axis too, through a pixel at the principal point.
    c = lens.pixel_to_ray([lens.K[0, 2], lens.K[1, 2]])
    assert lens.image_aop(c, [0, 1.0, 0]) == pytest.approx(np.pi / 2, abs=1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_rotating_scene_about_the_optical_axis_rotates_the_aop(seed):
    rng = np.random.default_rng(seed)
    lens = random_fisheye(rng)
    d = random_rays(rng, 2000, np.radians(170))
    E = np.cross(d, rng.normal(size=(2000, 3)))  # some E perpendicular to each ray
    b = rng.uniform(-np.pi, np.pi)
    Rz = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]])
    delta = lens.image_aop(d @ Rz.T, E @ Rz.T) - lens.image_aop(d, E)
    assert np.abs(wrap_pi(delta - b)).max() < 1e-9
