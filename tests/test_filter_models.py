"""Measurement models (Jacobians against finite differences), the tangent basis, angle wrapping
and the IMU noise conversions."""

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.filter import IMU_PRESETS, ImuNoise
from polnav.filter import quaternion as Q
from polnav.filter.models import (
    EulerModel,
    VectorModel,
    gravity_model,
    heading_model,
    roll_pitch_model,
)
from polnav.geometry import tangent_basis, wrap_angle
from test_filter import from_euler, qconj, qexp, qmul, rot_inv, to_euler

rng = np.random.default_rng(7)


def random_q(n):
    return Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_quat()[:, [3, 0, 1, 2]]


def numeric_jacobian(model, q, eps=1e-6):
    """d h(q (x) Exp(dtheta)) / d dtheta by central differences, residuals wrapped."""
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        hp = model.predict(tuple(qmul(q, qexp(d))))
        hm = model.predict(tuple(qmul(q, qexp(-d))))
        cols.append(model.residual(hp, hm) / (2 * eps))
    return np.column_stack(cols)


def test_tangent_basis_is_orthonormal_and_perpendicular():
    for m in list(np.eye(3)) + list(rng.normal(size=(50, 3))):
        m = m / np.linalg.norm(m)
        T = tangent_basis(m)
        assert np.allclose(T.T @ T, np.eye(2), atol=1e-12)
        assert np.allclose(m @ T, 0, atol=1e-12)
        assert np.isclose(np.linalg.det(np.column_stack([m, T])), 1.0)


def test_vector_model_jacobian_matches_finite_differences():
    for q in random_q(30):
        ref = rng.normal(size=3)
        meas = rot_inv(q, ref)
        m = VectorModel(meas, ref, np.eye(3) * 1e-4)
        h, H = m.predict_and_jacobian(tuple(q))
        assert np.allclose(h, 0, atol=1e-12) and np.allclose(h, m.predict(tuple(q)))
        assert np.allclose(H, numeric_jacobian(m, q), atol=1e-7)
        assert np.allclose(H, m.jacobian(tuple(q)))
        # off the measurement the Jacobian stays the one at the measurement: it differs from
        # the local derivative to first order in the angle between prediction and measurement
        q_off = qmul(q, qexp(0.01 * rng.normal(size=3)))
        assert np.abs(m.jacobian(tuple(q_off)) - numeric_jacobian(m, q_off)).max() < 0.1


def test_vector_model_residual_is_the_exact_perpendicular_error():
    """q_true = q_hat (x) Exp(d) with d perpendicular to the measured vector: z - h(q_hat) = T.T d,
    exactly, even for large d; rotations about the measured vector are unobserved (H m = 0)."""
    for q in random_q(10):
        ref = rng.normal(size=3)
        meas = rot_inv(q, ref)
        m = VectorModel(meas, ref, np.eye(3) * 1e-4)
        d = m.T @ rng.normal(size=2) * 0.3
        q_hat = qmul(q, qconj(qexp(d)))
        y = m.residual(m.z, m.predict(tuple(q_hat)))
        assert np.allclose(y, m.T.T @ d, atol=1e-12)
        assert np.allclose(m.jacobian(tuple(q)) @ m.m, 0, atol=1e-14)


def test_vector_model_noise_maps_to_the_rotation_space():
    meas = np.array([0.0, 0.0, 1.0])
    m0 = VectorModel(meas, [0, 0, 1.0], np.eye(3))
    t1, t2 = m0.T[:, 0], m0.T[:, 1]
    C = 4e-4 * np.outer(t1, t1) + 1e-4 * np.outer(t2, t2)  # noisier along t1
    m = VectorModel(meas, [0, 0, 1.0], C)
    # a displacement along t1 is a rotation about m x t1 = t2
    assert np.allclose(m.R, np.diag([1e-4, 4e-4]))


@pytest.mark.parametrize("which", [(2,), (0, 1), (0, 1, 2)])
def test_euler_jacobian_matches_finite_differences(which):
    for q in random_q(40):
        _, p, _ = to_euler(q)
        if abs(p) > 1.4:
            continue
        m = EulerModel(which, np.zeros(len(which)), np.eye(len(which)))
        _, H = m.predict_and_jacobian(tuple(q))
        assert np.allclose(H, numeric_jacobian(m, q), atol=1e-6)


def test_heading_residual_wraps_and_mean_handles_negative_weights():
    m = heading_model(math.radians(179.0), 0.01)
    assert np.isclose(m.residual(m.z, np.array([math.radians(-179.0)]))[0], math.radians(-2.0))
    assert np.isclose(wrap_angle(3 * math.pi), -math.pi)
    zs = np.array([[math.pi - 0.01], [-math.pi + 0.01], [math.pi - 0.03]])
    w = np.array([-1.0, 1.0, 1.0])
    mean = m.mean(zs, w)
    assert np.isclose(m.residual(mean, np.array([-math.pi + 0.03]))[0], -0.04, atol=1e-12)


def test_roll_pitch_and_gravity_models():
    r, p, y = 0.3, -0.2, 1.0
    q = tuple(from_euler(r, p, y))
    m = roll_pitch_model(r, p, np.eye(2) * 1e-4)
    assert np.allclose(m.predict(q), [r, p])
    acc = -9.81 * rot_inv(q, [0, 0, 1.0])  # specific force at rest
    g = gravity_model(acc, 0.01)
    assert np.allclose(g.predict(q), 0, atol=1e-12)
    assert np.allclose(g.R, 1e-4 * np.eye(2))
    with pytest.raises(PolnavError):
        heading_model(0.0, 0.0)
    with pytest.raises(PolnavError):
        roll_pitch_model(0.0, 0.0, [[1.0, 2.0], [2.0, 1.0]])


def test_imu_noise_units_and_presets():
    icm = IMU_PRESETS["icm-42688-p"]
    assert np.isclose(icm.gyro_noise, math.radians(0.0028))
    bmi = ImuNoise.preset("BMI088")
    assert np.isclose(bmi.gyro_noise, math.radians(0.014))
    assert bmi.source and icm.source
    # 1 deg/sqrt(h) ARW = 1/60 deg/s/sqrt(Hz)
    a = ImuNoise.from_datasheet(gyro_arw_deg_rth=0.6, bias_walk_dps_rts=1e-3)
    assert np.isclose(a.gyro_noise, math.radians(0.01))
    assert np.isclose(a.gyro_bias_walk, math.radians(1e-3))
    b = ImuNoise.from_datasheet(gyro_noise_dps_rthz=0.01, bias_instability_deg_h=3.6, bias_tau_s=200.0, bias_safety=1.0)
    assert np.isclose(b.gyro_bias_walk, math.radians(1e-3) * math.sqrt(2 / 200.0))
    with pytest.raises(PolnavError):
        ImuNoise.preset("nope")
    with pytest.raises(PolnavError):
        ImuNoise.from_datasheet(bias_walk_dps_rts=1e-3)
    with pytest.raises(PolnavError):
        ImuNoise(gyro_noise=-1.0, gyro_bias_walk=0.0)


def test_discrete_q_matches_van_loan():
    """Q of the error state [dtheta, dbias] (Phi_tb = -dt I, w = 0) by Van Loan's method."""
    n = ImuNoise(gyro_noise=0.02, gyro_bias_walk=0.005)
    dt = 0.7
    F = np.zeros((6, 6))
    F[:3, 3:] = -np.eye(3)
    Qc = np.diag([n.gyro_noise**2] * 3 + [n.gyro_bias_walk**2] * 3)
    M = np.zeros((12, 12))
    M[:6, :6] = -F
    M[:6, 6:] = Qc
    M[6:, 6:] = F.T
    E = expm(M * dt)
    Qd = E[6:, 6:].T @ E[:6, 6:]
    assert np.allclose(n.discrete_q(dt), Qd, atol=1e-14)


def test_sensitivity_error_adds_rate_proportional_attitude_noise():
    """A sensitivity error s at a rate |w| adds the white-rate variance (s |w|)^2 dt tau."""
    from polnav.filter.imu_noise import SCALE_TAU_S

    n = ImuNoise(gyro_noise=0.02, gyro_bias_walk=0.005, gyro_scale_sigma=0.01)
    dt, w = 0.01, 6.0
    extra = n.discrete_q(dt, rate_rad_s=w) - n.discrete_q(dt)
    assert np.allclose(np.diag(extra)[:3], (0.01 * w) ** 2 * dt * SCALE_TAU_S)
    assert np.allclose(extra[3:], 0.0) and np.allclose(extra[:3, 3:], 0.0)
    assert ImuNoise.from_datasheet(gyro_noise_dps_rthz=0.01, bias_walk_dps_rts=1e-3,
                                   gyro_scale_pct=0.5).gyro_scale_sigma == 0.005


def test_discrete_q_of_the_sensitivity_states():
    """15-state Q: the 6x6 block without the rate term, the sensitivity block a random walk
    reaching gyro_scale_sigma in SENSITIVITY_WALK_S."""
    from polnav.filter.imu_noise import SENSITIVITY_WALK_S

    n = ImuNoise(gyro_noise=0.02, gyro_bias_walk=0.005, gyro_scale_sigma=0.01)
    dt = 0.01
    Q15 = n.discrete_q(dt, np.zeros((15, 15)))
    assert np.allclose(Q15[:6, :6], n.discrete_q(dt), rtol=0, atol=0)
    assert np.allclose(np.diag(Q15)[6:], 0.01**2 * dt / SENSITIVITY_WALK_S)
    assert np.count_nonzero(Q15[6:, :6]) == 0 and np.count_nonzero(Q15[:6, 6:]) == 0


def test_ukf_process_model_matches_the_scalar_quaternion_maths():
    """The vectorized sigma-point propagation against mul_s / exp_s / log_s point by point,
    with zero, tiny, near-pi and sign-flipping rotations."""
    from polnav.filter.ukf import _process_rotvec

    rng = np.random.default_rng(0)
    a = np.vstack([rng.normal(size=(20, 3)) * 0.2, np.zeros((1, 3)), [[1e-12, 0, 0]], [[0.999 * math.pi, 0, 0]]])
    v = np.vstack([rng.normal(size=(20, 3)) * 0.02, np.zeros((1, 3)), [[0, 0, 0]], [[0.3, 0.0, 0.0]]])
    dq_conj = Q.conjugate_s(Q.normalize_s((0.98, 0.1, -0.15, 0.05)))
    got = _process_rotvec(dq_conj, a, v)
    for ai, vi, gi in zip(a, v, got):
        ref = Q.log_s(Q.mul_s(Q.mul_s(dq_conj, Q.exp_s(*ai)), Q.exp_s(*vi)))
        assert np.allclose(gi, ref, atol=1e-12), (ai, vi, gi, ref)


@pytest.mark.parametrize("kind", ["vector", "roll_pitch", "heading"])
def test_turning_cov_is_the_rotation_during_the_timestamp_error(kind):
    """``turning_cov``'s term is ``s2 (H w)(H w).T`` with ``H w`` the rate of the predicted
    measurement while the body turns at ``w``: checked against finite differences of
    ``predict`` along ``q (x) Exp(w dt)``."""
    q = Q.normalize_s((0.8, 0.2, -0.3, 0.4))
    w = np.array([0.7, -1.9, 2.4])
    if kind == "vector":
        sun = np.array([0.55, 0.35, -0.757]) / np.linalg.norm([0.55, 0.35, -0.757])
        m = VectorModel(rot_inv(np.array(q), sun), sun, 1e-6 * np.eye(3))
    elif kind == "roll_pitch":
        m = roll_pitch_model(0.1, -0.2, np.diag([1e-6, 2e-6]))
    else:
        m = heading_model(0.3, 1e-3)
    dt, s2 = 1e-6, 4e-6
    rate = (m.predict(Q.mul_s(q, Q.exp_s(*(w * dt)))) - m.predict(Q.mul_s(q, Q.exp_s(*(-w * dt))))) / (2 * dt)
    assert np.allclose(m.turning_cov(q, w, s2) - m.R, s2 * np.outer(rate, rate), rtol=1e-6, atol=1e-15)
    assert np.array_equal(m.turning_cov(q, w, 0.0), m.R)


def test_inv_small_matches_numpy():
    """The backends' closed-form inverse of 1x1 and 2x2 innovation covariances; larger or
    non-positive ones go to numpy (which raises on a singular one)."""
    from polnav.filter.backend import inv_small

    for S in (np.array([[2.5e-6]]), np.array([[3e-6, -1e-6], [-1e-6, 2e-6]]), np.diag([1.0, 2.0, 3.0])):
        assert np.allclose(inv_small(S) @ S, np.eye(len(S)), rtol=0, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        inv_small(np.zeros((2, 2)))
