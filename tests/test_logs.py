"""polnav.io.logs: the three flight-log formats read into one FlightLog.

Round trips through small writers (tests/logwriters.py) check every axis, unit and clock
exactly; the real logs in ../shared/data/logs are checked against facts that do not come from
the readers (gravity at rest, the log's own Euler angles, the ground station's clock, the log
file name PX4 wrote); a hypothesis property test corrupts the real logs.
"""

from __future__ import annotations

import datetime as dt
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from logwriters import G, Truth, corrupt, write_dataflash, write_tlog
from polnav.errors import PolnavError
from polnav.io.logs import (FlightLog, detect_format, gps_to_utc, leap_seconds_at, read_log)
from polnav.geometry import euler_zyx_from_quat

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "logs"
needs_logs = pytest.mark.skipif(not LOGS.is_dir(),
                                reason=f"real flight logs not present ({LOGS} is absent)")


def _date(posix: float) -> dt.date:
    return dt.datetime.fromtimestamp(float(posix), dt.UTC).date()


def _ang(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _check_consistent(log: FlightLog) -> None:
    """What every FlightLog must satisfy, whatever the input."""
    assert log.format in ("dataflash", "tlog", "ulog")
    for s in log.imu:
        assert s.t.ndim == 1 and s.gyro.shape == (s.t.size, 3) and s.accel.shape == (
            s.t_accel.size, 3)
        assert np.all(np.diff(s.t) > 0) and np.all(np.diff(s.t_accel) > 0)
        assert np.all(np.isfinite(s.gyro)) and np.all(np.isfinite(s.accel))
        assert np.all(np.abs(s.gyro) <= 70) and np.all(np.abs(s.accel) <= 500)
    for a in log.attitudes:
        assert np.all(np.diff(a.t) > 0)
        np.testing.assert_allclose(np.linalg.norm(a.q_nb, axis=1), 1.0, atol=1e-9)
        assert np.all(np.abs(a.pitch) <= np.pi / 2 + 1e-6)
    if log.primary_imu is not None:
        assert log.imu_rate_hz == log.imu[log.primary_imu].rate_hz
        assert log.primary_reason
    if log.gps is not None:
        assert np.all(np.diff(log.gps.t) > 0)
        ok = np.isfinite(log.gps.lat_deg)
        assert np.all(np.abs(log.gps.lat_deg[ok]) <= 90)
    log.summary()


# --- GPS time -------------------------------------------------------------------------------

def test_gps_time_leap_seconds():
    """GPS week/ms -> UTC with the offset in force: 18 s since 2017, 17 s in 2016, 0 at the
    epoch; checked against dates known independently (GPS week 1024 rollover 1999-08-22)."""
    utc, leap = gps_to_utc(1024, 0)
    assert leap == 13 and dt.datetime.fromtimestamp(utc + 13, dt.UTC) == dt.datetime(
        1999, 8, 22, tzinfo=dt.UTC)
    utc, leap = gps_to_utc(2048, 0)  # second rollover, 2019-04-07 GPS
    assert leap == 18 and utc == dt.datetime(2019, 4, 7, tzinfo=dt.UTC).timestamp() - 18
    # the leap second of 2016-12-31: GPS 17 s ahead just before, 18 s just after
    t_leap = 1483228800 - 315964800  # UTC 2017-01-01 on the GPS axis without leaps
    assert leap_seconds_at(t_leap + 16.5) == 17 and leap_seconds_at(t_leap + 18.5) == 18
    assert leap_seconds_at(0) == 0


# --- round trips with exact truth ---------------------------------------------------------

@pytest.mark.parametrize("instance_column, fmtu", [(True, True), (False, False)])
def test_dataflash_round_trip(tmp_path, instance_column, fmtu):
    """ArduPilot 4 style (I columns, FMTU units) and 3.x style (IMU2, no FMTU)."""
    T = Truth()
    p = tmp_path / "flight.bin"
    write_dataflash(p, T, instance_column=instance_column, fmtu=fmtu)
    log = read_log(p)
    _check_consistent(log)
    assert log.format == "dataflash" and not log.notes
    assert log.identity.autopilot == "ArduPilot" and log.identity.vehicle == "ArduCopter"
    assert log.identity.firmware == "4.5.7"
    assert [s.name for s in log.imu] == ["IMU[0]", "IMU[1]"] and log.primary_imu == 0
    for k, s in enumerate(log.imu):
        np.testing.assert_array_equal(s.t, np.round(T.t_imu * 1e6) * 1e-6)
        np.testing.assert_allclose(s.gyro, T.gyro * (1 + 0.1 * k), rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(s.accel, T.accel, rtol=1e-7, atol=1e-6)
        assert s.rate_hz == pytest.approx(50.0)
    assert log.imu_rate_hz == pytest.approx(50.0)
    att = log.attitude
    assert att.source == "ATT" and att.logged == "euler"
    np.testing.assert_allclose(att.t, T.t_att + 100e-6, atol=1e-9)
    for got, want in ((att.roll, T.roll), (att.pitch, T.pitch), (att.yaw, T.yaw)):
        assert _ang(got, want).max() <= np.radians(0.005) + 1e-12  # centidegrees
    xkq = next(a for a in log.attitudes if a.source == "XKQ[0]")
    assert xkq.logged == "quaternion"
    assert _ang(xkq.roll, T.roll).max() < 1e-6 and _ang(xkq.yaw, T.yaw).max() < 1e-6
    np.testing.assert_allclose(log.mag[0].field_ut, T.mag_ut, atol=0.05)
    assert log.mag[0].logged_units == "mGauss"
    g = log.gps
    assert g.leap_seconds == 18 and g.has_fix
    np.testing.assert_allclose(g.utc, T.t_gps + T.utc_offset_s, atol=1e-6)
    np.testing.assert_allclose(g.lat_deg, T.lat_deg, atol=1e-7)
    np.testing.assert_allclose(g.alt_m, T.alt_m, atol=0.005)
    m = log.time_mapping
    assert m.to_utc(40.0) == pytest.approx(40.0 + T.utc_offset_s - 200e-6, abs=1e-6)
    assert m.to_boot(m.to_utc(40.0)) == pytest.approx(40.0, abs=1e-9)
    assert [e.text for e in log.modes] == ["LOITER (reason 1)"]


def test_dataflash_before_2017_uses_17_leap_seconds(tmp_path):
    T = Truth(utc_offset_s=1464782400.0 - 30.0)  # 2016-06-01T12:00:00Z
    write_dataflash(tmp_path / "f.bin", T)
    log = read_log(tmp_path / "f.bin")
    assert log.gps.leap_seconds == 17
    np.testing.assert_allclose(log.gps.utc, T.t_gps + T.utc_offset_s, atol=1e-6)


@pytest.mark.parametrize("v1", [False, True])
def test_tlog_round_trip(tmp_path, v1):
    """MAVLink 2 and 1 frames; RAW_IMU in ArduPilot's milli-g / millirad/s, SCALED_IMU2,
    ATTITUDE and ATTITUDE_QUATERNION, SYSTEM_TIME as the UTC mapping."""
    T = Truth()
    p = tmp_path / "flight.tlog"
    write_tlog(p, T, v1=v1)
    log = read_log(p)
    _check_consistent(log)
    assert log.format == "tlog"
    assert log.identity.autopilot == "ArduPilot" and log.identity.vehicle == "ArduCopter"
    assert log.identity.details["HEARTBEAT.type"] == 2
    assert [s.name for s in log.imu] == ["RAW_IMU", "SCALED_IMU2"] and log.primary_imu == 0
    raw, s2 = log.imu
    np.testing.assert_allclose(raw.t, np.round(T.t_imu * 1e6) * 1e-6, atol=1e-12)
    np.testing.assert_allclose(s2.t, np.round(T.t_imu * 1e3) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(raw.gyro, T.gyro, atol=0.5e-3 + 1e-12)    # 1 mrad/s counts
    np.testing.assert_allclose(s2.gyro, 1.1 * T.gyro, atol=0.5e-3 + 1e-12)
    np.testing.assert_allclose(raw.accel, T.accel, atol=0.5e-3 * G + 1e-9)  # 1 mG counts
    np.testing.assert_allclose(log.mag[0].field_ut, [[21.9, -1.2, 42.1]] * 500, atol=1e-9)
    q, e = log.attitudes
    assert q.source == "ATTITUDE_QUATERNION" and e.source == "ATTITUDE"
    for a in (q, e):
        np.testing.assert_allclose(a.t, np.round(T.t_att * 1e3) * 1e-3, atol=1e-12)
        for got, want in ((a.roll, T.roll), (a.pitch, T.pitch), (a.yaw, T.yaw)):
            assert _ang(got, want).max() < 1e-6  # float32
    m = log.time_mapping
    assert "SYSTEM_TIME" in m.source
    assert m.to_utc(35.0) == pytest.approx(35.0 + T.utc_offset_s, abs=1e-5)
    np.testing.assert_allclose(log.gps.utc, T.t_gps + T.utc_offset_s, atol=1e-5)
    np.testing.assert_allclose(log.gps.alt_m, T.alt_m, atol=1e-9)
    assert [x.text for x in log.modes] == ["LOITER (armed)", "RTL (armed)"]
    assert log.modes[0].t == pytest.approx(T.t0_s - 0.5, abs=1e-3)
    assert log.messages[0].text.startswith("ArduCopter V4.5.7") and log.messages[0].severity == 6


def test_tlog_raw_imu_of_other_autopilots_is_not_scaled(tmp_path):
    """RAW_IMU is raw counts outside ArduPilot: left out with a note, never misread."""
    write_tlog(tmp_path / "f.tlog", Truth(), autopilot=12)
    log = read_log(tmp_path / "f.tlog")
    assert [s.name for s in log.imu] == ["SCALED_IMU2"]
    assert any("RAW_IMU left out" in n for n in log.notes)


# --- bad times, missing streams -----------------------------------------------------------

def test_non_monotonic_and_jumping_times_are_dropped_and_said(tmp_path):
    T = Truth()
    tu = np.round(T.t_imu * 1e6).astype(np.int64)
    tu[100:110] -= 3_000_000            # ten samples from the past
    tu[300] += 10**12                    # one spike 11 days ahead
    tu[-1] += 5 * 10**9                  # the last one 83 min later
    write_dataflash(tmp_path / "f.bin", T, time_us=tu)
    log = read_log(tmp_path / "f.bin")
    _check_consistent(log)
    imu = log.imu[0]
    assert imu.samples == 500 - 10 - 1 - 1
    assert log.duration_s == pytest.approx(T.duration_s - 1 / 50 - 1e-4, abs=0.05)
    said = " ".join(log.notes)
    assert "IMU[0]: dropped 11 samples whose time went backwards" in said
    assert "IMU[0]: dropped 1 samples cut off from the rest by a time jump" in said


def test_log_without_imu_or_attitude(tmp_path):
    p = tmp_path / "noimu.bin"
    write_dataflash(p, Truth(n_imu=0))
    log = read_log(p)
    assert log.imu == () and log.primary_imu is None and log.imu_rate_hz == 0.0
    assert "no IMU samples in the log" in log.notes
    assert log.attitude is not None
    # a tlog of IMU only
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    import struct
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(tmp_path / "imu.tlog", "wb") as f:
        for i in range(20):
            f.write(struct.pack(">Q", 1700000000_000000 + i * 20000) +
                    mav.scaled_imu_encode(1000 + 20 * i, 0, 0, -1000, 0, 0, 0, 0, 0, 0).pack(mav))
    log = read_log(tmp_path / "imu.tlog")
    assert log.attitude is None and "no attitude of the autopilot in the log" in log.notes
    assert log.imu_rate_hz == pytest.approx(50.0)
    np.testing.assert_allclose(log.primary.accel[0], [0, 0, -G])


def test_not_a_log(tmp_path):
    for name, content, words in (("empty.bin", b"", "is empty"),
                                 ("text.tlog", b"hello world\n" * 50, "not a flight log"),
                                 ("x.ulg", b"\x00" * 1000, "not a flight log"),
                                 ("a.log", b"FMT, 128, 89, FMT, BBnNZ, Type\n", "text log")):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(PolnavError, match=words):
            read_log(tmp_path / name)
    with pytest.raises(PolnavError, match="no such file"):
        read_log(tmp_path / "missing.bin")
    with pytest.raises(PolnavError, match="folder"):
        read_log(tmp_path)
    # a DataFlash file of FMT only: nothing to use
    p = tmp_path / "fmt.bin"
    write_dataflash(p, Truth())
    (tmp_path / "head.bin").write_bytes(p.read_bytes()[:89 * 3])
    with pytest.raises(PolnavError, match="without IMU, attitude"):
        read_log(tmp_path / "head.bin")


# --- the real logs --------------------------------------------------------------------------

def _tilt_from_accel(f):
    """Roll and pitch of a vehicle at rest from its specific force in FRD (f = R^T [0,0,-g])."""
    f = np.mean(f, axis=0)
    return np.arctan2(-f[1], -f[2]), np.arctan2(f[0], np.hypot(f[1], f[2]))


@needs_logs
def test_real_dataflash():
    log = read_log(LOGS / "test.BIN")
    _check_consistent(log)
    assert log.format == "dataflash"
    assert (log.identity.vehicle, log.identity.firmware) == ("ArduPlane", "3.8.2-dev")
    assert [s.name for s in log.imu] == ["IMU[0]", "IMU[1]"]
    assert 45 < log.imu_rate_hz < 55
    f = log.primary.accel
    assert np.linalg.norm(f, axis=1).mean() == pytest.approx(9.8, abs=0.3)
    assert f[:, 2].mean() < -9.5  # FRD: at rest the specific force points up, -z
    # AHR2 logs Euler angles and the quaternion in one message: they must agree
    ahr2 = next(a for a in log.attitudes if a.source == "AHR2")
    r, p, y = euler_zyx_from_quat(ahr2.q_nb)
    assert max(_ang(r, ahr2.roll).max(), _ang(p, ahr2.pitch).max(),
               _ang(y, ahr2.yaw).max()) < np.radians(0.02)
    # ATT (centidegrees) against the EKF2 quaternion of core 0: the same attitude within degrees
    att, nkq = log.attitude, next(a for a in log.attitudes if a.source == "NKQ[0]")
    assert att.source == "ATT"
    assert np.degrees(_ang(att.yaw, np.interp(att.t, nkq.t, np.unwrap(nkq.yaw)))).max() < 3
    # and the tilt of the accelerometer (the plane sits on the ground)
    roll_a, pitch_a = _tilt_from_accel(f)
    assert np.degrees(abs(roll_a - att.roll.mean())) < 5
    assert np.degrees(abs(pitch_a - att.pitch.mean())) < 5
    g = log.gps
    assert g.has_fix and g.leap_seconds == 18 and g.lat_deg[0] == pytest.approx(-35.36, abs=0.01)
    assert _date(g.utc[0]) == dt.date(2017, 10, 29)  # ArduPlane 3.8.2-dev: autumn 2017
    assert log.time_mapping.residual_s < 0.05
    assert log.mag and log.mag[0].logged_units == "mGauss"
    assert 20 < np.linalg.norm(log.mag[0].field_ut, axis=1).mean() < 70  # Earth's field, uT
    assert log.modes[0].text.startswith("MANUAL") and len(log.params) > 500


@needs_logs
def test_real_tlog():
    log = read_log(LOGS / "vtol.tlog")
    _check_consistent(log)
    assert log.format == "tlog"
    assert log.identity.autopilot == "ArduPilot" and log.identity.vehicle == "ArduPlane"
    assert log.identity.details["HEARTBEAT.type"] == 1  # fixed wing
    assert 3 < log.imu_rate_hz < 6 and [s.name for s in log.imu] == ["RAW_IMU", "SCALED_IMU2"]
    assert log.duration_s == pytest.approx(208, abs=3)
    f = log.primary.accel[:8]  # on the ground before QLOITER takes off
    assert np.linalg.norm(f, axis=1).mean() == pytest.approx(9.8, abs=0.2)
    att = log.attitude
    roll_a, pitch_a = _tilt_from_accel(f)
    assert np.degrees(abs(roll_a - att.roll[:8].mean())) < 3
    assert np.degrees(abs(pitch_a - att.pitch[:8].mean())) < 3
    # UTC from SYSTEM_TIME against the ground station's own clock (the record stamps)
    m = log.time_mapping
    assert "SYSTEM_TIME" in m.source and m.residual_s < 0.01
    assert _date(m.to_utc(log.t_start)) == dt.date(2018, 8, 8)
    rx0 = int.from_bytes((LOGS / "vtol.tlog").read_bytes()[:8], "big") * 1e-6
    assert abs(m.to_utc(log.t_start) - rx0) < 60
    assert log.has_gps and log.gps.lat_deg[0] == pytest.approx(-35.36, abs=0.01)
    assert [x.text.split()[0] for x in log.modes][:4] == ["QLOITER", "CIRCLE", "GUIDED", "QLAND"]
    assert log.mag


@needs_logs
def test_real_ulog_hardware_without_gps():
    log = read_log(LOGS / "sample.ulg")
    _check_consistent(log)
    assert log.format == "ulog"
    assert log.identity.autopilot == "PX4" and log.identity.board == "AUAV_X21"
    assert log.identity.details["ver_sw"].startswith("fd483321")
    assert log.primary.name == "sensor_combined"
    assert 245 <= log.imu_rate_hz <= 251 and log.primary.mean_rate_hz == pytest.approx(248, abs=2)
    assert log.duration_s == pytest.approx(69, abs=1)
    assert log.gps is None and not log.has_gps and log.time_mapping is None
    assert any("no GPS" in n for n in log.notes)
    f = log.primary.accel[:250]
    assert np.linalg.norm(f, axis=1).mean() == pytest.approx(9.8, abs=0.3)
    att = log.attitude
    assert att.source == "vehicle_attitude" and 70 < att.rate_hz < 100
    sel = att.t < log.primary.t[250]
    roll_a, pitch_a = _tilt_from_accel(f)
    assert np.degrees(abs(roll_a - att.roll[sel].mean())) < 3
    assert np.degrees(abs(pitch_a - att.pitch[sel].mean())) < 3
    assert log.mag and log.mag[0].logged_units == "gauss"


@needs_logs
def test_real_ulog_sitl_with_gps():
    log = read_log(LOGS / "sample_px4_events.ulg")
    _check_consistent(log)
    assert log.identity.firmware.startswith("v1.15") and log.identity.board == "PX4_SITL"
    assert 245 <= log.imu_rate_hz <= 255 and len(log.imu) == 2
    assert log.duration_s == pytest.approx(31, abs=1)
    assert log.has_gps and log.gps.time_source.startswith("time_utc_usec")
    # the logger named its file after the UTC time it started: ./log/2024-03-18/14_49_10.ulg
    name = next(e for e in log.messages if "Opened full log file" in e.text)
    started = dt.datetime.strptime(name.text.split("/log/")[1][:19], "%Y-%m-%d/%H_%M_%S")
    started = started.replace(tzinfo=dt.UTC).timestamp()
    assert abs(log.time_mapping.to_utc(name.t) - started) < 2
    assert [m.text for m in log.modes][:2] == ["AUTO_LOITER (disarmed)", "AUTO_TAKEOFF (armed)"]


@needs_logs
def test_wrong_extension_is_read_by_content(tmp_path):
    for src, dst, fmt in (("vtol.tlog", "a.bin", "tlog"), ("test.BIN", "b.ulg", "dataflash"),
                          ("sample_px4_events.ulg", "c.tlog", "ulog")):
        shutil.copy(LOGS / src, tmp_path / dst)
        assert detect_format(tmp_path / dst) == fmt
        assert read_log(tmp_path / dst).format == fmt


# --- the property: corrupted real logs ------------------------------------------------------

_CACHE: dict[str, bytes] = {}


def _bytes(name: str) -> bytes:
    if name not in _CACHE:
        b = (LOGS / name).read_bytes()
        _CACHE[name] = b[:600_000] if name == "sample.ulg" else b  # keep examples fast
    return _CACHE[name]


@needs_logs
@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(name=st.sampled_from(["vtol.tlog", "test.BIN", "sample_px4_events.ulg", "sample.ulg"]),
       cut=st.one_of(st.none(), st.floats(0, 1)),
       flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 7)), max_size=40),
       garbage=st.one_of(st.none(), st.tuples(st.floats(0, 1), st.binary(max_size=3000))),
       ext=st.sampled_from([".bin", ".tlog", ".ulg", ".txt", ""]))
def test_corrupted_real_logs_give_a_log_or_a_reason(tmp_path, name, cut, flips, garbage, ext):
    p = tmp_path / ("x" + ext)
    p.write_bytes(corrupt(_bytes(name), cut, flips, garbage))
    try:
        log = read_log(p)
    except PolnavError as e:
        assert str(p) in str(e) and "\n" not in str(e)
        return
    _check_consistent(log)
