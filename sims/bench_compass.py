"""The compass Monte Carlo with the thesis' algorithms beside it: 30 random frames (times,
places with the sun 5 to 75 deg high, roll/pitch within 30 deg, any yaw), a clear and a cloudy
sky. Prints the table of docs/benchmarks.md as it goes.

Run: ``python sims/bench_compass.py [--frames 30]``
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

if __package__ in (None, ""):  # run as ``python sims/bench_compass.py``: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.bench import compass_cases, report
from sims.thesis import attitude_from_pattern, yaw_from_azimuth

__all__ = ["bench_compass", "main"]


def _grid_index(shape: tuple[int, int], step: int) -> np.ndarray:
    """Flat indices of every ``step``-th row and column of a 2-D sample grid."""
    return np.ravel_multi_index(np.ix_(np.arange(0, shape[0], step), np.arange(0, shape[1], step)), shape).ravel()


def bench_compass(n_cases: int = 30) -> Iterator[tuple[str, str]]:
    """The compass Monte Carlo: ``n_cases`` frames of :func:`polnav.bench.compass_cases`
    (fisheye DoFP 1224x1024, 8 bit, sensor noise, the true roll/pitch given), a clear Rayleigh
    sky and Berry + 30 % cloud; heading errors of the production compass and of the thesis'
    5.9 and 5.13 on the same frames, the clear sky's RMSE against the Cramer-Rao bound."""
    from polnav.camera.camera import Camera
    from polnav.camera.inverse import stokes_image
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.compass.crlb import heading_crlb
    from polnav.compass.exposure import Ephemeris, observe_exposure
    from polnav.geometry import euler_zyx_to_matrix, zenith_azimuth_ned
    from polnav.sky.berry import BerrySky
    from polnav.sky.clouds import CloudySky
    from polnav.sky.rayleigh import RayleighSky

    camera = Camera(default_fisheye_spec(1224, 1024))
    for label, make_sky, with_crlb in (("clear Rayleigh", lambda k: RayleighSky(), True),
                                       ("Berry + 30 % cloud", lambda k: CloudySky(BerrySky(), 0.3, seed=k), False)):
        errs, flips, nofix, ratios = [], 0, 0, []
        # the thesis' algorithms on the same frames (sims.thesis): 5.9 yaw from the
        # meridian azimuth (every 2nd row and column), rays levelled by the known roll/pitch;
        # 5.13 roll/pitch/yaw from the DoP > 0.4 pattern (every 8th row and column), bounds roll,
        # pitch +-35 deg and yaw +-20 deg about 5.9's (our choice), the turn about the sun axis
        # (unobservable from the pattern) tie-broken to the centre of the bounds
        thesis = {"5.9": ([], [0, 0]), "5.13": ([], [0, 0])}
        t_thesis = {"5.9": 0.0, "5.13": 0.0}
        for k, (t, lat, lon, r, p, y) in enumerate(tqdm(compass_cases(n_cases, 7), desc=label, leave=False)):
            eph = Ephemeris.at(t, lat, lon)
            scene = Scene(make_sky(k), eph.sun_ned, euler_zyx_to_matrix(r, p, y))
            frames = render_frames(camera, scene, NoiseSpec("sensor"), rng=k).frames
            fix = observe_exposure(camera, frames, ephemeris=eph, roll_pitch_rad=[r, p],
                                   roll_pitch_cov_rad2=np.zeros((2, 2)))  # the true tilt, exact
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
            if fix.heading is None or not fix.heading.valid:
                nofix += 1
                continue
            e = (np.rad2deg(fix.heading.heading_rad) - np.rad2deg(y) + 180.0) % 360.0 - 180.0
            flips += abs(e) > 90.0
            errs.append(abs(e))
            if with_crlb:
                ratios.append(e**2 / np.rad2deg(heading_crlb(camera, scene, r, p)) ** 2)
        a = np.array(errs)
        yield (f"compass {label}: heading error median / p95 ({len(a)} of {n_cases} fixes)",
               f"{np.median(a):.3f} / {np.percentile(a, 95):.3f} deg")
        yield f"compass {label}: 180-deg errors, no heading", f"{flips}, {nofix}"
        if ratios:
            yield f"compass {label}: heading RMSE / CRLB", f"{np.sqrt(np.mean(ratios)):.2f}"
        for name, what in (("5.9", "yaw from azimuth, levelled"), ("5.13", "roll/pitch/yaw from pattern")):
            e_list, (n_flip, n_none) = thesis[name]
            b = np.array(e_list)
            fig = f"{np.median(b):.3f} / {np.percentile(b, 95):.3f} deg" if len(b) else "no fixes"
            yield (f"thesis {name} {label}: {what}, heading error median / p95 ({len(b)} of {n_cases})",
                   f"{fig}; 180-deg {n_flip}, none {n_none}; {t_thesis[name] / n_cases * 1e3:.0f} ms/frame")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=30, help="frames per sky (default 30)")
    args = ap.parse_args(argv)
    report("sims/bench_compass.py", bench_compass(args.frames))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
