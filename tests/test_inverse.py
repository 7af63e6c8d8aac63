"""The fast paths of the inverse model against the reference ones: the Stokes lattice against the
full interpolated image at its pixels, the algebraic E-vectors against the trigonometric ones."""

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.inverse import e_vectors, stokes_image, stokes_lattice
from polnav.camera.polarizer import PolarizerSpec
from polnav.camera.presets import default_catadioptric_spec, default_fisheye_spec, default_pinhole_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky

SCENE = Scene(RayleighSky(), direction_ned(np.deg2rad(40.0), 1.0), euler_zyx_to_matrix(0.1, -0.2, 0.3))

CAMERAS = {
    "fisheye 8 bit": lambda: default_fisheye_spec(612, 512),
    "fisheye 12 bit, black level": lambda: replace(default_fisheye_spec(612, 512, bit_depth=12), black_level=60),
    "pinhole 16 bit, another mosaic": lambda: replace(default_pinhole_spec(306, 256, bit_depth=16),
                                                      polarizer=PolarizerSpec(pattern_deg=((0, 60), (120, 30)))),
    "fisheye stack": lambda: replace(default_fisheye_spec(306, 256),
                                     polarizer=PolarizerSpec(layout="stack", angles_deg=(0.0, 60.0, 120.0))),
    "catadioptric stack": lambda: default_catadioptric_spec(160, 160, bit_depth=12),
    "catadioptric dofp": lambda: replace(default_catadioptric_spec(160, 160, bit_depth=12), polarizer=PolarizerSpec()),
}


@cache
def shot(name: str, exposure: float | None = None):
    cam = Camera(CAMERAS[name]())
    return cam, render_frames(cam, SCENE, NoiseSpec("sensor"), rng=1, exposure_e_per_unit=exposure).frames


@cache
def reference(name: str, calibrate: bool, exposure: float | None = None):
    cam, frames = shot(name, exposure)
    return stokes_image(cam, frames, "interpolate", calibrate=calibrate)


def assert_lattice_is_the_image_at_its_pixels(lat, ref, step):
    """Every per-sample field equal at the pixels ``step (i, j)``: exactly for the camera maps and
    the mask, to 1e-12 relative (1e-9 DN) for the arithmetic (the neighbour means and ``M I``
    summed in another order)."""
    at = (slice(None, None, step), slice(None, None, step))
    for name in ("rays", "axes", "u", "v", "valid"):
        np.testing.assert_array_equal(getattr(lat, name), getattr(ref, name)[at], err_msg=name)
    for name in ("stokes", "sigma_dn"):
        np.testing.assert_allclose(getattr(lat, name), getattr(ref, name)[at], rtol=1e-12, atol=1e-9, err_msg=name)
    np.testing.assert_array_equal(lat.var_pattern, ref.var_pattern)
    np.testing.assert_array_equal(lat.angles_rad, ref.angles_rad)
    assert lat.extinction_ratio == ref.extinction_ratio
    if ref.transfer_inv is None:
        assert lat.transfer_inv is None
    else:
        np.testing.assert_array_equal(lat.transfer_inv, ref.transfer_inv[at])


@pytest.mark.parametrize("name", sorted(CAMERAS))
@pytest.mark.parametrize("step", [1, 2, 3, 5, 6])
def test_the_lattice_is_the_interpolated_image_at_its_pixels(name, step):
    cam, frames = shot(name)
    calibrate = "catadioptric" not in name or step != 5  # the raw reflected Stokes once
    lat = stokes_lattice(cam, frames, step, calibrate=calibrate)
    assert lat.stokes.shape == (-(-cam.height // step), -(-cam.width // step), 3)
    assert_lattice_is_the_image_at_its_pixels(lat, reference(name, calibrate), step)


@pytest.mark.parametrize("step", [1, 3, 4])
def test_saturation_and_dark_samples_are_masked_as_in_the_image(step):
    """Over-exposed: the sky's bright part saturates, and the samples next to a saturated pixel
    are invalid; the ground under a short exposure is dark."""
    name = "fisheye 12 bit, black level"
    n_valid = reference(name, True).valid.sum()
    for exposure in (30.0, 1e4):
        cam, frames = shot(name, exposure)
        ref = reference(name, True, exposure)
        assert 0 < ref.valid.sum() < 0.7 * n_valid  # dark, or saturated and next to it
        assert (frames[0] >= cam.sensor.max_dn).any() == (exposure > 30)
        assert_lattice_is_the_image_at_its_pixels(stokes_lattice(cam, frames, step), ref, step)


def test_the_lattice_maps_are_cached_and_read_only():
    cam, frames = shot("fisheye 8 bit")
    a, b = stokes_lattice(cam, frames, 3), stokes_lattice(cam, frames, 3)
    assert a.rays is b.rays and a.axes is b.axes and a.u is b.u
    for x in (a.rays, a.axes, a.u, a.v):
        assert not x.flags.writeable


def test_a_lens_lattice_computes_no_full_frame_map():
    """A lens has no Stokes transfer: the camera's full-frame ray maps (120 MB each at
    2448x2048) are never made for a lattice."""
    cam = Camera(default_fisheye_spec(612, 512))
    frames = render_frames(cam, SCENE, NoiseSpec("none")).frames
    for name in ("pixel_rays", "pixel_axes"):  # whatever the renderer made
        cam.__dict__.pop(name, None)
    stokes_lattice(cam, frames, 3)
    assert not {"pixel_rays", "pixel_axes", "_tinv_pixel", "_sinv_pixel"} & set(cam.__dict__)


def test_lattice_input_errors():
    cam, frames = shot("fisheye 8 bit")
    for step in (0, -3, 1.5, True, "3"):
        with pytest.raises(PolnavError, match="step"):
            stokes_lattice(cam, frames, step)
    with pytest.raises(PolnavError):
        stokes_lattice(cam, [frames[0][:, :-2]], 3)
    with pytest.raises(PolnavError):
        stokes_lattice(cam, [frames[0].astype(np.uint16)], 3)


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
    img = reference("fisheye 8 bit", True)
    np.testing.assert_array_equal(img.e_vectors(), e_vectors(img.stokes, img.rays, img.axes))
