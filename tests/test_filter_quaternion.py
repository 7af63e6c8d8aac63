"""The filter's scalar quaternion kernels against scipy's Rotation, property by property."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from polnav.filter import quaternion as Q

finite = st.floats(-1.0, 1.0, allow_nan=False)
quat = arrays(np.float64, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 0.1).map(lambda q: q / np.linalg.norm(q))
rotvec = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False)).filter(lambda v: np.linalg.norm(v) < math.pi - 1e-3)
vec = arrays(np.float64, 3, elements=st.floats(-10.0, 10.0, allow_nan=False))


def sp(q):
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def same_rotation(p, q, atol=1e-9):
    return abs(abs(float(np.dot(p, q))) - 1.0) < atol


@settings(max_examples=150, deadline=None)
@given(quat, quat)
def test_product_composes_like_scipy(p, q):
    pq = Q.mul_s(tuple(p), tuple(q))
    assert same_rotation(pq, (sp(p) * sp(q)).as_quat(scalar_first=True))
    assert same_rotation(Q.conjugate_s(tuple(q)), sp(q).inv().as_quat(scalar_first=True))


@settings(max_examples=150, deadline=None)
@given(quat, vec)
def test_inverse_rotation_and_matrix_match_scipy(q, v):
    q = tuple(q)
    assert np.allclose(Q.rotate_inverse_s(q, v), sp(q).inv().apply(v), atol=1e-10)
    assert np.allclose(np.reshape(Q.inverse_matrix_s(q), (3, 3)), sp(q).as_matrix().T, atol=1e-12)
    M = Q.inverse_matrix_s(q)
    assert np.allclose(Q.matvec_s(M, v), np.reshape(M, (3, 3)) @ v, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(rotvec)
def test_exp_log_match_scipy_and_invert(v):
    q = Q.exp_s(*v)
    assert same_rotation(q, Rotation.from_rotvec(v).as_quat(scalar_first=True))
    assert np.allclose(Q.log_s(q), v, atol=1e-9)
    assert math.isclose(Q.angle_s(q), float(np.linalg.norm(v)), abs_tol=1e-9)


@settings(max_examples=150, deadline=None)
@given(quat)
def test_normalize_gives_the_canonical_sign(q):
    n = Q.normalize_s(tuple(2.0 * q))
    assert n[0] >= 0 and abs(np.linalg.norm(n) - 1) < 1e-12 and same_rotation(n, q)


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_zyx_matches_scipy(r, p, y):
    q = Rotation.from_euler("ZYX", [y, p, r]).as_quat(scalar_first=True)
    assert np.allclose(Q.euler_zyx_s(tuple(q)), [r, p, y], atol=1e-7)


def test_small_angle_paths_are_smooth():
    for v in (np.zeros(3), np.array([1e-12, 0, 0]), np.array([1e-9, -2e-9, 3e-9])):
        q = Q.exp_s(*v)
        assert np.allclose(q, [1, *(v / 2)], atol=1e-15)
        assert np.allclose(Q.log_s(q), v, atol=1e-18)
