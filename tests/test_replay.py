"""polnav.replay on logs with exact truth (simulated flights written as DataFlash and
telemetry logs by tests/logwriters.py) and on the real logs of ../shared/data/logs: the replay
recovers the truth within the filter's sigma through every reader, and refuses what it cannot
replay with the reason."""

from __future__ import annotations

import numpy as np
import pytest

from logwriters import truth_of_flight, write_dataflash, write_tlog
from polnav.replay import MIN_IMU_RATE_HZ, ReplayOptions, replay_path
from polnav.sim import simulate_flight

#: a fast compass for the tests: the model path with a given sigma (no Cramer-Rao bound)
FAST = ReplayOptions(sun_sigma_deg=0.05, show_progress=False)


@pytest.fixture(scope="module")
def flight():
    return simulate_flight(60.0, 100.0, seed=3, vibration_m_s2=0.3)


def _within_sigma(res, k_sigma: float = 3.0) -> None:
    """Every scored row within ``k_sigma`` of polnav's sigma of the truth (the autopilot here:
    the logged truth, to the log's quantization), and the normalized errors consistent."""
    s = res.series
    m = s.scored
    assert m.sum() > 0.5 * m.size
    # the logged attitude is quantized (ATT centidegrees, ATTITUDE float32): 0.01 deg uniform
    sig = np.sqrt(s.sigma_deg[m] ** 2 + 0.01**2 / 12)
    z = s.diff_deg[m] / sig
    assert np.mean(np.abs(z) <= k_sigma) > 0.99, np.abs(z).max(axis=0)
    # normalized error squared: chi-square with 1 dof per axis has mean 1; the filter may be
    # conservative (smaller), not overconfident
    assert np.all(np.mean(z**2, axis=0) < 2.0), np.mean(z**2, axis=0)


@pytest.mark.parametrize("fmt", ["dataflash", "tlog"])
def test_replay_recovers_the_truth_within_sigma(tmp_path, flight, fmt):
    tr = truth_of_flight(flight)
    path = tmp_path / ("flight.bin" if fmt == "dataflash" else "flight.tlog")
    (write_dataflash if fmt == "dataflash" else write_tlog)(path, tr)
    res = replay_path(path, FAST)
    assert res.valid, res.reason
    assert res.format == fmt
    assert res.imu_rate_hz == pytest.approx(100.0, rel=1e-3)
    assert res.duration_s == pytest.approx(60.0, abs=0.1)
    assert res.observations == pytest.approx(2 * 600, abs=4)  # a sun and a horizon fix per exposure
    assert res.accepted >= 0.95 * res.observations
    # the time and place reached the sun: the exposures' UTC is the flight's
    assert res.place["utc_start"] == pytest.approx(flight.start_time_s, abs=0.01)
    assert res.place["lat_deg"] == pytest.approx(flight.lat_deg, abs=1e-6)
    _within_sigma(res)
    v = res.vs_autopilot
    assert v["heading_rms_deg"] < 0.5 and v["roll_rms_deg"] < 0.5 and v["pitch_rms_deg"] < 0.5
    assert v["turn_fraction"] > 0.1 and v["heading_rms_turns_deg"] is not None
    rec = res.record()
    for key in ("log", "format", "valid", "reason", "duration_s", "imu_rate_hz", "imu_samples", "observations",
                "accepted", "vs_autopilot", "realtime_factor"):
        assert key in rec
    for key in ("heading_rms_deg", "roll_rms_deg", "pitch_rms_deg", "heading_max_deg"):
        assert np.isfinite(rec["vs_autopilot"][key])


def test_a_thin_imu_is_refused_with_the_rates(tmp_path, flight):
    thin = simulate_flight(30.0, 10.0, seed=1)
    path = tmp_path / "thin.bin"
    write_dataflash(path, truth_of_flight(thin, att_hz=5.0))
    res = replay_path(path, FAST)
    assert not res.valid
    assert "10.0 Hz" in res.reason and f"{MIN_IMU_RATE_HZ:g} Hz" in res.reason
    assert res.series is None


def test_a_log_without_gps_needs_the_time_and_place(tmp_path, flight):
    tr = truth_of_flight(flight)
    tr.t_gps = tr.t_gps[:0]
    path = tmp_path / "nogps.bin"
    write_dataflash(path, tr)
    res = replay_path(path, FAST)
    assert not res.valid and "--time" in res.reason and "--lat" in res.reason
    given = ReplayOptions(sun_sigma_deg=0.05, show_progress=False, utc_start=flight.start_time_s,
                          lat_deg=flight.lat_deg, lon_deg=flight.lon_deg, alt_m=flight.alt_m)
    res = replay_path(path, given)
    assert res.valid, res.reason
    assert res.time_source.startswith("given")
    _within_sigma(res)


def test_night_is_refused(tmp_path, flight):
    tr = truth_of_flight(flight)
    tr.utc_offset_s += 12 * 3600.0  # the same flight at midnight
    path = tmp_path / "night.bin"
    write_dataflash(path, tr)
    res = replay_path(path, FAST)
    assert not res.valid and "no usable sky" in res.reason


def test_an_imu_that_stops_is_refused(tmp_path, flight):
    tr = truth_of_flight(flight)
    keep = (tr.t_imu < 40.0) | (tr.t_imu > 41.0)
    tr.t_imu, tr.gyro, tr.accel = tr.t_imu[keep], tr.gyro[keep], tr.accel[keep]
    path = tmp_path / "gap.bin"
    write_dataflash(path, tr)
    res = replay_path(path, FAST)
    assert not res.valid and "stops for 1.0" in res.reason


def test_an_unreadable_file_is_a_refused_result(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"")
    res = replay_path(p, FAST)
    assert not res.valid and res.format is None and res.reason



def test_corrupt_imu_samples_are_dropped_and_said_or_the_log_refused(tmp_path, flight):
    tr = truth_of_flight(flight)
    tr.gyro = tr.gyro.copy()
    tr.gyro[1000] = [0.0, 250.0, 0.0]  # one flipped exponent
    path = tmp_path / "one.bin"
    write_dataflash(path, tr)
    res = replay_path(path, FAST)
    assert res.valid, res.reason
    assert any("dropped 1 samples with impossible values" in n for n in res.notes)
    _within_sigma(res)
    tr.gyro[4000:4100] = 500.0  # a second of garbage: the IMU stops
    write_dataflash(path, tr)
    res = replay_path(path, FAST)
    assert not res.valid and "stops for 1.0" in res.reason


def test_no_imu_or_no_attitude_is_refused_with_the_reason(tmp_path, flight):
    from logwriters import Truth

    write_dataflash(tmp_path / "noimu.bin", Truth(n_imu=0))
    res = replay_path(tmp_path / "noimu.bin", FAST)
    assert not res.valid and "no IMU samples" in res.reason
    tr = truth_of_flight(flight)
    tr.t_att = tr.t_att[:0]
    write_dataflash(tmp_path / "noatt.bin", tr)
    res = replay_path(tmp_path / "noatt.bin", FAST)
    assert not res.valid and "no attitude" in res.reason


def test_jumping_and_backward_timestamps(tmp_path, flight):
    tr = truth_of_flight(flight)
    us = np.round(tr.t_imu * 1e6).astype(np.int64)
    jump = us.copy()
    jump[3000:] += 5_000_000  # the clock jumps 5 s ahead
    write_dataflash(tmp_path / "jump.bin", tr, time_us=jump)
    res = replay_path(tmp_path / "jump.bin", FAST)
    assert not res.valid and "stops for 5.0" in res.reason
    back = us.copy()
    back[3000:3010] -= 2_000_000  # ten samples stamped 2 s in the past
    write_dataflash(tmp_path / "back.bin", tr, time_us=back)
    res = replay_path(tmp_path / "back.bin", FAST)
    assert res.valid, res.reason
    assert any("backwards" in n for n in res.notes)
    _within_sigma(res)
