"""``polnav bench``: what a user measures on their own computer. Throughput and latency of the
solar position, rendering, the Stokes image, the compass on a few frames and the attitude
filter's step; the live companion's latency and CPU against the autopilot stand-in.

Each figure is the best of ``repeat`` timed runs (after one warm-up), wall clock, with numpy's
own threading as installed. The long accuracy benchmarks are in ``sims/`` (docs/benchmarks.md).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

if TYPE_CHECKING:
    from polnav.filter import AttitudeFilter

__all__ = ["BENCH_NAMES", "BENCHES", "bench_compass", "bench_filter", "bench_filter_speed", "bench_pipeline",
           "bench_render", "bench_replay", "bench_stokes", "bench_sun", "best_time", "compass_cases", "one_core",
           "report", "run_benchmarks"]

BENCH_NAMES = ("sun", "render", "stokes", "compass", "filter", "replay", "pipeline")

Rows = Iterator[tuple[str, str]]


def best_time(fn: Callable[[], object], repeat: int) -> float:
    """Best wall-clock seconds of ``repeat`` calls after one warm-up call."""
    fn()
    best = np.inf
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@contextmanager
def one_core() -> Iterator[None]:
    """Run the block pinned to one CPU (the last this process may use; Linux), as a real-time
    task on a companion computer would be: a single-threaded loop timed without the scheduler
    moving it between cores, which here spreads repeated runs by about 10 %. Elsewhere, as is."""
    if not hasattr(os, "sched_setaffinity"):
        yield
        return
    cpus = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {max(cpus)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cpus)


def bench_sun(repeat: int, n: int = 1_000_000) -> Rows:
    """Solar positions per second for ``n`` random times and places and for ``n`` samples of a
    2-hour flight, and the latency of one position."""
    from polnav.sun import solar_position

    rng = np.random.default_rng(0)
    t0 = -631152000.0  # 1950-01-01
    times = rng.uniform(t0, 4102444800.0, n)  # .. 2100-01-01
    lat, lon = rng.uniform(-90, 90, n), rng.uniform(-180, 180, n)
    flight = 1.7e9 + np.linspace(0.0, 7200.0, n)  # a 2-hour log, one place per sample
    lat_f = 46.8 + np.linspace(0, 0.2, n)
    lon_f = 4.42 + np.linspace(0, 0.2, n)
    size = f"{n:.0e}".replace("e+0", "e").replace("e+", "e")  # 1e6
    for label, args in ((f"{size} random times 1950-2100, random places", (times, lat, lon)),
                        (f"{size} samples of a 2-hour flight", (flight, lat_f, lon_f))):
        s = best_time(lambda args=args: solar_position(*args), repeat)
        yield f"sun: {label}", f"{n / s / 1e6:.2f} M positions/s ({s * 1e3:.0f} ms)"
    s = best_time(lambda: solar_position(1.7e9, 46.8, 4.42), repeat * 20)
    yield "sun: one position (latency)", f"{s * 1e6:.0f} us"


def _full_frame_setup():
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import Scene
    from polnav.geometry import direction_ned, euler_zyx_to_matrix
    from polnav.sky.rayleigh import RayleighSky

    t0 = time.perf_counter()
    camera = Camera(default_fisheye_spec(2448, 2048))
    for ray_map in ("pixel_rays", "pixel_axes", "superpixel_rays", "superpixel_axes"):
        getattr(camera, ray_map)  # computed once, cached on the camera
    setup = time.perf_counter() - t0
    scene = Scene(RayleighSky(), direction_ned(np.deg2rad(40), np.deg2rad(120)),
                  euler_zyx_to_matrix(0.1, -0.05, 0.5))
    return camera, scene, setup


def bench_render(repeat: int) -> Rows:
    """The camera's ray maps (once per camera) and a 2448x2048 DoFP frame rendered; then a
    1224x1024 DoFP frame with sensor noise on one core (:func:`one_core`), the camera's rays and
    render maps cached: the log replay's ``render`` path and the companion's simulated camera
    render one per exposure."""
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import NoiseSpec, render_frames

    camera, scene, setup = _full_frame_setup()
    yield "camera ray maps 2448x2048 fisheye (once per camera)", f"{setup * 1e3:.0f} ms"
    for kind in ("none", "sensor"):
        s = best_time(lambda kind=kind: render_frames(camera, scene, NoiseSpec(kind), rng=0), repeat)
        yield f"render 2448x2048 DoFP frame, noise {kind}", f"{s * 1e3:.0f} ms"
    small = Camera(default_fisheye_spec(1224, 1024))
    with one_core():
        s = best_time(lambda: render_frames(small, scene, NoiseSpec("sensor"), rng=0), repeat)  # the warm-up caches
    yield "render a 1224x1024 DoFP frame with sensor noise (rays cached)", f"{s * 1e3:.0f} ms on one core (target 50 ms)"


def bench_stokes(repeat: int) -> Rows:
    """The Stokes image of a 2448x2048 DoFP frame, by superpixels and by interpolation."""
    from polnav.camera.inverse import stokes_image
    from polnav.camera.render import NoiseSpec, render_frames

    camera, scene, _ = _full_frame_setup()
    frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=0).frames
    for method in ("superpixel", "interpolate"):
        s = best_time(lambda method=method: stokes_image(camera, frames, method), repeat)
        yield f"Stokes image from 2448x2048 DoFP, {method}", f"{s * 1e3:.0f} ms"


def compass_cases(n: int, seed: int) -> list[tuple[float, float, float, float, float, float]]:
    """Random times 2010-2030, places within 60 deg of the equator, sun 5-75 deg high,
    roll/pitch within 30 deg, any yaw: ``(posix_time, lat, lon, roll, pitch, yaw)`` (radians)."""
    from polnav.sun import solar_position

    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < n:
        t, lat, lon = rng.uniform(1.26e9, 1.89e9), rng.uniform(-60, 60), rng.uniform(-180, 180)
        if 5.0 <= float(solar_position(t, lat, lon).elevation_deg) <= 75.0:
            r, p = np.deg2rad(rng.uniform(-30, 30, 2))
            cases.append((t, lat, lon, r, p, rng.uniform(0, 2 * np.pi)))
    return cases


def bench_compass(repeat: int, n_frames: int = 5) -> Rows:
    """The compass on ``n_frames`` frames of :func:`compass_cases` (fisheye DoFP 1224x1024,
    8 bit, sensor noise, clear Rayleigh sky, the true roll/pitch given): the latency of one
    exposure through the whole compass (Stokes, horizon, sun vector, heading) and the heading
    error; then the compass core (Stokes image to sun vector and covariance) at 612x512 and
    2448x2048, and the raw frame to the sun vector on one core (the estimator's samples only, the
    Stokes stage included: :func:`~polnav.camera.inverse.stokes_lattice`)."""
    from polnav.camera.camera import Camera
    from polnav.camera.inverse import stokes_image, stokes_lattice
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.compass.exposure import Ephemeris, observe_exposure
    from polnav.compass.sun_vector import estimate_sun_vector, sample_step
    from polnav.geometry import euler_zyx_to_matrix, wrap_angle_deg
    from polnav.sky.rayleigh import RayleighSky

    camera = Camera(default_fisheye_spec(1224, 1024))
    errs, wall = [], []
    for k, (t, lat, lon, r, p, y) in enumerate(compass_cases(n_frames, 7)):
        eph = Ephemeris.at(t, lat, lon)
        scene = Scene(RayleighSky(), eph.sun_ned, euler_zyx_to_matrix(r, p, y))
        frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=k).frames
        t0 = time.perf_counter()
        fix = observe_exposure(camera, frames, ephemeris=eph, roll_pitch_rad=[r, p],
                               roll_pitch_cov_rad2=np.zeros((2, 2)))  # the true tilt, exact
        wall.append(time.perf_counter() - t0)
        if fix.heading is not None and fix.heading.valid:
            errs.append(abs(float(wrap_angle_deg(np.rad2deg(fix.heading.heading_rad - y)))))
    head = f"compass 1224x1024, clear sky, {n_frames} frames"
    yield f"{head}: one exposure -> heading (median)", f"{np.median(wall) * 1e3:.0f} ms"
    fig = f"{np.median(errs):.3f} / {np.max(errs):.3f} deg" if errs else "no fixes"
    yield f"{head}: heading error median / max ({len(errs)} fixes)", fig
    for w, h in ((612, 512), (2448, 2048)):
        cam = Camera(default_fisheye_spec(w, h))
        t, lat, lon, r, p, y = compass_cases(1, 3)[0]
        scene = Scene(RayleighSky(), Ephemeris.at(t, lat, lon).sun_ned, euler_zyx_to_matrix(r, p, y))
        frames = render_frames(cam, scene, NoiseSpec("sensor"), rng=0).frames
        img = stokes_image(cam, frames, "interpolate")
        s = best_time(lambda img=img: estimate_sun_vector(img), repeat)
        yield f"compass core {w}x{h}: Stokes image -> sun vector + covariance", f"{s * 1e3:.0f} ms"
        step = sample_step(h, w, 3)  # the estimator's candidates, as observe_exposure reads them
        with one_core():
            s = best_time(lambda frames=frames: estimate_sun_vector(stokes_lattice(cam, frames, step)), repeat)
        yield f"compass {w}x{h}: raw frame -> Stokes -> sun vector + covariance, one core", f"{s * 1e3:.1f} ms"


# -- the attitude filter's speed ---------------------------------------------------------------
def bench_filter_speed(kinds: Sequence[str] = ("ekf", "ukf"), n: int = 2000, repeat: int = 3,
                       imu_rate_hz: float = 400.0, camera_rate_hz: float = 30.0, gravity_rate_hz: float = 50.0,
                       filter_kwargs: dict | None = None) -> list[dict[str, Any]]:
    """Microseconds per ``predict``, ``update_gravity`` and ``update_sun`` for each filter kind
    (best of ``repeat`` runs of ``n`` calls, one warm-up), per *step* (a predict followed by a
    sun update, alternating as in operation: slower than the sum of the two timed alone, whose
    code then stays in the CPU's caches), and the CPU share of one core for an ``imu_rate_hz``
    IMU (a predict per sample), gravity updates at ``gravity_rate_hz`` (what ``run_filter``
    does by default) and a ``camera_rate_hz`` camera (a sun update per frame). The gravity
    average of the default ``gravity_mode="inertial"`` is running. Timed on one core
    (:func:`one_core`)."""
    from polnav.filter import AttitudeFilter
    from polnav.geometry import direction_ned

    sun_ned = direction_ned(np.deg2rad(50.0), np.deg2rad(120.0))  # elevation 40 deg
    rows = []
    for kind in kinds:
        f = AttitudeFilter(kind=kind, **(filter_kwargs or {}))
        f.initialize(q_nb=np.array([1.0, 0.0, 0.0, 0.0]), t=0.0)
        with one_core():
            per = _time_filter_calls(f, sun_ned, n, repeat, 1.0 / imu_rate_hz)
        share = (imu_rate_hz * per["predict"] + gravity_rate_hz * per["update_gravity"]
                 + camera_rate_hz * per["update_sun"]) * 1e-6
        rows.append({"kind": kind, "predict_us": per["predict"], "update_gravity_us": per["update_gravity"],
                     "update_sun_us": per["update_sun"], "step_us": per["step"], "cpu_share": share,
                     "imu_rate_hz": imu_rate_hz, "gravity_rate_hz": gravity_rate_hz, "camera_rate_hz": camera_rate_hz})
    return rows


def _time_filter_calls(f: AttitudeFilter, sun_ned: NDArray, n: int, repeat: int, dt: float) -> dict[str, float]:
    """Best-of-``repeat`` microseconds per call of ``f.predict``, ``f.update_gravity`` and
    ``f.update_sun`` (``n`` calls each, after one warm-up batch), and per ``step`` (``predict``
    then ``update_sun``). The sun measurements are the body sun vector of the estimate (a
    consistent measurement) with its tangent-plane covariance: for ``update_sun`` computing
    them is timed on its own and subtracted; for ``step`` they are computed before the timed
    loop, along the attitudes the constant rate will take the estimate through."""
    from scipy.spatial.transform import Rotation

    gyro = np.array([0.01, -0.02, 0.03])
    acc = np.array([0.0, 0.0, -9.81])
    var = np.deg2rad(0.2) ** 2
    clock = [0.0]
    f.update_gravity(acc, clock[0])  # start the gravity average

    def sun_measurement(q: NDArray) -> tuple[NDArray, NDArray]:
        z = Rotation.from_quat(q[[1, 2, 3, 0]]).inv().apply(sun_ned)
        return z, var * (np.eye(3) - np.outer(z, z))

    def predicts() -> None:
        for _ in range(n):
            clock[0] += dt
            f.predict(gyro, clock[0])

    def gravities() -> None:
        for _ in range(n):
            f.update_gravity(acc, clock[0])

    def suns() -> None:
        for _ in range(n):
            z, cov = sun_measurement(f.q_nb)
            f.update_sun(z, sun_ned, cov, clock[0])

    def sun_measurements() -> None:
        for _ in range(n):
            sun_measurement(f.q_nb)

    per = {label: best_time(fn, repeat) / n * 1e6
           for label, fn in (("predict", predicts), ("update_gravity", gravities), ("update_sun", suns),
                             ("sun_measurement", sun_measurements))}
    per["update_sun"] = max(per["update_sun"] - per.pop("sun_measurement"), 0.0)
    best = np.inf
    for k in range(max(1, repeat) + 1):  # the first run warms up
        w = np.linalg.solve(np.eye(3) + f.gyro_sensitivity, gyro - f.gyro_bias)  # the filter's rate
        steps = np.arange(1, n + 1)[:, None] * dt
        ahead = Rotation.from_quat(f.q_nb[[1, 2, 3, 0]]) * Rotation.from_rotvec(w * steps)
        q_ahead = ahead.as_quat()[:, [3, 0, 1, 2]]  # scipy is scalar-last
        meas = [sun_measurement(q) for q in q_ahead]
        t0 = time.perf_counter()
        for z, cov in meas:
            clock[0] += dt
            f.predict(gyro, clock[0])
            f.update_sun(z, sun_ned, cov, clock[0])
        if k > 0:
            best = min(best, time.perf_counter() - t0)
    per["step"] = best / n * 1e6
    return per



def bench_filter(repeat: int) -> Rows:
    """The attitude filter's speed on one core (:func:`bench_filter_speed`, best of ``repeat``)."""
    for r in bench_filter_speed(repeat=repeat):
        kind = r["kind"]
        yield (f"filter {kind}: predict / update_gravity / update_sun",
               f"{r['predict_us']:.0f} / {r['update_gravity_us']:.0f} / {r['update_sun_us']:.0f} us")
        yield f"filter {kind}: predict + update_sun, alternating (a step)", f"{r['step_us']:.0f} us"
        yield (f"filter {kind}: CPU share, 400 Hz IMU + 50 Hz gravity + 30 Hz camera",
               f"{100 * r['cpu_share']:.1f} % of one core")


def bench_replay(repeat: int, duration_s: float = 60.0, imu_rate_hz: float = 400.0, n_render: int = 5) -> Rows:
    """A log replayed (:func:`polnav.replay.replay_log`) on one core: a simulated flight of
    ``duration_s`` at ``imu_rate_hz`` as a log (:func:`polnav.sim.log.flight_log`, no file read),
    the ``model`` path at the default 10 Hz camera (the compass' sigma computed once before, as
    a fleet of logs with one camera does), and the ``render`` path's frames per second on
    ``n_render`` 1224x1024 frames; then a real log read (its reader's speed)."""
    from polnav.replay import ReplayOptions, replay_log
    from polnav.sim import simulate_flight
    from polnav.sim.log import flight_log

    log = flight_log(simulate_flight(duration_s, imu_rate_hz, seed=0))
    quiet = ReplayOptions(show_progress=False)
    with one_core():
        best = best_time(lambda: replay_log(log, quiet), repeat)
        yield (f"replay model: {duration_s:g} s of {imu_rate_hz:g} Hz IMU, 10 Hz camera",
               f"{best:.3f} s, {duration_s / best:.0f}x real time (target 500x)")
        short = flight_log(simulate_flight(float(n_render), imu_rate_hz, seed=0))
        render = ReplayOptions(observations="render", show_progress=False)
        best = best_time(lambda: replay_log(short, render), max(1, repeat // 2))
        yield f"replay render: {n_render} frames 1224x1024 (render + compass + filter)", f"{n_render / best:.2f} frames/s"


def bench_pipeline(repeat: int, n_frames: int = 40) -> Rows:
    """The live companion against the autopilot stand-in in its own process
    (:func:`polnav.companion.latency.companion_latency`): ``n_frames`` recorded exposures at
    10 Hz and a 200 Hz IMU, at 612x512 and 1224x1024; the latency from exposure to ODOMETRY on
    the wire (p50 / p99; the target is a p99 under 50 ms at 612x512) and the CPU of the whole
    companion (all its threads), with the frames the busy compass dropped. It runs in real time,
    once per size: ``repeat`` does not apply, the percentiles are over the run's exposures."""
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.companion.latency import companion_latency

    for w, h in ((612, 512), (1224, 1024)):
        r = companion_latency(Camera(default_fisheye_spec(w, h)), n_frames=n_frames)
        head = f"pipeline {w}x{h}, 10 Hz camera, 200 Hz IMU"
        target = " (target p99 < 50 ms)" if (w, h) == (612, 512) else ""
        lat = "no fix" if r["latency_p50_ms"] is None else (
            f"{r['latency_p50_ms']:.0f} / {r['latency_p99_ms']:.0f} ms of {r['latency_samples']} fixes")
        yield f"{head}: exposure -> ODOMETRY on the wire p50 / p99", lat + target
        yield (f"{head}: CPU of the companion", f"{100 * r['cpu_cores']:.0f} % of one core ({r['dropped']} of "
               f"{r['frames']} frames dropped)")


BENCHES: dict[str, Callable[[int], Rows]] = {"sun": bench_sun, "render": bench_render, "stokes": bench_stokes,
                                            "compass": bench_compass, "filter": bench_filter, "replay": bench_replay,
                                            "pipeline": bench_pipeline}


def report(title: str, rows: Iterable[tuple[str, str]], repeat: int | None = None) -> list[tuple[str, str]]:
    """Print ``title`` with this machine's description, then each ``(label, value)`` row as it
    comes; return the rows."""
    best = f"; best of {repeat}" if repeat is not None else ""
    print(f"{title} on {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}{best}", flush=True)
    out = []
    for label, value in rows:
        print(f"  {label:<58} {value}", flush=True)
        out.append((label, value))
    return out


def run_benchmarks(names: Sequence[str], repeat: int = 5) -> list[tuple[str, str]]:
    """Run the named benchmarks (of :data:`BENCH_NAMES`), print a table as it goes, return its
    rows."""
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        raise PolnavError(f"unknown benchmark {unknown[0]!r}; choose from {', '.join(BENCH_NAMES)}")
    return report("polnav bench", (row for name in names for row in BENCHES[name](repeat)), repeat)
