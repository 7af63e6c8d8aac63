"""The benchmarks of sims/: BROAD's metrics (analytic cases), the synthesized sun observations,
VQF on a BROAD slice, the match of observations to the filter's innovations, and the Monte
Carlo, the full path and the filter speed end to end."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.pipeline import run_filter
from sims.quaternion import multiply as quat_multiply
from sims.broad import sun_observations_from_truth
from sims.broad_io import broad_quat_to_ned, load_broad_trial
from sims.metrics import broad_error_angles, broad_errors, error_quat_earth, on_grid, remove_mean_heading_offset


def _q(rot: Rotation) -> np.ndarray:
    return rot.as_quat()[..., [3, 0, 1, 2]]


def _qz(angle):
    return np.stack([np.cos(np.asarray(angle) / 2), 0 * angle, 0 * angle, np.sin(np.asarray(angle) / 2)], axis=-1)


RNG = np.random.default_rng(3)
Q_TRUE = _q(Rotation.random(200, random_state=RNG))


# -- BROAD metrics --------------------------------------------------------------------------
def test_pure_heading_error_is_all_heading():
    delta = np.deg2rad(RNG.uniform(-30, 30, len(Q_TRUE)))
    q_est = quat_multiply(_qz(delta), Q_TRUE)  # rotated about the world vertical
    tot, head, incl = broad_error_angles(q_est, Q_TRUE)
    np.testing.assert_allclose(head, np.abs(delta), atol=1e-9)
    np.testing.assert_allclose(tot, np.abs(delta), atol=1e-7)
    np.testing.assert_allclose(incl, 0.0, atol=1e-7)
    e = broad_errors(q_est, Q_TRUE)
    assert e["heading_rmse_deg"] == pytest.approx(np.rad2deg(np.sqrt(np.mean(delta**2))), rel=1e-9)
    assert e["inclination_rmse_deg"] < 1e-5


def test_pure_tilt_error_is_all_inclination():
    ang = np.deg2rad(RNG.uniform(0, 40, len(Q_TRUE)))
    phi = RNG.uniform(0, 2 * np.pi, len(Q_TRUE))
    axis = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)  # horizontal world axis
    q_est = quat_multiply(_q(Rotation.from_rotvec(axis * ang[:, None])), Q_TRUE)
    tot, head, incl = broad_error_angles(q_est, Q_TRUE)
    np.testing.assert_allclose(incl, ang, atol=1e-7)
    np.testing.assert_allclose(tot, ang, atol=1e-7)
    np.testing.assert_allclose(head, 0.0, atol=1e-9)


def test_small_errors_split_in_quadrature_and_sign_of_q_is_irrelevant():
    err = RNG.normal(0, np.deg2rad(0.5), (len(Q_TRUE), 3))
    q_est = quat_multiply(_q(Rotation.from_rotvec(err)), Q_TRUE)
    tot, head, incl = broad_error_angles(-q_est, Q_TRUE)  # -q is the same rotation
    np.testing.assert_allclose(tot**2, head**2 + incl**2, rtol=1e-4)
    np.testing.assert_allclose(head, np.abs(err[:, 2]), rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(incl, np.hypot(err[:, 0], err[:, 1]), rtol=1e-3, atol=1e-9)


def test_errors_are_the_same_in_broad_frame_and_ned():
    q_est = quat_multiply(_q(Rotation.from_rotvec(RNG.normal(0, 0.1, (len(Q_TRUE), 3)))), Q_TRUE)
    a = broad_error_angles(q_est, Q_TRUE)
    b = broad_error_angles(broad_quat_to_ned(q_est), broad_quat_to_ned(Q_TRUE))
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-12)
    d = error_quat_earth(broad_quat_to_ned(q_est), broad_quat_to_ned(Q_TRUE))
    np.testing.assert_allclose(d, error_quat_earth(q_est, Q_TRUE) * [1, 1, -1, -1], atol=1e-12)


def test_movement_mask_and_nan_truth_are_excluded():
    q_est = Q_TRUE.copy()
    q_est[:50] = quat_multiply(_qz(np.deg2rad(10.0)), Q_TRUE[:50])  # 10 deg off outside movement
    q_true = Q_TRUE.copy()
    q_true[60:70] = np.nan  # optical dropout
    q_est[60:70] = quat_multiply(_qz(np.deg2rad(90.0)), Q_TRUE[60:70])
    movement = np.arange(len(Q_TRUE)) >= 50
    e = broad_errors(q_est, q_true, movement)
    assert e["total_rmse_deg"] < 1e-5
    e_all = broad_errors(q_est, q_true)
    assert e_all["heading_rmse_deg"] == pytest.approx(10 * np.sqrt(50 / 190), rel=1e-6)
    with pytest.raises(PolnavError, match="undefined"):
        broad_errors(q_est, q_true, np.zeros(len(Q_TRUE), bool))
    with pytest.raises(PolnavError, match="shape"):
        broad_errors(q_est[:, :3], q_true)
    with pytest.raises(PolnavError, match="movement"):
        broad_errors(q_est, q_true, movement[:10])


def test_mean_heading_offset_removal_leaves_the_scatter():
    noise = np.deg2rad(np.random.default_rng(5).normal(0, 1.0, len(Q_TRUE)))
    q_est = quat_multiply(_qz(np.deg2rad(123.0) + noise), Q_TRUE)
    q_c, off = remove_mean_heading_offset(q_est, Q_TRUE)
    # the circular mean equals the arithmetic one to O(sigma^3)
    assert np.rad2deg(off) == pytest.approx(123.0 + np.rad2deg(noise.mean()), abs=1e-3)
    e = broad_errors(q_c, Q_TRUE)
    assert e["heading_rmse_deg"] == pytest.approx(np.rad2deg(np.std(noise)), rel=1e-2)
    # inclination untouched
    np.testing.assert_allclose(broad_error_angles(q_c, Q_TRUE)[2], broad_error_angles(q_est, Q_TRUE)[2], atol=1e-7)


# -- synthesized sun observations -----------------------------------------------------------
def test_sun_observations_from_truth_noise_rate_and_gaps():
    n, rate = 3000, 100.0
    t = np.arange(n) / rate
    q = _q(Rotation.from_rotvec(np.outer(np.linspace(0, 3, n), [0.4, -0.3, 1.0])))
    q[1000:1200] = np.nan
    sun = np.array([0.3, 0.5, -0.8]) / np.linalg.norm([0.3, 0.5, -0.8])
    obs = sun_observations_from_truth(t, q, sun, rate_hz=10.0, sigma_deg=0.2, seed=1, latency_s=0.05)
    assert len(obs) == 300 - 20
    assert all(not (10.0 <= o.t < 12.0) for o in obs)
    k = np.round(np.array([o.t for o in obs]) * rate).astype(int)
    truth = Rotation.from_quat(q[k][:, [1, 2, 3, 0]]).inv().apply(sun)
    z = np.array([o.z for o in obs])
    ang = np.arccos(np.clip(np.sum(z * truth, axis=1), -1, 1))
    # isotropic tangent error, 0.2 deg per axis: mean square angle 2 sigma^2 (z-score bound)
    ms = np.mean(ang**2)
    se = np.std(ang**2) / np.sqrt(len(ang))
    assert abs(ms - 2 * np.deg2rad(0.2) ** 2) < 5 * se
    o = obs[0]
    assert o.kind == "sun" and o.t_arrival == pytest.approx(o.t + 0.05)
    np.testing.assert_allclose(o.cov @ o.z, 0.0, atol=1e-15)
    assert np.trace(o.cov) == pytest.approx(2 * np.deg2rad(0.2) ** 2)
    up = sun_observations_from_truth(t, q, sun, rate_hz=10.0, half_fov_deg=40.0, seed=1)
    seen = np.rad2deg(np.arccos(-truth[:, 2])) <= 40.0  # within 40 deg of the body's up axis
    assert 0 < seen.sum() < len(obs) and len(up) == seen.sum()


# -- VQF baseline on a BROAD slice ----------------------------------------------------------
def test_vqf_on_a_broad_slice(broad_dir):
    vqf = pytest.importorskip("vqf", reason="vqf (PyPI) is the BROAD baseline; pip install vqf")
    tr = load_broad_trial(broad_dir / "10_undisturbed_slow_translation_A.mat").slice(0, 20000)  # 70 s
    assert tr.movement.any()
    out = vqf.VQF(1.0 / tr.rate_hz).updateBatch(tr.gyro_imu, tr.acc_imu, tr.mag_imu)
    e9 = broad_errors(out["quat9D"], tr.q_truth_broad, tr.movement)
    q6, _ = remove_mean_heading_offset(out["quat6D"], tr.q_truth_broad, tr.movement)
    e6 = broad_errors(q6, tr.q_truth_broad, tr.movement)
    # VQF's published BROAD figures are a few degrees; a frame mistake would give tens
    assert e9["total_rmse_deg"] < 5.0 and e6["total_rmse_deg"] < 5.0
    assert e9["inclination_rmse_deg"] < 2.0
    # the same estimate scored in NED gives the same numbers
    e9_ned = broad_errors(broad_quat_to_ned(out["quat9D"]), tr.q_nb_truth, tr.movement)
    assert e9_ned == pytest.approx(e9, rel=1e-9)


# -- the polnav filter ----------------------------------------------------------------------
def test_observation_status_matches_the_filter_innovations():
    """Each sun observation is found among the history's innovations (or not: the one used to
    initialize), and the counts agree with the filter's health counters."""
    from sims.flights import observation_status

    n, rate = 1000, 100.0
    t = np.arange(1, n + 1) / rate
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    acc = np.tile([0.0, 0.0, -9.80665], (n, 1))
    obs = sun_observations_from_truth(t, q, rate_hz=10.0, sigma_deg=0.2, seed=2, latency_s=0.05)
    bad = 40
    obs[bad] = dataclasses.replace(obs[bad], sun_body=-obs[bad].sun_body)  # 180 deg off
    hist = run_filter(t, np.zeros((n, 3)), acc, obs, kind="ekf")
    status = observation_status(hist, obs)
    assert status[0] == -1  # the first sun vector initializes the filter (TRIAD), no innovation
    assert status[bad] == 0 and np.all(np.delete(status, [0, bad]) == 1)
    h = hist.health
    assert (status == 1).sum() == h["sun_accepted"] and (status == 0).sum() == h["sun_rejected"] == 1
    assert h["realignments"] == 0 and h["delayed"] == len(obs) - 1  # latency: fused in the past


def test_polnav_filters_on_a_broad_slice(broad_dir):
    # 30 s at rest then 17 s of movement (which starts at sample 10515)
    tr = load_broad_trial(broad_dir / "10_undisturbed_slow_translation_A.mat").slice(6000, 15000)
    assert tr.movement.any()
    obs = sun_observations_from_truth(tr.t, tr.q_nb_truth, None, rate_hz=10.0, sigma_deg=0.2, seed=0)
    for kind in ("ekf", "ukf"):
        hist = run_filter(tr.t, tr.gyro_rad_s, tr.acc_m_s2, obs, kind=kind)
        e = broad_errors(on_grid(hist.t, hist.q_nb, tr.t), tr.q_nb_truth, tr.movement)
        assert e["heading_rmse_deg"] < 2.0 and e["inclination_rmse_deg"] < 2.0, (kind, e)


def test_flight_bench_and_speed_run():
    """The machinery (cases, counts, NEES, ratios), not the filter's accuracy."""
    from polnav.bench import bench_filter_speed
    from sims.flights import evaluate_flights

    rows = evaluate_flights(2, kinds=("ekf",), duration_s=10.0, imu_rate_hz=100.0, workers=1)
    assert [r["case"] for r in rows] == ["clear", "10 % corrupted", "200 ms latency"]
    for r in rows:
        assert r["n_flights"] == 2 and r["n_obs"] == 2 * 100
        assert np.isfinite(r["heading_rmse_deg"]) and np.isfinite(r["roll_rmse_deg"])
        assert 0.0 <= r["nees_in_95"] <= 1.0 and r["nees_mean"] > 0 and 0 <= r["diverged"] <= 2
        assert 0 <= r["n_rejected_corrupted"] <= r["n_corrupted"] and r["n_rejected"] <= r["n_obs"]
        assert r["n_rejected"] == r["n_rejected_corrupted"] + r["n_rejected_clean"] and r["realignments"] >= 0
    assert rows[0]["n_corrupted"] == 0 and rows[1]["n_corrupted"] == 2 * 10
    assert np.isfinite(rows[2]["heading_rmse_ratio_vs_no_latency"]) and rows[2]["total_rmse_ratio_vs_no_latency_median"] > 0
    speed = bench_filter_speed(kinds=("ekf", "ukf"), n=50, repeat=1)
    for r in speed:
        assert r["predict_us"] > 0 and r["update_sun_us"] >= 0 and 0 < r["cpu_share"] < 10


def test_flight_bench_with_airspeed_runs():
    """evaluate_flights(airspeed=True) passes the flight's airspeed to the filter."""
    from sims.flights import evaluate_flights

    rows = evaluate_flights(1, kinds=("ekf",), duration_s=8.0, imu_rate_hz=100.0, workers=1,
                            cases=(("clear", 0.0, 0.0),), airspeed=True)
    assert len(rows) == 1 and rows[0]["n_flights"] == 1 and np.isfinite(rows[0]["heading_rmse_deg"])


def test_flight_bench_with_the_horizon_fuses_roll_pitch():
    """evaluate_flights(horizon_sigma_deg=) adds the horizon's roll/pitch: a tilt reference the
    accelerometer's offset and the turns do not bias, so roll/pitch come out better."""
    from sims.flights import evaluate_flights

    kw = dict(kinds=("ekf",), duration_s=10.0, imu_rate_hz=100.0, workers=1, cases=(("clear", 0.0, 0.0),))
    sun_only = evaluate_flights(2, **kw)[0]
    with_horizon = evaluate_flights(2, horizon_sigma_deg=0.25, **kw)[0]
    for k in ("roll_rmse_deg", "pitch_rmse_deg"):
        assert with_horizon[k] < sun_only[k]
    # the camera's observations are counted, the horizon's beside the sun's (one of each a frame)
    assert with_horizon["n_obs"] == 2 * sun_only["n_obs"]


def test_corrupted_horizon_fixes_are_corrupted_and_counted_too():
    """With the horizon, the corrupted fraction applies to its roll/pitch fixes as well, and the
    gate's rejections are matched to both kinds of observation."""
    from sims.flights import evaluate_flights

    kw = dict(kinds=("ekf",), duration_s=10.0, imu_rate_hz=100.0, workers=1, horizon_sigma_deg=0.25,
              cases=(("corrupted", 0.2, 0.0),))
    r = evaluate_flights(2, **kw)[0]
    # 2 flights x 100 frames x 2 observations, 20 % of each stream corrupted
    assert r["n_obs"] == 400 and r["n_corrupted"] == 80
    assert r["n_rejected_corrupted"] >= 0.9 * r["n_corrupted"] and r["n_accepted_corrupted"] <= 4


def test_full_path_flights_render_fuse_and_score():
    """evaluate_rendered_flights: frames rendered and run through the blind compass, its sun
    vectors and horizon roll/pitch fused; a short flight gives a fix on every frame and a
    sub-degree attitude."""
    from sims.rendered import evaluate_rendered_flights

    (r,) = evaluate_rendered_flights(1, ("ekf",), duration_s=4.0, imu_rate_hz=100.0, camera_rate_hz=1.0,
                                     size=(612, 512), settle_s=1.0, workers=1)  # a 306x256 frame loses fixes since the lattice
    assert r["frames"] == 4 and r["sun_fixes"] == 4 and r["horizon_fixes"] >= 3
    assert r["sun_error_median_deg"] < 0.2
    assert max(r["heading_rmse_deg"], r["roll_rmse_deg"], r["pitch_rmse_deg"]) < 1.0
