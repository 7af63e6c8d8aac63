"""AttitudeFilter (EKF and UKF): convergence, bias, gating, realignment, latency, consistency.

The truth is a constant-rate rotation (scipy's Rotation, scalar-last, for the truth only);
tolerances come from the simulated noise and the filters' own covariances."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter, FilterHistory, ImuNoise
from polnav.observations import make_observation
from polnav.pipeline import run_filter


# -- rotations for the tests: scipy's Rotation on scalar-first quaternions ---------------------
def _R(q):
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def _q(r):
    return r.as_quat(canonical=True, scalar_first=True)


def qmul(p, q):
    return _q(_R(p) * _R(q))


def qconj(q):
    return _q(_R(q).inv())


def qexp(v):
    return _q(Rotation.from_rotvec(np.asarray(v, dtype=np.float64)))


def qlog(q):
    return _R(q).as_rotvec()


def qnorm(q):
    return _q(_R(q))


def rot(q, v):
    return _R(q).apply(v)


def rot_inv(q, v):
    return _R(q).inv().apply(v)


def to_euler(q):
    """``(roll, pitch, yaw)`` (ZYX) of scalar-first quaternions."""
    e = _R(q).as_euler("ZYX")
    return e[..., 2], e[..., 1], e[..., 0]


def from_euler(r, p, y):
    return _q(Rotation.from_euler("ZYX", [y, p, r]))

DEG = math.pi / 180
G = 9.80665
SUN_NED = np.array([0.55, 0.35, -0.757])
SUN_NED = SUN_NED / np.linalg.norm(SUN_NED)
KINDS = ["ekf", "ukf"]


class Truth:
    """Constant body rate ``w`` from ``q0``; gyro = w + bias + white noise (density ``arw``)."""

    def __init__(self, w=(0.05, -0.03, 0.2), q0=None, bias=(0, 0, 0), arw=0.0, rate=100.0, T=10.0, seed=0):
        self.rng = np.random.default_rng(seed)
        self.w = np.asarray(w, float)
        self.R0 = Rotation.from_euler("ZYX", [0.7, 0.1, -0.05]) if q0 is None else Rotation.from_quat(np.asarray(q0)[[1, 2, 3, 0]])
        self.bias = np.asarray(bias, float)
        self.t = np.arange(0.0, T + 1e-9, 1.0 / rate)
        n = self.t.size
        self.gyro = self.w + self.bias + arw * math.sqrt(rate) * self.rng.normal(size=(n, 3))

    def R(self, t):
        return self.R0 * Rotation.from_rotvec(np.outer(np.atleast_1d(t), self.w))

    def q(self, t):
        return self.R(t).as_quat()[..., [3, 0, 1, 2]].squeeze()

    def acc(self, sigma=0.0):
        f = self.R(self.t).inv().apply([0.0, 0.0, -G])
        return f + sigma * self.rng.normal(size=f.shape)

    def sun_obs(self, every=0.1, sigma=0.0, latency=0.0, offset=0.0, t0=0.0, cov_sigma=None):
        """Sun vectors with tangent noise ``sigma`` (rad), stated covariance ``cov_sigma``
        (default ``sigma``, at least 1e-4 rad) in the tangent plane (rank 2)."""
        cs = max(sigma, 1e-4) if cov_sigma is None else cov_sigma
        out = []
        for tk in np.arange(t0 + offset, self.t[-1] - latency, every):
            m = self.R(tk).inv().apply(SUN_NED)[0]
            P = np.eye(3) - np.outer(m, m)
            if sigma > 0:
                m = m + sigma * (P @ self.rng.normal(size=3))
                m /= np.linalg.norm(m)
            out.append(make_observation("sun", tk, m, cs**2 * P, SUN_NED, t_arrival=tk + latency))
        return out


def att_err(q_est, q_true):
    """Body-frame error dtheta with q_true = q_est (x) Exp(dtheta)."""
    return qlog(qmul(qconj(q_est), q_true))


def run_late_and_now(tr, acc, **kw):
    """The same sun vectors 200 ms late and on time through run_filter: ``(late, h_late, h_now)``,
    with the checks every replay test shares: all late ones fused at their own time and
    accepted, the end state equal to the on-time run's (to 1e-6 of its sigma), and the states
    recorded while they waited different (latency mattered)."""
    late = tr.sun_obs(sigma=0.3 * DEG, offset=0.0021, latency=0.2)
    now = [make_observation(o.kind, o.t, o.z, o.cov, o.ref) for o in late]
    h0 = run_filter(tr.t, tr.gyro, acc, now, **kw)
    h1 = run_filter(tr.t, tr.gyro, acc, late, **kw)
    assert h1.health["delayed"] == len(late) and h1.health["sun_accepted"] == len(late)
    err = att_err(h1.q_nb[-1], h0.q_nb[-1])
    sig = np.sqrt(np.diag(h1.P[-1])[:3])
    assert np.all(np.abs(err) < 1e-6 * sig), (err / DEG, sig / DEG)
    assert np.allclose(h1.P[-1], h0.P[-1], rtol=1e-6, atol=1e-15)
    assert np.abs(h1.q_nb - h0.q_nb).max() > 1e-6
    return late, h1, h0


def _spin_run(f, tr, obs, acc=None, every=5):
    """Feed ``tr``'s gyro (and gravity every ``every`` samples) and ``obs`` (at their arrival)."""
    obs = sorted(obs, key=lambda o: o.t_arrival)
    k = 0
    for i, (ti, g) in enumerate(zip(tr.t, tr.gyro)):
        f.predict(g, ti)
        if acc is not None and i % every == 0:
            f.update_gravity(acc[i], ti)
        while k < len(obs) and obs[k].t_arrival <= ti:
            f.update(obs[k])
            k += 1


@pytest.mark.parametrize("kind", KINDS)
def test_zero_noise_converges_to_the_truth(kind):
    tr = Truth(T=10.0)
    q0 = qmul(tr.q(0.0), qexp([2 * DEG, -3 * DEG, 4 * DEG]))
    # exact data, but stated noise of a good compass (0.05 deg) and a near-perfect gyro (no
    # sensitivity error either)
    kw = {"imu": ImuNoise(gyro_noise=1e-6, gyro_bias_walk=1e-8), "gravity_sigma_rad": 0.002, "gravity_rate_tol_rad_s": 10.0}
    h = run_filter(tr.t, tr.gyro, tr.acc(), tr.sun_obs(cov_sigma=0.05 * DEG), kind=kind, q_nb0=q0, **kw)
    err = np.linalg.norm(att_err(h.q_nb, tr.q(h.t)), axis=-1)
    # from 5.4 deg to the truth: below 0.002 deg (no noise; the limit is the truth itself)
    assert err[-1] < 0.002 * DEG
    assert np.all(np.abs(h.gyro_bias[-1]) < 0.005 * DEG)
    assert h.health["sun_rejected"] == 0 and h.health["sun_accepted"] > 90
    assert np.allclose(np.linalg.norm(h.q_nb, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_initializes_from_the_first_sun_vector_and_gravity(kind):
    tr = Truth(T=2.0)
    # block gravity: every sample fused from the start (the averaged mode fuses every tau/3 s)
    h = run_filter(tr.t, tr.gyro, tr.acc(), tr.sun_obs(), kind=kind, gravity_mode="block")
    assert h.health["init_source"] == "gravity+sun"
    assert np.linalg.norm(att_err(h.q_nb[-1], tr.q(tr.t[-1]))) < 0.05 * DEG


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("sensitivity", [False, True])
def test_constant_gyro_bias_is_estimated_within_its_covariance(kind, sensitivity):
    """A constant rate: the 6-state filter learns the bias; the 15-state one learns the rate
    error ``(I + C) (omega - b_hat) - (omega - b)`` (at one constant rate the bias and the
    sensitivity are not separable), within its covariance ``J P J.T``, ``J = [-(I + C), U]``."""
    imu = ImuNoise.preset("icm-42688-p")
    bias = np.full(3, 0.5 * DEG)
    tr = Truth(w=(0.1, -0.2, 0.3), bias=bias, arw=imu.gyro_noise, rate=200.0, T=40.0, seed=1)
    sig_sun = 0.2 * DEG
    obs = tr.sun_obs(every=0.1, sigma=sig_sun)
    h = run_filter(tr.t, tr.gyro, tr.acc(sigma=0.02), obs, kind=kind, q_nb0=tr.q(0.0), imu=imu, record_every=10,
                   estimate_gyro_sensitivity=sensitivity)
    if sensitivity:
        c = np.linalg.inv(np.eye(3) + h.gyro_sensitivity[-1]) - np.eye(3)
        u = tr.gyro[-1] - h.gyro_bias[-1]
        err = (np.eye(3) + c) @ u - (tr.gyro[-1] - bias)
        J = np.hstack([-(np.eye(3) + c), np.kron(np.eye(3), u[None, :])])
        b_sig = np.sqrt(np.diag(J @ h.P[-1][3:, 3:] @ J.T))
    else:
        err = h.gyro_bias[-1] - bias
        b_sig = np.sqrt(np.diag(h.P[-1])[3:6])
    assert np.all(np.abs(err) < 4 * b_sig), (err / DEG, b_sig / DEG)
    assert np.all(b_sig < 0.05 * DEG)  # it did learn: from the 1 deg/s prior to a few 0.01 deg/s
    a_sig = np.sqrt(np.diag(h.P[-1])[:3])
    assert np.all(np.abs(att_err(h.q_nb[-1], tr.q(h.t[-1]))) < 4 * a_sig)


@pytest.mark.parametrize("kind", KINDS)
def test_gating_rejects_outliers_and_counts_them(kind):
    tr = Truth(T=6.0, seed=2)
    obs = tr.sun_obs(sigma=0.3 * DEG)
    bad = set(range(5, len(obs), 7))
    for i in bad:  # a 20-degree wrong sun vector (e.g. a cloud edge)
        o = obs[i]
        z = Rotation.from_rotvec([0, 0, 20 * DEG]).apply(o.z)
        obs[i] = make_observation("sun", o.t, z, o.cov, o.ref)
    h = run_filter(tr.t, tr.gyro, tr.acc(), obs, kind=kind, q_nb0=tr.q(0.0))
    ht = run_filter(tr.t, tr.gyro, tr.acc(), [o for i, o in enumerate(obs) if i not in bad], kind=kind, q_nb0=tr.q(0.0))
    assert h.health["sun_rejected"] == len(bad)
    assert h.health["realignments"] == 0
    sun = h.innovations("sun")
    assert np.all(sun["test_ratio"][~sun["accepted"]] > 1) and np.all(sun["test_ratio"][sun["accepted"]] <= 1)
    # the outliers did not move the state: same as without them
    assert np.linalg.norm(att_err(h.q_nb[-1], ht.q_nb[-1])) < 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_realignment_after_persistent_rejection(kind):
    tr = Truth(T=8.0, seed=3)
    wrong = qmul(qexp([0, 0, 60 * DEG]), tr.q(0.0))  # heading off by 60 deg
    # the truth spins in place (no centripetal acceleration): no turn-rate inflation of gravity
    f = AttitudeFilter(kind, init_attitude_sigma_deg=1.0, realign_after=5, history_every=1, gravity_rate_tol_rad_s=10.0)
    f.initialize(wrong, t=0.0)
    _spin_run(f, tr, tr.sun_obs(sigma=0.2 * DEG), tr.acc(sigma=0.02))
    hl = f.health
    assert hl["realignments"] == 1
    assert hl["sun_rejected"] >= 5
    assert np.linalg.norm(att_err(f.q_nb, tr.q(tr.t[-1]))) < 1.0 * DEG


@pytest.mark.parametrize("kind", KINDS)
def test_delayed_observation_is_fused_at_its_own_time(kind):
    """Sun vectors 200 ms late (fused at their own time by replay) give the zero-latency result."""
    tr = Truth(T=6.0, rate=200.0, seed=4, arw=0.01 * DEG, bias=(0.2 * DEG, 0, 0))
    acc = tr.acc(sigma=0.05)
    _, h1, h0 = run_late_and_now(tr, acc, kind=kind, q_nb0=tr.q(0.0), gravity_rate_hz=50.0)
    assert h1.health["too_old"] == 0
    # the last observation arrived 0.2 s before the end: both runs fused the same data
    assert np.allclose(h1.gyro_bias[-1], h0.gyro_bias[-1], atol=1e-6 * np.sqrt(h1.P[-1][3, 3]))
    # the same observations at their own times: the same innovations
    s0, s1 = h0.innovations("sun"), h1.innovations("sun")
    assert np.allclose(s1["innov_t"], s0["innov_t"])
    assert np.allclose(s1["innov"][:, :2], s0["innov"][:, :2], atol=1e-9)


def test_observation_older_than_the_horizon_is_rejected_and_counted():
    tr = Truth(T=2.0)
    f = AttitudeFilter("ekf", max_delay_s=0.3)
    f.initialize(tr.q(0.0), t=0.0)
    for ti, g in zip(tr.t, tr.gyro):
        f.predict(g, ti)
    old = tr.sun_obs(t0=1.5, every=1.0)[0]  # stamped 0.5 s ago
    assert not f.update(old)
    assert f.health["too_old"] == 1 and f.health["sun_rejected"] == 1
    ok = tr.sun_obs(t0=1.8, every=1.0)[0]  # 0.2 s ago
    assert f.update(ok) and f.health["delayed"] == 1


def test_both_filters_agree_within_their_covariances():
    imu = ImuNoise.preset("bmi088")
    tr = Truth(w=(0.2, 0.1, -0.3), bias=(0.3 * DEG, -0.2 * DEG, 0.1 * DEG), arw=imu.gyro_noise, rate=100.0, T=15.0, seed=5)
    obs = tr.sun_obs(sigma=0.5 * DEG)
    acc = tr.acc(sigma=0.05)
    he = run_filter(tr.t, tr.gyro, acc, obs, kind="ekf", imu=imu)
    hu = run_filter(tr.t, tr.gyro, acc, obs, kind="ukf", imu=imu)
    for k in (len(he) // 3, -1):
        d = att_err(he.q_nb[k], hu.q_nb[k])
        sig = np.sqrt(np.diag(he.P[k])[:3])
        assert np.all(np.abs(d) < 0.5 * sig), (k, d / DEG, sig / DEG)
        assert np.all(np.abs(he.gyro_bias[k] - hu.gyro_bias[k]) < 0.5 * np.sqrt(np.diag(he.P[k])[3:6]))
        assert np.all(np.abs(he.gyro_sensitivity[k] - hu.gyro_sensitivity[k]).ravel()
                      < 0.5 * np.sqrt(np.diag(he.P[k])[6:]))
        assert np.allclose(np.diag(he.P[k]), np.diag(hu.P[k]), rtol=0.3)


@pytest.mark.parametrize("kind,runs", [("ekf", 30), ("ukf", 10)])
def test_nees_over_a_short_monte_carlo_is_in_the_chi2_band(kind, runs):
    imu = ImuNoise(gyro_noise=0.02 * DEG, gyro_bias_walk=1e-7)
    P0 = np.diag([(3 * DEG) ** 2] * 3 + [(0.3 * DEG) ** 2] * 3)
    rng = np.random.default_rng(6)
    nees = []
    for r in range(runs):
        e0 = rng.multivariate_normal(np.zeros(6), P0)
        tr = Truth(w=(0.1, 0.05, 0.2), bias=e0[3:], arw=imu.gyro_noise, rate=100.0, T=5.0, seed=100 + r)
        q_hat0 = qmul(tr.q(0.0), qconj(qexp(e0[:3])))  # q_true = q_hat (x) Exp(e0)
        # the filter told the true noise: white gyro noise, 1 deg sun, 0.02 rad gravity
        # direction (the adaptive inflation, meant for manoeuvres, switched off)
        f = AttitudeFilter(
            kind,
            imu=imu,
            init_attitude_sigma_deg=3.0,
            init_bias_sigma_deg_s=0.3,
            gravity_sigma_rad=0.02,
            gravity_rate_tol_rad_s=1e3,
            gravity_acc_tol_g=1e3,
        )
        f.initialize(q_hat0, t=0.0)
        obs = iter(tr.sun_obs(every=0.2, sigma=1.0 * DEG))
        acc = tr.acc(sigma=0.02 * G)
        o = next(obs)
        for i, (ti, g) in enumerate(zip(tr.t, tr.gyro)):
            f.predict(g, ti)
            if i % 10 == 0:
                f.update_gravity(acc[i], ti)
            while o is not None and o.t <= ti:
                f.update(o)
                o = next(obs, None)
        e = np.concatenate([att_err(f.q_nb, tr.q(tr.t[-1])), tr.bias - f.gyro_bias])
        nees.append(float(e @ np.linalg.solve(f.P, e)))
    lo, hi = chi2.ppf([0.001, 0.999], 6 * runs) / runs
    assert lo < np.mean(nees) < hi, (np.mean(nees), lo, hi)


@pytest.mark.parametrize("kind", KINDS)
def test_heading_and_roll_pitch_updates(kind):
    tr = Truth(w=(0.0, 0.0, 0.3), T=5.0, seed=7)
    f = AttitudeFilter(kind, init_attitude_sigma_deg=5.0)
    f.initialize(qmul(tr.q(0.0), qexp([2 * DEG, 2 * DEG, -3 * DEG])), t=0.0)
    for i, (ti, g) in enumerate(zip(tr.t, tr.gyro)):
        f.predict(g, ti)
        if i % 10 == 0:
            r, p, y = to_euler(tr.q(ti))
            assert f.update_heading(float(y), 0.1 * DEG, ti)
            assert f.update_roll_pitch(float(r), float(p), np.eye(2) * (0.1 * DEG) ** 2, ti)
    assert np.linalg.norm(att_err(f.q_nb, tr.q(tr.t[-1]))) < 0.05 * DEG
    # a heading across the +-180 deg cut is a small residual, not a 360 deg one
    f2 = AttitudeFilter(kind)
    f2.initialize(from_euler(0.0, 0.0, math.radians(179.5)), t=0.0)
    assert f2.update_heading(math.radians(-179.5), 1 * DEG, 0.0)
    assert abs(f2.euler_deg[2]) > 179.0


@pytest.mark.parametrize("kind", KINDS)
def test_magnetometer_update(kind):
    tr = Truth(T=3.0)
    mag_ned = np.array([0.2, 0.02, 0.45])
    # the truth turns in place (no centripetal acceleration): no turn-rate inflation of gravity
    f = AttitudeFilter(kind, gravity_rate_tol_rad_s=10.0)
    f.initialize(qmul(tr.q(0.0), qexp([0, 0, 3 * DEG])), t=0.0)
    acc = tr.acc()
    for i, (ti, g) in enumerate(zip(tr.t, tr.gyro)):
        f.predict(g, ti)
        if i % 5 == 0:
            f.update_gravity(acc[i], ti)
            m = tr.R(ti).inv().apply(mag_ned)[0]
            assert f.update_mag(m, mag_ned, np.eye(3) * 1e-6, ti)
    assert np.linalg.norm(att_err(f.q_nb, tr.q(tr.t[-1]))) < 0.1 * DEG


def test_gravity_noise_adapts_and_far_from_1g_is_skipped():
    f = AttitudeFilter("ekf", history_every=1, gravity_mode="block")
    f.initialize([1, 0, 0, 0], t=0.0)
    f.predict([0, 0, 0], 0.01)
    assert f.update_gravity([0, 0, -G], 0.01)
    f.predict([0, 0, 1.0], 0.02)  # turning at 1 rad/s
    assert f.update_gravity([0, 0, -G], 0.02)
    assert not f.update_gravity([0, 0, -2 * G], 0.02)
    assert f.health["gravity_skipped"] == 1
    var = f.history.innovations("gravity")["innov_var"][:, 0]
    assert var[1] > 10 * var[0]


def test_predict_before_init_backwards_time_and_bad_inputs():
    f = AttitudeFilter()
    f.predict([0.1, 0, 0], 0.0)
    f.predict([0.1, 0, 0], 0.01)
    assert f.health["predict_before_init"] == 2 and not f.health["initialized"]
    assert np.all(np.isnan(f.q_nb))
    f.initialize([1, 0, 0, 0])
    f.predict([0.1, 0, 0], 0.02)
    f.predict([0.1, 0, 0], 0.02)  # repeated
    f.predict([0.1, 0, 0], 0.015)  # backwards
    assert f.health["time_not_increasing"] == 2 and f.health["predicts"] == 1
    assert np.isclose(f.euler_deg[0], math.degrees(0.1 * 0.01))
    for bad in ([0, 0], [np.nan, 0, 0], "abc"):
        with pytest.raises(PolnavError):
            f.predict(bad, 1.0)
    with pytest.raises(PolnavError):
        f.predict([0, 0, 0], float("nan"))
    with pytest.raises(PolnavError):
        f.update_sun([0, 0, 1], [0, 0, 1], np.eye(2), 1.0)
    for sun_body, sun_ned in (([0, 0, np.inf], [0, 0, 1]), ("abc", [0, 0, 1]), ([0, 0, 1], [0, 0]),
                              ([0, 0, 1], [0, 0, 0])):
        with pytest.raises(PolnavError):
            f.update_sun(sun_body, sun_ned, np.eye(3), 1.0)
    with pytest.raises(PolnavError):
        f.update_heading(0.0, -1.0, 1.0)
    with pytest.raises(PolnavError):
        f.initialize([1, 0, 0])
    with pytest.raises(PolnavError):
        AttitudeFilter("kalman")
    for bad in (-0.001, 1.0, "1 ms", None, True):
        with pytest.raises(PolnavError):
            AttitudeFilter(obs_time_sigma_s=bad)
    with pytest.raises(PolnavError):
        run_filter(np.arange(3.0), np.zeros((3, 2)))
    with pytest.raises(PolnavError):
        f.update("sun")


def test_gate_sigma_and_history_export():
    tr = Truth(T=2.0)
    h = run_filter(tr.t, tr.gyro, tr.acc(), tr.sun_obs(), q_nb0=tr.q(0.0), record_every=2, gate_sigma=5.0)
    assert isinstance(h, FilterHistory)
    a = h.to_arrays()
    n = len(h)
    assert a["t"].shape == (n,) and a["q_nb"].shape == (n, 4) and a["P"].shape == (n, 15, 15)
    assert a["euler_deg"].shape == (n, 3) and a["gyro_bias"].shape == (n, 3)
    assert a["gyro_sensitivity"].shape == (n, 3, 3)
    m = a["innov_t"].size
    assert a["innov"].shape == (m, 3) and a["test_ratio"].shape == (m,) and a["accepted"].dtype == bool
    assert set(a["innov_kind"]) == {"sun", "gravity"}
    assert np.all(np.isnan(a["innov"][:, 2]))  # vector innovations are 2-D (tangent plane)
    f = AttitudeFilter(gate_sigma=3.0)
    assert np.isclose(f._gate[1], 9.0)


def test_heading_realignment_and_init_from_roll_pitch_and_heading():
    f = AttitudeFilter("ekf", realign_after=3, init_attitude_sigma_deg=2.0)
    # a roll/pitch fix is a primary once a second one agrees with it: a corrupted first one
    # (40 deg off) and its disagreeing successor start nothing
    f.update_roll_pitch(0.8, -0.05, np.eye(2) * 1e-4, 0.0)
    f.update_heading(math.radians(30.0), 0.01, 0.0)
    f.update_roll_pitch(0.1, -0.05, np.eye(2) * 1e-4, 0.0)
    assert not f.health["initialized"]
    f.update_roll_pitch(0.1, -0.05, np.eye(2) * 1e-4, 0.0)
    assert f.health["initialized"] and f.health["init_source"] == "roll_pitch+heading"
    assert f.update_heading(math.radians(30.0), 0.01, 0.0)
    assert np.allclose(f.euler_deg, np.degrees([0.1, -0.05, math.radians(30.0)]), atol=1e-9)
    # the compass now says 120 deg, again and again: realign after 3 rejections
    results = [f.update_heading(math.radians(120.0), 0.01, 0.0) for _ in range(3)]
    assert results == [False, False, False]
    assert f.health["realignments"] == 1 and f.health["heading_rejected"] == 3
    assert np.isclose(f.euler_deg[2], 120.0) and np.isclose(f.euler_deg[0], math.degrees(0.1))
    assert np.allclose(np.sqrt(np.diag(f.P)[:3]), 2.0 * DEG)
    assert f.update_heading(math.radians(120.5), 0.01, 0.0)


def test_triad_recovers_the_attitude():
    from polnav.filter import triad

    q = Rotation.from_euler("ZYX", [2.0, 0.3, -0.4]).as_quat()[[3, 0, 1, 2]]
    down, sun = np.array([0, 0, 1.0]), SUN_NED
    qe = triad(rot_inv(q, down), down, rot_inv(q, sun), sun)
    assert abs(abs(qe @ q) - 1) < 1e-12
    with pytest.raises(PolnavError):
        triad(down, down, down, down)


def test_vector_update_consistent_with_a_wide_uncertainty_about_the_sun_axis():
    """After fast rotation the attitude about the sun direction is poorly known (10 deg) while
    the sun is measured to 0.2 deg. The UKF's sun update must stay consistent (NEES about 3,
    like the EKF): its sigma points once used the model's residual at ``q_hat (x) Exp(dtheta_i)``,
    whose invariant axis is the predicted sun direction rather than the measured one, and with
    the innovation angle that tilt leaked the sun-axis uncertainty into the observed components
    (NEES about 8, and on real IMU data 2.5 times the EKF's error)."""
    from polnav.filter.ekf import ErrorStateEKF
    from polnav.filter.imu_noise import DEFAULT_IMU
    from polnav.filter.models import VectorModel
    from polnav.filter.ukf import UsqueUKF, _vector_sigmas

    rng = np.random.default_rng(0)
    sa, sp, sn = 10 * DEG, 2 * DEG, 0.2 * DEG
    nees = {"ekf": [], "ukf": []}
    for _ in range(150):
        qt = qnorm(rng.standard_normal(4))
        m = rot_inv(qt, SUN_NED)
        t1 = np.cross(m, [1.0, 0, 0])
        t1 /= np.linalg.norm(t1)
        B = np.column_stack([m, t1, np.cross(m, t1)])
        P3 = B @ np.diag([sa**2, sp**2, sp**2]) @ B.T
        P = np.zeros((6, 6))
        P[:3, :3] = P3
        P[3:, 3:] = np.eye(3) * 1e-6
        d = np.linalg.cholesky(P3) @ rng.standard_normal(3)
        qh = tuple(qmul(qt, qexp(-d)))  # q_true = q_hat (x) Exp(d)
        mm = m + B[:, 1:] @ (sn * rng.standard_normal(2))
        model = VectorModel(mm, SUN_NED, sn**2 * (np.eye(3) - np.outer(mm, mm) / (mm @ mm)))
        if len(nees["ukf"]) == 0:  # noise-free: the measured value is the sigma function at the truth
            exact = VectorModel(m, SUN_NED, sn**2 * np.eye(3))
            z, hs = -exact.predict(qh), _vector_sigmas(exact, np.vstack([d, np.zeros(3)]))
            assert np.allclose(hs[0], z, atol=1e-12) and np.allclose(hs[1], 0.0)
        for kind, be in (("ekf", ErrorStateEKF(DEFAULT_IMU)), ("ukf", UsqueUKF(DEFAULT_IMU))):
            be.reset(qh, np.zeros(3), P)
            be.update(model)
            err = qlog(qmul(qconj(np.array(be.q)), qt))
            nees[kind].append(err @ np.linalg.solve(be.P[:3, :3], err))
    assert np.mean(nees["ekf"]) < 4.0
    assert np.mean(nees["ukf"]) < 4.0


def _tilt_err(q_est, q_true):
    """Angle (rad) between the estimated and the true body down directions."""
    d_est = np.array([rot_inv(q, [0.0, 0.0, 1.0]) for q in np.atleast_2d(q_est)])
    d_true = np.array([rot_inv(q, [0.0, 0.0, 1.0]) for q in np.atleast_2d(q_true)])
    return np.arccos(np.clip(np.sum(d_est * d_true, axis=-1), -1.0, 1.0))


def test_inertial_gravity_averages_out_linear_acceleration_that_biases_the_block_mode():
    """An IMU 0.2 m off the axis of a body spinning at 2 rad/s (a centripetal acceleration that is
    constant in body, zero-mean in NED) and shaken in NED (zero-mean): every block's gravity
    direction is tilted by the centripetal term (~5 deg here), the average over tau in the
    gyro-turned frame only by what survives it, ``a_c`` turned and shrunk by ``1 / (1 + i w tau)``
    (~0.9 deg at tau = 3 s)."""
    w = np.array([0.4, -0.3, 2.0])
    tr = Truth(w=w, T=40.0, rate=100.0, seed=7, arw=0.005 * DEG)
    a_cen = np.cross(w, np.cross(w, [0.2, 0.1, 0.0]))
    shake_ned = (np.outer(np.sin(2 * math.pi * 1.3 * tr.t), [1.5, 0.0, 0.0])
                 + np.outer(np.sin(2 * math.pi * 0.7 * tr.t + 1.0), [0.0, 1.0, 0.8]))
    f_true = tr.acc()
    acc = tr.acc(sigma=0.05) + a_cen + tr.R(tr.t).inv().apply(shake_ned)
    tau = 3.0

    def tilt_by(extra):  # RMS tilt of the specific force direction by a body-frame extra term
        fe = f_true + extra
        c = np.sum(f_true * fe, axis=1) / np.linalg.norm(f_true, axis=1) / np.linalg.norm(fe, axis=1)
        return float(np.sqrt(np.mean(np.arccos(np.clip(c, -1.0, 1.0)) ** 2)))

    s = np.arange(0.0, 10 * tau, 0.005)
    wts = np.exp(-s / tau) / np.exp(-s / tau).sum()
    resid = wts @ Rotation.from_rotvec(-np.outer(s, w)).apply(a_cen)  # the average's steady state
    pred_block, pred_avg = tilt_by(a_cen), tilt_by(resid)
    assert pred_block > 4.0 * DEG and pred_avg < 0.2 * pred_block
    q0 = qmul(tr.q(0.0), qexp([3 * DEG, -2 * DEG, 0.0]))
    # no turn-rate inflation (the same for both): the spin is not a coordinated turn here
    kw = {"q_nb0": q0, "gravity_rate_tol_rad_s": 100.0, "gyro_bias_walk_rad_s_rts": 1e-7, "gravity_tau_s": tau}
    err = {}
    for mode in ("block", "inertial"):
        h = run_filter(tr.t, tr.gyro, acc, (), gravity_mode=mode, **kw)
        late = h.t > 20.0
        err[mode] = float(np.sqrt(np.mean(_tilt_err(h.q_nb[late], tr.q(h.t[late])) ** 2)))
        assert h.health["gravity_accepted"] > 0
    msg = {k: v / DEG for k, v in err.items()}
    assert err["block"] > 0.8 * pred_block, msg
    assert err["inertial"] < pred_avg + 0.3 * DEG and err["inertial"] < 0.25 * err["block"], msg


@pytest.mark.parametrize("kind", KINDS)
def test_inertial_gravity_with_delayed_observations_replays_exactly(kind):
    """gravity_mode='inertial': late sun vectors (fused by replay, which re-runs the averaged
    gravity samples after them) and late accelerometer samples give the zero-latency result."""
    tr = Truth(T=5.0, rate=200.0, seed=4, arw=0.01 * DEG, bias=(0.2 * DEG, 0, 0))
    acc = tr.acc(sigma=0.3)
    late, h1, h0 = run_late_and_now(tr, acc, kind=kind, q_nb0=tr.q(0.0), gravity_mode="inertial", gravity_tau_s=1.0)
    assert h0.health["gravity_accepted"] == h1.health["gravity_accepted"] >= 10
    # the averages were fused at the same times (the innovations recorded differ: they are the
    # first fusion's, before the late sun vector corrected the state)
    assert np.allclose(h1.innovations("gravity")["innov_t"], h0.innovations("gravity")["innov_t"])

    # accelerometer samples 50 ms late (each inserted at its own time by replay): the same end
    def feed(delay):
        f = AttitudeFilter(kind, gravity_mode="inertial", gravity_tau_s=1.0)
        f.initialize(tr.q(0.0), t=0.0)
        pending = []
        for i, (ti, g) in enumerate(zip(tr.t, tr.gyro)):
            f.predict(g, ti)
            if i % 4 == 3:
                pending.append((ti + delay, ti, acc[i]))
            while pending and pending[0][0] <= ti + 1e-12:
                _, ts, a = pending.pop(0)
                f.update_gravity(a, ts)
            for o in late:  # the sun vectors on time
                if abs(o.t - ti) < 0.5 / 200:
                    f.update(o)
        for _, ts, a in pending:  # the last ones arrive after the gyro's end
            f.update_gravity(a, ts)
        return f

    f0, f1 = feed(0.0), feed(0.05)
    assert f1.health["delayed"] > 50 and f1.health["gravity_accepted"] == f0.health["gravity_accepted"]
    assert np.all(np.abs(att_err(f1.q_nb, f0.q_nb)) < 1e-6 * np.sqrt(np.diag(f0.P)[:3]))


def _coordinated_turn(bank_deg=30.0, V=15.0, T=20.0, rate=100.0, seed=0, arw=0.0):
    """A level coordinated turn at bank ``phi`` and airspeed ``V`` (along body x): yaw rate
    ``psi' = g tan(phi) / V``, body rate ``psi' [0, sin phi, cos phi]`` (constant), specific force
    ``omega x (V e_x) - R.T g = [0, 0, -g / cos(phi)]``: no lateral component, "level"."""
    phi = bank_deg * DEG
    psi_dot = G * math.tan(phi) / V
    w = psi_dot * np.array([0.0, math.sin(phi), math.cos(phi)])
    tr = Truth(w=w, q0=from_euler(phi, 0.0, 0.7), T=T, rate=rate, seed=seed, arw=arw)
    f = tr.R(tr.t).inv().apply([0.0, 0.0, -G]) + V * np.cross(w, [1.0, 0.0, 0.0])
    return tr, f


def test_airspeed_compensation_removes_the_coordinated_turn_tilt_of_block_gravity():
    """Block gravity in a steady 30 deg coordinated turn: without the airspeed the specific force
    says "level" and the estimate is pulled toward it; with the airspeed, its centripetal term
    ``omega x (V e_x)`` is removed and the tilt converges to the truth from a 3 deg error (ideal
    gyro, accelerometer noise 0.05 m/s^2: the tolerance is 4 sigma of the filter's own tilt
    covariance plus 0.05 deg)."""
    V = 15.0
    tr, f = _coordinated_turn(30.0, V, T=20.0)
    assert np.allclose(f[:, :2], 0.0, atol=1e-9)  # no lateral specific force
    acc = f + 0.05 * tr.rng.normal(size=f.shape)
    q0 = qmul(tr.q(0.0), qexp([3 * DEG, -2 * DEG, 0.0]))
    kw = {"q_nb0": q0, "gravity_mode": "block", "gyro_bias_walk_rad_s_rts": 1e-7}
    h0 = run_filter(tr.t, tr.gyro, acc, (), **kw)
    h1 = run_filter(tr.t, tr.gyro, acc, (), airspeed_m_s=V, **kw)
    hv = run_filter(tr.t, tr.gyro, acc, (), airspeed_m_s=np.full(tr.t.size, V), **kw)
    late = h0.t > 15.0
    e0 = _tilt_err(h0.q_nb[late], tr.q(h0.t[late]))
    e1 = _tilt_err(h1.q_nb[late], tr.q(h1.t[late]))
    assert np.allclose(hv.q_nb, h1.q_nb)  # a scalar and a constant array are the same
    assert h1.health["gravity_accepted"] > 500 and h1.health["gravity_skipped"] == 0
    # the tilt covariance: P's attitude block across the body down direction (yaw is unobserved)
    from polnav.geometry import tangent_basis

    Tb = tangent_basis(rot_inv(h1.q_nb[-1], [0.0, 0.0, 1.0]))
    sig = math.sqrt(float(np.max(np.linalg.eigvalsh(Tb.T @ h1.P[-1][:3, :3] @ Tb))))
    assert sig < 0.5 * DEG
    assert e0.min() > 5 * DEG, e0.min() / DEG  # biased toward level (the truth is 30 deg bank)
    assert e1.max() < 4 * sig + 0.05 * DEG, (e1.max() / DEG, sig / DEG)


@pytest.mark.parametrize("mode", ["block", "inertial"])
@pytest.mark.parametrize("corrected", [False, True])
def test_airspeed_compensated_gravity_replays_delayed_observations_exactly(mode, corrected):
    """With an airspeed, late sun vectors (replayed) give the zero-latency result: the
    compensation of every replayed sample is rebuilt from the rate and bias of its own time."""
    tr, f = _coordinated_turn(25.0, 15.0, T=5.0, rate=200.0, seed=4, arw=0.01 * DEG)
    tr.gyro = tr.gyro + np.array([0.0, 0.2 * DEG, -0.1 * DEG])
    acc = f + 0.3 * tr.rng.normal(size=f.shape)
    speed = 15.0 + 0.5 * np.sin(tr.t)
    _, h1, h0 = run_late_and_now(tr, acc, q_nb0=tr.q(0.0), gravity_mode=mode, airspeed_m_s=speed,
                                 gravity_airspeed_bias_corrected=corrected)
    assert h0.health["gravity_accepted"] == h1.health["gravity_accepted"] >= 10


def test_bad_airspeed_is_rejected():
    f = AttitudeFilter("ekf", gravity_mode="block")
    f.initialize([1.0, 0.0, 0.0, 0.0], t=0.0)
    f.predict([0.0, 0.0, 0.1], 0.01)
    for bad in (-1.0, math.nan, math.inf, "fast", [15.0, 15.0]):
        with pytest.raises(PolnavError):
            f.update_gravity([0.0, 0.0, -G], airspeed_m_s=bad)
    assert f.update_gravity([0.0, 0.0, -G], airspeed_m_s=0.0)
    for bad in (-2.0, math.nan, "x"):
        with pytest.raises(PolnavError):
            AttitudeFilter("ekf", gravity_airspeed_sigma_m_s=bad)
    t = np.arange(0.0, 1.0, 0.01)
    gyro, acc = np.zeros((t.size, 3)), np.tile([0.0, 0.0, -G], (t.size, 1))
    for bad in (-1.0, np.full(t.size - 1, 15.0), np.r_[np.full(t.size - 1, 15.0), np.nan],
                np.r_[np.full(t.size - 1, 15.0), -0.1], "x"):
        with pytest.raises(PolnavError):
            run_filter(t, gyro, acc, (), q_nb0=[1.0, 0.0, 0.0, 0.0], airspeed_m_s=bad)


def test_overriding_the_gyro_noise_keeps_the_rest_of_the_imu_model():
    """gyro_noise / gyro_bias_walk replace only themselves: the preset's sensitivity error and
    accelerometer figure stay (they once fell back to zero)."""
    base = ImuNoise.preset("bmi088")
    f = AttitudeFilter(imu="bmi088", gyro_noise_rad_s_rthz=1e-4)
    assert f.imu.gyro_noise == 1e-4 and f.imu.gyro_bias_walk == base.gyro_bias_walk
    assert f.imu.gyro_scale_sigma == base.gyro_scale_sigma > 0 and f.imu.acc_noise == base.acc_noise


def test_realignment_waits_for_two_rejected_observations_that_agree():
    """The 5th rejection in a row is a corrupted fix: realigning to it would be wrong; the next
    rejected (clean) one asks for a correction the corrupted one did not, and the one after
    agrees with it: the realignment comes then, and from a clean fix."""
    tr = Truth(T=4.0, seed=5)
    wrong = qmul(qexp([0, 0, 60 * DEG]), tr.q(0.0))
    obs = tr.sun_obs(sigma=0.1 * DEG)
    bad = obs[4]  # the fifth: 30 deg off about the body's x axis
    obs[4] = make_observation("sun", bad.t, rot(qexp([30 * DEG, 0, 0]), bad.z), bad.cov, bad.ref)
    f = AttitudeFilter("ekf", init_attitude_sigma_deg=1.0, realign_after=5, gravity_rate_tol_rad_s=10.0)
    f.initialize(wrong, t=0.0)
    _spin_run(f, tr, obs, tr.acc(sigma=0.02))
    assert f.health["realignments"] == 1 and f.health["sun_rejected"] == 7
    assert np.linalg.norm(att_err(f.q_nb, tr.q(tr.t[-1]))) < 0.5 * DEG


def test_roll_pitch_realignment_recovers_a_wrong_tilt():
    """A start 20 deg off in roll: the horizon's fixes are all rejected at first; at the
    realign_after-th (agreeing with the one before) roll and pitch are reset from it, the yaw
    kept; the later fixes are accepted and hold the truth."""
    tr = Truth(T=3.0, seed=6)
    wrong = qmul(tr.q(0.0), qexp([20 * DEG, 0, 0]))
    obs = []
    for tk in np.arange(0.0, 3.0, 0.1):
        r, p, _ = to_euler(tr.q(tk))
        obs.append(make_observation("roll_pitch", float(tk), [float(r), float(p)], np.eye(2) * (0.2 * DEG) ** 2))
    f = AttitudeFilter("ekf", init_attitude_sigma_deg=1.0, realign_after=5)
    f.initialize(wrong, t=0.0)
    k = 0
    for ti, g in zip(tr.t, tr.gyro):
        f.predict(g, ti)
        while k < len(obs) and obs[k].t <= ti + 1e-9:
            yaw_before = f.euler_deg[2]
            accepted = f.update(obs[k])
            if k < 4:
                assert not accepted and f.health["realignments"] == 0
            if k == 4:  # the fifth rejection realigns: roll/pitch from it, the yaw kept
                assert not accepted and f.health["realignments"] == 1
                assert np.isclose(f.euler_deg[2], yaw_before, atol=1e-9)
                assert np.allclose(f.euler_deg[:2], np.degrees(obs[k].z), atol=1e-9)
            if k > 5:
                assert accepted
            k += 1
    assert f.health["roll_pitch_rejected"] == 5
    r_true, p_true, _ = np.degrees(to_euler(tr.q(tr.t[-1])))
    assert max(abs(f.euler_deg[0] - r_true), abs(f.euler_deg[1] - p_true)) < 0.5


def test_a_start_from_late_observations_begins_at_their_time():
    """With every camera observation 200 ms late, the filter starts from the first ones at their
    own time, the gyro samples since kept and propagated: no observation is too old, and the run
    is the on-time run (roll/pitch and sun fixes only, so both start from the same pair)."""
    tr = Truth(T=4.0, rate=200.0, seed=7, arw=0.01 * DEG)
    late = tr.sun_obs(sigma=0.1 * DEG, latency=0.2)
    for tk in np.arange(0.0, tr.t[-1] - 0.2, 0.1):
        r, p, _ = to_euler(tr.q(tk))
        late.append(make_observation("roll_pitch", float(tk), np.array([float(r), float(p)]) + 0.1 * DEG,
                                         np.eye(2) * (0.2 * DEG) ** 2, t_arrival=float(tk) + 0.2))
    now = [make_observation(o.kind, o.t, o.z, o.cov, o.ref) for o in late]
    h0 = run_filter(tr.t, tr.gyro, None, now, kind="ekf")
    h1 = run_filter(tr.t, tr.gyro, None, late, kind="ekf")
    assert h0.health["init_source"] == h1.health["init_source"] == "roll_pitch+sun"
    assert h1.health["too_old"] == 0 and h1.health["delayed"] > 0
    for kind in ("sun", "roll_pitch"):
        assert h1.health[f"{kind}_accepted"] == h0.health[f"{kind}_accepted"]
    err = att_err(h1.q_nb[-1], h0.q_nb[-1])
    assert np.all(np.abs(err) < 1e-6 * np.sqrt(np.diag(h1.P[-1])[:3]))
    assert np.allclose(h1.P[-1], h0.P[-1], rtol=1e-6, atol=1e-15)


@pytest.mark.parametrize("kind", KINDS)
def test_gyro_sensitivity_is_estimated_within_its_covariance(kind):
    """A BMI088 (scale +-1 %, cross-axis +-1 %) over a 60 s simulated flight with sun and horizon
    fixes: the correction C = (I + S)^-1 - I is learned (its error a fraction of the prior's)
    and within 4 sigma of its covariance, element by element."""
    from polnav.sim import (
        BMI088,
        roll_pitch_observations,
        simulate_flight,
        sun_observations,
    )

    fl = simulate_flight(60.0, 100.0, 0, imu=BMI088)
    obs = list(sun_observations(fl, 10.0, seed=1)) + list(roll_pitch_observations(fl, 10.0, 0.25, seed=2))
    h = run_filter(fl.t, fl.gyro_meas, fl.acc_meas, obs, kind=kind, imu="bmi088", record_every=100)
    eye = np.eye(3)
    c_true = np.linalg.inv(eye + fl.gyro_sensitivity_true) - eye
    c_est = np.linalg.inv(eye + h.gyro_sensitivity[-1]) - eye
    sig = np.sqrt(np.diag(h.P[-1])[6:]).reshape(3, 3)
    assert np.all(np.abs(c_est - c_true) < 4 * sig), ((c_est - c_true) / sig)
    assert np.sqrt(np.mean((c_est - c_true) ** 2)) < 0.3 * np.sqrt(np.mean(c_true**2))
    assert np.all(sig < 0.5 * ImuNoise.preset("bmi088").gyro_scale_sigma)


def test_the_six_state_filter_without_the_sensitivity():
    tr = Truth(T=2.0)
    for kw in ({"estimate_gyro_sensitivity": False}, {"imu": ImuNoise(gyro_noise=1e-4, gyro_bias_walk=1e-6)}):
        f = AttitudeFilter(**kw)
        assert not f.estimates_sensitivity
        f.initialize(tr.q(0.0), t=0.0)
        for ti, g in zip(tr.t[1:], tr.gyro[1:]):
            f.predict(g, ti)
        assert f.P.shape == (6, 6) and np.all(f.gyro_sensitivity == 0.0)
    assert AttitudeFilter().estimates_sensitivity and AttitudeFilter().P.shape == (15, 15)


def test_ekf_transition_matches_finite_differences_of_the_propagation():
    """F's bias and sensitivity columns: the attitude error one step of propagation gives a
    perturbed bias or correction, to first order (F takes J_r(w dt) as I: a relative error of
    order |w dt|)."""
    from polnav.filter.ekf import ErrorStateEKF

    noise = ImuNoise.preset("bmi088")
    omega, dt, eps = np.array([0.6, -0.4, 0.9]), 0.01, 1e-7
    c0 = tuple(np.random.default_rng(3).uniform(-0.01, 0.01, 9))

    def step(db=(0.0,) * 3, dc=(0.0,) * 9):
        be = ErrorStateEKF(noise, 15)
        be.reset((0.9, 0.1, -0.3, 0.2), [0.01, -0.02, 0.005], np.eye(15) * 1e-4, np.add(c0, dc))
        be.b = be.b + db  # the truth's bias is b_hat + db
        be.predict(omega, dt)
        return be

    ref = step()
    F = ref.kf.F
    for k in range(12):
        d = np.zeros(12)
        d[k] = eps
        pert = step(d[:3], d[3:])
        col = qlog(qmul(qconj(np.array(ref.q)), np.array(pert.q))) / eps
        assert np.linalg.norm(col - F[:3, 3 + k]) < np.linalg.norm(omega) * dt * np.linalg.norm(F[:3, 3 + k]), (k, col)


@pytest.mark.parametrize("kind", KINDS)
def test_timestamp_uncertainty_keeps_fast_turns_from_rejecting_good_fixes(kind):
    """At 10 rad/s, sun fixes whose stamps jitter by 2 ms (1 sigma) are 1.1 deg (1 sigma) off the
    attitude at their stamp, eleven times their 0.1 deg noise: with no timestamp uncertainty
    the gate throws most of them out; with obs_time_sigma_s = 2 ms about as many pass as the
    gate's probability says, and the attitude error stays within a few sigma."""
    tr = Truth(w=(3.0, -4.0, 8.5), rate=400.0, T=6.0, seed=2)
    jitter = np.random.default_rng(3).normal(0.0, 0.002, 60)
    late = [make_observation(o.kind, o.t + dt, o.z, o.cov, o.ref)
            for o, dt in zip(tr.sun_obs(every=0.1, sigma=0.1 * DEG, t0=0.05), jitter)]
    rejected = {}
    for st in (0.0, 0.002):
        h = run_filter(tr.t, tr.gyro, None, late, kind=kind, q_nb0=tr.q(0.0), obs_time_sigma_s=st,
                       estimate_gyro_sensitivity=False, realign_after=0,
                       imu=ImuNoise(gyro_noise=1e-5, gyro_bias_walk=1e-7))
        rejected[st] = h.health["sun_rejected"]
        if st:
            err = np.linalg.norm(att_err(h.q_nb[-1], tr.q(h.t[-1])))
            assert err < 4 * np.sqrt(np.linalg.eigvalsh(h.P[-1][:3, :3])[-1]), err / DEG
    assert rejected[0.0] > 0.5 * len(late) and rejected[0.002] <= 2, rejected
