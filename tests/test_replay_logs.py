"""The replay on the real logs of ../shared/data/logs (ArduPilot DataFlash and telemetry, PX4
SITL, a real PX4 flight at 248 Hz without GPS): each replays or is refused with the right reason;
and, as a property, corrupted copies of them give a result or a reason, never a traceback."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from logwriters import corrupt
from polnav.replay import ReplayOptions, replay_path
from test_logs import LOGS, _bytes, needs_logs

FAST = ReplayOptions(sun_sigma_deg=0.05, show_progress=False)
#: the real flight without GPS, given a daytime and a place (its own are unknown)
PLACED = ReplayOptions(sun_sigma_deg=0.05, show_progress=False, utc_start=1529575200.0,  # 2018-06-21T10:00Z
                       lat_deg=47.37, lon_deg=8.54, alt_m=400.0)


def _sound(res) -> None:
    """A replayed result's figures are finite and its sigma positive."""
    assert res.valid, res.reason
    for k in ("heading_rms_deg", "roll_rms_deg", "pitch_rms_deg", "heading_max_deg"):
        assert math.isfinite(res.vs_autopilot[k])
    assert np.all(res.series.sigma_deg[res.series.scored] > 0)


@needs_logs
def test_real_dataflash_replays():
    res = replay_path(LOGS / "test.BIN", FAST)
    _sound(res)
    assert res.format == "dataflash" and res.imu == "IMU[0]" and res.imu_rate_hz == pytest.approx(49.9, abs=0.1)
    assert res.time_source.startswith("GPS")


@needs_logs
def test_real_tlog_is_refused_for_its_thin_imu():
    res = replay_path(LOGS / "vtol.tlog", FAST)
    assert not res.valid and res.format == "tlog"
    assert "4.2 Hz" in res.reason and "at least 20 Hz" in res.reason


@needs_logs
def test_real_px4_sitl_replays_close_to_ekf2():
    res = replay_path(LOGS / "sample_px4_events.ulg", FAST)
    _sound(res)
    assert res.format == "ulog" and res.imu_rate_hz == pytest.approx(250.0, abs=0.5)
    # SITL: the IMU is consistent with EKF2's attitude, so the two agree to a fraction of a degree
    assert res.vs_autopilot["heading_rms_deg"] < 1.0
    assert res.magnetometer is not None and res.magnetometer["samples"] > 100


@needs_logs
def test_real_px4_flight_needs_a_place_then_replays():
    res = replay_path(LOGS / "sample.ulg", FAST)
    assert not res.valid and "no GPS" in res.reason and "--time" in res.reason
    res = replay_path(LOGS / "sample.ulg", PLACED)
    _sound(res)
    assert res.imu_samples > 17000 and res.time_source.startswith("given")


@needs_logs
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(name=st.sampled_from(["vtol.tlog", "test.BIN", "sample_px4_events.ulg", "sample.ulg"]),
       cut=st.one_of(st.none(), st.floats(0, 1)),
       flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 7)), max_size=40),
       garbage=st.one_of(st.none(), st.tuples(st.floats(0, 1), st.binary(max_size=3000))),
       ext=st.sampled_from([".bin", ".tlog", ".ulg", ".txt", ""]),
       placed=st.booleans())
def test_corrupted_real_logs_replay_or_say_why(tmp_path, name, cut, flips, garbage, ext, placed):
    p = tmp_path / ("x" + ext)
    p.write_bytes(corrupt(_bytes(name), cut, flips, garbage))
    res = replay_path(p, PLACED if placed else FAST)
    if not res.valid:
        assert res.reason and "\n" not in res.reason
        assert res.series is None
        return
    _sound(res)
    assert res.series.t.size == res.series.diff_deg.shape[0]
