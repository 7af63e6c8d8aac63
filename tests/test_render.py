"""Render then invert: the camera sees the sky model's AoP and DoP, with the noise it predicts."""

from dataclasses import replace

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.presets import default_catadioptric_spec, default_fisheye_spec, default_pinhole_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames, render_intensities, render_maps, scene_stokes
from polnav.camera.polarizer import PolarizerSpec, analyzer_intensity
from polnav.camera.stokes import aop_dop, aop_sigma
from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.sky.model import Ground, sky_and_ground
from polnav.sky.berry import BerrySky
from polnav.sky.rayleigh import RayleighSky

SUN = direction_ned(np.deg2rad(40.0), np.deg2rad(120.0))
R_NB = euler_zyx_to_matrix(np.deg2rad(8.0), np.deg2rad(-5.0), np.deg2rad(30.0))


def camera(bits=16, layout=None, w=612, h=512, pinhole=False):
    spec = (default_pinhole_spec if pinhole else default_fisheye_spec)(w, h)
    spec = replace(spec, bit_depth=bits)
    if layout is not None:
        spec = replace(spec, polarizer=layout)
    return Camera(spec)


def axial_deg(a, b):
    """Difference of two axial angles (radians, modulo pi) in degrees, in (-90, 90]."""
    return np.rad2deg(np.pi / 2 - np.mod(np.pi / 2 - (a - b), np.pi))


def model_aop_dop(cam, scene, img):
    return aop_dop(scene_stokes(cam, scene, img.rays))


def away_from_horizon(cam, scene, img, margin_deg=2.0):
    """Samples whose pixels do not straddle the sky/ground edge (a real discontinuity)."""
    d = img.rays @ (scene.R_nb @ cam.R_body_camera).T
    return np.abs(d[..., 2]) > np.sin(np.deg2rad(margin_deg))


@pytest.mark.parametrize("method", ["superpixel", "interpolate"])
@pytest.mark.parametrize("pinhole", [False, True])
def test_noise_free_render_then_invert_recovers_aop_and_dop(method, pinhole):
    """The residual is the DoFP's own sampling error: its four analyzers see four rays."""
    cam = camera(bits=16, pinhole=pinhole, w=1224, h=1024)
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames, method)
    aop, dop = model_aop_dop(cam, scene, img)
    use = img.valid & (dop > 0.1) & away_from_horizon(cam, scene, img)
    assert use.sum() > 0.3 * img.valid.sum()
    assert np.abs(axial_deg(img.aop[use], aop[use])).max() < 0.1
    assert np.abs(img.dop[use] - dop[use]).max() < 2e-3


@pytest.mark.parametrize("angles", [(0, 45, 90), (0, 60, 120), (0, 45, 90, 135)])
def test_stack_cameras_recover_aop_and_dop(angles):
    cam = camera(bits=16, layout=PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=angles))
    scene = Scene(RayleighSky(), SUN, R_NB)
    frames = render_frames(cam, scene, NoiseSpec("none")).frames
    assert len(frames) == len(angles)
    img = stokes_image(cam, frames)
    aop, dop = model_aop_dop(cam, scene, img)
    use = img.valid & (dop > 0.1)
    assert np.abs(axial_deg(img.aop[use], aop[use])).max() < 0.05
    assert np.abs(img.dop[use] - dop[use]).max() < 1e-3


@pytest.mark.parametrize("method", ["superpixel", "interpolate"])
def test_sensor_noise_gives_the_aop_spread_the_noise_model_predicts(method):
    cam = camera(bits=12)
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    clean_frames = render_frames(cam, scene, NoiseSpec("none"))
    frames = render_frames(cam, scene, NoiseSpec("sensor"), clean_frames.exposure_e_per_unit, rng=1).frames
    img = stokes_image(cam, frames, method)
    clean = stokes_image(cam, clean_frames.frames, method)
    use = img.valid & (clean.dop > 0.2)
    sig = img.aop_sigma()[use]
    # the Stokes-level formula agrees with the noise model's closed form for superpixels
    if method == "superpixel":
        ref = aop_sigma(img.stokes[..., 0], img.dop, img.sigma_dn, img.angles_rad,
                        extinction_ratio=img.extinction_ratio)[use]
        assert np.allclose(sig, ref, rtol=1e-9)
    z = np.deg2rad(axial_deg(img.aop[use], clean.aop[use])) / sig
    n = z.size
    # the spread of z is 1 within its own sampling error (4 sigma of a std estimate), plus the
    # first-order model's error at this SNR (sigma < 1 deg: a few 1e-3)
    assert abs(z.std() - 1.0) < 4 / np.sqrt(2 * n) + 0.01
    assert abs(z.mean()) < 4 / np.sqrt(n) + 0.01


def test_e_vector_along_image_x_gives_aop_zero_the_90_degree_trap():
    """Sun due east, body level heading north: at the zenith E = s x d points north, which is
    body forward and so image +x for the default mounting: AoP 0. Sun due north: AoP 90 deg.
    (A low sun keeps the pattern near the zenith nearly uniform over the sample's offset.)"""
    cam = camera(bits=16)
    for sun_az, expect in ((90.0, 0.0), (0.0, 90.0)):
        scene = Scene(RayleighSky(luminance="uniform"), direction_ned(np.deg2rad(85), np.deg2rad(sun_az)),
                      np.eye(3))
        img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames)
        d = np.linalg.norm(img.rays[..., :2], axis=-1)
        i, j = np.unravel_index(np.nanargmin(d), d.shape)
        assert abs(axial_deg(img.aop[i, j], np.deg2rad(expect))) < 0.2


def test_e_vectors_from_the_image_are_the_sky_e_vectors():
    """The 3-D E-vector rebuilt from the image AoP is the sky's, off by exactly the AoP error."""
    cam = camera(bits=16)
    scene = Scene(RayleighSky(), SUN, R_NB)
    img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames)
    R_nc = R_NB @ cam.R_body_camera
    keep = img.valid & away_from_horizon(cam, scene, img)
    d = img.rays[keep] @ R_nc.T
    sky = sky_and_ground(RayleighSky(), Ground(), d, SUN)
    e = img.e_vectors()[keep] @ R_nc.T
    assert np.abs(np.sum(e * d, -1)).max() < 1e-9
    cos = np.abs(np.sum(e * sky.e_vector, -1))
    angle = np.rad2deg(np.arccos(np.clip(cos, 0, 1)))
    aop_err = np.abs(axial_deg(img.aop, model_aop_dop(cam, scene, img)[0]))[keep]
    use = sky.dop > 0.1
    assert np.allclose(angle[use], aop_err[use], atol=1e-4)
    assert np.median(angle[use]) < 0.5


def test_default_exposure_keeps_a_clear_sky_unsaturated():
    cam = camera(bits=8)
    scene = Scene(RayleighSky(), SUN, R_NB)
    raw = render_frames(cam, scene, NoiseSpec("none")).frames[0]
    assert raw.max() < 255 and raw.max() > 150


def test_outside_the_fov_and_saturation_are_invalid():
    cam = camera(bits=8)
    scene = Scene(RayleighSky(), SUN, R_NB)
    r = render_frames(cam, scene, NoiseSpec("none"))
    img = stokes_image(cam, r.frames)
    assert not img.valid[~np.isfinite(img.rays[..., 0])].any()
    over = render_frames(cam, scene, NoiseSpec("none"), exposure_e_per_unit=r.exposure_e_per_unit * 4).frames
    sat = stokes_image(cam, over)
    assert sat.valid.sum() < img.valid.sum()
    raw = over[0]
    cells = cam.layout.split_superpixels(raw)
    assert not sat.valid[(cells == 255).any(-1)].any()


def test_thesis_noise_changes_the_frame_and_none_is_deterministic():
    cam = camera(bits=8)
    scene = Scene(RayleighSky(), SUN, R_NB)
    a = render_frames(cam, scene, NoiseSpec("none")).frames[0]
    b = render_frames(cam, scene, NoiseSpec("none")).frames[0]
    assert np.array_equal(a, b)
    g = render_frames(cam, scene, NoiseSpec.parse("gaussian:0,0.0001"), rng=2).frames[0]
    sp = render_frames(cam, scene, NoiseSpec.parse("speckle:0.001"), rng=2).frames[0]
    diff_g = g.astype(float) - a
    inside = (a > 20) & (a < 230)
    # imnoise: sigma = sqrt(var) in [0, 1] units -> 0.01 * 255 DN (plus re-quantization 1/12)
    assert diff_g[inside].std() == pytest.approx(np.sqrt(0.0001 * 255**2 + 1 / 12), rel=0.05)
    assert np.abs(sp.astype(float) - a)[inside].mean() > 0.5


def test_bad_noise_and_frames_are_clear_errors():
    for bad in ("gaussian:1", "speckle:-1", "loud", "gaussian:a,b"):
        with pytest.raises(PolnavError, match="noise"):
            NoiseSpec.parse(bad)
    cam = camera(bits=8)
    with pytest.raises(PolnavError, match="612x512"):
        stokes_image(cam, [np.zeros((100, 100), np.uint8)])
    with pytest.raises(PolnavError, match="dtype"):
        stokes_image(cam, [np.zeros((512, 612), np.uint16)])
    with pytest.raises(PolnavError, match="frame"):
        stokes_image(cam, [np.zeros((512, 612), np.uint8)] * 2)


def test_night_sky_renders_dark_and_gives_no_valid_samples():
    cam = camera(bits=8)
    night = Scene(RayleighSky(), direction_ned(np.deg2rad(90 + 20.0), 0.3), R_NB)
    dusk = Scene(RayleighSky(), direction_ned(np.deg2rad(90 + 4.0), 0.3), R_NB)
    img_night = stokes_image(cam, render_frames(cam, night).frames)
    img_dusk = stokes_image(cam, render_frames(cam, dusk).frames)
    assert img_night.valid.mean() < 0.01
    assert img_dusk.valid.mean() > 0.3  # twilight polarization is strong and usable


@pytest.mark.parametrize("kind", ["fisheye", "pinhole", "stack", "mirror-stack", "mirror-dofp"])
@pytest.mark.parametrize("sky", [RayleighSky(), BerrySky()], ids=["rayleigh", "berry"])
def test_the_float32_render_is_the_float64_stokes_behind_each_polarizer(kind, sky):
    """The cached float32 maps, each DoFP pixel's Stokes in its polarizer's frame: the float64
    Stokes of every pixel ray through the analyzer, to 1e-6 of the brightest pixel."""
    if kind.startswith("mirror"):
        spec = default_catadioptric_spec(96, 96)
        if kind == "mirror-dofp":
            spec = replace(spec, polarizer=PolarizerSpec())
        cam, R = Camera(spec), np.eye(3)
    else:
        layout = PolarizerSpec(layout="stack", angles_deg=(0, 60, 120)) if kind == "stack" else None
        cam, R = camera(layout=layout, w=306, h=256, pinhole=kind == "pinhole"), R_NB
    scene = Scene(sky, SUN, R)
    s = scene_stokes(cam, scene, cam.pixel_rays, cam.pixel_axes)
    er = cam.sensor.extinction_ratio
    if cam.is_dofp:
        ref = [analyzer_intensity(s, cam.layout.angle_map(cam.height, cam.width), er)]
    else:
        ref = [analyzer_intensity(s, a, er) for a in cam.layout.angles_rad]
    got = render_intensities(cam, scene)
    assert len(got) == len(ref)
    for g, r in zip(got, ref):
        assert g.dtype == np.float64 and g.shape == (cam.height, cam.width)
        assert np.abs(g - r).max() < 1e-6 * r.max()


def test_render_maps_are_computed_once_per_camera_and_cover_the_field_of_view():
    cam = camera(w=306, h=256)
    maps = render_maps(cam)
    assert render_maps(cam) is maps and render_maps(camera(w=306, h=256)) is not maps
    assert np.array_equal(maps.inside, np.isfinite(cam.pixel_rays[..., 0]))
    assert maps.d.dtype == np.float32 and len(maps.d) == maps.inside.sum()
    assert np.abs(maps.d - cam.pixel_rays[maps.inside]).max() < 1e-7
    # each frame is orthonormal and perpendicular to its ray
    for a, b in ((maps.d, maps.x), (maps.d, maps.y), (maps.x, maps.y)):
        assert np.abs(np.sum(a * b, -1)).max() < 1e-6
    assert np.abs(np.linalg.norm(maps.x, axis=-1) - 1).max() < 1e-6
    assert not (maps.d.flags.writeable or maps.x.flags.writeable or maps.inside.flags.writeable)
