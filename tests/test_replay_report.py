"""The replay's files: Parquet tables that read back column for column with their units and
record, and a PNG report of the expected size that is not blank; nothing for a refused replay."""

from __future__ import annotations

import json
from dataclasses import fields, replace

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from polnav.geometry import quat_from_euler_zyx
from polnav.replay.report import file_stem, write_report_png, write_tables
from polnav.replay.result import ReplayResult, ReplaySeries

STATE_COLUMNS = (["t_s", "q_nb_w", "q_nb_x", "q_nb_y", "q_nb_z", "roll_deg", "pitch_deg", "yaw_deg",
                  "roll_sigma_deg", "pitch_sigma_deg", "yaw_sigma_deg",
                  "gyro_bias_x_rad_s", "gyro_bias_y_rad_s", "gyro_bias_z_rad_s",
                  "autopilot_q_nb_w", "autopilot_q_nb_x", "autopilot_q_nb_y", "autopilot_q_nb_z",
                  "autopilot_roll_deg", "autopilot_pitch_deg", "autopilot_yaw_deg",
                  "roll_diff_deg", "pitch_diff_deg", "yaw_diff_deg", "turning", "scored"])
P_COLUMNS = [f"P_{i}{j}" for i in range(6) for j in range(i, 6)]
INNOV_COLUMNS = ["t_s", "kind", "innov_0", "innov_1", "innov_2", "innov_var_0", "innov_var_1", "innov_var_2",
                 "test_ratio", "accepted"]


def _wrap(a):
    return (a + 180.0) % 360.0 - 180.0


def _result(n: int = 600, mag: bool = True) -> ReplayResult:
    """Two minutes of a vehicle turning through north, polnav within a degree or two of the autopilot."""
    rng = np.random.default_rng(3)
    t = 100.0 + np.linspace(0.0, 120.0, n)
    ap = np.column_stack([8 * np.sin(t / 7), 4 * np.cos(t / 5), _wrap(300 + 1.5 * (t - 100) + 20 * np.sin(t / 9))])
    sigma = np.column_stack([0.4 + 10 * np.exp(-(t - 100) / 8)] * 2 + [1.0 + 40 * np.exp(-(t - 100) / 10)])
    err = rng.normal(0, 1, (n, 3)) * sigma / 2 + np.array([0.1, -0.2, 1.0])
    eul = ap + err
    eul[:, 2] = _wrap(eul[:, 2])
    rate = np.gradient(np.unwrap(np.radians(ap[:, 2])), t)
    A = rng.normal(0, 1e-3, (n, 6, 6))
    series = ReplaySeries(t=t, q_nb=quat_from_euler_zyx(*np.radians(eul).T), euler_deg=eul, sigma_deg=sigma,
                          gyro_bias_rad_s=rng.normal(0, 1e-3, (n, 3)), P=A @ A.transpose(0, 2, 1),
                          autopilot_q_nb=quat_from_euler_zyx(*np.radians(ap).T), autopilot_euler_deg=ap,
                          diff_deg=_wrap(eul - ap), turning=np.abs(rate) > np.radians(2.5), scored=t > 110.0)
    m = 300
    ratio = rng.gamma(1.0, 0.15, m)
    ratio[::37] = rng.uniform(1.5, 40, ratio[::37].size)
    innov = rng.normal(0, 0.01, (m, 3))
    innov[::2, 2] = np.nan
    innovations = {"t": np.sort(rng.uniform(t[0], t[-1], m)), "kind": np.array(["sun", "gravity", "mag"] * 100),
                   "innov": innov, "innov_var": np.abs(innov) + 1e-4, "test_ratio": ratio, "accepted": ratio <= 1.0}
    mt = t[::3]
    mag_heading = {"t": mt, "heading_deg": np.mod(ap[::3, 2] + rng.normal(4, 3, mt.size), 360.0)} if mag else None
    return ReplayResult(log="/logs/flights/sample.ulg", format="ulog", valid=True, vehicle="quadrotor",
                        duration_s=120.0, imu="sensor_combined", imu_rate_hz=250.0, imu_samples=30000,
                        observation_mode="sun", observations=300, accepted=int(innovations["accepted"].sum()),
                        rejected=int((~innovations["accepted"]).sum()),
                        vs_autopilot={"heading_rms_deg": 1.7, "roll_rms_deg": 0.5, "pitch_rms_deg": 0.6,
                                      "n_scored": 500, "turn_heading_rms_deg": None},
                        series=series, innovations=innovations, mag_heading=mag_heading)


def test_the_stem_is_the_file_name_with_dots_as_underscores():
    assert file_stem("/logs/flights/sample.ulg") == "sample_ulg"
    assert file_stem("00000042.BIN") == "00000042_BIN"


def test_the_states_read_back_column_for_column_with_units_and_the_record(tmp_path):
    r = _result()
    paths = write_tables(r, tmp_path)
    assert [p.name for p in paths] == ["sample_ulg_states.parquet", "sample_ulg_innovations.parquet",
                                      "sample_ulg_mag.parquet"]
    tab = pq.read_table(paths[0])
    s = r.series
    assert tab.column_names == STATE_COLUMNS + P_COLUMNS
    assert tab.num_rows == s.t.size
    np.testing.assert_array_equal(tab["t_s"].to_numpy(), s.t)
    np.testing.assert_array_equal(np.column_stack([tab[f"q_nb_{c}"].to_numpy() for c in "wxyz"]), s.q_nb)
    np.testing.assert_array_equal(tab["yaw_sigma_deg"].to_numpy(), s.sigma_deg[:, 2])
    np.testing.assert_array_equal(tab["gyro_bias_y_rad_s"].to_numpy(), s.gyro_bias_rad_s[:, 1])
    np.testing.assert_array_equal(tab["autopilot_pitch_deg"].to_numpy(), s.autopilot_euler_deg[:, 1])
    np.testing.assert_array_equal(tab["yaw_diff_deg"].to_numpy(), s.diff_deg[:, 2])
    assert str(tab.schema.field("turning").type) == "bool"
    np.testing.assert_array_equal(tab["scored"].to_numpy(), s.scored)
    units = {f.name: f.metadata[b"unit"].decode() for f in tab.schema}
    assert units["t_s"] == "s" and units["roll_deg"] == "deg" and units["gyro_bias_z_rad_s"] == "rad/s"
    assert all(b"description" in f.metadata for f in tab.schema)
    meta = tab.schema.metadata
    assert meta[b"polnav.table"] == b"states"
    assert json.loads(meta[b"polnav.record"]) == json.loads(json.dumps(r.record()))


def test_innovations_and_magnetometer_round_trip(tmp_path):
    r = _result()
    _, p_inn, p_mag = write_tables(r, tmp_path)
    inn = pq.read_table(p_inn)
    assert inn.column_names == INNOV_COLUMNS
    assert inn.num_rows == r.innovations["t"].size
    assert inn["kind"].to_pylist() == r.innovations["kind"].tolist()
    np.testing.assert_array_equal(np.column_stack([inn[f"innov_{k}"].to_numpy() for k in range(3)]),
                                  r.innovations["innov"])  # NaN padding included
    np.testing.assert_array_equal(inn["test_ratio"].to_numpy(), r.innovations["test_ratio"])
    np.testing.assert_array_equal(inn["accepted"].to_numpy(), r.innovations["accepted"])
    assert inn.schema.field("innov_var_1").metadata[b"unit"] == b"rad^2"
    assert inn.schema.metadata[b"polnav.table"] == b"innovations"
    mag = pq.read_table(p_mag)
    assert mag.column_names == ["t_s", "heading_deg"]
    np.testing.assert_array_equal(mag["heading_deg"].to_numpy(), r.mag_heading["heading_deg"])
    assert mag.schema.field("heading_deg").metadata[b"unit"] == b"deg"


def test_without_a_magnetometer_there_is_no_mag_table(tmp_path):
    paths = write_tables(_result(mag=False), tmp_path)
    assert [p.name for p in paths] == ["sample_ulg_states.parquet", "sample_ulg_innovations.parquet"]


def test_the_covariance_is_its_upper_triangle_row_major(tmp_path):
    r = _result()
    tab = pq.read_table(write_tables(r, tmp_path)[0])
    iu = np.triu_indices(6)
    np.testing.assert_array_equal(np.column_stack([tab[c].to_numpy() for c in P_COLUMNS]), r.series.P[:, iu[0], iu[1]])
    units = {f.name: f.metadata[b"unit"] for f in tab.schema}
    assert (units["P_00"], units["P_25"], units["P_35"]) == (b"rad^2", b"rad^2/s", b"rad^2/s^2")


def test_the_png_is_1600_by_1200_and_not_blank(tmp_path):
    p = write_report_png(_result(), tmp_path / "sub" / "sample_ulg_report.png")
    img = cv2.imread(str(p))
    assert img.shape == (1200, 1600, 3)
    colours = np.unique((img.reshape(-1, 3) // 32).astype(int) @ [64, 8, 1])  # 8 levels per channel
    assert len(colours) >= 12, len(colours)
    assert (img.min(axis=2) < 200).mean() > 0.02  # ink, not only white


@pytest.mark.parametrize("n", [0, 1])
def test_a_series_of_no_or_one_row_is_still_drawn(tmp_path, n):
    r = _result(mag=n == 1)
    r.series = replace(r.series, **{f.name: getattr(r.series, f.name)[:n] for f in fields(r.series)})
    r.innovations = None if n == 0 else r.innovations
    assert cv2.imread(str(write_report_png(r, tmp_path / "r.png"))).shape == (1200, 1600, 3)


@pytest.mark.parametrize("series", [False, True])
def test_a_refused_replay_writes_nothing(tmp_path, series):
    r = _result()
    refused = ReplayResult(log=r.log, format="ulog", valid=False, reason="no attitude in the log",
                           series=r.series if series else None)
    assert write_tables(refused, tmp_path / "out") == []
    assert write_report_png(refused, tmp_path / "out" / "r.png") is None
    assert not (tmp_path / "out").exists()
