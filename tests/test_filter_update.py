"""The EKF's compiled measurement update (propagation.ekf_update) against filterpy's, the
reference: the same acceptances, counters, realignments and rows, the values to rounding
(another summation order; docs/filter.md derives the 1e-9 tolerance)."""

import numpy as np
import pytest

from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter
from polnav.filter.models import EulerModel, VectorModel, gravity_model
from polnav.observations import HeadingObservation, RollPitchObservation, SunObservation, make_observations

TOL = 1e-9


def _same_history(ha, hb):
    """The same rows, kinds and acceptances; the values within TOL (P relative to sqrt(P_ii P_jj))."""
    a, b = ha.to_arrays(), hb.to_arrays()
    np.testing.assert_array_equal(a["t"], b["t"])
    np.testing.assert_array_equal(a["innov_kind"], b["innov_kind"])
    np.testing.assert_array_equal(a["accepted"], b["accepted"])
    np.testing.assert_allclose(a["q_nb"], b["q_nb"], rtol=0, atol=TOL)
    np.testing.assert_allclose(a["gyro_bias"], b["gyro_bias"], rtol=0, atol=TOL)
    np.testing.assert_allclose(a["innov"], b["innov"], rtol=0, atol=TOL)
    np.testing.assert_allclose(a["innov_var"], b["innov_var"], rtol=TOL)
    np.testing.assert_allclose(a["nis"], b["nis"], rtol=TOL)
    np.testing.assert_allclose(a["test_ratio"], b["test_ratio"], rtol=TOL)
    d = np.einsum("kii->ki", b["P"])
    assert np.all(np.abs(a["P"] - b["P"]) <= TOL * np.sqrt(d[:, :, None] * d[:, None, :]))


def _scenario(compiled: bool, sensitivity: bool, mode: str) -> AttitudeFilter:
    """Gyro samples with sun, heading, roll/pitch, magnetometer and gravity updates, late ones,
    outliers (rejected) and a run of corrupted sun fixes (a realignment)."""
    rng = np.random.default_rng(7)
    f = AttitudeFilter("ekf", estimate_gyro_sensitivity=sensitivity, gravity_mode=mode, history_every=4,
                       realign_after=3)
    f._be.compiled_update = compiled
    f.initialize([0.9, 0.1, -0.2, 0.3], t=0.0)
    sun_ned = np.array([0.5, 0.5, -0.6])
    for k in range(1, 1600):
        t = k * 0.0025
        f.predict(rng.normal(0.0, 0.6, 3), t)
        if k % 8 == 0:
            f.update_gravity(np.array([0.3, -0.2, -9.8]) + rng.normal(0.0, 0.3, 3), t)
        if k % 40 == 0:
            sb = [1.0, 0.2, -0.5] if not 800 <= k < 1000 else [-0.3, 1.0, 0.4]  # corrupted: realigns
            f.update(SunObservation(t=t - 0.013 * (k % 80 == 0), sun_body=sb, cov_body=np.eye(3) * 1e-4,
                                    sun_ned=sun_ned))
        if k % 40 == 10:
            f.update(RollPitchObservation(t=t - 0.0011, roll_pitch_rad=[0.1, -0.2], cov_rad2=[[1e-4, 2e-5], [2e-5, 2e-4]]))
        if k % 40 == 20:
            f.update(HeadingObservation(t=t, heading_rad=1.0 + 2.0 * (k % 200 == 20), var_rad2=1e-4))  # outliers
        if k % 40 == 30:
            f.update_mag([0.2, 0.1, 0.4], [0.22, 0.0, 0.42], np.eye(3) * 1e-4)
    return f


@pytest.mark.parametrize("sensitivity, mode", [(True, "inertial"), (False, "inertial"), (False, "block")])
def test_compiled_update_is_filterpys(sensitivity, mode):
    fa, fb = _scenario(True, sensitivity, mode), _scenario(False, sensitivity, mode)
    ha, hb = fa.health, fb.health
    assert {k: v for k, v in ha.items() if not k.endswith("ratio")} == {
        k: v for k, v in hb.items() if not k.endswith("ratio")}
    assert ha["realignments"] >= 1 and ha["heading_rejected"] >= 1 and ha["delayed"] >= 10
    for k in ha:
        if k.endswith("ratio"):
            np.testing.assert_allclose(ha[k], hb[k], rtol=TOL)
    np.testing.assert_allclose(fa.q_nb, fb.q_nb, rtol=0, atol=TOL)
    np.testing.assert_allclose(fa.gyro_bias, fb.gyro_bias, rtol=0, atol=TOL)
    d = np.diag(fb.P)
    assert np.all(np.abs(fa.P - fb.P) <= TOL * np.sqrt(np.outer(d, d)))
    _same_history(fa.history, fb.history)


def test_checked_models_are_the_checked_ones():
    """The models update(obs) builds without checking again equal the checked constructors'."""
    rng = np.random.default_rng(2)
    sun = make_observations("sun", [0.1, 0.2], rng.normal(size=(2, 3)), np.eye(3) * 1e-4, ref=[0.5, 0.5, -0.6])
    for o in sun:
        a = VectorModel(o.sun_body, o.sun_ned, o.cov_body, name="sun")
        b = VectorModel(o.sun_body, o.sun_ned, o.cov_body, name="sun", checked=True)
        assert a._m == b._m and a._r == b._r and np.array_equal(a.R, b.R) and np.array_equal(a.params, b.params)
    rp = make_observations("roll_pitch", [0.1], [[3.1, 0.2]], [[1e-4, 1e-5], [1e-5, 2e-4]])[0]
    a = EulerModel((0, 1), rp.roll_pitch_rad, rp.cov_rad2)
    b = EulerModel((0, 1), rp.roll_pitch_rad, rp.cov_rad2, checked=True)
    assert np.array_equal(a.z, b.z) and np.array_equal(a.R, b.R)
    a, b = gravity_model([0.3, -0.2, -9.8], 0.01), gravity_model((0.3, -0.2, -9.8), 0.01, checked=True)
    assert a._m == b._m and np.array_equal(a.R, b.R)
    with pytest.raises(PolnavError, match="positive definite"):
        EulerModel((0, 1), [0.1, 0.2], np.zeros((2, 2)), checked=True)
    with pytest.raises(PolnavError, match="indices"):
        EulerModel((3,), [0.1], [[1.0]])


@pytest.mark.parametrize("latency_s, offset_s", [(0.0, 0.0), (0.03, 0.0011)])
def test_compiled_runs_fuse_the_gravity_average_as_filterpys_update_between_them(latency_s, offset_s):
    """A replay's blocks: the EKF's kernel fusing the inertial average inside its runs (and the
    camera's updates, on time or 30 ms late between samples, compiled) against filterpy's
    update with the runs stopping at each fusion."""
    from polnav.pipeline import ImuBlock, Pipeline
    from polnav.sim import simulate_flight, sun_observations

    fl = simulate_flight(8.0, 400.0, seed=3)
    obs = sorted(sun_observations(fl, 10.0, latency_s=latency_s, t0_s=offset_s, outlier_fraction=0.1, seed=4),
                 key=lambda o: o.t_arrival)
    hists = []
    for compiled in (True, False):
        f = AttitudeFilter("ekf", history_every=8)
        f._be.compiled_update = compiled
        hists.append((Pipeline(f, gravity_every=8).run([ImuBlock(fl.t, fl.gyro_meas, fl.acc_meas)], obs), f))
    (ha, fa), (hb, fb) = hists
    assert {k: v for k, v in ha.health.items() if not k.endswith("ratio")} == {
        k: v for k, v in hb.health.items() if not k.endswith("ratio")}
    assert ha.health["gravity_accepted"] > 20 and ha.health["sun_rejected"] >= 1
    _same_history(ha, hb)
    np.testing.assert_allclose(fa._last_down[1], fb._last_down[1], rtol=0, atol=TOL)
