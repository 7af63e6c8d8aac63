"""The full path over simulated flights: camera frames rendered and run through the whole
compass blind to the truth, its sun vectors and horizon fused with the IMU by the filter."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from polnav.pipeline import run_filter
from sims.quaternion import to_euler_zyx
from polnav.geometry import wrap_angle
from sims.flights import BENCH_FLIGHT_IMU_RATE_HZ, filter_kwargs_for
from sims.metrics import on_grid
from sims.pool import map_jobs

__all__ = ["RENDERED_CAMERA_HZ", "RENDERED_FLIGHTS", "RENDERED_FLIGHT_DURATION_S", "evaluate_rendered_flights"]

#: Flights of the full-path case, their length (s; a rendered frame costs 0.1 s) and camera rate.
RENDERED_FLIGHTS = 6
RENDERED_FLIGHT_DURATION_S = 15.0
RENDERED_CAMERA_HZ = 10.0


def _rendered_flight_job(args: tuple) -> list[dict[str, Any]]:
    seed, kinds, duration_s, imu_rate_hz, camera_rate_hz, size, settle_s = args
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.sim import rendered_observations, simulate_flight

    fl = simulate_flight(duration_s, imu_rate_hz, seed)
    obs = rendered_observations(fl, Camera(default_fisheye_spec(*size)), camera_rate_hz, seed=seed, blind=True)
    t = np.asarray(fl.t, dtype=np.float64)
    q_true = fl.q_at(t)
    out = []
    for kind in kinds:
        hist = run_filter(t, fl.gyro_meas, fl.acc_meas, list(obs) + obs.horizon, kind=kind,
                          **filter_kwargs_for(fl, None))
        q = on_grid(hist.t, hist.q_nb, t)
        err = wrap_angle(np.stack(to_euler_zyx(q)) - np.stack(to_euler_zyx(q_true)))
        m = (t >= settle_s) & np.isfinite(q).all(axis=1)
        out.append({"seed": seed, "kind": kind, "mse": np.mean(err[:, m] ** 2, axis=1), "frames": obs.frames,
                    "sun_fixes": len(obs), "horizon_fixes": len(obs.horizon), "sun_errors": obs.error_rad})
    return out


def evaluate_rendered_flights(n_flights: int = 6, kinds: Sequence[str] = ("ekf", "ukf"), *,
                              duration_s: float = RENDERED_FLIGHT_DURATION_S,
                              imu_rate_hz: float = BENCH_FLIGHT_IMU_RATE_HZ, camera_rate_hz: float = 2.0,
                              size: tuple[int, int] = (612, 512), settle_s: float = 2.0,
                              seed: int = 0, workers: int = 2) -> list[dict[str, Any]]:
    """The full path: ``n_flights`` simulated flights whose camera frames (``size``, fisheye DoFP,
    8 bit, sensor noise, at ``camera_rate_hz``) are rendered and run through the whole compass
    blind to the truth (:func:`polnav.sim.rendered_observations` with ``blind``: its own
    horizon's roll/pitch for the sun/anti-sun choice), its sun vectors and horizon roll/pitch
    fused with the IMU by each filter ``kind``. Returns one dict per kind: heading / roll / pitch
    RMSE (deg) after ``settle_s``, frames, sun and horizon fixes, and the compass' median sun
    vector error (deg)."""
    jobs = [(seed + i, tuple(kinds), duration_s, imu_rate_hz, camera_rate_hz, tuple(size), settle_s)
            for i in range(n_flights)]
    results = [r for rs in map_jobs(_rendered_flight_job, jobs, workers, "rendered flights") for r in rs]
    rows = []
    for kind in kinds:
        rs = [r for r in results if r["kind"] == kind]
        rmse = np.rad2deg(np.sqrt(np.mean([r["mse"] for r in rs], axis=0)))
        rows.append({"kind": kind, "n_flights": len(rs), "roll_rmse_deg": float(rmse[0]),
                     "pitch_rmse_deg": float(rmse[1]), "heading_rmse_deg": float(rmse[2]),
                     "frames": int(sum(r["frames"] for r in rs)), "sun_fixes": int(sum(r["sun_fixes"] for r in rs)),
                     "horizon_fixes": int(sum(r["horizon_fixes"] for r in rs)),
                     "sun_error_median_deg": float(np.rad2deg(np.median(np.concatenate([r["sun_errors"] for r in rs]))))})
    return rows

