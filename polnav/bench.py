"""``polnav bench``: throughput and latency on this machine, printed for the README.

Each figure is the best of ``repeat`` timed runs (after one warm-up), wall clock, with numpy's
own threading as installed.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

BENCH_NAMES = ("sun", "render", "stokes", "calibration", "compass", "filter")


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


def bench_sun(repeat: int) -> list[tuple[str, str]]:
    from polnav.sun import solar_position

    rng = np.random.default_rng(0)
    n = 1_000_000
    t0 = -631152000.0  # 1950-01-01
    times = rng.uniform(t0, 4102444800.0, n)  # .. 2100-01-01
    lat, lon = rng.uniform(-90, 90, n), rng.uniform(-180, 180, n)
    flight = 1.7e9 + np.linspace(0.0, 7200.0, n)  # a 2-hour log, one place per sample
    lat_f = 46.8 + np.linspace(0, 0.2, n)
    lon_f = 4.42 + np.linspace(0, 0.2, n)
    rows = []
    for label, args in (("1e6 random times 1950-2100, random places", (times, lat, lon)),
                        ("1e6 samples of a 2-hour flight", (flight, lat_f, lon_f))):
        s = best_time(lambda args=args: solar_position(*args), repeat)
        rows.append((f"sun: {label}", f"{n / s / 1e6:.2f} M positions/s ({s * 1e3:.0f} ms)"))
    s = best_time(lambda: solar_position(1.7e9, 46.8, 4.42), repeat * 20)
    rows.append(("sun: one position (latency)", f"{s * 1e6:.0f} us"))
    return rows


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


def bench_render(repeat: int) -> list[tuple[str, str]]:
    from polnav.camera.render import NoiseSpec, render_frames

    camera, scene, setup = _full_frame_setup()
    rows = [("camera ray maps 2448x2048 fisheye (once per camera)", f"{setup * 1e3:.0f} ms")]
    for kind in ("none", "sensor"):
        s = best_time(lambda kind=kind: render_frames(camera, scene, NoiseSpec(kind), rng=0), repeat)
        rows.append((f"render 2448x2048 DoFP frame, noise {kind}", f"{s * 1e3:.0f} ms"))
    return rows


def bench_stokes(repeat: int) -> list[tuple[str, str]]:
    from polnav.camera.inverse import stokes_image
    from polnav.camera.render import NoiseSpec, render_frames

    camera, scene, _ = _full_frame_setup()
    frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=0).frames
    rows = []
    for method in ("superpixel", "interpolate"):
        s = best_time(lambda method=method: stokes_image(camera, frames, method), repeat)
        rows.append((f"Stokes image from 2448x2048 DoFP, {method}", f"{s * 1e3:.0f} ms"))
    return rows


def bench_calibration(repeat: int) -> list[tuple[str, str]]:
    from polnav.camera.camera import Camera
    from polnav.camera.inverse import stokes_image
    from polnav.camera.presets import default_catadioptric_spec
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.geometry import direction_ned
    from polnav.sky.rayleigh import RayleighSky

    t0 = time.perf_counter()
    camera = Camera(default_catadioptric_spec(2048, 2048))
    camera.sample_transfer_inverse(superpixel=False)  # builds and caches the calibration maps
    setup = time.perf_counter() - t0
    scene = Scene(RayleighSky(), direction_ned(np.deg2rad(40), np.deg2rad(120)), np.eye(3))
    frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=0).frames
    reflected = stokes_image(camera, frames, calibrate=False).stokes
    cal = best_time(lambda: camera.calibrate_stokes(reflected, False), repeat)
    full = best_time(lambda: stokes_image(camera, frames), repeat)
    return [("catadioptric 2048x2048: ray and calibration maps (once per camera)", f"{setup * 1e3:.0f} ms"),
            ("catadioptric 2048x2048: calibration, reflected -> incident Stokes", f"{cal * 1e3:.0f} ms"),
            ("catadioptric 2048x2048: calibrated Stokes image from the 3 frames", f"{full * 1e3:.0f} ms")]


def _compass_cases(n: int, seed: int):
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


def _grid_index(shape: tuple[int, int], step: int) -> np.ndarray:
    """Flat indices of every ``step``-th row and column of a 2-D sample grid."""
    return np.ravel_multi_index(np.ix_(np.arange(0, shape[0], step), np.arange(0, shape[1], step)), shape).ravel()


def bench_compass(repeat: int, n_cases: int = 30) -> list[tuple[str, str]]:
    """The compass Monte Carlo of issue 4: fisheye DoFP 1224x1024, 8 bit, sensor noise."""
    from polnav.camera.camera import Camera
    from polnav.camera.inverse import stokes_image
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.compass.crlb import heading_crlb
    from polnav.compass.sun_vector import estimate_sun_vector
    from polnav.compass.thesis import attitude_from_pattern, yaw_from_azimuth
    from polnav.estimate import Ephemeris, observe
    from polnav.geometry import euler_zyx_to_matrix, zenith_azimuth_ned
    from polnav.sky.berry import BerrySky
    from polnav.sky.clouds import CloudySky
    from polnav.sky.rayleigh import RayleighSky

    camera = Camera(default_fisheye_spec(1224, 1024))
    rows = []
    for label, make_sky, with_crlb in (("clear Rayleigh", lambda k: RayleighSky(), True),
                                       ("Berry + 30 % cloud", lambda k: CloudySky(BerrySky(), 0.3, seed=k), False)):
        errs, flips, nofix, ratios = [], 0, 0, []
        # the thesis' algorithms on the same frames (polnav.compass.thesis): 5.9 yaw from the
        # meridian azimuth (every 2nd row and column), rays levelled by the known roll/pitch;
        # 5.13 roll/pitch/yaw from the DoP > 0.4 pattern (every 8th row and column), bounds roll,
        # pitch +-35 deg and yaw +-20 deg about 5.9's (our choice), the turn about the sun axis
        # (unobservable from the pattern) tie-broken to the centre of the bounds
        thesis = {"5.9": ([], [0, 0]), "5.13": ([], [0, 0])}
        t_thesis = {"5.9": 0.0, "5.13": 0.0}
        for k, (t, lat, lon, r, p, y) in enumerate(_compass_cases(n_cases, 7)):
            eph = Ephemeris.at(t, lat, lon)
            scene = Scene(make_sky(k), eph.sun_ned, euler_zyx_to_matrix(r, p, y))
            frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=k).frames
            rec = observe(camera, frames, ephemeris=eph, roll_rad=r, pitch_rad=p)
            img = stokes_image(camera, frames, method="interpolate")
            zs, az = (float(v) for v in zenith_azimuth_ned(eph.sun_ned))
            t0 = time.perf_counter()
            y9 = yaw_from_azimuth(img.take(_grid_index(img.valid.shape, 2)), camera.R_body_camera, az, r, p)
            t_thesis["5.9"] += time.perf_counter() - t0
            fixes = {"5.9": y9.yaw_deg if y9.valid else None, "5.13": None}
            if y9.valid:
                t0 = time.perf_counter()
                a13 = attitude_from_pattern(img.take(_grid_index(img.valid.shape, 8)), camera.R_body_camera, zs, az,
                                            [[-35, 35], [-35, 35], [y9.yaw_deg - 20, y9.yaw_deg + 20]],
                                            grid_step_deg=(10.0, 10.0, 20.0), n_starts=1)
                t_thesis["5.13"] += time.perf_counter() - t0
                fixes["5.13"] = float(a13.euler_deg[2]) if a13.valid else None
            for name, est in fixes.items():
                e_list, counts = thesis[name]
                if est is None:
                    counts[1] += 1
                    continue
                e = (est - np.rad2deg(y) + 180.0) % 360.0 - 180.0
                counts[0] += abs(e) > 90.0
                e_list.append(abs(e))
            if rec["heading_deg"] is None:
                nofix += 1
                continue
            e = (rec["heading_deg"] - np.rad2deg(y) + 180.0) % 360.0 - 180.0
            flips += abs(e) > 90.0
            errs.append(abs(e))
            if with_crlb:
                ratios.append(e**2 / np.rad2deg(heading_crlb(camera, scene, r, p)) ** 2)
        a = np.array(errs)
        rows.append((f"compass {label}: heading error median / p95 ({len(a)} of {n_cases} fixes)",
                     f"{np.median(a):.3f} / {np.percentile(a, 95):.3f} deg"))
        rows.append((f"compass {label}: 180-deg errors, no heading", f"{flips}, {nofix}"))
        if ratios:
            rows.append((f"compass {label}: heading RMSE / CRLB", f"{np.sqrt(np.mean(ratios)):.2f}"))
        for name, what in (("5.9", "yaw from azimuth, levelled"), ("5.13", "roll/pitch/yaw from pattern")):
            e_list, (n_flip, n_none) = thesis[name]
            b = np.array(e_list)
            fig = f"{np.median(b):.3f} / {np.percentile(b, 95):.3f} deg" if len(b) else "no fixes"
            rows.append((f"thesis {name} {label}: {what}, heading error median / p95 ({len(b)} of {n_cases})",
                         f"{fig}; 180-deg {n_flip}, none {n_none}; {t_thesis[name] / n_cases * 1e3:.0f} ms/frame"))
    for w, h in ((612, 512), (2448, 2048)):
        cam = Camera(default_fisheye_spec(w, h))
        t, lat, lon, r, p, y = _compass_cases(1, 3)[0]
        scene = Scene(RayleighSky(), Ephemeris.at(t, lat, lon).sun_ned, euler_zyx_to_matrix(r, p, y))
        img = stokes_image(cam, render_frames(cam, scene, NoiseSpec("sensor"), rng=0).frames, "interpolate")
        s = best_time(lambda img=img: estimate_sun_vector(img), repeat)
        rows.append((f"compass core {w}x{h}: Stokes image -> sun vector + covariance", f"{s * 1e3:.0f} ms"))
    return rows


def bench_filter(repeat: int) -> list[tuple[str, str]]:
    """The attitude filter's evaluation of issue 5 (:func:`polnav.evaluation.bench_filter`)."""
    from polnav.evaluation import bench_filter as run

    return run(repeat)


BENCHES = {"sun": bench_sun, "render": bench_render, "stokes": bench_stokes, "calibration": bench_calibration,
           "compass": bench_compass, "filter": bench_filter}


def run_benchmarks(names: list[str], repeat: int = 5) -> list[tuple[str, str]]:
    """Run the named benchmarks, print a table, return its rows."""
    print(f"polnav bench on {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}; best of {repeat}")
    rows = []
    for name in names:
        for label, value in BENCHES[name](repeat):
            print(f"  {label:<58} {value}", flush=True)
            rows.append((label, value))
    return rows
