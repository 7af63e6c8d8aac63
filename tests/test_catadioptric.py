"""The catadioptric camera (polnav.camera.catadioptric) end to end: pixel geometry, a sky rendered
through the mirror and inverted to its incident polarization, the mirror's effect on the raw
image checked against an independent 3-D Jones computation, and the mirror calibration from
unpolarized light (polnav.camera.mirror_calibration)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from polnav.camera.camera import Camera, apply_per_sample
from polnav.camera.catadioptric import CatadioptricLens
from polnav.camera.inverse import stokes_image
from polnav.camera.mirror_calibration import (
    estimate_mirror_normals,
    fit_mirror,
    fit_mirror_normals,
)
from polnav.camera.presets import default_catadioptric_spec, default_pinhole_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.camera.polarizer import PolarizerSpec
from polnav.optics.mirror_spec import MirrorSpec
from polnav.camera.stokes import aop_dop
from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.optics.mirrors import ParabolicMirror, SphericalMirror, UniformMirror
from polnav.sky.model import sky_and_ground
from polnav.sky.rayleigh import RayleighSky
from polnav.sky.unpolarized import UnpolarizedSky

N_AL = 1.44 + 5.23j
SUN = direction_ned(np.deg2rad(40.0), np.deg2rad(120.0))
R_NB = euler_zyx_to_matrix(np.deg2rad(8.0), np.deg2rad(-5.0), np.deg2rad(30.0))


def spec(size=256, bits=16, mirror=None, angles=(0.0, 45.0, 90.0), dofp=False):
    s = replace(default_catadioptric_spec(size, size, angles_deg=angles), bit_depth=bits)
    if mirror is not None:
        s = replace(s, mirror=mirror)
    if dofp:
        s = replace(s, polarizer=PolarizerSpec())
    return s


def axial_deg(a, b):
    """Difference of two axial angles (radians, modulo pi) in degrees, in (-90, 90]."""
    return np.rad2deg(np.pi / 2 - np.mod(np.pi / 2 - (a - b), np.pi))


def incident_model(cam, scene, img):
    """Sky AoP / DoP in the frame (axes, rays x axes) of the samples, straight from the sky model."""
    R_nc = scene.R_nb @ cam.R_body_camera
    ok = np.isfinite(img.rays[..., 0])
    aop, dop = np.full(ok.shape, np.nan), np.full(ok.shape, np.nan)
    d = img.rays[ok] @ R_nc.T
    rad = sky_and_ground(scene.sky, scene.ground, d, scene.sun_ned)
    aop[ok], dop[ok] = aop_dop(rad.stokes(d, img.axes[ok] @ R_nc.T))
    return aop, dop


def away_from_horizon(cam, scene, img, margin_deg=2.0):
    d = img.rays @ (scene.R_nb @ cam.R_body_camera).T
    with np.errstate(invalid="ignore"):
        return np.abs(d[..., 2]) > np.sin(np.deg2rad(margin_deg))


# -- geometry ------------------------------------------------------------------------------
def test_pixels_and_rays_round_trip_on_the_valid_annulus():
    lens = (spec(256)).lens()
    assert isinstance(lens, CatadioptricLens)
    u, v = lens.grid_pixels()
    rays = lens.grid_rays()
    rpx = np.hypot(u - lens.centre_px[0], v - lens.centre_px[1])
    ok = np.isfinite(rays[..., 0])
    assert np.array_equal(ok, (rpx >= lens.occlusion_radius_px) & (rpx <= lens.rim_radius_px))
    assert lens.occlusion_radius_px == pytest.approx(0.05 * lens.rim_radius_px)
    np.testing.assert_allclose(np.linalg.norm(rays[ok], axis=-1), 1.0, atol=1e-12)
    back = lens.ray_to_pixel(rays[ok])
    inner = rpx[ok] < 0.98 * lens.rim_radius_px  # asin(r / R) loses digits at the hemisphere's rim
    np.testing.assert_allclose(back[inner], np.stack([u[ok], v[ok]], -1)[inner], atol=1e-8)
    np.testing.assert_allclose(back[~inner], np.stack([u[ok], v[ok]], -1)[~inner], atol=1e-4)
    # straight up (camera -z) is the centre, hidden by the camera; the rim shows 2 theta(R) = 180 deg
    assert np.all(np.isnan(lens.ray_to_pixel([0.0, 0.0, -1.0])))
    assert lens.max_theta_rad == pytest.approx(np.pi)
    # a ray the mirror shows at 60 deg from the zenith, azimuth 30 deg in the camera's x-y plane
    a = np.deg2rad(30.0)
    uv = lens.ray_to_pixel([np.sin(np.deg2rad(60)) * np.cos(a), np.sin(np.deg2rad(60)) * np.sin(a), -0.5])
    r = 0.02 * np.sin(np.deg2rad(30.0)) / lens.pixel_scale_m  # theta = 30 deg on the sphere
    np.testing.assert_allclose(uv, [lens.centre_px[0] + r * np.cos(a), lens.centre_px[1] + r * np.sin(a)], atol=1e-9)


@pytest.mark.parametrize("mirror", [MirrorSpec("uniform", R_m=0.02, tmax_deg=40.0),
                                    MirrorSpec("parabolic", R_m=0.02, h_m=0.02),
                                    MirrorSpec("hyperbolic", R_m=0.02, h_m=0.01, e=1.4)])
def test_other_mirrors_round_trip_and_obey_reflection_at_each_pixel(mirror):
    lens = (spec(128, mirror=mirror)).lens()
    u, v = lens.grid_pixels()
    rays = lens.grid_rays()
    ok = np.isfinite(rays[..., 0])
    np.testing.assert_allclose(lens.ray_to_pixel(rays[ok]), np.stack([u[ok], v[ok]], -1), atol=1e-8)
    # law of reflection with the normal from the mirror's profile (numerical slope)
    xy = lens.mirror_points(np.stack([u[ok], v[ok]], -1))
    r, psi = np.hypot(xy[:, 0], xy[:, 1]), np.arctan2(xy[:, 1], xy[:, 0])
    m = lens.mirror
    h = 1e-8
    fp = (m.profile(np.minimum(r + h, m.rim_radius_m)) - m.profile(r - h)) / (np.minimum(r + h, m.rim_radius_m) - r + h)
    n = np.stack([-fp * np.cos(psi), -fp * np.sin(psi), -np.ones_like(r)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d_ref = np.array([0, 0, 1.0]) - 2 * n[:, 2:3] * n
    np.testing.assert_allclose(rays[ok], d_ref, atol=1e-5)
    assert lens.max_theta_rad == pytest.approx(m.max_sky_zenith_rad)


def test_polarization_axes_are_the_s_direction():
    lens = (spec(128)).lens()
    rays = lens.grid_rays()
    ok = np.isfinite(rays[..., 0])
    a = lens.polarization_axes(rays)[ok]
    d = rays[ok]
    np.testing.assert_allclose(np.sum(a * d, -1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-12)
    assert np.all(a[:, 2] == 0)
    # perpendicular to the plane of incidence, which holds the axis and the ray
    np.testing.assert_allclose(np.sum(a * np.cross([0.0, 0.0, 1.0], d) / np.linalg.norm(d[:, :2], axis=-1)[:, None], -1),
                               1.0, atol=1e-12)


def test_conditioning_mask_is_the_quarter_wave_and_grazing_rule():
    """Independent of polnav.optics: the retardance from the Fresnel coefficients written out."""
    lens = CatadioptricLens(UniformMirror(np.deg2rad(89.0), 0.02), 200, 200, (99.5, 99.5), 0.02 / 99,
                            occlusion_radius_px=0.0)
    theta = np.deg2rad(np.linspace(0.5, 88.9, 3000))
    rays = np.stack([np.sin(2 * theta), np.zeros_like(theta), -np.cos(2 * theta)], -1)
    tinv, good = lens.stokes_transfer_inverse(rays)
    c, s = np.cos(theta), np.sin(theta)
    w = np.sqrt(N_AL**2 - s**2)
    r_s, r_p = (c - w) / (c + w), (N_AL**2 * c - w) / (N_AL**2 * c + w)
    cos_delta = np.cos(np.angle(r_p * np.conj(r_s)))
    expect = (np.abs(cos_delta) >= 0.1) & (theta <= np.deg2rad(85.0))
    assert np.array_equal(good, expect)
    assert not good[(theta > np.deg2rad(79.0)) & (theta < np.deg2rad(80.7))].any()
    T = lens.stokes_transfer(rays)
    np.testing.assert_allclose(tinv[good] @ T[good], np.broadcast_to(np.eye(3), T[good].shape), atol=1e-9)


# -- render and invert ---------------------------------------------------------------------
@pytest.mark.parametrize("angles", [(0.0, 45.0, 90.0), (0.0, 60.0, 120.0)])
def test_noise_free_render_then_invert_recovers_the_incident_aop_and_dop(angles):
    cam = Camera(spec(256, 16, angles=angles))
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames)
    assert img.transfer_inv is not None
    aop, dop = incident_model(cam, scene, img)
    _, conditioned = cam.sample_transfer_inverse(False)
    assert not (img.valid & ~conditioned).any()
    use = img.valid & (dop > 0.1) & away_from_horizon(cam, scene, img)
    assert use.sum() > 0.3 * img.valid.sum()
    assert np.abs(axial_deg(img.aop[use], aop[use])).max() < 0.05
    assert np.abs(img.dop[use] - dop[use]).max() < 1e-3


def test_dofp_catadioptric_camera_renders_and_inverts():
    """A mosaic samples four rays per cell: near the mirror's centre the rays turn fast, so only
    the median error is tight."""
    cam = Camera(spec(256, 16, dofp=True))
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    for method in ("superpixel", "interpolate"):
        img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("none")).frames, method)
        aop, dop = incident_model(cam, scene, img)
        use = img.valid & (dop > 0.1) & away_from_horizon(cam, scene, img, 5.0)
        assert use.sum() > 1000
        assert np.median(np.abs(axial_deg(img.aop[use], aop[use]))) < 1.0


def test_sensor_noise_gives_the_aop_spread_the_noise_model_predicts():
    cam = Camera(spec(256, 12))
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    clean_frames = render_frames(cam, scene, NoiseSpec("none"))
    frames = render_frames(cam, scene, NoiseSpec("sensor"), clean_frames.exposure_e_per_unit, rng=1).frames
    img = stokes_image(cam, frames)
    clean = stokes_image(cam, clean_frames.frames)
    use = img.valid & (clean.dop > 0.2) & away_from_horizon(cam, scene, img)
    sig = img.aop_sigma()[use]
    z = np.deg2rad(axial_deg(img.aop[use], clean.aop[use])) / sig
    n = z.size
    assert n > 3000
    assert abs(z.std() - 1.0) < 4 / np.sqrt(2 * n) + 0.01
    assert abs(z.mean()) < 4 / np.sqrt(n) + 0.01


def jones_reflected_stokes(lens, rays, e_vec, dop, intensity):
    """Reflected image-frame Stokes (camera frame vectors) from the Fresnel amplitudes, by Jones
    calculus on explicit 3-D field vectors: Born & Wolf r_s, r_p with p = k x s on each beam."""
    k_in = -rays  # the sky light travels opposite to the direction it is seen in
    x, y = rays[:, 0], rays[:, 1]
    theta = lens.normal_zenith_of_rays(rays)
    psi = np.arctan2(y, x)
    n = np.stack([np.sin(theta) * np.cos(psi), np.sin(theta) * np.sin(psi), -np.cos(theta)], -1)
    k_out = np.broadcast_to([0.0, 0.0, -1.0], rays.shape)  # up to the camera
    s = np.cross(k_in, n)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    p_in, p_out = np.cross(k_in, s), np.cross(k_out, s)
    c, sn = np.cos(theta), np.sin(theta)
    w = np.sqrt(N_AL**2 - sn**2)
    r_s, r_p = (c - w) / (c + w), (N_AL**2 * c - w) / (N_AL**2 * c + w)

    def stokes_of(e):  # a unit real incident field -> image Stokes of its reflection
        E = (r_s * np.sum(e * s, -1))[:, None] * s + (r_p * np.sum(e * p_in, -1))[:, None] * p_out
        ex, ey = E[:, 0], E[:, 1]  # image frame (x, y), view +z: y = z x x
        return np.stack([abs(ex) ** 2 + abs(ey) ** 2, abs(ex) ** 2 - abs(ey) ** 2, 2 * (ex * np.conj(ey)).real], -1)

    pol = stokes_of(e_vec)
    unpol = 0.5 * (stokes_of(s) + stokes_of(p_in))
    return intensity[:, None] * (dop[:, None] * pol + (1 - dop[:, None]) * unpol)


def test_raw_reflected_polarization_is_what_fresnel_reflection_predicts():
    """The uncalibrated image shows the mirror: its AoP and DoP differ from the sky's, by what a
    3-D Jones computation of the reflection (independent of polnav.optics.mueller) predicts."""
    cam = Camera(spec(256, 16))
    scene = Scene(RayleighSky(luminance="uniform"), SUN, R_NB)
    frames = render_frames(cam, scene, NoiseSpec("none")).frames
    raw = stokes_image(cam, frames, calibrate=False)
    cal = stokes_image(cam, frames)
    assert raw.transfer_inv is None and cal.transfer_inv is not None
    R_nc = scene.R_nb @ cam.R_body_camera
    keep = raw.valid & cal.valid & away_from_horizon(cam, scene, raw)
    d = raw.rays[keep]
    T = cam.lens.stokes_transfer(d)  # calibrate=False skips exactly the per-pixel inverse
    np.testing.assert_allclose(np.einsum("nij,nj->ni", T, cal.stokes[keep]), raw.stokes[keep], rtol=1e-9, atol=1e-6)
    sky = sky_and_ground(scene.sky, scene.ground, d @ R_nc.T, SUN)
    e_cam = sky.e_vector @ R_nc  # NED -> camera
    expect = jones_reflected_stokes(cam.lens, d, e_cam, sky.dop, sky.intensity)
    aop_j, dop_j = aop_dop(expect)
    use = (sky.dop > 0.1)
    assert use.sum() > 3000
    assert np.abs(axial_deg(raw.aop[keep][use], aop_j[use])).max() < 0.05
    assert np.abs(raw.dop[keep][use] - dop_j[use]).max() < 1e-3
    # ... and the mirror matters: the raw AoP is not the incident one in any fixed frame, and the
    # DoP changes by the reflection's diattenuation
    s_angle = np.arctan2(d[:, 1], d[:, 0]) + np.pi / 2
    mirrored = s_angle - cal.aop[keep]  # a perfect mirror at normal incidence: flip about s
    change = np.abs(axial_deg(raw.aop[keep], mirrored))[use]
    theta = cam.lens.normal_zenith_of_rays(d)[use]
    assert change.max() > 2.0  # degrees, at the larger incidences
    assert np.median(change[theta > np.deg2rad(30)]) > 0.5  # (none along s or p)
    assert np.abs(raw.dop[keep][use] - cal.dop[keep][use]).max() > 0.01


def test_calibrate_flag_changes_nothing_for_a_lens():
    from polnav.camera.presets import default_fisheye_spec

    cam = Camera(replace(default_fisheye_spec(612, 512), bit_depth=12))
    scene = Scene(RayleighSky(), SUN, R_NB)
    frames = render_frames(cam, scene, NoiseSpec("none")).frames
    a, b = stokes_image(cam, frames), stokes_image(cam, frames, calibrate=False)
    assert a.transfer_inv is None and b.transfer_inv is None
    assert np.array_equal(a.stokes, b.stokes) and np.array_equal(a.valid, b.valid)


def test_near_normal_incidence_the_reflection_keeps_the_physical_e_line():
    """Close to the mirror's centre the camera sees the sky's E-vector line as it is in space
    (projected on the image plane), and the calibrated incident AoP is its mirror image about s."""
    cam = Camera(spec(256, 16))
    scene = Scene(RayleighSky(luminance="uniform"), SUN, np.eye(3))
    frames = render_frames(cam, scene, NoiseSpec("none")).frames
    raw = stokes_image(cam, frames, calibrate=False)
    cal = stokes_image(cam, frames)
    R_nc = scene.R_nb @ cam.R_body_camera
    theta = cam.lens.normal_zenith_of_rays(np.where(np.isfinite(raw.rays), raw.rays, 0.0))
    near = raw.valid & (theta < np.deg2rad(8.0))
    assert near.sum() > 200
    d = raw.rays[near]
    th_deg = np.rad2deg(theta[near])
    e = sky_and_ground(scene.sky, scene.ground, d @ R_nc.T, SUN).e_vector @ R_nc
    line = np.arctan2(e[:, 1], e[:, 0])  # image angle of the E line, from +x toward +y
    # the departures (projection onto the image plane, Fresnel) vanish as theta^2 on the axis
    assert np.all(np.abs(axial_deg(raw.aop[near], line)) < 0.02 * th_deg**2)
    assert np.abs(axial_deg(raw.aop[near], line))[th_deg < 3].max() < 0.15
    s_angle = np.arctan2(d[:, 1], d[:, 0]) + np.pi / 2
    assert np.all(np.abs(axial_deg(raw.aop[near], s_angle - cal.aop[near])) < 0.02 * th_deg**2)


def test_catadioptric_lens_rejects_bad_parameters():
    m = SphericalMirror(0.02)
    with pytest.raises(PolnavError, match="pixel_scale_m"):
        CatadioptricLens(m, 100, 100, (50, 50), 0.0)
    with pytest.raises(PolnavError, match="centre_px"):
        CatadioptricLens(m, 100, 100, (50,), 1e-4)
    with pytest.raises(PolnavError, match="occlusion_radius_px"):
        CatadioptricLens(m, 100, 100, (50, 50), 1e-3, occlusion_radius_px=20.0)
    with pytest.raises(PolnavError, match="refractive index"):
        CatadioptricLens(m, 100, 100, (50, 50), 1e-3, index=1.4 - 5j)
    with pytest.raises(PolnavError, match="Mirror"):
        CatadioptricLens("sphere", 100, 100, (50, 50), 1e-3)
    with pytest.raises(PolnavError, match="mirror must be a MirrorSpec, got NoneType"):
        replace(spec(64), mirror=None)
    with pytest.raises(PolnavError, match="centre_px .* lies outside the 64x64 image"):
        replace(spec(64), centre_px=(80.0, 10.0))
    with pytest.raises(PolnavError, match=r"mirror: parabolic mirror apex height h_m \(metres\) must be > 0"):
        replace(spec(64), mirror=MirrorSpec("parabolic", R_m=0.02, h_m=-1.0))
    lens = CatadioptricLens(ParabolicMirror(0.01, 0.02), 100, 100, (50, 50), 4e-4)
    assert "ParabolicMirror" in repr(lens) and lens.K is None and lens.D is None


# -- calibration from unpolarized light ----------------------------------------------------
def test_unpolarized_sky():
    sky = UnpolarizedSky(2.0)
    d = np.array([[0, 0, -1.0], [1, 0, 0], [0.6, 0, 0.8]])
    rad = sky.evaluate(d, SUN)
    assert np.all(rad.dop == 0) and np.all(rad.intensity == 2.0)
    np.testing.assert_allclose(np.sum(rad.e_vector * d, -1), 0.0, atol=1e-12)
    for bad in (0.0, -1.0, np.nan, "1"):
        with pytest.raises(PolnavError, match="intensity"):
            UnpolarizedSky(bad)


UNPOL = Scene(UnpolarizedSky(), np.array([0.0, 0.0, -1.0]), np.eye(3), ground=None)


def test_estimated_normals_match_the_mirror_noise_free():
    true = spec(128, 16)
    cam = Camera(true)
    frames = render_frames(cam, UNPOL, NoiseSpec("none")).frames
    with pytest.raises(PolnavError, match="calibrate=False"):
        estimate_mirror_normals(stokes_image(cam, frames))
    nm = estimate_mirror_normals(stokes_image(cam, frames, calibrate=False))
    cx, cy = true.centre_px
    assert nm.centre_px == pytest.approx((cx, cy), abs=0.05)  # default: the intensity centroid
    x, y = (nm.u - cx) * true.pixel_scale_m, (nm.v - cy) * true.pixel_scale_m
    r = np.hypot(x, y)
    strong = (nm.dop > 10 * nm.dop_sigma) & (r < 0.98 * 0.02)  # the DoP peaks at 79.8 deg: r = 0.984 R
    assert strong.sum() > 1000
    theta_true = SphericalMirror(0.02).normal_zenith(r[strong])
    assert np.abs(nm.theta[strong] - theta_true).max() < np.deg2rad(0.3)
    assert np.abs(np.rad2deg(nm.psi - np.arctan2(y, x))[strong]).max() < 0.05
    assert np.all(np.isfinite(nm.psi)) and np.all(np.abs(nm.psi) <= np.pi)


def noisy_normals(true, guess, seed):
    cam, gcam = Camera(true), Camera(guess)
    exposure = render_frames(cam, UNPOL, NoiseSpec("none")).exposure_e_per_unit
    frames = render_frames(cam, UNPOL, NoiseSpec("sensor"), exposure, rng=seed).frames
    return estimate_mirror_normals(stokes_image(gcam, frames, calibrate=False), centre_px=guess.centre_px)


def test_mirror_fit_recovers_centre_and_radius_within_the_noise():
    """8-bit frames with shot and read noise, starting 3 px and 10 % off; over six noise seeds the
    fitted radius scatters as the fit's own sigma says, around the truth."""
    true = spec(128, 8)
    guess = replace(true, centre_px=(true.centre_px[0] + 2.5, true.centre_px[1] - 2.0),
                    mirror=MirrorSpec("spherical", R_m=0.018))
    R, cx, cy, sR = [], [], [], []
    for seed in range(6):
        fit = fit_mirror_normals(noisy_normals(true, guess, seed), "spherical", guess)
        assert fit.success and 0.8 < fit.chi2_dof < 1.2
        R.append(fit.values["R_m"])
        sR.append(fit.sigma["R_m"])
        cx.append(fit.values["cx"])
        cy.append(fit.values["cy"])
        assert abs(fit.values["cx"] - true.centre_px[0]) < 0.15 and abs(fit.values["cy"] - true.centre_px[1]) < 0.15
        assert abs(fit.values["cx"] - true.centre_px[0]) < 4.5 * fit.sigma["cx"]
        assert abs(fit.values["R_m"] - 0.02) < 4.5 * fit.sigma["R_m"]
    R, sR = np.array(R), np.mean(sR)
    assert 0.2 < R.std(ddof=1) / sR < 2.2  # chi with 5 degrees of freedom, 99.9 % range
    assert abs(R.mean() - 0.02) < 4 * sR / np.sqrt(len(R))
    assert sR < 2e-5  # 0.1 % of the radius
    spec_fit = fit.camera_spec(guess)
    assert spec_fit.mirror.R_m == fit.values["R_m"] and spec_fit.centre_px == fit.centre_px


def test_mirror_fit_of_a_parabola_and_its_input_checks():
    true = spec(128, 12, mirror=MirrorSpec("parabolic", R_m=0.02, h_m=0.02))
    guess = replace(true, centre_px=(true.centre_px[0] - 1.5, true.centre_px[1] + 1.0),
                    mirror=MirrorSpec("parabolic", R_m=0.02, h_m=0.017))
    nm = noisy_normals(true, guess, 7)
    fit = fit_mirror_normals(nm, "parabolic", guess)
    assert fit.free == ("cx", "cy", "h_m")
    assert abs(fit.values["h_m"] - 0.02) < 4.5 * fit.sigma["h_m"] and fit.sigma["h_m"] < 2e-4
    assert abs(fit.values["cx"] - true.centre_px[0]) < 0.2 and abs(fit.values["cy"] - true.centre_px[1]) < 0.2
    # the angle form runs too (per-pixel theta with its sigmas; biased, so only roughly right)
    good = np.isfinite(nm.theta) & np.isfinite(nm.theta_sigma)
    rough = fit_mirror(nm.theta[good], nm.psi[good], nm.u[good], nm.v[good], nm.weights[good], "parabolic", guess)
    assert abs(rough.values["h_m"] - 0.02) < 0.001
    with pytest.raises(PolnavError, match="cannot separate"):
        fit_mirror_normals(nm, "parabolic", guess, free=("cx", "cy", "h_m", "R_m", "pixel_scale_m"))
    with pytest.raises(PolnavError, match="cannot fit 'e'"):
        fit_mirror_normals(nm, "parabolic", guess, free=("e",))
    with pytest.raises(PolnavError, match="initial camera spec has a parabolic mirror"):
        fit_mirror_normals(nm, "spherical", guess)
    with pytest.raises(PolnavError, match="initial needs cx"):
        fit_mirror_normals(nm, "parabolic", {"R_m": 0.02, "h_m": 0.02})
    with pytest.raises(PolnavError, match="same length"):
        fit_mirror(nm.theta, nm.psi[:-1], nm.u, nm.v, None, "parabolic", guess)


# -- structured calibration ----------------------------------------------------------------
@pytest.mark.parametrize("mirror", [SphericalMirror(0.02), ParabolicMirror(0.02, 0.015),
                                    UniformMirror(np.deg2rad(89.0), 0.02)])
def test_structured_inverse_is_the_per_pixel_inverse(mirror):
    """Five numbers per ray (A', B', C', w) rebuild the nine of stokes_transfer_inverse exactly,
    NaN and well_conditioned included; the structure itself is [[A', B', 0], [B', A', 0],
    [0, 0, C']] @ R3(psi + 90 deg) with R3 the Stokes rotator, checked entry by entry."""
    lens = CatadioptricLens(mirror, 120, 90, (61.3, 40.7), 0.02 / 40, occlusion_radius_px=3.0)
    rng = np.random.default_rng(3)
    rays = lens.rays_at(rng.uniform(-5, 125, 4000), rng.uniform(-5, 95, 4000))
    rays[::97] = np.nan
    tinv, good = lens.stokes_transfer_inverse(rays)
    st = lens.stokes_transfer_inverse_structured(rays)
    assert st.shape == good.shape and np.array_equal(st.well_conditioned, good)
    assert good.any()
    if not isinstance(mirror, ParabolicMirror):  # these show ill-conditioned pixels too
        assert (~good & np.isfinite(rays[:, 0])).any()
    np.testing.assert_array_equal(st.matrices(), tinv)  # NaN where tinv is NaN
    ok = np.isfinite(tinv).all((-1, -2))
    assert np.array_equal(ok, np.isfinite(st.coefficients).all(0)) and np.array_equal(ok, np.isfinite(st.rotation))
    a, b, c = st.coefficients[:, ok]
    psi = np.arctan2(rays[ok, 1], rays[ok, 0]) + np.pi / 2
    M = np.zeros((ok.sum(), 3, 3))
    M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1], M[:, 2, 2] = a, b, b, a, c
    R = np.zeros_like(M)
    R[:, 0, 0], R[:, 1, 1], R[:, 2, 2] = 1.0, np.cos(2 * psi), np.cos(2 * psi)
    R[:, 1, 2], R[:, 2, 1] = np.sin(2 * psi), -np.sin(2 * psi)
    scale = np.abs(tinv[ok]).max(axis=(-1, -2), keepdims=True)
    assert (np.abs(M @ R - tinv[ok]) / scale).max() < 1e-14


@pytest.mark.parametrize("dofp, superpixel", [(False, False), (True, True), (True, False)])
def test_calibrate_stokes_equals_the_per_sample_product(dofp, superpixel):
    cam = Camera(spec(96, dofp=dofp))
    tinv, good = cam.sample_transfer_inverse(superpixel)
    st = cam.sample_structured_inverse(superpixel)
    assert st is not None and np.array_equal(st.well_conditioned, good)
    rng = np.random.default_rng(5)
    x = rng.normal(size=good.shape + (3,))
    x[..., 0] += 4.0
    x[3, 5, 1] = np.nan
    ref = apply_per_sample(tinv, x)
    got = cam.calibrate_stokes(x, superpixel)
    assert got.shape == x.shape and np.array_equal(np.isnan(got), np.isnan(ref))
    fin = np.isfinite(ref).all(-1)
    assert (~good & fin).any()  # the ill-conditioned pixels are computed too, not masked
    err = np.abs(got[fin] - ref[fin]).max(-1) / np.abs(ref[fin]).max(-1)
    assert err[good[fin]].max() < 1e-13 and err.max() < 1e-11
    inplace = x.copy()
    assert cam.calibrate_stokes(inplace, superpixel, overwrite=True) is inplace
    np.testing.assert_array_equal(inplace, got)
    strided = np.concatenate([x, x], axis=-1)[..., :3]  # not contiguous: a new array, input untouched
    keep = strided.copy()
    res = cam.calibrate_stokes(strided, superpixel, overwrite=True)
    assert res is not strided and np.array_equal(strided, keep, equal_nan=True)
    np.testing.assert_array_equal(res, got)
    buf = np.empty_like(x)
    assert st.apply(x, out=buf) is buf
    np.testing.assert_array_equal(buf, got)
    # chunked on the thread pool: the same numbers for any chunk size
    np.testing.assert_array_equal(st.apply(x, chunk=100), got)
    with pytest.raises(PolnavError, match="shape"):
        st.apply(x[:-1])
    with pytest.raises(PolnavError, match="out must be"):
        st.apply(x, out=np.empty(x.shape, np.float32))
    with pytest.raises(PolnavError, match="overlap"):
        big = np.empty((x.size + 3,))
        big[3:] = x.ravel()
        st.apply(big[3:].reshape(x.shape), out=big[:-3].reshape(x.shape))


def test_calibrate_stokes_of_a_lens_without_a_transfer_is_the_identity():
    cam = Camera(default_pinhole_spec(306, 256))
    assert cam.sample_structured_inverse(False) is None and cam.sample_transfer_inverse(False) is None
    x = np.ones((256, 306, 3))
    assert cam.calibrate_stokes(x, False) is x
