"""polnav.observations.make_observations: many observations checked as a whole give exactly
what the one-by-one constructors give, and refuse what they refuse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.errors import PolnavError
from polnav.observations import make_observation, make_observations


def _random(kind: str, m: int, rng: np.random.Generator):
    t = np.sort(rng.uniform(0, 100, m))
    if kind == "roll_pitch":
        z = np.column_stack([rng.uniform(-3, 3, m), rng.uniform(-1.5, 1.5, m)])
        A = rng.normal(size=(m, 2, 2))
    else:
        z = rng.normal(size=(m, 3)) * (10.0 if kind == "gravity" else 1.0)
        A = rng.normal(size=(m, 3, 3))
        A[:, :, 2] = 0.0  # rank 2, as the compass gives a sun covariance
    cov = A @ np.swapaxes(A, 1, 2) * 1e-4
    ref = rng.normal(size=(m, 3)) if kind in ("sun", "mag") else None
    return t, z, cov, ref, t + rng.uniform(0, 0.2, m)


@settings(max_examples=30, deadline=None)
@given(kind=st.sampled_from(["sun", "roll_pitch", "gravity", "mag"]), m=st.integers(0, 20), seed=st.integers(0, 10**6))
def test_many_at_once_equal_one_by_one(kind, m, seed):
    t, z, cov, ref, ta = _random(kind, m, np.random.default_rng(seed))
    many = make_observations(kind, t, z, cov, ref, ta)
    one = [make_observation(kind, t[i], z[i], cov[i], None if ref is None else ref[i], ta[i]) for i in range(m)]
    assert len(many) == len(one) == m
    for a, b in zip(many, one):
        assert type(a) is type(b) and a.t == b.t and a.t_arrival == b.t_arrival
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.cov, b.cov, rtol=0, atol=1e-18)
        if ref is not None:
            np.testing.assert_allclose(a.ref, b.ref, rtol=0, atol=1e-15)


def test_a_shared_covariance_and_reference_broadcast_and_the_input_is_not_shared():
    z = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    obs = make_observations("sun", [1.0, 2.0], z, np.eye(3) * 1e-6, [0.0, 0.0, -1.0])
    z[0] = 5.0
    np.testing.assert_array_equal(obs[0].sun_body, [0.0, 0.0, 1.0])
    assert obs[1].t_arrival == 2.0 and np.array_equal(obs[1].sun_ned, [0.0, 0.0, -1.0])


@pytest.mark.parametrize("kind, z, cov, ref, ta, why", [
    ("sun", [[0.0, 0.0, 0.0]], np.eye(3), [0, 0, 1], None, "non-zero"),
    ("sun", [[0.0, 0.0, 1.0]], -np.eye(3), [0, 0, 1], None, "positive semi-definite"),
    ("sun", [[0.0, 0.0, 1.0]], np.eye(3), None, None, "NED reference"),
    ("sun", [[0.0, np.nan, 1.0]], np.eye(3), [0, 0, 1], None, "finite"),
    ("roll_pitch", [[0.1, 2.0]], np.eye(2), None, None, "pitch"),
    ("gravity", [[0.0, 0.0, -9.8]], np.eye(3), None, [0.5], "before"),
    ("heading", [[0.1]], np.eye(1), None, None, "takes one of"),
    ("gravity", [[0.0, 0.0]], np.eye(3), None, None, "expected"),
])
def test_what_the_constructors_refuse_is_refused(kind, z, cov, ref, ta, why):
    with pytest.raises(PolnavError, match=why):
        make_observations(kind, [1.0], z, cov, ref, ta)
