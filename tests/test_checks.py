"""The shared argument checks: the value in its checked form, or a PolnavError naming it."""

from __future__ import annotations

import numpy as np
import pytest

from polnav.checks import array, covariance, number, seed, vector
from polnav.errors import PolnavError


def test_a_unit_vector_of_huge_entries_is_normalized_not_zeroed():
    np.testing.assert_allclose(vector([1e308, 1e308, 0.0], 3, "v", unit=True), [2**-0.5, 2**-0.5, 0.0])
    np.testing.assert_allclose(vector([0.0, 3e-320, 0.0], 3, "v", unit=True), [0.0, 1.0, 0.0])
    with pytest.raises(PolnavError, match="non-zero"):
        vector([0.0, 0.0, 0.0], 3, "v", unit=True)


@pytest.mark.parametrize("bad", [[1, 2], [1, np.nan, 3], [[1, 2], [3]], {"a": 1}, [10**400, 0, 0], "abc", None])
def test_a_vector_that_is_not_three_finite_numbers_is_refused_by_name(bad):
    with pytest.raises(PolnavError, match="sun_body"):
        vector(bad, 3, "sun_body")


def test_numbers_ranges_and_seeds():
    assert number(3, "x", 0, 5) == 3.0 and number(0.5, "x", 0, 1, lo_open=True) == 0.5
    for bad, kw in ((0.0, {"lo": 0.0, "lo_open": True}), (6, {"hi": 5}), (True, {}), ("1", {}), (10**400, {}),
                    (float("inf"), {})):
        with pytest.raises(PolnavError, match="x"):
            number(bad, "x", **kw)
    assert seed(7) == 7
    with pytest.raises(PolnavError):
        seed(-1)


def test_covariances_are_symmetrized_and_must_be_positive_semi_definite():
    c = covariance([[1.0, 0.2], [0.0, 1.0]], 2, "C")
    np.testing.assert_array_equal(c, c.T)
    with pytest.raises(PolnavError, match="semi-definite"):
        covariance([[1.0, 0.0], [0.0, -1.0]], 2, "C")
    with pytest.raises(PolnavError, match="2x2"):
        covariance(np.eye(3), 2, "C")
    with pytest.raises(PolnavError, match="numbers"):
        array([[1, 2], [3]], "A")
