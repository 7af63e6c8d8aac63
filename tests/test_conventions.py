"""CONVENTIONS.md, clause by clause: the contract with cameras and autopilots."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from polnav.camera.camera import Camera
from polnav.camera.polarizer import DofpLayout, analyzer_intensity
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.stokes import stokes_from_aop_dop
from polnav.geometry import (
    R_BODY_CAMERA_UP,
    direction_ned,
    euler_zyx_to_matrix,
    matrix_to_euler_zyx,
)
from polnav.sky.model import rayleigh_dop, rayleigh_e_vector

rng = np.random.default_rng(11)


def test_euler_zyx_is_rz_ry_rx_and_matches_scipy():
    r, p, y = rng.uniform(-1.5, 1.5, (3, 100))
    R = euler_zyx_to_matrix(r, p, y)
    ref = Rotation.from_euler("ZYX", np.stack([y, p, r], -1)).as_matrix()
    assert np.allclose(R, ref, atol=1e-12)
    back = matrix_to_euler_zyx(R)
    assert np.allclose(np.stack(back), np.stack([r, p, y]), atol=1e-9)


def test_r_nb_maps_body_to_ned_and_yaw_is_heading_from_north_toward_east():
    R = euler_zyx_to_matrix(0.0, 0.0, np.deg2rad(90.0))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])  # nose points east
    R = euler_zyx_to_matrix(0.0, np.deg2rad(30.0), 0.0)
    assert (R @ [1, 0, 0])[2] < 0  # pitch up: nose above the horizon (NED z down)
    R = euler_zyx_to_matrix(np.deg2rad(30.0), 0.0, 0.0)
    assert (R @ [0, 1, 0])[2] > 0  # roll right: right wing down


def test_default_mounting_looks_up_with_image_x_forward():
    R = R_BODY_CAMERA_UP
    assert np.allclose(R @ [0, 0, 1], [0, 0, -1])  # optical axis = body up
    assert np.allclose(R @ [1, 0, 0], [1, 0, 0])  # image +x = body forward
    assert np.allclose(R, default_fisheye_spec().R_body_camera)
    assert np.isclose(np.linalg.det(R), 1)


def test_pixel_origin_is_the_centre_of_the_top_left_pixel():
    cam = Camera(default_fisheye_spec(612, 512))
    K = cam.spec.K
    assert (K[0, 2], K[1, 2]) == ((612 - 1) / 2, (512 - 1) / 2)  # centred optics
    assert np.allclose(cam.lens.pixel_to_ray([[K[0, 2], K[1, 2]]]), [[0, 0, 1]])
    u, v = cam.lens.grid_pixels()
    assert u[0, 0] == 0 and v[0, 0] == 0 and u[0, 1] == 1 and v[1, 0] == 1  # (u, v) = (col, row)
    # image +x is increasing column, +y increasing row
    assert cam.lens.ray_to_pixel([[0.1, 0, 1]])[0, 0] > K[0, 2]
    assert cam.lens.ray_to_pixel([[0, 0.1, 1]])[0, 1] > K[1, 2]


def test_sun_vector_formula():
    z, a = rng.uniform(0, np.pi, 50), rng.uniform(0, 2 * np.pi, 50)
    s = direction_ned(z, a)
    assert np.allclose(s, np.stack([np.sin(z) * np.cos(a), np.sin(z) * np.sin(a), -np.cos(z)], -1))
    assert np.allclose(direction_ned(np.pi / 2, np.pi / 2), [0, 1, 0], atol=1e-15)  # east on the horizon


def test_e_vector_is_s_cross_d_and_dop_is_rayleighs():
    s, d = direction_ned(0.5, 1.0), direction_ned(np.array([0.3, 1.2]), np.array([2.0, 4.0]))
    e = rayleigh_e_vector(d, s)
    ref = np.cross(s, d)
    assert np.allclose(np.abs(np.sum(e * ref / np.linalg.norm(ref, axis=-1, keepdims=True), -1)), 1)
    g = np.arccos(d @ s)
    assert np.allclose(rayleigh_dop(np.cos(g), 0.7), 0.7 * np.sin(g) ** 2 / (1 + np.cos(g) ** 2))


def test_image_aop_and_polarizer_law():
    aop = rng.uniform(0, np.pi, 20)
    S = stokes_from_aop_dop(2.0, aop, 0.6)
    assert np.allclose(S[..., 1], 2.0 * 0.6 * np.cos(2 * aop)) and np.allclose(S[..., 2], 2.0 * 0.6 * np.sin(2 * aop))
    phi = rng.uniform(0, np.pi, 20)
    I = analyzer_intensity(S, phi)
    assert np.allclose(I, (S[..., 0] + S[..., 1] * np.cos(2 * phi) + S[..., 2] * np.sin(2 * phi)) / 2)


@pytest.mark.parametrize("deg", [0.0, 45.0, 90.0, 135.0])
def test_sony_dofp_pattern_rows_top_to_bottom(deg):
    layout = DofpLayout()
    cell = np.rad2deg(layout.angle_map(2, 2))
    assert np.allclose(cell, [[90, 45], [135, 0]])
    # a fully polarized scene at AoP = deg is brightest behind the pixel whose angle is deg
    S = stokes_from_aop_dop(1.0, np.deg2rad(deg), 1.0)
    raw = analyzer_intensity(S, layout.angle_map(2, 2))
    assert np.isclose(cell[np.unravel_index(np.argmax(raw), raw.shape)], deg)


def test_euler_quaternion_pair_matches_the_zyx_matrix_and_inverts():
    """quat_from_euler_zyx is the scalar-first q_nb of Rz(yaw) Ry(pitch) Rx(roll), w >= 0, and
    euler_zyx_from_quat inverts it (checked against the hand-written ZYX matrix)."""
    from scipy.spatial.transform import Rotation

    from polnav.geometry import euler_zyx_from_quat, euler_zyx_to_matrix, quat_from_euler_zyx

    rng = np.random.default_rng(4)
    r, y = rng.uniform(-np.pi, np.pi, (2, 200))
    p = rng.uniform(-1.5, 1.5, 200)
    q = quat_from_euler_zyx(r, p, y)
    assert q.shape == (200, 4) and np.all(q[:, 0] >= 0)
    R = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(R, euler_zyx_to_matrix(r, p, y), atol=1e-12)
    r2, p2, y2 = euler_zyx_from_quat(q)
    np.testing.assert_allclose(np.angle(np.exp(1j * (np.stack([r2, p2, y2]) - np.stack([r, p, y])))), 0, atol=1e-9)
