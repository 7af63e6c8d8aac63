"""The four thesis mirrors (polnav.optics.mirrors): profiles against their own derivatives, the
law of reflection from the profile alone, the uniform mirror's linear map, and the parameter
checks."""

from __future__ import annotations

import numpy as np
import pytest

from polnav.optics.mirror_spec import MirrorSpec
from polnav.errors import PolnavError
from polnav.optics.mirrors import (
    HyperbolicMirror,
    ParabolicMirror,
    SphericalMirror,
    UniformMirror,
    mirror_from_spec,
)

MIRRORS = {
    "uniform": UniformMirror(np.deg2rad(50.0), 0.02),
    "spherical": SphericalMirror(0.02),
    "spherical-cap": SphericalMirror(0.025, rim_m=0.02),
    "parabolic": ParabolicMirror(0.015, 0.02),
    "hyperbolic": HyperbolicMirror(1.3, 0.012, 0.02),
}


def numeric_slope(m, r, h=1e-7):
    """Central differences of the profile (one-sided at the ends)."""
    lo = np.clip(r - h, 0.0, m.rim_radius_m)
    hi = np.clip(r + h, 0.0, m.rim_radius_m)
    return (m.profile(hi) - m.profile(lo)) / (hi - lo)


@pytest.mark.parametrize("name", MIRRORS)
def test_profile_slope_and_normal_match_numerical_derivatives(name):
    m = MIRRORS[name]
    R = m.rim_radius_m
    r = np.linspace(1e-5 * R, 0.97 * R, 300)  # the hemisphere's slope diverges at its rim
    assert m.profile(R) == pytest.approx(0.0, abs=1e-15)
    f = m.profile(r)
    assert np.all(np.diff(f) < 0) and f[0] > 0  # dome up, decreasing
    num = numeric_slope(m, r)
    np.testing.assert_allclose(m.slope(r), num, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(m.normal_zenith(r), -np.arctan(num), atol=1e-6)
    assert m.normal_zenith(0.0) == 0.0
    assert np.all(np.diff(m.normal_zenith(r)) > 0)
    assert m.max_sky_zenith_rad == pytest.approx(2 * m.normal_zenith(R))


@pytest.mark.parametrize("name", MIRRORS)
def test_radius_of_normal_zenith_inverts_normal_zenith(name):
    m = MIRRORS[name]
    R = m.rim_radius_m
    r = np.linspace(0.0, R, 501)
    back = m.radius_of_normal_zenith(m.normal_zenith(r))
    np.testing.assert_allclose(back, r, atol=1e-9 * R if name != "spherical" else 2e-6 * R)
    t = np.linspace(0.0, m.max_normal_zenith_rad, 200)
    np.testing.assert_allclose(m.normal_zenith(m.radius_of_normal_zenith(t)), t, atol=1e-12)
    outside = m.radius_of_normal_zenith([-0.1, m.max_normal_zenith_rad + 1e-6, np.nan])
    assert np.all(np.isnan(outside))
    assert np.all(np.isnan(m.profile([-1e-9, R * 1.0001, np.nan])))
    assert np.all(np.isnan(m.normal_zenith([R * 1.01])))


@pytest.mark.parametrize("name", MIRRORS)
def test_reflected_direction_obeys_the_law_of_reflection_everywhere(name):
    """The normal is built from the numerical derivative of the profile alone (the surface is
    ``z = -f(r)`` in the mirror frame, z down the axis), the vertical viewing ray reflected about it
    by hand; the module's sky direction must be that ray, coplanar with the viewing ray and the
    normal, at equal angles."""
    m = MIRRORS[name]
    R = m.rim_radius_m
    rng = np.random.default_rng(3)
    rr = R * np.sqrt(rng.uniform(0.0, 0.95**2, 400))
    psi = rng.uniform(-np.pi, np.pi, 400)
    x, y = rr * np.cos(psi), rr * np.sin(psi)
    fp = numeric_slope(m, rr)
    grad = np.stack([fp * np.cos(psi), fp * np.sin(psi), np.ones_like(rr)], -1)  # of z + f(r)
    n = -grad / np.linalg.norm(grad, axis=-1, keepdims=True)  # outward: toward -z, the camera
    view = np.array([0.0, 0.0, 1.0])
    d_ref = view - 2 * (n @ view)[:, None] * n
    d = m.sky_directions(x, y)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(d, d_ref, atol=2e-6)
    np.testing.assert_allclose(m.normals(x, y), n, atol=2e-6)
    # angle of incidence = angle of reflection, and coplanarity
    cos_in = -(n @ view)
    cos_out = np.sum(d * n, -1)
    np.testing.assert_allclose(cos_in, cos_out, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(np.stack([np.broadcast_to(view, d.shape), m.normals(x, y), d], 1)),
                               0.0, atol=1e-12)
    # incidence angle = normal zenith; the sky direction is 2 theta from the upward axis
    np.testing.assert_allclose(np.arccos(np.clip(cos_in, -1, 1)), m.normal_zenith(rr), atol=3e-6)
    np.testing.assert_allclose(np.arccos(np.clip(-d[:, 2], -1, 1)), m.sky_zenith(rr), atol=1e-7)


def test_uniform_mirror_maps_radius_linearly_to_sky_zenith_angle():
    tmax = np.deg2rad(47.0)
    m = UniformMirror(tmax, 0.015)
    r = np.linspace(0, 0.015, 31)
    d = m.sky_directions(r, np.zeros_like(r))
    sky = np.arccos(-d[:, 2])  # from the upward axis, independent of sky_zenith()
    np.testing.assert_allclose(sky, 2 * tmax * r / 0.015, atol=1e-12)
    assert np.allclose(np.diff(sky), np.diff(sky)[0])
    assert m.max_sky_zenith_rad == pytest.approx(2 * tmax)
    # f = ln(cos k r) / k + const, f(R) = 0
    k = tmax / 0.015
    np.testing.assert_allclose(m.profile(r), (np.log(np.cos(k * r)) - np.log(np.cos(tmax))) / k, atol=1e-15)


def test_shapes_are_what_their_names_say():
    r = np.linspace(0, 0.02, 50)
    # a hemisphere: every surface point at distance R from the centre of its rim
    np.testing.assert_allclose(np.hypot(r, SphericalMirror(0.02).profile(r)), 0.02, atol=1e-15)
    cap = SphericalMirror(0.025, rim_m=0.02)
    np.testing.assert_allclose(np.hypot(r, cap.profile(r) + np.sqrt(0.025**2 - 0.02**2)), 0.025, atol=1e-15)
    assert cap.max_normal_zenith_rad == pytest.approx(np.arcsin(0.02 / 0.025))
    assert SphericalMirror(0.02).max_sky_zenith_rad == pytest.approx(np.pi)
    # parabola of apex height h
    p = ParabolicMirror(0.01, 0.02)
    np.testing.assert_allclose(p.profile(r), 0.01 * (1 - (r / 0.02) ** 2), atol=1e-15)
    # hyperbola of eccentricity e: Z^2/a^2 - r^2/b^2 = 1, b^2 = a^2 (e^2 - 1), Z from its centre
    e, h, R = 1.3, 0.012, 0.02
    hm = HyperbolicMirror(e, h, R)
    a = hm.semi_major_axis_m
    assert a == pytest.approx((R**2 / (e**2 - 1) - h**2) / (2 * h))
    Z = h + a - hm.profile(r)
    np.testing.assert_allclose(Z**2 / a**2 - r**2 / (a**2 * (e**2 - 1)), 1.0, atol=1e-9)
    assert hm.profile(0.0) == pytest.approx(h) and hm.profile(R) == pytest.approx(0.0, abs=1e-15)


def test_hyperbolic_constraint_and_bad_parameters_are_rejected():
    with pytest.raises(PolnavError, match=r"R\^2 > h\^2 \(e\^2 - 1\)"):
        HyperbolicMirror(2.0, 0.012, 0.02)  # R^2 = 4e-4 <= h^2 (e^2 - 1) = 4.32e-4
    with pytest.raises(PolnavError, match="eccentricity e must be > 1"):
        HyperbolicMirror(1.0, 0.01, 0.02)
    with pytest.raises(PolnavError, match="tmax_rad"):
        UniformMirror(np.pi / 2, 0.02)
    with pytest.raises(PolnavError, match="tmax_rad"):
        UniformMirror(0.0, 0.02)
    with pytest.raises(PolnavError, match="R_m"):
        SphericalMirror(-0.02)
    with pytest.raises(PolnavError, match="rim_m"):
        SphericalMirror(0.02, rim_m=0.03)
    with pytest.raises(PolnavError, match="h_m"):
        ParabolicMirror(0.0, 0.02)
    with pytest.raises(PolnavError, match="finite"):
        ParabolicMirror(0.01, np.inf)
    with pytest.raises(PolnavError, match="number"):
        ParabolicMirror("0.01", 0.02)


def test_mirror_from_spec_builds_each_shape_and_checks_its_parameters():
    specs = [
        MirrorSpec("spherical", R_m=0.02),
        MirrorSpec("spherical", R_m=0.025, rim_m=0.02),
        MirrorSpec("uniform", R_m=0.02, tmax_deg=50.0),
        MirrorSpec("parabolic", R_m=0.02, h_m=0.015),
        MirrorSpec("hyperbolic", R_m=0.02, h_m=0.012, e=1.3),
    ]
    kinds = [SphericalMirror, SphericalMirror, UniformMirror, ParabolicMirror, HyperbolicMirror]
    for spec, kind in zip(specs, kinds):
        m = mirror_from_spec(spec)
        assert type(m) is kind and m.to_spec() == spec
    assert mirror_from_spec(specs[2]).tmax_rad == pytest.approx(np.deg2rad(50.0))
    with pytest.raises(PolnavError, match="needs the parameter h_m"):
        mirror_from_spec(MirrorSpec("parabolic", R_m=0.02))
    with pytest.raises(PolnavError, match="e is not a parameter of a parabolic mirror"):
        mirror_from_spec(MirrorSpec("parabolic", R_m=0.02, h_m=0.01, e=1.2))
    with pytest.raises(PolnavError, match="shape must be one of"):
        mirror_from_spec(MirrorSpec("conical", R_m=0.02))
    with pytest.raises(PolnavError, match="R\\^2 > h\\^2"):
        mirror_from_spec(MirrorSpec("hyperbolic", R_m=0.02, h_m=0.02, e=1.5))
