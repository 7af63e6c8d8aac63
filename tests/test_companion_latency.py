"""The companion's latency benchmark (polnav.companion.latency, ``polnav bench pipeline``): a short
run against the stand-in in its own process measures exposure to ODOMETRY on the wire and the
companion's CPU; the bench prints its rows."""

from __future__ import annotations

import functools

import numpy as np

import polnav.bench
from polnav.camera.camera import Camera
from polnav.cli import main
from polnav.companion.latency import YAW_DEG, companion_latency, still_flight, still_sky_frames
from polnav.compass.exposure import Ephemeris, observe_exposure
from polnav.geometry import wrap_angle_deg
from test_companion import CAMERA_SPEC


def test_the_still_sky_gives_the_still_heading():
    cam = Camera(CAMERA_SPEC)
    flight = still_flight(5.0)
    assert np.ptp(flight.yaw) < 1e-9 and np.abs(flight.euler_at(np.arange(5.0))[:, :2]).max() < 1e-9
    eph = Ephemeris.at(flight.start_time_s, flight.lat_deg, flight.lon_deg, flight.alt_m)
    for frame in still_sky_frames(cam, flight, n=2):
        fix = observe_exposure(cam, [frame], ephemeris=eph)
        assert abs(float(wrap_angle_deg(np.degrees(fix.heading.heading_rad) - YAW_DEG))) < 2.0


def test_companion_latency_measures_exposure_to_the_wire():
    r = companion_latency(Camera(CAMERA_SPEC), n_frames=30)  # the first second's or so are stale
    assert r["frames"] == 30 and r["latency_samples"] >= 2 and r["sent"] >= r["latency_samples"]
    assert 0.0 < r["latency_p50_ms"] <= r["latency_p99_ms"] < 1000.0
    assert 0.0 < r["cpu_cores"] < 2.0 and 0.0 < r["state_age_p50_ms"] < 50.0
    assert r["standin_accepted"] == r["sent"] and r["standin_rejected"] == {}
    assert r["imu_samples"] > 200 * 3.0  # 200 Hz over most of the 5 s run


def test_bench_pipeline_prints_its_rows(capsys, monkeypatch):
    def fake(camera, n_frames):
        return {"latency_samples": 7, "latency_p50_ms": 40.2, "latency_p99_ms": 48.9, "cpu_cores": 0.412,
                "dropped": 3, "frames": n_frames}

    monkeypatch.setattr("polnav.companion.latency.companion_latency", fake)
    monkeypatch.setitem(polnav.bench.BENCHES, "pipeline", functools.partial(polnav.bench.bench_pipeline, n_frames=9))
    assert main(["bench", "pipeline", "--repeat", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("polnav bench on ") and len(out) == 5
    assert out[1].split()[:2] == ["pipeline", "612x512,"]
    assert out[1].endswith("40 / 49 ms of 7 fixes (target p99 < 50 ms)")
    assert out[2].endswith("41 % of one core (3 of 9 frames dropped)") and "1224x1024" in out[3]
    assert "pipeline" in polnav.bench.BENCH_NAMES
