"""Heading from the sun vector: exact without noise, sigma against Monte Carlo, no fix when
there is no heading to have."""

import numpy as np
import pytest

from polnav.compass.heading import heading_from_sun
from polnav.errors import PolnavError
from polnav.geometry import direction_ned, euler_zyx_to_matrix

rng = np.random.default_rng(5)
EXACT = np.zeros((2, 2))  # the tilt known exactly
NO_SUN_NOISE = np.zeros((3, 3))


def tangent_cov(s, sigma):
    """Isotropic covariance sigma^2 in the plane perpendicular to unit s (rank 2)."""
    return sigma**2 * (np.eye(3) - np.outer(s, s))


def test_noise_free_heading_is_exact_over_random_attitudes():
    for _ in range(500):
        r, p = rng.uniform(-0.6, 0.6, 2)
        y = rng.uniform(0, 2 * np.pi)
        s_n = direction_ned(rng.uniform(np.deg2rad(5), np.deg2rad(88)), rng.uniform(0, 2 * np.pi))
        s_b = euler_zyx_to_matrix(r, p, y).T @ s_n
        fix = heading_from_sun(s_b, s_n, r, p, NO_SUN_NOISE, EXACT)
        assert fix.valid
        assert abs(np.angle(np.exp(1j * (fix.heading_rad - y)))) < 1e-9


@pytest.mark.parametrize("elev_deg", [10.0, 45.0, 80.0])
def test_sigma_matches_monte_carlo_and_grows_toward_the_zenith(elev_deg):
    r, p, y = 0.2, -0.1, 1.0
    s_n = direction_ned(np.deg2rad(90 - elev_deg), 2.0)
    R = euler_zyx_to_matrix(r, p, y)
    s_b = R.T @ s_n
    sig = np.deg2rad(0.2)
    C = tangent_cov(s_b, sig)
    fix = heading_from_sun(s_b, s_n, r, p, cov_body=C, roll_pitch_cov=EXACT)
    n = 4000
    noisy = s_b + rng.multivariate_normal(np.zeros(3), C, size=n)
    yaw = np.array([heading_from_sun(x, s_n, r, p, NO_SUN_NOISE, EXACT).heading_rad for x in noisy])
    err = np.angle(np.exp(1j * (yaw - y)))
    # the sample std agrees with the first-order sigma within its sampling error (5 sigma)
    assert err.std() == pytest.approx(fix.sigma_rad, rel=5 / np.sqrt(2 * n) + 0.01)
    # horizontal sun: sigma = sun sigma; generally sigma = sun sigma / cos(elevation)
    assert fix.sigma_rad == pytest.approx(sig / np.cos(np.deg2rad(elev_deg)), rel=0.05)


@pytest.mark.parametrize("elev_deg", [15.0, 50.0])
def test_the_tilt_uncertainty_is_in_the_sigma_and_matches_monte_carlo(elev_deg):
    """A heading levelled by an uncertain roll/pitch: its sigma is what the tilt's errors do."""
    s_n = direction_ned(np.deg2rad(90 - elev_deg), 1.0)
    r, p, y = 0.3, -0.2, 0.7
    s_b = euler_zyx_to_matrix(r, p, y).T @ s_n
    C_rp = np.array([[4e-4, 1e-4], [1e-4, 2.5e-4]])  # about 1 deg, correlated
    fix = heading_from_sun(s_b, s_n, r, p, NO_SUN_NOISE, C_rp)
    n = 4000
    rp = rng.multivariate_normal([r, p], C_rp, size=n)
    yaw = np.array([heading_from_sun(s_b, s_n, a, b, NO_SUN_NOISE, EXACT).heading_rad for a, b in rp])
    err = np.angle(np.exp(1j * (yaw - y)))
    assert err.std() == pytest.approx(fix.sigma_rad, rel=5 / np.sqrt(2 * n) + 0.02)
    both = heading_from_sun(s_b, s_n, r, p, tangent_cov(s_b, 0.003), C_rp)
    assert both.sigma_rad**2 == pytest.approx(fix.sigma_rad**2 + heading_from_sun(
        s_b, s_n, r, p, tangent_cov(s_b, 0.003), EXACT).sigma_rad**2, rel=1e-9)


def test_no_heading_at_night_or_with_the_sun_at_the_zenith():
    night = heading_from_sun([0.5, 0, 0.8], direction_ned(np.deg2rad(100), 0.0), 0.0, 0.0, NO_SUN_NOISE, EXACT)
    assert not night.valid and "night" in night.reason
    zen = heading_from_sun([0, 0, -1.0], [0, 0, -1.0], 0.0, 0.0, NO_SUN_NOISE, EXACT)
    assert not zen.valid and "zenith" in zen.reason


@pytest.mark.parametrize("args, match", [
    (([0, 0, 0], [0, 0, -1.0], 0.0, 0.0, NO_SUN_NOISE, EXACT), "sun_body"),
    (([1.0, 0, -1], [1.0, 0, -1], 0.0, 0.0, np.eye(2), EXACT), "cov_body"),
    (([1.0, 0, -1], [1.0, 0, -1], 0.0, 0.0, NO_SUN_NOISE, np.eye(3)), "roll_pitch_cov"),
    (([1.0, 0, -1], [1.0, 0, -1], 0.0, 0.0, NO_SUN_NOISE, -np.eye(2)), "semi-definite"),
    (([1.0, 0, -1], [1.0, 0, -1], float("nan"), 0.0, NO_SUN_NOISE, EXACT), "roll"),
    (([1.0, 0, -1], [1.0, 0, -1], 0.0, 1.7, NO_SUN_NOISE, EXACT), "pitch"),
    (([1.0, 0, -1], [1.0, 0, -1], 4.0, 0.0, NO_SUN_NOISE, EXACT), "roll"),
])
def test_bad_inputs_are_refused_with_the_reason(args, match):
    with pytest.raises(PolnavError, match=match):
        heading_from_sun(*args)


def test_a_heading_needs_the_tilt_uncertainty():
    """No default tilt: leaving out the roll/pitch covariance is an error, not an assumption."""
    with pytest.raises(TypeError):
        heading_from_sun([1.0, 0, -1], [1.0, 0, -1], 0.0, 0.0, NO_SUN_NOISE)
