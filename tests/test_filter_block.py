"""AttitudeFilter.predict_block, the compiled propagation of a run of gyro samples, against
predict sample by sample: the same arithmetic for the attitude, the covariance to rounding
(another summation order; docs/filter.md derives the tolerance)."""

import hashlib
import inspect

import numpy as np
import pytest

import polnav.filter.propagation as propagation
from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter

#: the covariance's tolerance, relative to sqrt(P_ii P_jj): summation-order rounding is ~1e-15
P_RTOL = 1e-9


def _filters(kind, sensitivity, seed=0, **kw):
    """Two filters in the same state: a bias, a gyro correction, a correlated covariance, a
    running gravity average."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(2):
        f = AttitudeFilter(kind, estimate_gyro_sensitivity=sensitivity, history_every=3, **kw)
        f.initialize([0.9, 0.1, -0.2, 0.3], t=0.0)
        f.update_gravity([0.3, -0.2, -9.8], 0.0)
        out.append(f)
    be0 = out[0]._be
    A = rng.normal(0.0, 3e-3, (be0.n, be0.n))
    P = np.diag(rng.uniform(1e-6, 1e-3, be0.n)) + A @ A.T
    b = rng.normal(0.0, 0.01, 3)
    c = tuple(rng.normal(0.0, 0.01, 9)) if be0.n == 15 else None
    for f in out:
        f._be.reset(f._be.q, b, P, c)
    return out


def _same_state(fa, fb, atol_q=0.0):
    np.testing.assert_allclose(fa.q_nb, fb.q_nb, rtol=0, atol=max(atol_q, 1e-15))
    np.testing.assert_allclose(fa.gyro_bias, fb.gyro_bias, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fa.gyro_sensitivity, fb.gyro_sensitivity, rtol=0, atol=1e-15)
    scale = np.sqrt(np.outer(np.diag(fb.P), np.diag(fb.P)))
    assert np.all(np.abs(fa.P - fb.P) <= P_RTOL * scale)
    assert fa.t == fb.t
    np.testing.assert_allclose(fa._grav.rot, fb._grav.rot, rtol=0, atol=1e-15)
    ha, hb = fa.health, fb.health
    assert {k: v for k, v in ha.items() if not k.endswith("ratio")} == {
        k: v for k, v in hb.items() if not k.endswith("ratio")}


def _same_rows(ha, hb):
    a, b = ha.to_arrays(), hb.to_arrays()
    np.testing.assert_array_equal(a["t"], b["t"])
    for key in ("q_nb", "gyro_bias", "gyro_sensitivity"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-15)
    np.testing.assert_allclose(a["euler_deg"], b["euler_deg"], rtol=0, atol=1e-12)
    d = np.einsum("kii->ki", b["P"])
    assert np.all(np.abs(a["P"] - b["P"]) <= P_RTOL * np.sqrt(d[:, :, None] * d[:, None, :]))


def test_the_kernels_dependencies_digest_is_current():
    """numba's cache sees propagation.py only: a change to what it compiles from other modules
    must change DEPENDENCIES there, which renews the cache."""
    digest = hashlib.sha256("".join(inspect.getsource(f) for f in propagation.COMPILED_FROM).encode()).hexdigest()
    assert propagation.DEPENDENCIES == digest, f"set polnav.filter.propagation.DEPENDENCIES = {digest!r}"


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("sensitivity", [True, False])
def test_predict_block_is_predict_sample_by_sample(kind, sensitivity):
    fa, fb = _filters(kind, sensitivity)
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.001, 0.004, 40))  # uneven steps
    w = rng.normal(0.0, 0.8, (40, 3))
    for lo, hi in ((0, 1), (1, 17), (17, 40)):  # runs of 1, 16 and 23: history rows inside and across
        fa.predict_block(t[lo:hi], w[lo:hi])
    for tk, wk in zip(t, w):
        fb.predict(wk, tk)
    # the EKF's attitude is the same arithmetic; the UKF's mean goes through the covariance
    _same_state(fa, fb, atol_q=0.0 if kind == "ekf" else 1e-13)
    _same_rows(fa.history, fb.history)
    assert len(fa.history) == 40 // 3


@pytest.mark.parametrize("kind, mode", [("ekf", "inertial"), ("ukf", "inertial"), ("ekf", "block")])
def test_predict_block_with_accelerometer_samples_is_predict_then_update_gravity(kind, mode):
    """The inertial average's samples in the compiled loop (its fusions every 1/3 s between the
    loops; its first sample, a zero one and the block mode by update_gravity) as predict and
    update_gravity sample by sample."""
    rng = np.random.default_rng(3)
    fa, fb = (AttitudeFilter(kind, gravity_mode=mode, history_every=5) for _ in range(2))
    t = np.arange(1, 801) * 0.0025
    w = rng.normal(0.0, 0.3, (800, 3))
    at = np.arange(7, 800, 8)
    acc = np.array([0.4, -0.3, -9.7]) + rng.normal(0.0, 0.2, (at.size, 3))
    acc[5] = 0.0  # skipped
    for f in (fa, fb):
        f.initialize([0.9, 0.1, -0.2, 0.3], t=0.0)
    for lo, hi in ((0, 300), (300, 800)):
        sel = (at >= lo) & (at < hi)
        fa.predict_block(t[lo:hi], w[lo:hi], at[sel] - lo, acc[sel])
    e = 0
    for k in range(800):
        fb.predict(w[k], t[k])
        if e < at.size and at[e] == k:
            fb.update_gravity(acc[e], t[k])
            e += 1
    h = fa.health
    assert h["gravity_accepted"] >= 5 and h["gravity_skipped"] == 1
    _same_state(fa, fb, atol_q=1e-12)
    _same_rows(fa.history, fb.history)
    np.testing.assert_allclose(fa.history.nis, fb.history.nis, rtol=1e-9)
    if mode == "inertial":
        np.testing.assert_allclose(fa._grav.state.flat(), fb._grav.state.flat(), rtol=1e-12, atol=1e-12)


def test_ukf_block_goes_sample_by_sample_from_a_covariance_it_cannot_factor():
    fa, fb = _filters("ukf", False)
    for f in (fa, fb):
        P = f.P
        P[0, 0] = -1e-9  # indefinite: robust_sqrt's eigenvalue floor instead of a Cholesky factor
        f._be.kf.P = P
    t = np.arange(1, 11) * 0.0025
    w = np.tile([0.1, -0.2, 0.3], (10, 1))
    fa.predict_block(t, w)
    for tk, wk in zip(t, w):
        fb.predict(wk, tk)
    _same_state(fa, fb, atol_q=1e-13)
    _same_rows(fa.history, fb.history)


def test_predict_block_keeps_the_per_sample_rules():
    """Before the start the samples are kept (counted); the first sample after a start without
    a time only starts the clock; times that do not increase are ignored and counted."""
    w = np.tile([0.01, 0.02, -0.03], (6, 1))
    fa, fb = AttitudeFilter("ekf"), AttitudeFilter("ekf")
    fa.predict_block(np.arange(6) * 0.01, w)
    for k in range(6):
        fb.predict(w[k], k * 0.01)
    assert fa.health["predict_before_init"] == 6
    assert [(tk, wk.tolist()) for tk, wk in fa._init.pre] == [(tk, wk.tolist()) for tk, wk in fb._init.pre]
    fa, fb = AttitudeFilter("ekf"), AttitudeFilter("ekf")
    for f in (fa, fb):
        f.initialize([1.0, 0.0, 0.0, 0.0])  # the next sample's time starts it
    t = np.array([0.1, 0.11, 0.12, 0.12, 0.11, 0.13])
    fa.predict_block(t[:3], w[:3])
    fa.predict_block(t[3:], w[3:])  # not increasing: sample by sample
    for k in range(6):
        fb.predict(w[k], t[k])
    _same_state(fa, fb)
    assert fa.health["predicts"] == 3 and fa.health["time_not_increasing"] == 2
    fa.predict_block(np.zeros(0), np.zeros((0, 3)))  # an empty run changes nothing
    assert fa.t == 0.13


@pytest.mark.parametrize("t, w, match", [
    ([0.1, 0.2], [[0, 0, 0]], "shapes"),
    ([0.1, 0.2], [[0, 0, 0], [0, 2e3, 0]], "beyond"),
    ([0.1, 0.2], [[0, 0, 0], [0, np.nan, 0]], "beyond"),
    ([0.1, np.inf], [[0, 0, 0], [0, 0, 0]], "finite"),
    ([0.1, np.nan], [[0, 0, 0], [0, 0, 0]], "finite"),
    ("x", [[0, 0, 0]], "numbers"),
])
def test_predict_block_refuses_bad_runs_whole(t, w, match):
    f = AttitudeFilter("ekf")
    f.initialize([1.0, 0.0, 0.0, 0.0], t=0.0)
    with pytest.raises(PolnavError, match=match):
        f.predict_block(t, w)
    assert f.t == 0.0 and f.health["predicts"] == 0


@pytest.mark.parametrize("at, acc, match", [
    ([0], None, "together"),
    ([1, 1], [[0, 0, -9.8]] * 2, "increasing"),
    ([2], [[0, 0, -9.8]], "increasing"),
    ([0.5], [[0, 0, -9.8]], "indices"),
    ([0], [[0, 0, np.nan]], "finite"),
])
def test_predict_block_refuses_bad_accelerometer_samples(at, acc, match):
    f = AttitudeFilter("ekf")
    f.initialize([1.0, 0.0, 0.0, 0.0], t=0.0)
    with pytest.raises(PolnavError, match=match):
        f.predict_block([0.1, 0.2], [[0, 0, 0], [0, 0, 0]], at, acc)
