"""The companion's latency and CPU (``polnav bench pipeline``, ``sims/bench_companion.py``): from a
frame's exposure to its ODOMETRY on the wire (p50, p99) and the companion process' CPU use
(``time.process_time`` over the wall time, all its threads), against the autopilot stand-in
(:mod:`polnav.mavlink.standin`) run in its own process.

The vehicle flies straight and level (a still sky, :func:`still_flight`); the frames are rendered
once along it (:func:`still_sky_frames`) and played from a folder as ``--source frames:DIR`` plays
recorded frames (:func:`write_recorded_frames`), so the measure holds the frame reading, the
compass, the filter and the link, not the rendering.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.companion.runtime import STATE_AGE_MS, Companion, CompanionOptions
from polnav.compass.exposure import Ephemeris
from polnav.errors import PolnavError
from polnav.io import write_frame
from polnav.mavlink.params import required_params
from polnav.mavlink.standin import StandIn, free_udp_port
from polnav.sim import Flight, simulate_flight
from polnav.sky.rayleigh import RayleighSky

__all__ = ["companion_latency", "still_flight", "still_sky_frames", "write_recorded_frames"]

#: the still vehicle's heading (deg)
YAW_DEG = 30.0


def still_flight(duration_s: float) -> Flight:
    """A 400 Hz flight of ``duration_s`` straight and level at :data:`YAW_DEG` (seed 0): its sky
    does not move but for the sun's few arc seconds."""
    return simulate_flight(duration_s, 400.0, seed=0, max_bank_deg=0.0, max_pitch_deg=0.0, initial_yaw_deg=YAW_DEG)


def still_sky_frames(camera: Camera, flight: Flight, n: int = 3, seed: int = 0) -> list[np.ndarray]:
    """``n`` raw frames (Rayleigh sky, sensor noise; one DoFP mosaic each) of the sky seen from
    ``flight``'s vehicle at 1 s, at the flight's start time and place."""
    eph = Ephemeris.at(flight.start_time_s, flight.lat_deg, flight.lon_deg, flight.alt_m)
    scene = Scene(RayleighSky(), eph.sun_ned, flight.R_nb_at(1.0)[0])
    rng = np.random.default_rng(seed)
    return [render_frames(camera, scene, NoiseSpec("sensor"), rng=rng).frames[0] for _ in range(n)]


def write_recorded_frames(folder: str | Path, shots: list[np.ndarray], n_frames: int, rate_hz: float) -> None:
    """``n_frames`` files in ``folder`` named as ``--source frames:DIR`` reads them (the exposure
    in integer microseconds, ``rate_hz`` apart from 0), cycling through ``shots``."""
    for k in range(n_frames):
        write_frame(Path(folder) / f"{round(k * 1e6 / rate_hz)}.png", shots[k % len(shots)])


def _serve(flavour: str, port: int, duration_s: float, out: Any) -> None:
    """The stand-in in its own process, sending to ``port`` for ``duration_s``: ``"ready"`` to
    ``out`` once it runs, its summary at the end."""
    params = {p.name: p.value for p in required_params(flavour, attitude_age_ms=STATE_AGE_MS, send="odometry")}
    with StandIn(flavour, flight=still_flight(duration_s + 5.0), peer=("127.0.0.1", port), params=params) as ap:
        out.put("ready")
        time.sleep(duration_s)
        out.put(ap.summary())


def _get(out: Any, timeout_s: float) -> Any:
    """What the stand-in's process put on ``out`` next."""
    try:
        return out.get(timeout=timeout_s)
    except queue.Empty:
        raise PolnavError("the autopilot stand-in's process did not answer") from None


def companion_latency(camera: Camera, n_frames: int = 100, imu_hz: float = 200.0, camera_hz: float = 10.0,
                      flavour: str = "ardupilot") -> dict[str, Any]:
    """Run the companion for ``n_frames`` exposures at ``camera_hz`` against the stand-in streaming
    its IMU at ``imu_hz``; the latency from exposure to ODOMETRY on the wire (ms, p50 and p99,
    for the samples sent right after a fix), the CPU use of the companion process (all its
    threads; 1.0 is one core), the frames dropped while the compass was busy and what the stand-in
    accepted."""
    shots = still_sky_frames(camera, still_flight(5.0))
    port = free_udp_port()
    run_s = n_frames / camera_hz + 2.0  # frames start with the run, the link syncs within its first second
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    with tempfile.TemporaryDirectory() as d, open("/dev/null", "w") as quiet:
        write_recorded_frames(d, shots, n_frames, camera_hz)
        server = ctx.Process(target=_serve, args=(flavour, port, run_s + 3.0, out))
        server.start()
        try:
            comp = Companion(CompanionOptions(mavlink=f"udpin:127.0.0.1:{port}", source=f"frames:{d}",
                                              imu_rate_hz=imu_hz, duration_s=run_s), camera=camera, out=quiet)
            _get(out, 60.0)  # the frames start with the run: not before the autopilot is there
            cpu0, wall0 = time.process_time(), time.perf_counter()
            summary = comp.run()
            cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
            ap = _get(out, 30.0)
        finally:
            server.join(10.0)
            if server.is_alive():
                server.terminate()
    lat = np.asarray(comp.latency_s) * 1e3
    return {"width": camera.width, "height": camera.height, "camera_hz": camera_hz, "imu_hz": imu_hz,
            "latency_samples": int(lat.size), "latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
            "latency_p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
            "cpu_cores": cpu, "frames": summary["counts"]["frames"], "dropped": summary["compass"]["dropped"],
            "fixes": summary["counts"]["fixes"], "sent": summary["counts"]["sent"],
            "imu_samples": summary["counts"]["imu"], "state_age_p50_ms": 1e3 * (summary["state_age_p50_s"] or 0.0),
            "standin_accepted": ap["accepted"], "standin_rejected": ap["rejected"]}
