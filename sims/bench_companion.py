"""The companion's latency and CPU: from a frame's exposure to its ODOMETRY on the wire (p50,
p99) and the companion process' CPU use (``time.process_time`` over the wall time, all its
threads), against the autopilot stand-in (polnav.mavlink.standin) run in its own process.

The vehicle flies straight and level (a still sky); the frames are rendered once along it and
played from a folder as ``--source frames:DIR`` plays recorded frames, at ``camera_hz``, so the
measure holds the frame reading, the compass, the filter and the link, not the rendering.

    python sims/bench_companion.py            # 612x512 and 1224x1024, 10 Hz camera, 200 Hz IMU
"""

from __future__ import annotations

import json
import multiprocessing as mp
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from polnav.camera.camera import Camera  # noqa: E402
from polnav.camera.presets import default_fisheye_spec  # noqa: E402
from polnav.camera.render import NoiseSpec, Scene, render_frames  # noqa: E402
from polnav.companion import Companion, CompanionOptions  # noqa: E402
from polnav.companion.runtime import STATE_AGE_MS  # noqa: E402
from polnav.compass.exposure import Ephemeris  # noqa: E402
from polnav.io import write_frame  # noqa: E402
from polnav.mavlink.params import required_params  # noqa: E402
from polnav.sim import simulate_flight  # noqa: E402
from polnav.sky.rayleigh import RayleighSky  # noqa: E402

_YAW_DEG = 30.0


def _flight(duration_s: float):
    return simulate_flight(duration_s, 400.0, seed=0, max_bank_deg=0.0, max_pitch_deg=0.0, initial_yaw_deg=_YAW_DEG)


def _serve(flavour: str, port: int, duration_s: float, out) -> None:
    """The stand-in in its own process, sending to ``port`` for ``duration_s``; its summary to ``out``."""
    from polnav.mavlink.standin import StandIn

    params = {p.name: p.value for p in required_params(flavour, attitude_age_ms=STATE_AGE_MS, send="odometry")}
    with StandIn(flavour, flight=_flight(duration_s + 5.0), peer=("127.0.0.1", port), params=params) as ap:
        time.sleep(duration_s)
        out.put(ap.summary())


def companion_latency(camera: Camera, n_frames: int = 100, imu_hz: float = 200.0, camera_hz: float = 10.0,
                      flavour: str = "ardupilot") -> dict:
    """Run the companion for ``n_frames`` exposures at ``camera_hz`` against the stand-in streaming
    its IMU at ``imu_hz``; the latency from exposure to ODOMETRY on the wire (ms, p50 and p99,
    for the samples sent right after a fix), the CPU use of the companion process (all its
    threads; 1.0 is one core), the frames dropped while the compass was busy and what the stand-in
    accepted."""
    flight = _flight(5.0)
    eph = Ephemeris.at(flight.start_time_s, flight.lat_deg, flight.lon_deg, flight.alt_m)
    rng = np.random.default_rng(0)
    shots = [render_frames(camera, Scene(RayleighSky(), eph.sun_ned, flight.R_nb_at(1.0)[0]), NoiseSpec("sensor"),
                           rng=rng).frames[0] for _ in range(3)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run_s = n_frames / camera_hz + 2.0  # frames start with the run, the link syncs within its first second
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    with tempfile.TemporaryDirectory() as d:
        for k in range(n_frames):
            write_frame(Path(d) / f"{round(k * 1e6 / camera_hz)}.png", shots[k % len(shots)])
        server = ctx.Process(target=_serve, args=(flavour, port, run_s + 3.0, out))
        server.start()
        comp = Companion(CompanionOptions(mavlink=f"udpin:127.0.0.1:{port}", source=f"frames:{d}",
                                          imu_rate_hz=imu_hz, duration_s=run_s), camera=camera,
                         out=open("/dev/null", "w"))
        cpu0, wall0 = time.process_time(), time.perf_counter()
        summary = comp.run()
        cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
        ap = out.get(timeout=30.0)
        server.join(10.0)
    lat = np.asarray(comp.latency_s) * 1e3
    return {"width": camera.width, "height": camera.height, "camera_hz": camera_hz, "imu_hz": imu_hz,
            "latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
            "latency_p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
            "cpu_cores": cpu, "frames": summary["counts"]["frames"], "dropped": summary["compass"]["dropped"],
            "fixes": summary["counts"]["fixes"], "sent": summary["counts"]["sent"],
            "imu_samples": summary["counts"]["imu"], "state_age_p50_ms": 1e3 * (summary["state_age_p50_s"] or 0.0),
            "standin_accepted": ap["accepted"], "standin_rejected": ap["rejected"]}


def main() -> None:
    for w, h in ((612, 512), (1224, 1024)):
        print(json.dumps(companion_latency(Camera(default_fisheye_spec(w, h)), n_frames=100)), flush=True)


if __name__ == "__main__":
    main()
