"""Sky models against analytic special cases, a second method and invariants."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix, rotate_about_axis, unit, wrap_axial, zenith_azimuth_ned
from polnav.sky.berry import BerrySky
from polnav.sky.clouds import CloudySky, fibonacci_hemisphere
from polnav.sky.luminance import chord_angle, relative_luminance
from polnav.sky.model import Ground, SkyModel, ViewFrames, sky_and_ground, sky_and_ground_stokes
from polnav.sky.unpolarized import UnpolarizedSky
from polnav.sky.rayleigh import (
    RayleighSky,
    thesis_aop,
    thesis_aop_vector,
    thesis_dop,
    thesis_incident_stokes,
    thesis_local_frame,
)

rng = np.random.default_rng(7)
DIRS = fibonacci_hemisphere(4000)
sun_angles = st.tuples(st.floats(0.05, 1.5), st.floats(0.0, 2 * np.pi))


def axial_parallel(a, b):
    """|cos| of the angle between sign-free unit vectors (1 when parallel)."""
    return np.abs(np.sum(a * b, -1))


@given(sun_angles)
@settings(max_examples=30, deadline=None)
def test_rayleigh_e_vector_is_perpendicular_to_view_and_sun(sun):
    s = direction_ned(*sun)
    r = RayleighSky().evaluate(DIRS, s)
    assert np.allclose(np.linalg.norm(r.e_vector, axis=-1), 1)
    assert np.abs(np.sum(r.e_vector * DIRS, -1)).max() < 1e-12
    assert np.abs(r.e_vector @ s).max() < 1e-12


def test_rayleigh_dop_zero_at_sun_and_antisun_and_max_at_90_deg():
    s = direction_ned(0.6, 1.2)
    sky = RayleighSky(dop_max=0.8)
    at = sky.evaluate(np.array([s, -s]), s).dop
    assert np.allclose(at, 0, atol=1e-15)
    # directions 90 deg from the sun: a great circle
    perp = np.cross(s, [0, 0, 1.0]); perp /= np.linalg.norm(perp)
    ring = rotate_about_axis(np.tile(perp, (50, 1)), s, np.linspace(0, 2 * np.pi, 50))
    assert np.allclose(sky.evaluate(ring, s).dop, 0.8)
    assert sky.evaluate(DIRS, s).dop.max() <= 0.8 + 1e-12


@given(sun_angles, st.floats(0.0, 1.5))
@settings(max_examples=50, deadline=None)
def test_thesis_alpha_is_zero_on_the_solar_antisolar_meridian(sun, z):
    zs, as_ = sun
    for a in (as_, as_ + np.pi):
        if abs(z - zs) < 1e-6 and a == as_:
            continue  # the sun itself
        assert abs(thesis_aop(z, a, zs, as_)) < 1e-9


def test_thesis_eq_3_2_matches_vector_form_eq_3_1():
    n = 20000
    z, a = rng.uniform(0, np.pi / 2, n), rng.uniform(0, 2 * np.pi, n)
    zs, as_ = rng.uniform(0, np.pi / 2, n), rng.uniform(0, 2 * np.pi, n)
    diff = wrap_axial(thesis_aop(z, a, zs, as_) - thesis_aop_vector(z, a, zs, as_))
    assert np.abs(diff).max() < 1e-9


def test_thesis_alpha_and_stokes_agree_with_the_rayleigh_e_vector():
    zs, as_ = 0.7, 2.0
    s = direction_ned(zs, as_)
    z, a = zenith_azimuth_ned(DIRS)
    C, R, B = thesis_local_frame(z, a)
    r = RayleighSky(dop_max=0.7, luminance="uniform").evaluate(C, s)
    alpha = np.arctan2(np.sum(r.e_vector * B, -1), np.sum(r.e_vector * R, -1))
    assert np.abs(wrap_axial(alpha - thesis_aop(z, a, zs, as_))).max() < 1e-9
    assert np.allclose(thesis_dop(z, a, zs, as_, 0.7), r.dop)
    # eq. 4.21 in the frame (R, B); Stokes' own reference y is d x R = -B, so S2 flips sign
    st_thesis = thesis_incident_stokes(z, a, zs, as_, 0.7)
    st_vec = r.stokes(C, R)
    assert np.allclose(st_thesis[:, :2], st_vec[:, :2], atol=1e-9)
    assert np.allclose(st_thesis[:, 2], -st_vec[:, 2], atol=1e-9)


@given(sun_angles)
@settings(max_examples=30, deadline=None)
def test_rayleigh_pattern_is_mirror_symmetric_across_the_solar_meridian(sun):
    s = direction_ned(*sun)
    n = np.array([-np.sin(sun[1]), np.cos(sun[1]), 0.0])
    M = np.eye(3) - 2 * np.outer(n, n)
    for sky in (RayleighSky(), BerrySky(15.0)):
        r, m = sky.evaluate(DIRS, s), sky.evaluate(DIRS @ M.T, s)
        assert np.allclose(r.dop, m.dop, atol=1e-12)
        assert np.allclose(r.intensity, m.intensity)
        assert np.allclose(axial_parallel(r.e_vector @ M.T, m.e_vector), 1, atol=1e-9)


@given(sun_angles, st.floats(-np.pi, np.pi))
@settings(max_examples=30, deadline=None)
def test_whole_pattern_turns_with_the_sun_azimuth(sun, turn):
    c, s_ = np.cos(turn), np.sin(turn)
    Rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
    s = direction_ned(*sun)
    for sky in (RayleighSky(), BerrySky(12.0)):
        a, b = sky.evaluate(DIRS, s), sky.evaluate(DIRS @ Rz.T, Rz @ s)
        assert np.allclose(a.dop, b.dop, atol=1e-12)
        assert np.allclose(a.intensity, b.intensity)
        assert np.allclose(axial_parallel(a.e_vector @ Rz.T, b.e_vector), 1, atol=1e-9)


def test_stokes_magnitude_is_intensity_times_dop():
    s = direction_ned(0.4, 0.3)
    r = RayleighSky().evaluate(DIRS, s)
    ref = np.cross(DIRS, [0.3, -0.5, 0.8]); ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    st_ = r.stokes(DIRS, ref)
    assert np.allclose(np.hypot(st_[:, 1], st_[:, 2]), r.intensity * r.dop)


def test_berry_reduces_to_rayleigh_as_separation_goes_to_zero():
    s = direction_ned(0.9, 4.0)
    ray = RayleighSky().evaluate(DIRS, s)
    errs = []
    for sep in (4.0, 1.0, 0.25):
        b = BerrySky(sep).evaluate(DIRS, s)
        errs.append((np.abs(b.dop - ray.dop).max(), 1 - axial_parallel(b.e_vector, ray.e_vector).min()))
    b0 = BerrySky(0.0).evaluate(DIRS, s)
    assert np.allclose(b0.dop, ray.dop) and np.allclose(axial_parallel(b0.e_vector, ray.e_vector), 1)
    dop_err, e_err = np.array(errs).T
    assert np.all(np.diff(dop_err) < 0) and np.all(np.diff(e_err) < 0)
    assert dop_err[-1] < 1e-3


@pytest.mark.parametrize("sun_zenith_deg", [10.0, 40.0, 70.0])
def test_berry_dop_vanishes_at_the_four_neutral_points(sun_zenith_deg):
    zs, as_, sep = np.deg2rad(sun_zenith_deg), 1.0, np.deg2rad(15.0)
    s = direction_ned(zs, as_)
    anti = np.pi - zs
    points = direction_ned(np.array([zs - sep, zs + sep, anti - sep, anti + sep]),
                           np.array([as_, as_, as_ + np.pi, as_ + np.pi]))
    sky = BerrySky(15.0)
    assert np.abs(sky.evaluate(points, s).dop).max() < 1e-9
    # and nowhere else near them is it zero: a ring 3 deg around each has DoP > 0
    for p in points:
        ax = np.cross(p, [0.1, 0.2, 0.97]); ax /= np.linalg.norm(ax)
        off = rotate_about_axis(p, ax, np.deg2rad(3.0))
        ring = rotate_about_axis(np.tile(off, (24, 1)), p, np.linspace(0, 2 * np.pi, 24, endpoint=False))
        assert sky.evaluate(ring, s).dop.min() > 1e-4


def _stereo(d, sun_az):
    z, a = zenith_azimuth_ned(d)
    return np.tan(z / 2) * np.exp(1j * (a - sun_az))


def test_berry_e_vector_matches_the_complex_field_in_the_stereographic_plane():
    """Second method: push the E-vector into the plane and compare 2*angle with arg(w_B)."""
    zs, as_, sep = 0.8, 0.5, np.deg2rad(15.0)
    s = direction_ned(zs, as_)
    d = fibonacci_hemisphere(3000)
    e = BerrySky(15.0).evaluate(d, s).e_vector
    eps = 1e-6
    dzeta = _stereo(d + eps * e, as_) - _stereo(d - eps * e, as_)
    zeta = _stereo(d, as_)
    tm, tp = np.tan((zs - sep) / 2), np.tan((zs + sep) / 2)
    w = -(zeta - tm) * (zeta - tp) * (1 + zeta * tm) * (1 + zeta * tp)
    diff = np.angle(np.exp(1j * (2 * np.angle(dzeta) - np.angle(w))))
    keep = np.abs(w) > 1e-3
    assert np.abs(diff[keep]).max() < 1e-5


def _winding(sky, center, s, radius_deg=2.0, n=360):
    """Turns of the E-vector (index) on a small loop around ``center``, in a fixed local frame."""
    ax = np.cross(center, [0.3, 0.1, 0.9]); ax /= np.linalg.norm(ax)
    loop = rotate_about_axis(np.tile(rotate_about_axis(center, ax, np.deg2rad(radius_deg)), (n, 1)),
                             center, np.linspace(0, 2 * np.pi, n, endpoint=False))
    e = sky.evaluate(loop, s).e_vector
    t1 = np.cross(center, ax)  # a fixed tangent frame at the centre, projected along the loop
    t2 = np.cross(center, t1)
    ang = 2 * np.arctan2(e @ t2, e @ t1)
    return np.sum(np.angle(np.exp(1j * np.diff(np.append(ang, ang[0]))))) / (4 * np.pi)


def test_berry_singularities_have_index_one_half_like_the_rayleigh_sun_has_one():
    zs, as_, sep = np.deg2rad(45.0), 0.0, np.deg2rad(15.0)
    s = direction_ned(zs, as_)
    ray_index = _winding(RayleighSky(), s, s)
    assert ray_index == pytest.approx(round(ray_index)) and abs(ray_index) == 1
    for p in direction_ned(np.array([zs - sep, zs + sep]), np.array([as_, as_])):
        assert _winding(BerrySky(15.0), p, s) == pytest.approx(ray_index / 2, abs=1e-6)


def test_clouds_cover_the_requested_fraction_and_depolarize():
    base = RayleighSky()
    sky = CloudySky(base, cover=0.3, seed=3)
    d = -np.abs(rng.normal(size=(20000, 3)))  # random upper-hemisphere directions (z <= 0)
    d[:, :2] *= rng.choice([-1, 1], size=(20000, 2))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    tau = sky.cloud_opacity(d)
    frac = (tau > 0.5).mean()
    assert abs(frac - 0.3) < 4 * np.sqrt(0.3 * 0.7 / len(d)) + 0.01
    s = direction_ned(0.7, 1.0)
    clear, cloudy = base.evaluate(d, s), sky.evaluate(d, s)
    inside = tau == 1.0
    assert np.all(cloudy.dop[inside] <= 0.1 * clear.dop[inside] + 1e-12)
    assert np.all(cloudy.intensity[inside] == pytest.approx(2.0))
    outside = tau == 0
    assert np.allclose(cloudy.dop[outside], clear.dop[outside])
    turned = 1 - axial_parallel(cloudy.e_vector[inside], clear.e_vector[inside])
    assert turned.max() > 1e-3


def test_clouds_from_a_given_mask_and_no_cover():
    base = RayleighSky()
    s = direction_ned(0.7, 1.0)
    half = CloudySky(base, opacity=lambda d: (d[:, 0] > 0).astype(float))
    r, c = base.evaluate(DIRS, s), half.evaluate(DIRS, s)
    north = DIRS[:, 0] > 0
    assert np.allclose(c.dop[~north], r.dop[~north]) and np.all(c.dop[north] <= r.dop[north] * 0.1 + 1e-12)
    none = CloudySky(base, cover=0.0).evaluate(DIRS, s)
    assert np.allclose(none.dop, r.dop) and np.allclose(none.intensity, r.intensity)
    with pytest.raises(PolnavError, match="cover"):
        CloudySky(base, cover=1.5)


def test_cie_clear_luminance_brightens_toward_sun_and_horizon():
    s = direction_ned(np.deg2rad(50), 0.0)
    zen = np.array([[0, 0, -1.0]])
    assert relative_luminance("cie_clear", zen, s)[0] == pytest.approx(1.0)
    near_sun = direction_ned(np.deg2rad(45), 0.0)[None]
    away_high = direction_ned(np.deg2rad(30), np.pi)[None]
    away_low = direction_ned(np.deg2rad(85), np.pi)[None]
    L = lambda d: relative_luminance("cie_clear", d, s)[0]
    assert L(near_sun) > 3 * L(zen)
    assert L(away_low) > L(away_high)
    assert np.all(relative_luminance("uniform", DIRS, s) == 1)
    with pytest.raises(PolnavError, match="luminance"):
        RayleighSky(luminance="bright")


def test_ground_below_the_horizon_is_dim_and_weakly_polarized():
    s = direction_ned(0.5, 0.0)
    d = np.array([[0, 0, -1.0], [0.6, 0, 0.8], [0, 0, 1.0]])
    r = sky_and_ground(RayleighSky(), Ground(radiance=0.2, dop=0.03), d, s)
    assert r.dop[1:] == pytest.approx([0.03, 0.03]) and r.intensity[1:] == pytest.approx([0.2, 0.2])
    assert abs(r.e_vector[1] @ d[1]) < 1e-12 and abs(r.e_vector[1][2]) < 1e-12


def test_bad_sky_input_is_a_clear_error():
    with pytest.raises(PolnavError, match="shape"):
        RayleighSky().evaluate(np.zeros((3, 2)), [0, 0, -1.0])
    with pytest.raises(PolnavError, match="sun vector"):
        RayleighSky().evaluate(DIRS, [0, 0, 0.0])
    with pytest.raises(PolnavError, match="dop_max"):
        RayleighSky(dop_max=1.2)


def test_sky_darkens_below_the_horizon_by_the_twilight_factor():
    from polnav.sky.luminance import twilight_factor

    assert twilight_factor(0.3) == 1.0
    assert twilight_factor(np.deg2rad(-6.0)) == pytest.approx(10 ** (-6 / 2.5))
    zen = np.array([[0, 0, -1.0]])
    for model in ("uniform", "cie_clear"):
        day = relative_luminance(model, zen, direction_ned(np.deg2rad(80), 0.0))[0]
        night = relative_luminance(model, zen, direction_ned(np.deg2rad(108), 0.0))[0]
        assert day == pytest.approx(1.0) and night == pytest.approx(10 ** (-18 / 2.5))


def random_views(n, sun_ned, R_nf, dtype=np.float64, near_sun=0, seed=3):
    """``n`` random views in a frame F and ``near_sun`` more within about 0.1 deg of the sun,
    each with a random frame."""
    g = np.random.default_rng(seed)
    s_f = R_nf.T @ sun_ned
    d = unit(np.vstack([g.standard_normal((n, 3)), s_f + 1e-3 * g.standard_normal((near_sun, 3))]))
    x = unit(np.cross(d, g.standard_normal(d.shape)))
    return ViewFrames(*(v.astype(dtype) for v in (d, x, np.cross(d, x))), R_nf)


@pytest.mark.parametrize("sky", [RayleighSky(), RayleighSky(dop_max=0.6, luminance="uniform"), Ground()],
                         ids=["rayleigh", "rayleigh-uniform", "ground"])
def test_closed_form_frame_stokes_equal_the_e_vector_route(sky):
    """Rayleigh's and the ground's frame_stokes (components of the sun or the down axis in each
    view's frame) give the Stokes of their E-vector, DoP and intensity in that frame; in float32
    to 1e-6 of the intensity, next to the sun too."""
    s = direction_ned(0.7, 2.0)
    R = euler_zyx_to_matrix(0.3, -0.2, 1.0)
    views = random_views(20000, s, R, near_sun=2000)
    ref = SkyModel.frame_stokes(sky, views, s)
    assert np.abs(sky.frame_stokes(views, s) - ref).max() < 1e-12 * ref[0].max()
    views32 = random_views(20000, s, R, np.float32, near_sun=2000)
    got = sky.frame_stokes(views32, s)
    assert got.dtype == np.float32
    assert np.abs(got - ref).max() < 1e-6 * ref[0].max()


def test_frame_stokes_are_the_radiance_stokes_with_the_ground_below_the_horizon():
    """(Not next to the sun, where Berry's orientation is ill-conditioned: rounding of 1e-16 in
    the directions there moves its Stokes by 1e-9.)"""
    s = direction_ned(0.9, 0.4)
    R = euler_zyx_to_matrix(0.2, 0.5, -1.0)
    views = random_views(5000, s, R)
    d_ned, x_ned = views.to_ned(views.d), views.to_ned(views.x)
    for sky in (RayleighSky(), BerrySky(), CloudySky(RayleighSky(), cover=0.5), UnpolarizedSky(2.0)):
        for ground in (Ground(), None):
            ref = sky_and_ground(sky, ground, d_ned, s).stokes(d_ned, x_ned)
            got = sky_and_ground_stokes(sky, ground, views, s)
            assert np.abs(got.T - ref).max() < 1e-12 * np.abs(ref).max()


def test_the_chord_angle_is_accurate_next_to_the_sun_in_float32():
    """To the float32 rounding of the directions, from the sun to 90 deg from it (past that the
    CIE indicatrix is flat and arccos is as good)."""
    s = direction_ned(0.7, 2.0)
    g = np.geomspace(1e-5, np.pi / 2, 500)
    perp = unit(np.cross(s, [0.0, 0.0, 1.0]))
    d = np.cos(g)[:, None] * s + np.sin(g)[:, None] * perp
    chord2 = np.sum((d.astype(np.float32) - s.astype(np.float32)) ** 2, axis=-1)
    assert np.abs(chord_angle(chord2) - g).max() < 3e-7
