"""BROAD loader: frame mapping to NED/FRD checked on the real files, and clear errors."""

import numpy as np
import pytest
import scipy.io
from scipy.spatial.transform import Rotation

from conftest import BROAD_TRIALS as TRIALS
from polnav.errors import PolnavError
from sims.broad_io import (
    BROAD_DIR_ENV,
    D_BROAD_TO_NED,
    broad_dir,
    broad_quat_to_ned,
    broad_vec_to_frd,
    find_broad_trials,
    load_broad_trial,
    ned_quat_to_broad,
)


def _rot(q):
    """scalar-first -> scipy Rotation."""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def test_quaternion_map_is_D_R_D():
    rng = np.random.default_rng(1)
    q = Rotation.random(50, random_state=rng).as_quat()[:, [3, 0, 1, 2]]
    D = np.diag([1.0, -1.0, -1.0])
    np.testing.assert_array_equal(D_BROAD_TO_NED, D)
    R_ned = _rot(broad_quat_to_ned(q)).as_matrix()
    np.testing.assert_allclose(R_ned, D @ _rot(q).as_matrix() @ D, atol=1e-12)
    np.testing.assert_allclose(ned_quat_to_broad(broad_quat_to_ned(q)), q)
    v = rng.normal(size=(5, 3))
    np.testing.assert_allclose(broad_vec_to_frd(v), v @ D)
    # a body vector mapped to the world either way agrees: R_nb (D v) = D (R_wi v)
    np.testing.assert_allclose(_rot(broad_quat_to_ned(q[:5])).apply(broad_vec_to_frd(v)),
                               _rot(q[:5]).apply(v) @ D, atol=1e-12)


@pytest.mark.parametrize("path", TRIALS, ids=lambda p: p.stem)
def test_real_trial_gravity_points_down_in_ned(path, broad_dir):
    tr = load_broad_trial(path)
    assert tr.name == path.stem and abs(tr.rate_hz - 285.714) < 0.01
    n = tr.n
    for a in (tr.gyro_rad_s, tr.acc_m_s2, tr.mag_ut):
        assert a.shape == (n, 3)
    assert tr.q_nb_truth.shape == tr.q_truth_broad.shape == (n, 4) and tr.movement.dtype == bool
    assert tr.t[0] == 0.0 and np.allclose(np.diff(tr.t), 1 / tr.rate_hz)
    # rest samples: outside the movement phase, truth tracked, gyro quiet
    rest = ~tr.movement & tr.truth_valid & (np.linalg.norm(tr.gyro_rad_s, axis=1) < 0.02)
    assert rest.sum() > 1000
    f_ned = _rot(tr.q_nb_truth[rest]).apply(tr.acc_m_s2[rest])
    mean = f_ned.mean(axis=0)
    # specific force at rest is -g in NED (pointing up): within 1 deg of -z (a wrong sign of the
    # map would put it 180 deg away), magnitude within 1 % of 9.81 (the sensor's scale error)
    tilt_deg = np.rad2deg(np.arccos(-mean[2] / np.linalg.norm(mean)))
    assert tilt_deg < 1.0, mean
    assert abs(np.linalg.norm(mean) / 9.81 - 1) < 0.01, mean
    # and the normalised truth is unit, NaN only where the file has NaN
    ok = tr.truth_valid
    np.testing.assert_allclose(np.linalg.norm(tr.q_nb_truth[ok], axis=1), 1.0, atol=1e-9)
    assert np.array_equal(ok, np.isfinite(tr.q_truth_broad).all(axis=1))


def test_slice(broad_dir):
    tr = load_broad_trial(find_broad_trials(broad_dir)[0]).slice(1000, 2000)
    assert tr.n == 1000 and tr.t[0] == 0.0
    with pytest.raises(PolnavError, match="fewer than 2"):
        tr.slice(5, 6)


def _fake(n=100, **over):
    d = {"imu_gyr": np.zeros((n, 3)), "imu_acc": np.tile([0, 0, 9.81], (n, 1)), "imu_mag": np.ones((n, 3)),
         "opt_quat": np.tile([1.0, 0, 0, 0], (n, 1)), "opt_pos": np.zeros((n, 3)),
         "movement": np.ones(n, np.uint8), "sampling_rate": 100.0}
    d.update(over)
    return d


def test_synthetic_file_roundtrip(tmp_path):
    p = tmp_path / "t.mat"
    scipy.io.savemat(p, _fake())
    tr = load_broad_trial(p)
    np.testing.assert_allclose(tr.acc_m_s2[0], [0, 0, -9.81])
    np.testing.assert_allclose(tr.q_nb_truth[0], [1, 0, 0, 0])
    assert tr.rate_hz == 100.0 and tr.movement.all()


def test_errors(tmp_path):
    with pytest.raises(PolnavError, match="no such BROAD"):
        load_broad_trial(tmp_path / "absent.mat")
    p = tmp_path / "other.mat"
    scipy.io.savemat(p, {"x": np.zeros(3)})
    with pytest.raises(PolnavError, match="missing imu_gyr"):
        load_broad_trial(p)
    p = tmp_path / "short.mat"
    scipy.io.savemat(p, _fake(opt_quat=np.tile([1.0, 0, 0, 0], (90, 1))))
    with pytest.raises(PolnavError, match="differ in length"):
        load_broad_trial(p)
    p = tmp_path / "shape.mat"
    scipy.io.savemat(p, _fake(imu_acc=np.zeros((100, 2))))
    with pytest.raises(PolnavError, match="shape"):
        load_broad_trial(p)
    p = tmp_path / "rate.mat"
    scipy.io.savemat(p, _fake(sampling_rate=0.0))
    with pytest.raises(PolnavError, match="sampling_rate"):
        load_broad_trial(p)
    p = tmp_path / "nan.mat"
    g = np.zeros((100, 3))
    g[7] = np.nan
    scipy.io.savemat(p, _fake(imu_gyr=g))
    with pytest.raises(PolnavError, match="non-finite"):
        load_broad_trial(p)
    # a file cut short on disk
    good = tmp_path / "good.mat"
    scipy.io.savemat(good, _fake(n=2000))
    cut = tmp_path / "cut.mat"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(PolnavError, match="cut.mat"):
        load_broad_trial(cut)
    txt = tmp_path / "text.mat"
    txt.write_text("not a mat file")
    with pytest.raises(PolnavError, match="not a readable MATLAB"):
        load_broad_trial(txt)


def test_the_directory_is_an_argument_or_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv(BROAD_DIR_ENV, raising=False)
    with pytest.raises(PolnavError, match="--broad-dir"):
        broad_dir()
    assert broad_dir(tmp_path) == tmp_path and find_broad_trials(tmp_path) == []
    scipy.io.savemat(tmp_path / "t.mat", _fake())
    monkeypatch.setenv(BROAD_DIR_ENV, str(tmp_path))
    assert find_broad_trials() == [tmp_path / "t.mat"]
