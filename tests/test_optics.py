"""Fresnel reflection with a complex index, the mirror's Mueller calculus and its inversion
(polnav.optics; thesis ch. 4). The truths are independent of the code under test: textbook
Snell-angle Fresnel formulas, Maxwell boundary conditions, Jones calculus on 3D field vectors,
published reflectances, and Monte Carlo noise."""

import numpy as np
import pytest

from polnav.errors import PolnavError
from polnav.optics.fresnel import (
    ALUMINIUM_INDEX,
    brewster_angle,
    fresnel_coefficients,
    fresnel_reflectance,
    principal_angle,
)
from polnav.optics.mueller import (
    MAX_INCIDENCE_RAD,
    MIN_ABS_COS_DELTA,
    incident_from_reflected,
    linear_transfer,
    linear_transfer_inverse,
    partial_polarizer,
    reflected_stokes,
    retarder,
    rotator,
    specular_reflection,
)
from polnav.optics.unpolarized import (
    incidence_from_unpolarized_dop,
    max_unpolarized_dop,
    unpolarized_reflection_dop,
)
from polnav.sky.model import SkyRadiance

AL = ALUMINIUM_INDEX


# -- independent helpers: 3D fields and Jones calculus ---------------------------------------
def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _random_perp(rng, v):
    """Random unit vectors perpendicular to the unit vectors ``v`` (M, 3)."""
    return _unit(np.cross(v, rng.normal(size=v.shape)))


def jones_to_stokes(ex, ey):
    """The module's Stokes definition, written out: S3 = 2 Im(Ex conj(Ey))."""
    x = ex * np.conj(ey)
    return np.stack([abs(ex) ** 2 + abs(ey) ** 2, abs(ex) ** 2 - abs(ey) ** 2, 2 * x.real, 2 * x.imag], -1)


def random_geometry(rng, incidence):
    """A mirror facet with random normal, random plane of incidence and random beam frames
    following y = view x x, for the incidence angles ``incidence`` (M,)."""
    m = incidence.size
    N = _unit(rng.normal(size=(m, 3)))
    u = _random_perp(rng, N)
    k_in = np.sin(incidence)[:, None] * u - np.cos(incidence)[:, None] * N
    k_out = k_in - 2 * _dot(k_in, N)[:, None] * N
    view_in, view_out = -k_in, -k_out
    x_in = _random_perp(rng, view_in)
    x_out = _random_perp(rng, view_out)
    y_in, y_out = np.cross(view_in, x_in), np.cross(view_out, x_out)
    s = _unit(np.cross(k_in, N))
    return {"N": N, "k_in": k_in, "k_out": k_out, "x_in": x_in, "y_in": y_in, "x_out": x_out,
            "y_out": y_out, "s": s, "s_in": np.arctan2(_dot(s, y_in), _dot(s, x_in)),
            "s_out": np.arctan2(_dot(s, y_out), _dot(s, x_out))}


def reflect_field_3d(g, ex, ey, r_s, r_p):
    """Reflect the incident field ``ex x_in + ey y_in`` with the Fresnel coefficients in the
    (s, p = k x s) bases of each beam; return the Jones vector in the output frame."""
    E = ex[:, None] * g["x_in"] + ey[:, None] * g["y_in"]
    s = g["s"]
    p_in, p_out = np.cross(g["k_in"], s), np.cross(g["k_out"], s)
    Er = (r_s * _dot(E, s))[:, None] * s + (r_p * _dot(E, p_in))[:, None] * p_out
    return _dot(Er, g["x_out"]), _dot(Er, g["y_out"])


def random_jones(rng, m):
    return rng.normal(size=m) + 1j * rng.normal(size=m), rng.normal(size=m) + 1j * rng.normal(size=m)


def random_index(rng, m):
    return rng.uniform(0.2, 4.0, m) + 1j * rng.uniform(0.0, 8.0, m)


def aop(S):
    return np.mod(0.5 * np.arctan2(S[..., 2], S[..., 1]), np.pi)


def dop_linear(S):
    return np.hypot(S[..., 1], S[..., 2]) / S[..., 0]


def angle_mod_pi_diff(a, b):
    return np.abs(np.mod(a - b + np.pi / 2, np.pi) - np.pi / 2)


# -- Fresnel ---------------------------------------------------------------------------------
def test_dielectric_at_brewster_angle_reflects_only_s_polarized_light():
    tb = brewster_angle(1.5)
    assert np.isclose(np.rad2deg(tb), 56.30993247, atol=1e-8)
    R_s, R_p, _ = fresnel_reflectance(1.5, tb)
    assert R_p < 1e-30 and np.isclose(R_s, 0.1479289940828402)  # ((n^2-1)/(n^2+1))^2
    assert np.isclose(unpolarized_reflection_dop(1.5, tb), 1.0, atol=1e-14)
    # unpolarized light in, in random beam frames: fully polarized out, its E-vector along s,
    # i.e. perpendicular to the plane of incidence (checked as a 3D vector)
    rng = np.random.default_rng(1)
    g = random_geometry(rng, np.full(20, tb))
    out = reflected_stokes(np.array([1.0, 0.0, 0.0]), tb, 1.5, g["s_in"], g["s_out"])
    assert np.allclose(dop_linear(out), 1.0, atol=1e-12)
    assert np.allclose(out[..., 3], 0.0, atol=1e-15)
    psi = aop(out)
    e = np.cos(psi)[:, None] * g["x_out"] + np.sin(psi)[:, None] * g["y_out"]
    plane_normal = _unit(np.cross(g["k_in"], g["N"]))
    assert np.allclose(np.abs(_dot(e, plane_normal)), 1.0, atol=1e-12)


def test_aluminium_reflectances_match_published_values():
    R_s, R_p, delta = fresnel_reflectance(AL, np.deg2rad(45.0))
    assert abs(R_s - 0.8753) < 1e-4 and abs(R_p - 0.7661) < 1e-4
    assert abs(unpolarized_reflection_dop(AL, np.deg2rad(45.0)) - 0.0665) < 1e-4
    # normal incidence: R = |(n-1)/(n+1)|^2 for both, no DoP, a half-wave retardance
    R0 = abs((AL - 1) / (AL + 1)) ** 2
    R_s, R_p, delta = fresnel_reflectance(AL, 0.0)
    assert np.isclose(R_s, R0, rtol=1e-14) and np.isclose(R_p, R0, rtol=1e-14)
    assert np.isclose(delta, np.pi, atol=1e-12)
    assert abs(unpolarized_reflection_dop(AL, 0.0)) < 1e-15
    r_s, r_p = fresnel_coefficients(AL, 0.0)
    assert np.isclose(r_p, -r_s, rtol=1e-14)  # Born & Wolf: r_p(0) = -r_s(0)
    out = reflected_stokes(np.array([2.0, 0.6, -0.8, 0.0]), 0.0, AL, 0.3, -0.3)
    assert np.isclose(dop_linear(out), 0.5, rtol=1e-13)  # DoP unchanged at normal incidence
    assert np.allclose(specular_reflection(AL, 0.0), R0 * np.diag([1.0, 1.0, -1.0, -1.0]), atol=1e-15)


@pytest.mark.parametrize("n", [1.2, 1.5, 2.4, 4.0])
def test_dielectric_matches_snell_fresnel_formulas_and_conserves_energy(n):
    i = np.deg2rad(np.linspace(0.5, 89.5, 179))
    t = np.arcsin(np.sin(i) / n)  # Snell
    # Born & Wolf's Fresnel formulas in terms of the refraction angle (independent of w)
    r_s_ref = -np.sin(i - t) / np.sin(i + t)
    r_p_ref = np.tan(i - t) / np.tan(i + t)
    t_s = 2 * np.sin(t) * np.cos(i) / np.sin(i + t)
    t_p = 2 * np.sin(t) * np.cos(i) / (np.sin(i + t) * np.cos(i - t))
    T_s = n * np.cos(t) / np.cos(i) * t_s**2
    T_p = n * np.cos(t) / np.cos(i) * t_p**2
    r_s, r_p = fresnel_coefficients(n, i)
    assert np.allclose(r_s, r_s_ref, atol=1e-13) and np.allclose(r_p, r_p_ref, atol=1e-13)
    R_s, R_p, delta = fresnel_reflectance(n, i)
    assert np.allclose(R_s + T_s, 1.0, atol=1e-13) and np.allclose(R_p + T_p, 1.0, atol=1e-13)
    below = i < brewster_angle(n) - 1e-6
    above = i > brewster_angle(n) + 1e-6
    assert np.allclose(delta[below], np.pi, atol=1e-12)
    assert np.allclose(delta[above], 0.0, atol=1e-12)


def test_absorbing_coefficients_satisfy_maxwell_boundary_conditions():
    """Tangential E and H are continuous across the interface z = 0 (medium below), with the
    transmitted wave decaying into the medium; p = k x s on each beam."""
    rng = np.random.default_rng(2)
    n = np.concatenate([[AL], random_index(rng, 30)])
    inc = rng.uniform(0.0, np.pi / 2 - 1e-3, n.size)
    r_s, r_p = fresnel_coefficients(n, inc)
    si, ci = np.sin(inc), np.cos(inc)
    z0 = np.zeros_like(si)
    k_in = np.stack([si, z0, -ci], -1)
    k_out = np.stack([si, z0, ci], -1)
    kz_t = -np.sqrt(n**2 - si**2 + 0j)
    kz_t = np.where(kz_t.imag > 0, -kz_t, kz_t)  # decay toward z -> -inf: Im(k_z) <= 0
    k_t = np.stack([si + 0j, z0 + 0j, kz_t], -1)
    s = np.tile([0.0, 1.0, 0.0], (n.size, 1))
    p_in, p_out = np.cross(k_in, s), np.cross(k_out, s)
    for a_s, a_p in [(1.0, 0.0), (0.0, 1.0), (0.6, 0.8j)]:
        E_in = a_s * s + a_p * p_in
        E_out = (r_s * a_s)[:, None] * s + (r_p * a_p)[:, None] * p_out
        Et = (E_in + E_out).astype(complex)
        Et[:, 2] = -(k_t[:, 0] * Et[:, 0] + k_t[:, 1] * Et[:, 1]) / k_t[:, 2]  # k_t . E_t = 0
        H_air = np.cross(k_in, E_in) + np.cross(k_out, E_out)
        H_med = np.cross(k_t, Et)
        assert np.allclose(H_air[:, :2], H_med[:, :2], atol=1e-12)
    R_s, R_p, _ = fresnel_reflectance(n, inc)
    assert np.all(R_s <= 1 + 1e-15) and np.all(R_p <= 1 + 1e-15)  # the decaying branch


def test_retardance_and_principal_angle_of_aluminium():
    pa = principal_angle(AL)
    assert np.isclose(np.rad2deg(pa), 79.855, atol=1e-3)
    delta = fresnel_reflectance(AL, pa)[2]
    assert abs(np.cos(delta)) < 1e-12 and np.isclose(delta, 1.5 * np.pi)
    t = np.deg2rad(np.linspace(0.0, 89.9, 900))
    d = fresnel_reflectance(AL, t)[2]
    assert np.all(np.diff(d) > 0) and np.isclose(d[0], np.pi) and d[-1] > 1.99 * np.pi  # pi -> 2 pi
    assert fresnel_reflectance(AL, np.pi / 2)[2] == 0.0  # grazing folds to 0
    assert np.isclose(principal_angle(1.5), brewster_angle(1.5), atol=1e-14)
    assert np.allclose(principal_angle([AL, 1.5]), [pa, brewster_angle(1.5)], atol=1e-14)


def test_nan_incidence_propagates():
    R_s, R_p, _ = fresnel_reflectance(AL, [0.3, np.nan])
    assert np.isfinite(R_s[0]) and np.isnan(R_s[1]) and np.isnan(R_p[1])


# -- Mueller matrices ------------------------------------------------------------------------
def test_rotator_reexpresses_linear_polarization_in_the_rotated_frame():
    psi, beta = 0.4, 1.1
    S = np.array([1.0, np.cos(2 * psi), np.sin(2 * psi), 0.0])
    out = rotator(beta) @ S
    assert np.isclose(aop(out), np.mod(psi - beta, np.pi))
    assert np.allclose(rotator(0.3) @ rotator(0.5), rotator(0.8))
    assert np.allclose(rotator(np.pi), np.eye(4), atol=1e-15)
    assert rotator(np.zeros((2, 3))).shape == (2, 3, 4, 4)


def test_stokes_frame_matches_sky_model_convention():
    """SkyRadiance.stokes(dirs, ref_x) uses ref_y = d x ref_x: the same frame as here."""
    rng = np.random.default_rng(3)
    d = _unit(rng.normal(size=(10, 3)))
    e = _random_perp(rng, d)
    ref_x = _random_perp(rng, d)
    sky = SkyRadiance(e_vector=e, dop=np.ones(10), intensity=np.ones(10))
    S_sky = sky.stokes(d, ref_x)
    ref_y = np.cross(d, ref_x)
    S_field = jones_to_stokes(_dot(e, ref_x) + 0j, _dot(e, ref_y) + 0j)
    assert np.allclose(S_sky, S_field[:, :3], atol=1e-12)


def test_s3_sign_is_positive_for_e_turning_from_y_to_x():
    """A quarter-wave retarder on +45 deg light: Jones (1, i)/sqrt 2; the physical field
    Re(E exp(-i w t)) turns from x toward y, which the module calls S3 < 0."""
    E = np.array([1.0, 1j]) / np.sqrt(2)
    wt = np.array([0.0, 0.1])
    field = (E[None, :] * np.exp(-1j * wt)[:, None]).real
    turns_x_to_y = field[0, 0] * field[1, 1] - field[0, 1] * field[1, 0] > 0
    S = retarder(np.pi / 2) @ np.array([1.0, 0.0, 1.0, 0.0])
    assert turns_x_to_y and np.allclose(S, [1.0, 0.0, 0.0, -1.0], atol=1e-15)
    assert np.allclose(jones_to_stokes(E[:1], E[1:])[0], S, atol=1e-15)


def test_specular_mueller_equals_jones_calculus():
    rng = np.random.default_rng(4)
    n = random_index(rng, 40)
    inc = rng.uniform(0.0, np.pi / 2, 40)
    M = specular_reflection(n, inc)
    r_s, r_p = fresnel_coefficients(n, inc)
    # S = A (E kron conj E) for E = (Ex, Ey); Jones in the Stokes frames (x = s, y = view x s = -p)
    A = np.array([[1, 0, 0, 1], [1, 0, 0, -1], [0, 1, 1, 0], [0, -1j, 1j, 0]])
    P = np.diag([1.0, -1.0])
    for k in range(40):
        J = P @ np.diag([r_s[k], r_p[k]]) @ P
        Mj = A @ np.kron(J, np.conj(J)) @ np.linalg.inv(A)
        assert np.allclose(Mj.imag, 0.0, atol=1e-14)
        assert np.allclose(M[k], Mj.real, atol=1e-14)
    R_s, R_p, delta = fresnel_reflectance(n, inc)
    assert np.allclose(M, partial_polarizer(R_s, R_p) @ retarder(delta), atol=1e-14)


def test_specular_mueller_is_physical_and_non_depolarizing():
    rng = np.random.default_rng(5)
    m = 500
    n = random_index(rng, m)
    inc = rng.uniform(0.0, np.pi / 2, m)
    v = _unit(rng.normal(size=(m, 3)))
    S_full = np.concatenate([np.ones((m, 1)), v], -1)
    S_part = np.concatenate([np.ones((m, 1)), v * rng.uniform(0, 1, (m, 1))], -1)
    M = specular_reflection(n, inc)
    for S, exact in ((S_full, True), (S_part, False)):
        out = np.einsum("mij,mj->mi", M, S)
        p = np.linalg.norm(out[:, 1:], axis=-1) / out[:, 0]
        assert np.all(out[:, 0] > 0) and np.all(p <= 1 + 1e-12)
        if exact:
            assert np.allclose(p, 1.0, atol=1e-12)


def test_reflected_stokes_equals_3d_field_reflection():
    """The s-frame bookkeeping (rotations in, reflection, rotations out) against the field
    reflected as a 3D vector, at random facets, incidences, indices and frames."""
    rng = np.random.default_rng(6)
    m = 300
    inc = rng.uniform(0.0, np.pi / 2 - 1e-6, m)
    n = random_index(rng, m)
    g = random_geometry(rng, inc)
    ex, ey = random_jones(rng, m)
    r_s, r_p = fresnel_coefficients(n, inc)
    expected = jones_to_stokes(*reflect_field_3d(g, ex, ey, r_s, r_p))
    got = reflected_stokes(jones_to_stokes(ex, ey), inc, n, g["s_in"], g["s_out"])
    assert np.allclose(got, expected, atol=1e-12 * np.max(np.abs(expected)))
    # the same through explicit matrices
    M = rotator(-g["s_out"]) @ specular_reflection(n, inc) @ rotator(g["s_in"])
    assert np.allclose(np.einsum("mij,mj->mi", M, jones_to_stokes(ex, ey)), got, atol=1e-12)


def test_s_and_p_polarizations_keep_their_planes():
    rng = np.random.default_rng(7)
    inc = rng.uniform(0.05, 1.5, 50)
    s_in, s_out = rng.uniform(-np.pi, np.pi, (2, 50))
    for offset in (0.0, np.pi / 2):  # along s, in the plane of incidence
        a = s_in + offset
        S = np.stack([np.ones(50), np.cos(2 * a), np.sin(2 * a)], -1)
        out = reflected_stokes(S, inc, AL, s_in, s_out)
        assert np.allclose(dop_linear(out), 1.0, atol=1e-12) and np.allclose(out[:, 3], 0.0, atol=1e-14)
        assert np.all(angle_mod_pi_diff(aop(out), s_out + offset) < 1e-10)


def test_normal_incidence_on_a_perfect_conductor_keeps_the_e_vector_line():
    # incident beam going -Z, frame x = X, y = view x X = Y; reflected beam going +Z, x = X,
    # y = (-Z) x X = -Y. Any transverse axis can be s at normal incidence.
    X, Y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    y_out = -Y
    psi = np.linspace(0.0, np.pi, 7, endpoint=False) + 0.1
    S = np.stack([np.ones(7), np.cos(2 * psi), np.sin(2 * psi), np.zeros(7)], -1)
    for phi in (0.0, 0.7, np.pi / 2):
        s = np.cos(phi) * X + np.sin(phi) * Y
        s_out = np.arctan2(s @ y_out, s @ X)
        out = reflected_stokes(S, 0.0, 1.0 + 1e7j, phi, s_out)
        assert np.allclose(out[:, 0], 1.0, atol=1e-6) and np.allclose(dop_linear(out), 1.0)
        chi = aop(out)
        e_out = np.cos(chi)[:, None] * X + np.sin(chi)[:, None] * y_out
        e_in = np.cos(psi)[:, None] * X + np.sin(psi)[:, None] * Y
        assert np.allclose(np.abs(np.sum(e_in * e_out, -1)), 1.0, atol=1e-12)


# -- linear transfer and calibration ---------------------------------------------------------
def test_linear_transfer_closed_forms():
    rng = np.random.default_rng(8)
    m = 200
    inc = rng.uniform(0.0, 1.5, m)
    n = random_index(rng, m)
    s_in, s_out = rng.uniform(-np.pi, np.pi, (2, m))
    T = linear_transfer(inc, n, s_in, s_out)
    M = rotator(-s_out) @ specular_reflection(n, inc) @ rotator(s_in)
    assert np.allclose(T, M[:, :3, :3], atol=1e-14)
    Ti = linear_transfer_inverse(inc, n, s_in, s_out)
    assert np.allclose(Ti @ T, np.eye(3), atol=1e-9) and np.allclose(T @ Ti, np.eye(3), atol=1e-9)
    t = rng.normal(size=(m, 3))
    est, _, cond = incident_from_reflected(t, inc, n, s_in, s_out, min_abs_cos_delta=0.0,
                                           max_incidence_rad=np.pi / 2)
    assert np.allclose(cond, np.linalg.cond(T), rtol=1e-9)
    assert np.allclose(est, np.einsum("mij,mj->mi", Ti, t), rtol=1e-9, atol=1e-9)
    # image-shaped maps broadcast: (H, W, 3) measurements, (H, W) geometry, one index
    est, valid, cond = incident_from_reflected(t[:120].reshape(10, 12, 3), inc[:120].reshape(10, 12), AL,
                                               s_in[:120].reshape(10, 12), 0.3)
    assert est.shape == (10, 12, 3) and valid.shape == cond.shape == (10, 12) and valid.dtype == bool
    assert linear_transfer(inc[:120].reshape(10, 12), AL, 0.0, s_out[:12]).shape == (10, 12, 3, 3)


def test_calibration_recovers_incident_linear_stokes_where_valid():
    rng = np.random.default_rng(9)
    m = 2000
    inc = rng.uniform(0.0, np.pi / 2, m)
    g = random_geometry(rng, inc)
    psi, p = rng.uniform(0, np.pi, m), rng.uniform(0, 1, m)
    S0 = rng.uniform(0.5, 2.0, m)
    S = np.stack([S0, S0 * p * np.cos(2 * psi), S0 * p * np.sin(2 * psi)], -1)
    t = reflected_stokes(S, inc, AL, g["s_in"], g["s_out"])[:, :3]
    got, valid, cond = incident_from_reflected(t, inc, AL, g["s_in"], g["s_out"])
    cos_d = np.cos(fresnel_reflectance(AL, inc)[2])
    expect_valid = (np.abs(cos_d) >= MIN_ABS_COS_DELTA) & (inc <= MAX_INCIDENCE_RAD)
    assert np.array_equal(valid, expect_valid) and 0.5 * m < valid.sum() < m
    assert np.allclose(got[valid], S[valid], atol=1e-9, rtol=0)
    assert np.all(np.isnan(got[~valid]))
    assert np.all(np.isfinite(cond[inc < 1.5]))
    # non-finite input: invalid, NaN; a dielectric at Brewster's angle: singular, invalid
    t_bad = t[:3].copy()
    t_bad[0, 1] = np.nan
    got, valid, _ = incident_from_reflected(t_bad, [0.2, np.nan, 0.2], AL, [0.1, 0.1, np.inf], 0.0)
    assert not valid.any() and np.isnan(got).all()
    got, valid, cond = incident_from_reflected([1.0, 1.0, 0.0], brewster_angle(1.5), 1.5, 0.0, 0.0)
    assert not valid and np.isnan(got).all() and cond > 1e12


def test_calibration_noise_follows_the_inverse_transfer():
    """i.i.d. noise sigma on t gives the incident-Stokes error covariance sigma^2 T^-1 T^-T, and
    its largest standard deviation is sigma cond(T) / max(Rs, Rp): worse near the principal angle."""
    rng = np.random.default_rng(10)
    N, sigma = 40000, 0.01
    S = np.array([1.0, 0.3, -0.2])
    scales = []
    for inc_deg in (30.0, 78.5):
        inc = np.deg2rad(inc_deg)
        T = linear_transfer(inc, AL, 0.4, -1.0)
        Ti = np.linalg.inv(T)
        t = T @ S + sigma * rng.normal(size=(N, 3))
        est, valid, cond = incident_from_reflected(t, inc, AL, 0.4, -1.0)
        assert valid.all()
        err = est - S
        C = np.cov(err, rowvar=False)
        C_pred = sigma**2 * Ti @ Ti.T
        d = np.sqrt(np.diag(C_pred))
        tol = 5 * np.sqrt((np.outer(d**2, d**2) + C_pred**2) / N)
        assert np.all(np.abs(C - C_pred) < tol)
        assert np.all(np.abs(err.mean(0)) < 5 * d / np.sqrt(N))
        R_s, R_p, _ = fresnel_reflectance(AL, inc)
        worst = np.sqrt(np.linalg.eigvalsh(C)[-1])
        assert np.isclose(worst, sigma * cond[0] / max(R_s, R_p), rtol=0.04)
        scales.append((worst, cond[0]))
    (w_lo, c_lo), (w_hi, c_hi) = scales
    assert c_hi > 5 * c_lo and w_hi > 5 * w_lo


# -- shape from polarization: DoP of reflected unpolarized light -----------------------------
def test_unpolarized_dop_equals_reflected_stokes_and_points_along_s():
    inc = np.deg2rad([10.0, 45.0, 70.0])
    out = reflected_stokes(np.array([1.0, 0.0, 0.0]), inc, AL, 0.25, 1.0)
    assert np.allclose(dop_linear(out), unpolarized_reflection_dop(AL, inc), atol=1e-14)
    assert np.all(angle_mod_pi_diff(aop(out), 1.0) < 1e-12)


@pytest.mark.parametrize("n", [AL, 1.5, 0.3 + 3.0j, 20.0 + 50.0j])
def test_incidence_from_unpolarized_dop_inverts_the_rising_branch(n):
    t_max, d_max = max_unpolarized_dop(n)
    grid = np.linspace(0.0, np.pi / 2, 20001)
    d_grid = unpolarized_reflection_dop(n, grid)
    assert abs(grid[np.argmax(d_grid)] - t_max) < 1e-4 and d_max >= d_grid.max() - 1e-15
    t = np.linspace(0.01, t_max - 0.01, 5001)
    back = incidence_from_unpolarized_dop(unpolarized_reflection_dop(n, t), n)
    assert np.allclose(back, t, atol=1e-9, rtol=0)
    assert incidence_from_unpolarized_dop(0.0, n) == 0.0
    assert np.isclose(incidence_from_unpolarized_dop(d_max, n), t_max, atol=1e-6)
    assert np.isnan(incidence_from_unpolarized_dop([d_max + 1e-6, -0.01, np.nan], n)).all()


def test_dielectric_unpolarized_dop_peaks_at_brewster():
    t_max, d_max = max_unpolarized_dop(1.5)
    assert np.isclose(t_max, np.arctan(1.5), atol=1e-12) and np.isclose(d_max, 1.0, atol=1e-14)
    t_max, d_max = max_unpolarized_dop(AL)
    assert np.isclose(np.rad2deg(t_max), 79.8376, atol=1e-4) and np.isclose(d_max, 0.25755, atol=1e-5)


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call",
    [
        lambda: fresnel_reflectance(-1.0 + 1j, 0.2),
        lambda: fresnel_reflectance(0.0, 0.2),
        lambda: fresnel_reflectance(1.4 - 0.1j, 0.2),
        lambda: fresnel_reflectance(np.nan, 0.2),
        lambda: fresnel_reflectance("aluminium", 0.2),
        lambda: fresnel_reflectance(AL, -0.1),
        lambda: fresnel_reflectance(AL, 1.6),
        lambda: fresnel_reflectance(AL, np.inf),
        lambda: fresnel_reflectance(AL, 0.2 + 0.1j),
        lambda: fresnel_coefficients([AL, 1.5], [0.1, 0.2, 0.3]),
        lambda: brewster_angle(AL),
        lambda: brewster_angle(-1.5),
        lambda: principal_angle(-1.0),
        lambda: partial_polarizer(1.2, 0.5),
        lambda: partial_polarizer(-0.1, 0.5),
        lambda: rotator(1j),
        lambda: specular_reflection(AL, 2.0),
        lambda: reflected_stokes(np.ones((4, 2)), 0.2, AL, 0.0, 0.0),
        lambda: reflected_stokes(np.ones((4, 3)), np.zeros(3), AL, 0.0, 0.0),
        lambda: linear_transfer(0.2, AL, np.zeros(2), np.zeros(3)),
        lambda: incident_from_reflected(np.ones(4), 0.2, AL, 0.0, 0.0),
        lambda: incident_from_reflected(np.ones(3), 0.2, AL, 0.0, 0.0, min_abs_cos_delta=1.5),
        lambda: incident_from_reflected(np.ones(3), 0.2, AL, 0.0, 0.0, max_incidence_rad=2.0),
        lambda: incident_from_reflected(np.ones(3), -0.5, AL, 0.0, 0.0),
        lambda: incidence_from_unpolarized_dop(0.1, [AL, AL]),
        lambda: incidence_from_unpolarized_dop(0.1, 1.0),
        lambda: max_unpolarized_dop(1.4 - 1j),
    ],
)
def test_bad_input_raises_polnav_error(call):
    with pytest.raises(PolnavError):
        call()
