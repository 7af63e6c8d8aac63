"""Sensor model (quantization, shot and read noise, saturation) and the thesis' image noise.

Statistical tolerances are derived from the sample sizes (standard errors), never tuned: a
check fails at a z-score of 5, which a correct implementation hits with probability ~6e-7.
"""

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.sensor import (
    GAUSSIAN_SHOT_THRESHOLD_E,
    SensorModel,
    SensorSpec,
    thesis_gaussian_noise,
    thesis_speckle_noise,
)
from polnav.camera.spec import PinholeSpec
from polnav.errors import PolnavError

Z = 5.0


def _var_and_se(x):
    """Sample variance and its standard error from the sample's own 4th central moment."""
    d = x - x.mean()
    var = np.mean(d**2)
    return var, np.sqrt((np.mean(d**4) - var**2) / x.size)


# -- construction ---------------------------------------------------------------------------
def test_defaults_and_from_spec():
    s = SensorModel()
    assert (s.bit_depth, s.black_level, s.full_well_e, s.read_noise_e) == (8, 0, 10500.0, 2.5)
    assert s.max_dn == 255 and s.dtype == np.uint8
    assert s.gain_dn_per_e == pytest.approx(255 / 10500)
    t = SensorModel.from_spec(SensorSpec(full_well_e=20000.0, read_noise_e=3.0, extinction_ratio=150.0), 12, 64)
    got = (t.bit_depth, t.black_level, t.full_well_e, t.read_noise_e, t.extinction_ratio)
    assert got == (12, 64, 20000.0, 3.0, 150.0)
    assert t.dtype == np.uint16 and t.gain_dn_per_e == pytest.approx((4095 - 64) / 20000)
    cam = Camera(PinholeSpec(4, 4, [[2.0, 0, 1.5], [0, 2.0, 1.5], [0, 0, 1]], np.zeros(5), bit_depth=10, black_level=16))
    assert cam.sensor == SensorModel.from_spec(SensorSpec(), 10, 16)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"bit_depth": 0}, "bit_depth"),
        ({"bit_depth": 17}, "bit_depth"),
        ({"bit_depth": 8.0}, "bit_depth"),
        ({"black_level": 255}, "black_level"),
        ({"black_level": -1}, "black_level"),
        ({"full_well_e": 0.0}, "full_well_e"),
        ({"read_noise_e": -1.0}, "read_noise_e"),
        ({"extinction_ratio": 1.0}, "extinction_ratio"),
    ],
)
def test_bad_parameters_rejected(kwargs, match):
    with pytest.raises(PolnavError, match=match):
        SensorModel(**kwargs)


# -- quantization, saturation ---------------------------------------------------------------
def test_quantization_only_is_deterministic_and_exact():
    s = SensorModel(bit_depth=12, black_level=100, full_well_e=8000.0)
    rad = np.random.default_rng(0).uniform(0, 1, (20, 30))
    a = s.expose(rad, 8000.0, noise="none")
    b = s.expose(rad, 8000.0, noise="none", rng=123)
    assert a.dtype == np.uint16 and a.shape == rad.shape
    np.testing.assert_array_equal(a, b)
    expected = np.clip(np.rint(rad * 8000.0 * (4095 - 100) / 8000.0 + 100), 0, 4095)
    np.testing.assert_array_equal(a, expected)
    np.testing.assert_allclose(s.to_signal(a), expected - 100)
    assert s.to_signal(a).dtype == np.float64
    # zero light reads the black level; the full well reads the top code
    assert s.expose(np.zeros(1), 1.0, noise="none")[0] == 100
    assert s.expose(np.ones(1), 8000.0, noise="none")[0] == 4095


def test_saturation_clips_and_is_flagged():
    s = SensorModel(bit_depth=8)
    rad = np.array([0.5, 0.9, 1.2, 1.5, 40.0])  # in full wells (noise ~1 %: 0.9 stays below, 1.2 above)
    raw = s.expose(rad, s.full_well_e, noise="sensor", rng=1)
    assert raw.dtype == np.uint8
    assert np.all(raw[2:] == 255)
    np.testing.assert_array_equal(s.saturated(raw), raw == 255)
    assert not s.saturated(raw)[0]
    assert np.all(s.saturated(raw)[3:])


def test_seeded_noise_is_reproducible():
    s = SensorModel()
    rad = np.full((8, 8), 0.3)
    np.testing.assert_array_equal(s.expose(rad, 10500.0, rng=5), s.expose(rad, 10500.0, rng=5))
    assert not np.array_equal(s.expose(rad, 10500.0, rng=5), s.expose(rad, 10500.0, rng=6))


def test_expose_rejects_bad_input():
    s = SensorModel()
    with pytest.raises(PolnavError, match="radiance"):
        s.expose(np.array([-0.1]), 1.0)
    with pytest.raises(PolnavError, match="radiance"):
        s.expose(np.array([np.nan]), 1.0)
    with pytest.raises(PolnavError, match="exposure"):
        s.expose(np.ones(2), 0.0)
    with pytest.raises(PolnavError, match="noise"):
        s.expose(np.ones(2), 1.0, noise="poisson")


# -- shot and read noise --------------------------------------------------------------------
@pytest.mark.parametrize("mean_e", [37.0, 900.0, 2.0 * GAUSSIAN_SHOT_THRESHOLD_E])  # Poisson and Gaussian paths
def test_shot_noise_variance_equals_mean_in_electrons(mean_e):
    # 16 bits with gain 1 DN/e-, no read noise, no black: DN = electron count exactly
    s = SensorModel(bit_depth=16, full_well_e=65535.0, read_noise_e=0.0)
    assert s.gain_dn_per_e == 1.0
    n = 200_000
    e = s.to_signal(s.expose(np.full(n, mean_e), 1.0, rng=11))
    assert abs(e.mean() - mean_e) < Z * np.sqrt(mean_e / n)
    var, se = _var_and_se(e)
    # the Gaussian path rounds to whole electrons: + 1/12 of uniform quantization
    expected = mean_e + (1 / 12 if mean_e > GAUSSIAN_SHOT_THRESHOLD_E else 0.0)
    assert abs(var - expected) < Z * se, (var, expected, se)


def test_read_noise_adds_in_quadrature_and_dn_noise_sigma_predicts_it():
    s = SensorModel(bit_depth=12, black_level=64, full_well_e=10500.0, read_noise_e=6.0)
    n = 200_000
    for mean_e in (0.0, 40.0, 5000.0):
        raw = s.expose(np.full(n, mean_e), 1.0, rng=12)
        sig = s.to_signal(raw)
        var, se = _var_and_se(sig)
        predicted = s.dn_noise_sigma(mean_e * s.gain_dn_per_e) ** 2
        assert abs(var - predicted) < Z * se, (mean_e, var, predicted, se)
        assert abs(sig.mean() - mean_e * s.gain_dn_per_e) < Z * np.sqrt(var / n)


def test_dn_noise_sigma_formula():
    s = SensorModel(bit_depth=8, full_well_e=10500.0, read_noise_e=2.5)
    g = 255 / 10500
    assert s.dn_noise_sigma(100.0) == pytest.approx(np.sqrt(g * 100 + (g * 2.5) ** 2 + 1 / 12))
    assert s.dn_noise_sigma(-3.0) == pytest.approx(s.dn_noise_sigma(0.0))
    assert s.dn_noise_sigma(np.ones((2, 3))).shape == (2, 3)


def test_normalize_round_trip():
    s = SensorModel(bit_depth=10)
    raw = np.arange(0, 1024, 7, dtype=np.uint16)
    x = s.normalize(raw)
    assert x.min() == 0.0 and x.max() <= 1.0
    np.testing.assert_array_equal(s.from_normalized(x), raw)
    assert s.from_normalized(np.array([1.2, -0.1])).tolist() == [1023, 0]


# -- the thesis' noise (MATLAB imnoise) -----------------------------------------------------
def test_thesis_gaussian_noise_mean_and_variance():
    n = 400_000
    img = np.full((400, 1000), 0.5)  # mid-grey: 0.5 +- 0.52 reaches the clip at > 4.6 sigma
    mean, var = 0.02, 0.01
    d = (thesis_gaussian_noise(img, mean, var, rng=21) - img).ravel()
    assert abs(d.mean() - mean) < Z * np.sqrt(var / n)
    v, se = _var_and_se(d)
    assert abs(v - var) < Z * se
    assert abs(v - var) < Z * var * np.sqrt(2 / n)  # the Gaussian closed form of the same error


def test_thesis_speckle_noise_is_multiplicative_uniform():
    n = 400_000
    img = np.full(n, 0.5)
    var = 0.05
    J = thesis_speckle_noise(img, var, rng=22)
    noise = J / img - 1.0  # n in J = I + n I; 0.5 (1 +- 0.39) never clips
    assert abs(noise.mean()) < Z * np.sqrt(var / n)
    v, se = _var_and_se(noise)
    assert abs(v - var) < Z * se
    assert abs(v - var) < Z * var * np.sqrt(0.8 / n)  # uniform: var(s^2) = (9/5 - 1) sigma^4 / n
    half_width = np.sqrt(3 * var)
    assert noise.min() >= -half_width and noise.max() <= half_width
    assert noise.min() < -0.99 * half_width and noise.max() > 0.99 * half_width  # uniform, not bell-shaped
    # multiplicative: black stays black
    np.testing.assert_array_equal(thesis_speckle_noise(np.zeros(100), var, rng=1), 0.0)


def test_thesis_noise_clips_to_unit_range_and_validates():
    img = np.array([0.0, 1.0] * 5000)
    J = thesis_gaussian_noise(img, 0.0, 0.5, rng=3)
    assert J.min() == 0.0 and J.max() == 1.0
    assert np.all(thesis_speckle_noise(np.ones(1000), 1.0, rng=3) <= 1.0)
    with pytest.raises(PolnavError, match=r"\[0, 1\]"):
        thesis_gaussian_noise(np.array([255.0]), 0.0, 0.01)
    with pytest.raises(PolnavError, match="variance"):
        thesis_gaussian_noise(np.array([0.5]), 0.0, -0.01)
    with pytest.raises(PolnavError, match="variance"):
        thesis_speckle_noise(np.array([0.5]), -1.0)
    # the defaults are MATLAB's
    np.testing.assert_array_equal(thesis_gaussian_noise(np.full(10, 0.5), rng=4),
                                  thesis_gaussian_noise(np.full(10, 0.5), 0.0, 0.01, rng=4))
