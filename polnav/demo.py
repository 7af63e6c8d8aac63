"""The built-in demo: a simulated UAV flight, seen by the polarization camera, fused by the filter.

The main job on an embedded default, no hardware needed:

1. a flight from :func:`polnav.sim.simulate_flight` (Le Creusot, the thesis' site, on a
   July morning: straight legs and coordinated turns banked up to 45 deg), with the samples of
   an ICM-42688-P IMU shaken by airframe vibration;
2. camera frames at ``camera_rate_hz`` rendered by the default fisheye DoFP camera under a
   clear sky with sensor noise, written as raw PNG frames with their truth;
3. the compass on every frame (:func:`polnav.compass.exposure.observe_exposure`, time and place
   given, roll and pitch from its own polarization horizon: it knows nothing of the truth): the
   sun vector in body with its covariance, the horizon's roll/pitch, and the heading from them;
4. the attitude filter on the IMU and those observations, each arriving ``latency_s`` after its
   exposure as from a companion computer, all merged by time in a :class:`polnav.pipeline.Pipeline`
   (the same path a log replay and the companion take).

It prints the compass per frame and the filter's accuracy against the truth, and writes
``demo.json`` (index, per-frame estimates, filter summary) and ``filter.npz`` (the filter's
history beside the truth).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from collections.abc import Iterator
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec
from polnav.errors import PolnavError
from polnav.compass.exposure import CompassFix, Ephemeris
from polnav.estimate import fix_record
from polnav.filter import AttitudeFilter
from polnav.geometry import euler_zyx_from_quat, wrap_angle_deg
from polnav.pipeline import CompassStage, FrameEvent, Pipeline, gravity_block, imu_samples
from polnav.sim import simulate_flight
from polnav.io import read_camera, write_camera
from polnav.sim.scenario import Shot, render_shot, write_shot
from polnav.sky.rayleigh import RayleighSky

__all__ = ["DEMO_MAX_FRAMES", "run_demo"]

#: The demo flight: 30 s at 200 Hz, a frame a second, 50 ms from exposure to the filter.
DEMO_DURATION_S = 30.0
DEMO_IMU_RATE_HZ = 200.0
DEMO_CAMERA_RATE_HZ = 1.0
DEMO_LATENCY_S = 0.05
#: Filter errors are scored after this many seconds (initialization and first bias estimate),
#: or after half a shorter flight.
DEMO_SETTLE_S = 5.0
#: The longest demo: ten minutes of flight (its filter history, a state and covariance row per
#: IMU sample, then holds about 250 MB).
DEMO_MAX_FRAMES = 600
#: What one demo frame costs here (a 1224x1024 frame and its truth on disk; rendering and the
#: compass), for the estimate said before a long run.
_FRAME_DISK_MB, _FRAME_SECONDS = 0.55, 0.9
_HISTORY_ROW_BYTES = 8 * (1 + 4 + 3 + 3 + 9 + 9 + 225)


def run_demo(out_dir: str | Path = "logs/demo", n_frames: int | None = None, camera_path: str | Path | None = None,
             seed: int = 0, kind: str = "ekf") -> dict[str, Any]:
    """Fly, render, estimate and fuse the demo flight (module docstring); ``n_frames`` frames at
    ``DEMO_CAMERA_RATE_HZ`` (default: the whole ``DEMO_DURATION_S``). Returns the summary
    written to ``demo.json``."""
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, int)
                                 or not 1 <= n_frames <= DEMO_MAX_FRAMES):
        raise PolnavError(f"the demo takes 1 to {DEMO_MAX_FRAMES} frames, got {n_frames!r}")
    duration = DEMO_DURATION_S if n_frames is None else float(n_frames) / DEMO_CAMERA_RATE_HZ
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PolnavError(f"{out} exists and is not a folder")
    camera = read_camera(camera_path) if camera_path else Camera(default_fisheye_spec(1224, 1024))
    n = round(duration * DEMO_CAMERA_RATE_HZ)
    print(f"demo: {n} frames over {duration:g} s of flight, about {n * _FRAME_SECONDS:.0f} s here; "
          f"{n * _FRAME_DISK_MB:.0f} MB of frames to {out}, "
          f"{duration * DEMO_IMU_RATE_HZ * _HISTORY_ROW_BYTES / 1e6:.0f} MB of filter history", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    write_camera(camera.spec, out / "camera.json")
    flight = simulate_flight(max(duration, 2.0 / DEMO_IMU_RATE_HZ), DEMO_IMU_RATE_HZ, seed)
    times = np.arange(0.0, duration - 1e-9, 1.0 / DEMO_CAMERA_RATE_HZ)
    sun_ned, elev = flight.sun_ned_at(times)
    ephemeris = {float(t): Ephemeris(sun_ned[k], float(elev[k])) for k, t in enumerate(times)}
    euler = np.rad2deg(flight.euler_at(times))
    shots: list[tuple[Shot, dict[str, Any], list[Path]]] = []
    index: list[dict[str, Any]] = []

    def camera_frames() -> Iterator[FrameEvent]:
        """The camera: each exposure rendered along the flight, written with its truth."""
        sky = RayleighSky()
        rng = np.random.default_rng(seed)
        for k, t in enumerate(times):
            shot = Shot(flight.start_time_s + t, flight.lat_deg, flight.lon_deg, flight.alt_m, *euler[k])
            rendered, truth = render_shot(camera, shot, sky, NoiseSpec("sensor"), rng=rng)
            name = f"frame_{k:03d}"
            paths = write_shot(camera, rendered.frames, out / f"{name}.png", truth, out / f"{name}.json")
            if k == 0:
                from polnav.viz import write_aop_dop_preview

                write_aop_dop_preview(stokes_image(camera, rendered.frames), out / "preview.png")
            shots.append((shot, truth, paths))
            yield FrameEvent(float(t), rendered.frames, float(t) + DEMO_LATENCY_S)

    def report(ev: FrameEvent, fix: CompassFix) -> None:
        """One line per exposure as the compass gives it, scored against the frame's truth."""
        k = len(index)
        shot, truth, paths = shots[k]
        rec = fix_record(fix)
        sun_err = (float(np.rad2deg(np.arccos(np.clip(np.dot(rec["sun_body"], truth["sun_body"]), -1.0, 1.0))))
                   if rec["sun_body"] is not None else None)
        head_err = (float(wrap_angle_deg(rec["heading_deg"] - shot.yaw_deg)) if rec["heading_deg"] is not None else None)
        index.append({"t_s": ev.t, "frames": [p.name for p in paths], "truth": f"frame_{k:03d}.json",
                      "estimate": rec, "sun_body_error_deg": sun_err, "heading_error_deg": head_err})
        sig = np.rad2deg(np.sqrt(np.trace(np.asarray(rec["sun_cov_camera"])) / 2)) if sun_err is not None else 0.0
        compass = (f"sun vector error {sun_err:.3f} deg (sigma {sig:.3f}), heading error {head_err:+.3f} deg"
                   if sun_err is not None and head_err is not None else f"no heading: {rec['reason']}")
        print(f"[{k + 1}/{len(times)}] {paths[0]}  roll {shot.roll_deg:5.1f}  pitch {shot.pitch_deg:5.1f}  "
              f"yaw {shot.yaw_deg:6.1f} deg  {compass}", file=sys.stderr)

    # the filter configured for the flight's IMU (its noise preset), as a user would; the compass
    # blind to the truth (its own horizon's roll and pitch)
    filt = AttitudeFilter(kind, imu=flight.imu.filter_preset or None, history_every=1)
    stage = CompassStage(camera, ephemeris.get, on_fix=report)
    pipe = Pipeline(filt, compass=stage, gravity_every=gravity_block(flight.t, 50.0))
    hist = pipe.run(imu_samples(flight.t, flight.gyro_meas, flight.acc_meas), camera_frames())
    q_true = flight.q_at(hist.t)
    e_true = np.rad2deg(np.column_stack(euler_zyx_from_quat(q_true)))
    err = wrap_angle_deg(hist.euler_deg - e_true)
    settle = min(DEMO_SETTLE_S, duration / 2)
    m = hist.t >= settle
    rmse = np.sqrt(np.mean(err[m] ** 2, axis=0)) if m.any() else np.full(3, np.nan)
    h = hist.health
    summary = {
        "flight": {k: v for k, v in flight.summary().items() if k != "segments"},
        "camera": "camera.json", "sky": "rayleigh, dop_max 0.75", "noise": "sensor", "seed": seed,
        "filter": {"kind": kind, "latency_s": DEMO_LATENCY_S, "scored_after_s": settle,
                   "roll_rmse_deg": float(rmse[0]), "pitch_rmse_deg": float(rmse[1]),
                   "heading_rmse_deg": float(rmse[2]),
                   "final_sigma_deg": np.rad2deg(np.sqrt(np.diag(hist.P[-1])[:3])).tolist(),
                   "sun_accepted": int(h["sun_accepted"]), "sun_rejected": int(h["sun_rejected"]),
                   "roll_pitch_accepted": int(h["roll_pitch_accepted"]),
                   "roll_pitch_rejected": int(h["roll_pitch_rejected"]),
                   "gravity_accepted": int(h["gravity_accepted"]), "realignments": int(h["realignments"])},
        "frames": index,
    }
    (out / "demo.json").write_text(json.dumps(summary, indent=1) + "\n")
    np.savez_compressed(out / "filter.npz", t=hist.t, q_nb=hist.q_nb, euler_deg=hist.euler_deg, P=hist.P,
                        gyro_bias=hist.gyro_bias, q_nb_true=q_true, euler_deg_true=e_true,
                        gyro_bias_true=flight.gyro_bias_true[np.searchsorted(flight.t, hist.t)])
    fixes = [e["sun_body_error_deg"] for e in index if e["sun_body_error_deg"] is not None]
    heads = [abs(e["heading_error_deg"]) for e in index if e["heading_error_deg"] is not None]
    if fixes:
        print(f"compass: sun vector on {len(fixes)} of {len(times)} frames, median error {np.median(fixes):.3f} deg; "
              f"single-frame heading (horizon roll/pitch) on {len(heads)}, median error "
              f"{np.median(heads) if heads else float('nan'):.3f} deg")
    f = summary["filter"]
    print(f"filter ({kind}, IMU {flight.imu.name} (preset {flight.imu.filter_preset!r}) at {DEMO_IMU_RATE_HZ:g} Hz, camera {DEMO_CAMERA_RATE_HZ:g} Hz, "
          f"{DEMO_LATENCY_S * 1e3:.0f} ms latency): after {settle:g} s heading RMSE {f['heading_rmse_deg']:.3f} deg, "
          f"roll {f['roll_rmse_deg']:.3f}, pitch {f['pitch_rmse_deg']:.3f}; sun fixes accepted {f['sun_accepted']}, "
          f"rejected {f['sun_rejected']}")
    print(f"wrote {len(times)} frames, their truth and estimates, camera.json, demo.json, filter.npz and "
          f"preview.png to {out}")
    return summary
