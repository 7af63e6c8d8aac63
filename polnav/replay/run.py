"""One flight log replayed: what a polarization compass would have given on that flight.

:func:`replay_log` synthesizes the camera along the autopilot's logged attitude at the log's
time and place (:mod:`polnav.replay.sources`), runs polnav's filter on the log's own gyro and
accelerometer with those observations (blind to the autopilot: it starts from gravity and the
first sun fix), and sets it beside the autopilot (:mod:`polnav.replay.compare`) and, where the
log has one, the magnetometer's tilt-compensated heading. :func:`replay_path` reads the log
first; a log that cannot be read or replayed gives a refused result whose ``reason`` says why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter
from polnav.io import read_camera
from polnav.io.logs import read_log
from polnav.io.logs.model import FlightLog
from polnav.pipeline import CompassStage, Pipeline, gravity_block, imu_blocks
from polnav.progress import progress
from polnav.replay.compare import series_vs_autopilot, statistics
from polnav.replay.context import AutopilotAttitude, ReplayRefused, imu_stream, time_place
from polnav.replay.magnetic import magnetometer_heading
from polnav.replay.result import ReplayResult
from polnav.replay.sources import (
    Exposures,
    exposure_times,
    model_observations,
    model_sigma_deg,
    pattern_image,
    recorded_events,
    recorded_exposures,
    rendered_exposures,
)

__all__ = ["DEFAULT_CAMERA_RATE_HZ", "OBSERVATION_MODES", "ReplayOptions", "replay_log", "replay_path"]

OBSERVATION_MODES = ("model", "render")
#: Exposures per second when ``camera_rate_hz`` is not given, per observation mode (a rendered
#: 1224x1024 frame and its compass take about a second here).
DEFAULT_CAMERA_RATE_HZ = {"model": 10.0, "render": 1.0}
#: Filter rows recorded per second of log (a state and its covariance each).
RECORD_HZ = 50.0
#: Gravity updates per second: accelerometer blocks averaged to this rate, at least two samples
#: each for the slowest IMU replayed (:data:`~polnav.replay.context.MIN_IMU_RATE_HZ`): single
#: samples let the airframe's vibration into the attitude (docs/replay.md).
GRAVITY_RATE_HZ = 10.0
_CAMERA_KINDS = ("sun", "roll_pitch", "heading")


@dataclass(frozen=True)
class ReplayOptions:
    """How to replay: ``observations`` ``"model"`` or ``"render"`` (ignored with ``frames_dir``,
    recorded frames named by boot microseconds); ``camera_path`` a camera file (None: the default
    fisheye preset); ``camera_rate_hz`` (None: :data:`DEFAULT_CAMERA_RATE_HZ`); ``utc_start`` (POSIX
    s at the log's start), ``lat_deg``, ``lon_deg``, ``alt_m``: the time and place when the log has
    no GPS (all three, or none); ``kind`` the filter; ``seed`` the observation noise;
    ``sun_sigma_deg`` the model path's sun sigma (None: the compass' Cramer-Rao bound for the
    camera, :func:`~polnav.replay.sources.model_sigma_deg`); ``keep_images`` keep the compass'
    patterns (for a recording)."""

    observations: str = "model"
    camera_path: str | None = None
    camera_rate_hz: float | None = None
    frames_dir: str | None = None
    utc_start: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float = 0.0
    kind: str = "ekf"
    seed: int = 0
    sun_sigma_deg: float | None = None
    keep_images: bool = False
    show_progress: bool = True

    def __post_init__(self) -> None:
        if self.observations not in OBSERVATION_MODES:
            raise PolnavError(f"observations must be one of {OBSERVATION_MODES}, got {self.observations!r}")
        if self.sun_sigma_deg is not None and not 0.0 < self.sun_sigma_deg <= 45.0:
            raise PolnavError(f"sun_sigma_deg must be in (0, 45] degrees, got {self.sun_sigma_deg!r}")
        if self.kind not in ("ekf", "ukf"):
            raise PolnavError(f"the filter is 'ekf' or 'ukf', got {self.kind!r}")

    @property
    def mode(self) -> str:
        return "frames" if self.frames_dir is not None else self.observations

    def camera(self) -> Camera:
        return read_camera(self.camera_path) if self.camera_path else Camera(default_fisheye_spec(1224, 1024))


def replay_path(path: str | Path, options: ReplayOptions = ReplayOptions()) -> ReplayResult:
    """Read and replay one log; never raises for a bad log (the result is refused, with why)."""
    t0 = time.perf_counter()
    try:
        log = read_log(path)
    except PolnavError as e:
        return ReplayResult(log=str(path), format=None, valid=False, reason=str(e))
    res = replay_log(log, options)
    res.wall_s = time.perf_counter() - t0
    if res.valid and res.wall_s > 0 and res.duration_s:
        res.realtime_factor = res.duration_s / res.wall_s
    return res


def replay_log(log: FlightLog, options: ReplayOptions = ReplayOptions()) -> ReplayResult:
    """Replay a log already read (module docstring); refused logs give ``valid=False``."""
    t0 = time.perf_counter()
    res = ReplayResult(log=log.path, format=log.format, valid=False, vehicle=log.identity.describe(),
                       duration_s=log.duration_s, notes=list(log.notes),
                       observation_mode=options.mode, events=sorted(log.messages + log.modes, key=lambda e: e.t))
    try:
        _replay(log, options, res)
    except ReplayRefused as e:
        res.reason = str(e)
        res.series = res.innovations = res.sun = None
        return res
    res.valid = True
    res.wall_s = time.perf_counter() - t0
    res.realtime_factor = res.duration_s / res.wall_s if res.wall_s > 0 else None
    return res


def _replay(log: FlightLog, o: ReplayOptions, res: ReplayResult) -> None:
    imu = imu_stream(log)
    res.imu, res.imu_reason, res.imu_rate_hz, res.imu_samples = imu.name, imu.reason, imu.rate_hz, int(imu.t.size)
    attitude = AutopilotAttitude(log.attitude)
    where = time_place(log, o.utc_start, o.lat_deg, o.lon_deg, o.alt_m)
    res.time_source = where.source
    res.place = where.describe(float(imu.t[0]))
    camera = o.camera()
    record_every = max(1, round(imu.rate_hz / RECORD_HZ))
    if o.mode == "frames":
        recorded = recorded_exposures(camera, o.frames_dir)
        ts = np.array([t for t, _ in recorded])
        inside = (ts >= imu.t[0]) & (ts <= imu.t[-1])
        if not inside.any():
            raise ReplayRefused(f"none of the {ts.size} recorded frames in {o.frames_dir} is within the log's IMU span "
                                f"({imu.t[0]:.3f} to {imu.t[-1]:.3f} s boot time)")
        recorded = [r for r, k in zip(recorded, inside) if k]
        exposures = Exposures(ts[inside], where, attitude, camera)
        res.camera_rate_hz = float((len(recorded) - 1) / (ts[inside][-1] - ts[inside][0])) if len(recorded) > 1 else None
    else:
        rate = o.camera_rate_hz or DEFAULT_CAMERA_RATE_HZ[o.mode]
        res.camera_rate_hz = rate
        exposures = Exposures(exposure_times(float(imu.t[0]), float(imu.t[-1]), rate), where, attitude, camera)
    if not exposures.usable.any():
        elev = exposures.elevation_deg
        raise ReplayRefused(f"no usable sky during the log: the sun is {elev.min():.1f} to {elev.max():.1f} deg high "
                            f"(night below the compass' limit) or the camera never faces the sky")
    stage = None
    if o.mode == "model":
        sigma = o.sun_sigma_deg if o.sun_sigma_deg is not None else model_sigma_deg(
            camera, exposures, camera_key=str(Path(o.camera_path).resolve()) if o.camera_path else "default")
        source = model_observations(exposures, sigma, o.seed)
        res.filter["model_sigma_deg"] = sigma
    else:
        stage = _compass_stage(camera, exposures, o, res)
        source = (rendered_exposures(camera, exposures, o.seed) if o.mode == "render"
                  else recorded_events(camera, recorded))
    pipe = Pipeline(AttitudeFilter(o.kind, history_every=record_every), compass=stage,
                    gravity_every=gravity_block(imu.t, GRAVITY_RATE_HZ))
    # a block a second of log: the progress bar counts seconds of the flight replayed
    per_s = max(1, round(imu.rate_hz))
    blocks = imu_blocks(imu.t, imu.gyro_rad_s, imu.acc_m_s2, block_size=per_s)
    if o.show_progress:
        blocks = progress(blocks, total=-(-imu.t.size // per_s), desc=f"{Path(res.log).name}: {o.mode}",
                          unit="s of log")
    hist = pipe.run(blocks, source)
    res.observations = pipe.counts["observations"]
    if stage is not None:
        _count_fixes(stage, res)
    h = hist.health
    res.accepted = sum(int(h.get(f"{k}_accepted", 0)) for k in _CAMERA_KINDS)
    res.rejected = sum(int(h.get(f"{k}_rejected", 0)) for k in _CAMERA_KINDS)
    res.filter.update({"kind": o.kind, "initialized": bool(h.get("initialized")), "init_source": h.get("init_source"),
                       "gravity_accepted": int(h.get("gravity_accepted", 0)),
                       "gravity_rejected": int(h.get("gravity_rejected", 0)),
                       "realignments": int(h.get("realignments", 0)), "rows": len(hist)})
    a = hist.to_arrays()
    if not h.get("initialized") or a["t"].size == 0:
        raise ReplayRefused(f"the filter never started: {res.observations} observations, {res.accepted} accepted "
                            "(it needs gravity and a sun fix)")
    series = series_vs_autopilot(a["t"], a["q_nb"], a["P"], a["gyro_bias"], attitude, float(a["t"][0]))
    res.series = series
    res.vs_autopilot = statistics(series)
    res.filter["gyro_bias_deg_s"] = np.rad2deg(a["gyro_bias"][-1]).tolist()
    res.innovations = {"t": a["innov_t"], "kind": a["innov_kind"], "innov": a["innov"], "innov_var": a["innov_var"],
                       "test_ratio": a["test_ratio"], "accepted": a["accepted"]}
    u = exposures.usable
    res.sun = {"t": exposures.t[u], "sun_body": exposures.sun_body[u], "sun_ned": exposures.sun_ned[u]}
    mag = magnetometer_heading(log, where, attitude, series)
    if mag is not None:
        res.magnetometer, res.mag_heading = mag


def _compass_stage(camera: Camera, exposures: Exposures, o: ReplayOptions, res: ReplayResult) -> CompassStage:
    """The compass on each frame (render and frames paths), keeping its patterns if asked."""
    eph = {float(t): exposures.ephemeris(k) for k, t in enumerate(exposures.t)}

    def keep(ev, fix) -> None:
        if o.keep_images:
            res.images.append(pattern_image(camera, ev, fix))

    return CompassStage(camera, eph.get, on_fix=keep)


def _count_fixes(stage: CompassStage, res: ReplayResult) -> None:
    """The compass' fixes, and its exposures without one by reason."""
    res.filter["compass_fixes"] = sum(1 for _, f in stage.fixes if f.sun is not None)
    res.filter["compass_no_fix"] = {}
    for _, f in stage.fixes:
        if f.reason:
            key = f.reason.split(":")[0]
            res.filter["compass_no_fix"][key] = res.filter["compass_no_fix"].get(key, 0) + 1
