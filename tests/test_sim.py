"""polnav.sim: flight truth kinematics, IMU model, fast-path and rendered observations."""

from dataclasses import replace

import numpy as np
import pytest

from polnav.errors import PolnavError
from polnav.geometry import STANDARD_GRAVITY_M_S2
from polnav.geometry import euler_zyx_to_matrix
from polnav.observations import Observation
from polnav.sim import (
    BMI088,
    ICM42688P,
    heading_observations,
    rendered_observations,
    roll_pitch_observations,
    simulate_flight,
    sun_observations,
    sun_observations_along,
)

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def flight():
    return simulate_flight(60.0, 400.0, seed=1)


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _quat_angle(q1, q2):
    """Angle (rad) of the rotation between scalar-first unit quaternions (rows)."""
    q1, q2 = np.broadcast_arrays(np.atleast_2d(q1), np.atleast_2d(q2))
    w = np.sum(q1 * q2, axis=-1)  # scalar part of conj(q1) (x) q2
    v = q1[:, :1] * q2[:, 1:] - q2[:, :1] * q1[:, 1:] - np.cross(q1[:, 1:], q2[:, 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))  # accurate at small angles


def test_integrating_body_rates_reproduces_attitude(flight):
    # omega_body[k] is the delta-angle rate over (t[k-1], t[k]] (stamped at the end of its
    # interval): q[k+1] = q[k] (x) exp(omega[k+1] dt), sequentially from q[0] over the minute
    dt = flight.dt
    th = np.linalg.norm(flight.omega_body, axis=1) * dt
    ax = flight.omega_body / np.where(th > 0, np.linalg.norm(flight.omega_body, axis=1), 1.0)[:, None]
    dq = np.column_stack([np.cos(th / 2), ax * np.sin(th / 2)[:, None]])
    q = tuple(flight.q_nb[0])
    out = np.empty_like(flight.q_nb)
    out[0] = q
    for k in range(flight.n - 1):
        q = _qmul(q, dq[k + 1])
        out[k + 1] = q
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    assert _quat_angle(out, flight.q_nb).max() < 1e-9


def test_ideal_gyro_drives_the_filter_along_the_truth():
    # the filter holds a gyro sample over (t_previous, t] (AttitudeFilter.predict), the
    # simulator's delta-angle convention: from the true q[0], the ideal gyro alone (no
    # observations) must carry the filter along the truth, to rounding, through manoeuvres
    from polnav.pipeline import run_filter

    f = simulate_flight(20.0, 200.0, seed=1, imu=ICM42688P.ideal(), vibration_m_s2=0.0)
    assert np.linalg.norm(f.omega_body, axis=1).max() > 30 * DEG
    h = run_filter(f.t, f.gyro_meas, None, [], kind="ekf", q_nb0=f.q_nb[0])
    assert len(h.t) > 0.9 * f.n
    assert _quat_angle(h.q_nb, f.q_at(h.t)).max() < 1e-10


def test_attitude_matches_euler_and_conventions(flight):
    R = euler_zyx_to_matrix(flight.roll, flight.pitch, flight.yaw)
    assert np.abs(R - flight.R_nb).max() < 1e-12
    assert np.all(flight.q_nb[:, 0] >= 0)
    assert np.allclose(np.linalg.norm(flight.q_nb, axis=1), 1.0, atol=1e-12)
    # the delta-angle rate omega_body[k] over (t[k-1], t[k]] equals the ZYX kinematics at that
    # interval's midpoint, to O(dt^2)
    e = np.column_stack([flight.roll, flight.pitch, flight.yaw])
    de = np.diff(e, axis=0) / flight.dt
    m = 0.5 * (e[1:] + e[:-1])
    r, p = m[:, 0], m[:, 1]
    w = np.column_stack([de[:, 0] - de[:, 2] * np.sin(p), de[:, 1] * np.cos(r) + de[:, 2] * np.sin(r) * np.cos(p),
                         -de[:, 1] * np.sin(r) + de[:, 2] * np.cos(r) * np.cos(p)])
    assert np.abs(w - flight.omega_body[1:]).max() < 1e-4
    # q_at: exact at the samples, and between samples k and k+1 at the constant rate omega[k+1]
    k = np.array([0, 1234, flight.n - 2, flight.n - 1])
    assert _quat_angle(flight.q_at(flight.t[k]), flight.q_nb[k]).max() < 1e-12
    k = np.flatnonzero(np.linalg.norm(flight.omega_body, axis=1) > 10 * DEG)[100]  # in a manoeuvre
    qm = flight.q_at(flight.t[k] + 0.5 * flight.dt)
    half = 0.5 * np.linalg.norm(flight.omega_body[k + 1]) * flight.dt
    assert _quat_angle(qm, flight.q_nb[[k]]) == pytest.approx(half, rel=1e-9, abs=1e-15)
    assert _quat_angle(qm, flight.q_nb[[k + 1]]) == pytest.approx(half, rel=1e-9, abs=1e-15)
    # ...at the midpoint exactly: q[k] (x) exp(omega[k+1] dt / 2), the old convention's
    # q[k] (x) exp(omega[k] dt / 2) is off by dt / 2 times the change of rate
    th = half
    ax = flight.omega_body[k + 1] / np.linalg.norm(flight.omega_body[k + 1])
    expected = np.array(_qmul(flight.q_nb[k], np.concatenate([[np.cos(th / 2)], ax * np.sin(th / 2)])))
    assert _quat_angle(qm, expected)[0] < 1e-12


def test_velocity_position_and_acceleration_consistent(flight):
    assert np.allclose(np.linalg.norm(flight.vel_ned, axis=1), flight.speed_m_s)
    # a_ned is the derivative of v_ned (central differences, O(dt^2))
    dv = (flight.vel_ned[2:] - flight.vel_ned[:-2]) / (2 * flight.dt)
    assert np.abs(dv - flight.acc_ned[1:-1]).max() < 2e-3
    dp = np.diff(flight.pos_ned, axis=0) / flight.dt
    assert np.abs(dp - 0.5 * (flight.vel_ned[1:] + flight.vel_ned[:-1])).max() < 1e-9
    # f_body = R^T (a - g)
    f = np.einsum("nji,nj->ni", flight.R_nb, flight.acc_ned - np.array([0.0, 0.0, STANDARD_GRAVITY_M_S2]))
    assert np.abs(f - flight.f_body).max() < 1e-9


def test_straight_level_specific_force_is_minus_g():
    f = simulate_flight(10.0, 400.0, seed=2, level_start_s=5.0, vibration_m_s2=0.0)
    level = f.t < 5.0 - 1e-9
    assert np.abs(f.f_body[level] - [0.0, 0.0, -STANDARD_GRAVITY_M_S2]).max() < 1e-12
    assert np.abs(f.omega_body[level]).max() < 1e-12
    # measured: mean of (acc - bias) over the level leg is -g down, within the noise of the mean
    resid = (f.acc_meas - f.acc_bias_true)[level].mean(axis=0) - [0.0, 0.0, -STANDARD_GRAVITY_M_S2]
    tol = 5.0 * f.imu.accel_sigma(f.imu_rate_hz) / np.sqrt(level.sum())
    assert np.all(np.abs(resid) < tol)


def test_coordinated_turn_has_no_lateral_specific_force(flight):
    assert np.abs(flight.f_body[:, 1]).max() < 1e-9
    # in the steady level max-bank turn the load factor is 1 / cos(bank)
    steady = (np.abs(np.abs(flight.roll) - 45.0 * DEG) < 1e-9) & (np.abs(flight.pitch) < 1e-12)
    steady[1:] &= steady[:-1]  # omega_body[k] spans (t[k-1], t[k]]: both ends steady
    steady[0] = False
    assert steady.sum() > 100
    assert np.allclose(flight.f_body[steady, 2], -STANDARD_GRAVITY_M_S2 / np.cos(45.0 * DEG), rtol=1e-9)
    # ...and the body rate is the coordinated-turn rate g tan(bank) / V about the vertical
    phi = flight.roll[steady]
    w = (STANDARD_GRAVITY_M_S2 * np.tan(phi) / flight.speed_m_s)[:, None] * np.column_stack([0 * phi, np.sin(phi), np.cos(phi)])
    assert np.abs(flight.omega_body[steady] - w).max() < 1e-9
    # measured lateral: zero-mean apart from bias, vibration and noise
    turn = np.abs(flight.roll) > 20 * DEG
    lateral = flight.acc_meas[turn, 1] - flight.acc_bias_true[turn, 1]
    spread = np.sqrt(flight.imu.accel_sigma(400.0) ** 2 + np.mean(flight.vibration_body[:, 1] ** 2))
    assert abs(lateral.mean()) < 5 * spread / np.sqrt(turn.sum()) + 0.01  # vibration tones are not white


@pytest.mark.parametrize("seed", [0, 1, 5])
@pytest.mark.parametrize("bank", [45.0, 30.0])
def test_max_bank_reached_not_exceeded(seed, bank):
    f = simulate_flight(40.0, 200.0, seed=seed, max_bank_deg=bank)
    assert np.rad2deg(np.abs(f.roll).max()) == pytest.approx(bank, abs=1e-9)
    assert np.rad2deg(np.abs(f.pitch).max()) <= 15.0 + 1e-9
    assert f.summary()["max_bank_deg"] == pytest.approx(bank, abs=1e-9)


def test_gyro_and_accel_noise_match_datasheet_density():
    f = simulate_flight(60.0, 400.0, seed=4)
    n = f.n
    S = f.gyro_sensitivity_true
    for resid, sigma in ((f.gyro_meas - f.omega_body @ (np.eye(3) + S).T - f.gyro_bias_true, f.imu.gyro_sigma(400.0)),
                         (f.acc_meas - f.f_body - f.vibration_body - f.acc_bias_true, f.imu.accel_sigma(400.0))):
        s = resid.std(axis=0)
        # the sample std of n Gaussian values has relative standard error 1 / sqrt(2 (n - 1))
        assert np.all(np.abs(s / sigma - 1.0) < 5.0 / np.sqrt(2 * (n - 1)))
        assert np.all(np.abs(resid.mean(axis=0)) < 5 * sigma / np.sqrt(n))
    assert ICM42688P.gyro_sigma(400.0) == pytest.approx(0.0028 * DEG * 20.0)
    assert ICM42688P.accel_noise_density_m_s2_rthz == pytest.approx(70e-6 * STANDARD_GRAVITY_M_S2)
    assert BMI088.gyro_noise_density_rad_s_rthz == pytest.approx(0.014 * DEG)
    # biases: turn-on within the datasheet range, random-walk steps of rw sqrt(dt)
    assert np.all(np.abs(f.gyro_bias_true[0]) <= f.imu.gyro_turn_on_bias_rad_s)
    assert np.all(np.abs(f.acc_bias_true[0]) <= f.imu.accel_turn_on_bias_m_s2)
    steps = np.diff(f.gyro_bias_true, axis=0)
    rw = f.imu.gyro_bias_walk_rad_s_rts * np.sqrt(f.dt)
    assert np.all(np.abs(steps.std(axis=0) / rw - 1.0) < 5.0 / np.sqrt(2 * (n - 2)))
    # sensitivity: scale factors and cross-axis terms within their datasheet ranges
    assert np.all(np.abs(np.diag(S)) <= f.imu.gyro_scale_error) and np.any(np.diag(S) != 0)
    off = S[~np.eye(3, dtype=bool)]
    assert np.all(np.abs(off) <= f.imu.gyro_cross_axis_error) and np.any(off != 0)


def test_gyro_sensitivity_error_is_drawn_from_its_own_stream():
    """The sensitivity error has a stream of its own: the same seed with an error-free part
    flies the same trajectory with the same noise and biases, and differs only by S omega."""
    from dataclasses import replace

    f = simulate_flight(5.0, 200.0, seed=9)
    g = simulate_flight(5.0, 200.0, seed=9, imu=replace(ICM42688P, gyro_scale_error=0.0, gyro_cross_axis_error=0.0))
    assert np.array_equal(g.gyro_sensitivity_true, np.zeros((3, 3)))
    np.testing.assert_array_equal(f.acc_meas, g.acc_meas)
    np.testing.assert_allclose(f.gyro_meas - g.gyro_meas, f.omega_body @ f.gyro_sensitivity_true.T, atol=1e-15)


def test_vibration_is_band_limited_with_the_requested_rms():
    f = simulate_flight(20.0, 400.0, seed=3, vibration_m_s2=2.0)
    v = f.vibration_body
    assert np.allclose(np.sqrt(np.mean(v**2, axis=0)), 2.0, rtol=1e-9)
    spec = np.abs(np.fft.rfft(v, axis=0)) ** 2
    freqs = np.fft.rfftfreq(f.n, f.dt)
    assert spec[freqs < 45.0].sum() < 0.01 * spec.sum()
    assert np.all(simulate_flight(2.0, 100.0, vibration_m_s2=0.0).vibration_body == 0.0)


def test_sun_observations_statistics(flight):
    sigma_deg = 0.1
    obs = sun_observations(flight, rate_hz=30.0, sigma_deg=sigma_deg, seed=7)
    m = len(obs)
    assert m == 1800  # 0 .. 59.9667 s at 30 Hz (the last exposure within the flight)
    assert all(isinstance(o, Observation) and o.kind == "sun" for o in obs)
    t = np.array([o.t for o in obs])
    assert np.allclose(np.diff(t), 1 / 30.0)
    assert np.all([o.t_arrival == o.t for o in obs])
    s = np.deg2rad(sigma_deg)
    z = np.array([o.z for o in obs])
    ref = np.array([o.ref for o in obs])
    true = np.einsum("nji,nj->ni", flight.R_nb_at(t), ref)
    assert np.allclose(true, obs.truth)
    assert np.allclose(np.linalg.norm(z, axis=1), 1.0)
    err = np.arccos(np.clip(np.sum(z * true, axis=1), -1, 1))
    # isotropic tangent error of s per axis: err^2 / s^2 is chi^2 with 2 dof (mean 2, var 4),
    # so mean(err^2) / (2 s^2) has standard error 1 / sqrt(m)
    assert abs(np.mean(err**2) / (2 * s**2) - 1.0) < 5.0 / np.sqrt(m)
    assert not obs.outlier.any()
    for o in obs[:5]:
        assert np.allclose(o.cov @ o.z, 0.0, atol=1e-15)
        assert np.trace(o.cov) == pytest.approx(2 * s**2)
    # the ephemeris sun at the exposure
    sun0, _ = flight.sun_ned_at([0.0])
    assert np.allclose(obs[0].ref, sun0[0])


def test_sun_outliers_and_latency(flight):
    obs = sun_observations(flight, rate_hz=10.0, sigma_deg=0.1, seed=3, outlier_fraction=0.1, latency_s=0.08)
    m = len(obs)
    assert obs.outlier.sum() == round(0.1 * m)
    errs = np.rad2deg(obs.error_rad)
    assert np.all((errs[obs.outlier] >= 5.0 - 1e-9) & (errs[obs.outlier] <= 90.0 + 1e-9))
    assert np.all(errs[~obs.outlier] < 6 * 0.1)
    assert np.allclose([o.t_arrival - o.t for o in obs], 0.08)
    bad = obs[int(obs.outlier.argmax())]  # outliers keep the nominal covariance
    assert np.trace(bad.cov) == pytest.approx(2 * (0.1 * DEG) ** 2)
    assert np.allclose(bad.cov @ bad.z, 0.0, atol=1e-15)
    fixed = sun_observations(flight, rate_hz=5.0, seed=3, sun_ned=[1.0, 0.0, -1.0])
    assert np.allclose(fixed[3].ref, [2**-0.5, 0.0, -(2**-0.5)])


def test_heading_and_roll_pitch_observations(flight):
    h = heading_observations(flight, rate_hz=20.0, seed=1)
    _, elev = flight.sun_ned_at([o.t for o in h])
    sig = np.sqrt([o.cov[0, 0] for o in h])
    assert np.allclose(sig, 0.1 * DEG / np.cos(elev))
    z = np.array([o.z[0] for o in h])
    assert np.all((z >= 0) & (z < 2 * np.pi))
    e = (z - h.truth[:, 0] + np.pi) % (2 * np.pi) - np.pi
    assert abs(np.std(e / sig) - 1.0) < 5.0 / np.sqrt(2 * len(h))
    h2 = heading_observations(flight, rate_hz=10.0, sigma_deg=0.5, outlier_fraction=0.2, latency_s=0.1, seed=1)
    assert h2.outlier.sum() == round(0.2 * len(h2))
    assert np.all(np.rad2deg(h2.error_rad[h2.outlier]) >= 5.0 - 1e-9)
    assert h2[0].t_arrival == pytest.approx(h2[0].t + 0.1)
    rp = roll_pitch_observations(flight, rate_hz=20.0, sigma_deg=1.0, seed=2)
    assert rp[0].kind == "roll_pitch" and rp[0].cov.shape == (2, 2)
    z = np.array([o.z for o in rp])
    assert np.allclose(rp.truth, flight.euler_at([o.t for o in rp])[:, :2])
    assert np.all(np.abs(np.std(z - rp.truth, axis=0) / DEG - 1.0) < 5.0 / np.sqrt(2 * len(rp)))


def test_roll_pitch_terrain_error_is_a_correlated_unreported_error():
    """terrain_sigma_deg adds a stationary first-order Gauss-Markov error: its standard
    deviation, its lag-one correlation exp(-dt / tau), and a covariance that does not report it."""
    fl = simulate_flight(600.0, 50.0, seed=3, max_bank_deg=0.0, max_pitch_deg=0.0)
    kw = dict(rate_hz=10.0, sigma_deg=0.01, seed=4)
    white = roll_pitch_observations(fl, **kw)
    rp = roll_pitch_observations(fl, terrain_sigma_deg=0.5, terrain_corr_s=2.0, **kw)
    assert all(np.array_equal(a.cov, b.cov) for a, b in zip(rp, white))
    x = np.array([o.z for o in rp]) - np.array([o.z for o in white])  # the terrain part alone
    n_eff = len(x) / (2 * 2.0 * 10.0)  # independent samples: one per two correlation times
    assert np.all(np.abs(x.std(axis=0) / (0.5 * DEG) - 1.0) < 4.0 / np.sqrt(2 * n_eff))
    rho = [np.corrcoef(x[:-1, i], x[1:, i])[0, 1] for i in range(2)]
    assert np.allclose(rho, np.exp(-0.1 / 2.0), atol=0.01)
    assert np.allclose(rp.error_rad, np.linalg.norm(np.array([o.z for o in rp]) - rp.truth, axis=1))


def test_reproducible_with_seed():
    a, b = simulate_flight(5.0, 200.0, seed=9), simulate_flight(5.0, 200.0, seed=9)
    for name in ("q_nb", "omega_body", "gyro_meas", "acc_meas", "gyro_bias_true", "vibration_body"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    c = simulate_flight(5.0, 200.0, seed=10)
    assert not np.array_equal(a.gyro_meas, c.gyro_meas)
    # another IMU, same seed: the same trajectory and vibration
    d = simulate_flight(5.0, 200.0, seed=9, imu=BMI088)
    assert np.array_equal(a.q_nb, d.q_nb) and np.array_equal(a.vibration_body, d.vibration_body)
    assert not np.array_equal(a.gyro_meas, d.gyro_meas)
    o1 = sun_observations(a, seed=4, outlier_fraction=0.2)
    o2 = sun_observations(a, seed=4, outlier_fraction=0.2)
    assert np.array_equal(np.array([o.z for o in o1]), np.array([o.z for o in o2]))
    assert np.array_equal(o1.outlier, o2.outlier)
    ideal = simulate_flight(5.0, 200.0, seed=9, imu=ICM42688P.ideal(), vibration_m_s2=0.0)
    assert np.allclose(ideal.gyro_meas, ideal.omega_body) and np.allclose(ideal.acc_meas, ideal.f_body)


@pytest.mark.parametrize("kwargs", [
    {"duration_s": 0.0}, {"duration_s": -1.0}, {"imu_rate_hz": 0.0}, {"max_bank_deg": 80.0},
    {"max_bank_deg": -5.0}, {"vibration_m_s2": -1.0}, {"imu": "icm"}, {"seed": -1}, {"seed": 1.5},
    {"lat_deg": 91.0}, {"duration_s": 0.001}, {"start_time": "not a time"}, {"speed_m_s": 0.0},
])
def test_bad_flight_arguments(kwargs):
    with pytest.raises(PolnavError):
        simulate_flight(**{"duration_s": 2.0, "imu_rate_hz": 100.0, **kwargs})


@pytest.mark.parametrize("kwargs", [
    {"rate_hz": 0.0}, {"rate_hz": 1000.0}, {"sigma_deg": 0.0}, {"outlier_fraction": 1.5},
    {"latency_s": -0.1}, {"sun_ned": [0.0, 0.0]}, {"seed": -3}, {"outlier_range_deg": (50.0, 10.0)},
])
def test_bad_observation_arguments(kwargs):
    f = simulate_flight(2.0, 100.0)
    with pytest.raises(PolnavError):
        sun_observations(f, **kwargs)
    with pytest.raises(PolnavError):
        replace(ICM42688P, gyro_noise_density_rad_s_rthz=-1.0)
    with pytest.raises(PolnavError):
        f.q_at([5.0])


def test_night_has_no_sun_observations():
    f = simulate_flight(2.0, 100.0, start_time="2012-07-03T23:30:00Z")
    with pytest.raises(PolnavError, match="below"):
        sun_observations(f)
    assert len(sun_observations(f, sun_ned=[0.0, 1.0, -1.0])) == 20  # 0 .. 1.9 s at 10 Hz


def test_rendered_observations_agree_with_truth():
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec

    cam = Camera(default_fisheye_spec(306, 256))
    f = simulate_flight(12.0, 100.0, seed=1, level_start_s=1.0)
    calls = []
    obs = rendered_observations(f, cam, rate_hz=1.0, seed=2, max_frames=4, latency_s=0.05,
                                progress=lambda i, n: calls.append((i, n)))
    assert calls[-1] == (4, 4)
    assert obs.frames == 4 and len(obs) + obs.skipped == 4
    assert len(obs) >= 3
    for o, truth, err in zip(obs, obs.truth, obs.error_rad):
        assert o.kind == "sun" and o.t_arrival == pytest.approx(o.t + 0.05)
        assert np.allclose(truth, f.R_nb_at([o.t])[0].T @ o.ref)
        assert np.allclose(o.cov @ o.z, 0.0, atol=1e-6 * np.trace(o.cov))  # rank 2, tangent to z
        sigma = np.sqrt(np.trace(o.cov) / 2)
        assert err < 5 * sigma + 0.02 * DEG, (np.rad2deg(err), np.rad2deg(sigma))


def test_sun_observations_along_draws_the_tangent_error():
    """The isotropic tangent error of sigma per axis, the fov cut and the shapes."""
    rng = np.random.default_rng(0)
    s = rng.standard_normal((4000, 3))
    s[:, 2] = -np.abs(s[:, 2]) - 1.0  # all above the horizon of an up-looking camera
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    t = np.arange(len(s)) * 0.1
    ref = np.array([0.0, 0.6, -0.8])
    for seed in (0, [2, 3]):
        obs = sun_observations_along(t, s, ref, 0.5, seed=seed, latency_s=0.05)
        assert len(obs) == len(s) and obs[0].kind == "sun" and obs[0].t_arrival == pytest.approx(0.05)
        assert np.allclose(obs[5].ref, ref) and np.allclose(obs.truth, s)
        rms = np.sqrt(np.mean(obs.error_rad**2)) / DEG
        assert rms == pytest.approx(0.5 * np.sqrt(2.0), rel=0.05)
        z = np.array([o.z for o in obs])
        assert np.allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-12)
        assert np.allclose(np.einsum("nij,nj->ni", np.array([o.cov for o in obs]), z), 0.0, atol=1e-15)
    narrow = sun_observations_along(t, s, ref, 0.5, half_fov_deg=30.0)
    assert 0 < len(narrow) < len(s) and np.all(-narrow.truth[:, 2] >= np.cos(30.0 * DEG))
    for bad in ({"seed": "x"}, {"sigma_deg": -1.0}, {"half_fov_deg": 200.0}):
        with pytest.raises(PolnavError):
            sun_observations_along(t, s, ref, **({"sigma_deg": 0.5} | bad))
    with pytest.raises(PolnavError, match="sun_body"):
        sun_observations_along(t[:3], s, ref)
    with pytest.raises(PolnavError, match="sun_ned"):
        sun_observations_along(t, s, [0.0, 0.0, 2.0])
