"""The fast paths of the inverse model against the reference ones: the algebraic E-vectors against
the trigonometric ones."""

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.inverse import e_vectors, stokes_image
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky


def trig_e_vectors(stokes, rays, axes):
    """The definition: ``cos(AoP) a_x + sin(AoP) (d x a_x)``, ``AoP = atan2(S2, S1) / 2``."""
    a = 0.5 * np.arctan2(stokes[..., 2], stokes[..., 1])
    e = np.cos(a)[..., None] * axes + np.sin(a)[..., None] * np.cross(rays, axes)
    return np.where((stokes[..., :1] > 0), e, np.nan)


def test_algebraic_e_vectors_are_the_trigonometric_ones_up_to_sign():
    rng = np.random.default_rng(5)
    n = 20000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ax = np.cross(d, rng.normal(size=(n, 3)))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    s0 = rng.uniform(1, 1000, n)
    aop = rng.uniform(0, np.pi, n)
    p = rng.uniform(0, 1, n)
    # every quadrant, the branch switch S1 = 0, and AoP 0 / 90 deg exactly
    aop[:8] = [0.0, np.pi / 4, np.pi / 2, 3 * np.pi / 4, 1e-9, np.pi / 2 - 1e-9, np.pi / 2 + 1e-9, np.pi - 1e-9]
    S = np.stack([s0, s0 * p * np.cos(2 * aop), s0 * p * np.sin(2 * aop)], -1)
    S[8] = [5.0, 0.0, 0.0]  # unpolarized: a_x
    S[9] = [-1.0, 0.3, 0.2]  # S0 <= 0: NaN
    got, want = e_vectors(S, d, ax), trig_e_vectors(S, d, ax)
    assert np.array_equal(np.isnan(got), np.isnan(want)) and np.isnan(got[9]).all()
    ok = ~np.isnan(want[:, 0])
    sign = np.sign(np.sum(got[ok] * want[ok], -1))[:, None]
    np.testing.assert_allclose(got[ok], sign * want[ok], rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(got[ok], axis=1), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(got[8], ax[8])
    cam = Camera(default_fisheye_spec(306, 256))
    scene = Scene(RayleighSky(), direction_ned(np.deg2rad(40.0), 1.0), euler_zyx_to_matrix(0.1, -0.2, 0.3))
    img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("sensor"), rng=1).frames, "interpolate")
    np.testing.assert_array_equal(img.e_vectors(), e_vectors(img.stokes, img.rays, img.axes))
