"""polnav.filter.quaternion against scipy's Rotation (scalar-last!), property by property."""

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
    """scalar-first -> scipy Rotation"""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def same_rotation(p, q, atol=1e-9):
    return abs(abs(float(np.dot(p, q))) - 1.0) < atol


@settings(max_examples=150, deadline=None)
@given(quat, quat)
def test_multiply_composes_like_matrices(p, q):
    pq = Q.multiply(p, q)
    assert np.allclose(Q.to_matrix(pq), Q.to_matrix(p) @ Q.to_matrix(q), atol=1e-12)
    assert same_rotation(pq, (sp(p) * sp(q)).as_quat()[[3, 0, 1, 2]])
    assert np.allclose(Q.mul_s(p, q), pq, atol=1e-15)


@settings(max_examples=150, deadline=None)
@given(quat, vec)
def test_matrix_rotate_and_conjugate_match_scipy(q, v):
    assert np.allclose(Q.to_matrix(q), sp(q).as_matrix(), atol=1e-12)
    assert np.allclose(Q.rotate(q, v), sp(q).apply(v), atol=1e-10)
    assert np.allclose(Q.rotate_inverse(q, v), sp(q).inv().apply(v), atol=1e-10)
    assert np.allclose(Q.rotate_inverse_s(q, v), sp(q).inv().apply(v), atol=1e-10)
    assert np.allclose(Q.to_matrix(Q.conjugate(q)), Q.to_matrix(q).T, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(rotvec)
def test_exp_log_match_scipy_and_invert(v):
    q = Q.from_rotvec(v)
    assert same_rotation(q, Rotation.from_rotvec(v).as_quat()[[3, 0, 1, 2]])
    assert np.allclose(Q.to_rotvec(q), v, atol=1e-9)
    assert np.allclose(Q.exp_s(*v), q, atol=1e-12)
    assert np.allclose(Q.log_s(tuple(q)), v, atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(quat)
def test_from_matrix_shepperd_roundtrip(q):
    q2 = Q.from_matrix(Q.to_matrix(q))
    assert same_rotation(q, q2, atol=1e-10)
    assert q2[0] >= 0 and abs(np.linalg.norm(q2) - 1) < 1e-12


def test_from_matrix_near_180_degrees_each_axis():
    for axis in np.eye(3):
        for ang in (math.pi, math.pi - 1e-7):
            R = Rotation.from_rotvec(axis * ang)
            q = Q.from_matrix(R.as_matrix())
            assert np.allclose(Q.to_matrix(q), R.as_matrix(), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_euler_zyx_roundtrip_and_scipy(r, p, y):
    q = Q.from_euler_zyx(r, p, y)
    ref = Rotation.from_euler("ZYX", [y, p, r]).as_quat()[[3, 0, 1, 2]]
    assert same_rotation(q, ref)
    back = np.array(Q.to_euler_zyx(q))
    assert np.allclose(back, [r, p, y], atol=1e-7)
    assert np.allclose(Q.euler_zyx_s(tuple(q)), back, atol=1e-9)


def test_small_angle_paths_are_smooth():
    for v in (np.zeros(3), np.array([1e-12, 0, 0]), np.array([1e-9, -2e-9, 3e-9])):
        q = Q.from_rotvec(v)
        assert np.allclose(q, [1, *(v / 2)], atol=1e-15)
        assert np.allclose(Q.to_rotvec(q), v, atol=1e-18)
        assert np.allclose(Q.exp_s(*v), q, atol=1e-15)
        assert np.allclose(Q.log_s(tuple(q)), v, atol=1e-18)


def test_vectorized_over_leading_axes():
    rng = np.random.default_rng(3)
    qs = Rotation.random(50, random_state=4).as_quat()[:, [3, 0, 1, 2]].reshape(5, 10, 4)
    vs = rng.normal(size=(5, 10, 3))
    assert Q.to_matrix(qs).shape == (5, 10, 3, 3)
    assert np.allclose(Q.from_rotvec(Q.to_rotvec(qs)), Q.normalize(qs), atol=1e-12)
    assert np.allclose(Q.rotate(qs, vs), sp(qs.reshape(-1, 4)).apply(vs.reshape(-1, 3)).reshape(5, 10, 3), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(quat, arrays(np.float64, 3, elements=st.floats(-5, 5)), st.floats(1e-4, 0.5))
def test_integrate_is_exact_for_a_constant_body_rate(q, w, dt):
    q1 = Q.integrate(q, w, dt)
    ref = (sp(q) * Rotation.from_rotvec(w * dt)).as_quat()[[3, 0, 1, 2]]
    assert same_rotation(q1, ref)
    # many small steps = one big step (exactness), and the norm stays 1
    qn = np.asarray(q)
    for _ in range(20):
        qn = Q.integrate(qn, w, dt / 20)
    assert same_rotation(qn, q1, atol=1e-10)
    assert abs(np.linalg.norm(qn) - 1) < 1e-12
