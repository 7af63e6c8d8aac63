"""Reproduce the configurations of the thesis' chapter 5 tables (Shabayek 2012) with polnav's
reconstruction of its algorithms (:mod:`sims.thesis`) and print our numbers as
Markdown tables.

Every table has a "thesis" column for the thesis' own values. What is reproduced is the
configuration as described; the rest is ours:

* Table 5.1: latitude 66 N, longitude 18 E, 5 July 2012, local time GMT+1 (UTC = local - 1 h),
  06:00 to 18:00 local every 2 h; sun by polnav's SPA (:mod:`polnav.sun`); noise-free simulated
  128 x 128 and 256 x 256 images of a Rayleigh sky (p_max = 1, uniform luminance) seen by a
  zenith-looking fisheye with a 0/45/90 deg analyzer stack (the thesis' 3-CCD camera), 16 bit
  (:func:`~sims.thesis.thesis_simulation_camera`; our choice of lens and bit depth),
  on a level vehicle facing north. Solar azimuth by algorithm 5.6 ("from east", the thesis'
  convention, azimuth_from_north - 90), zenith by 5.7 (the +-45 deg contours) and 5.8 (DoP > 0.4).
* Tables 5.2 to 5.5: the same place and day, the thesis' image noise (MATLAB ``imnoise`` on each
  polarizer image scaled to [0, 1]): Gaussian (mean 0) and speckle at a few variances (our
  choice of levels; which table holds which sweep is our guess: 5.2/5.3 Gaussian, 5.4/5.5
  speckle, azimuth and zenith), mean and maximum absolute errors over the hours and seeds.
* Figures 5.9 to 5.11: the sun of 12:00 local; a 25 deg yaw (5.9, 5.10, 5.11), 10 deg about x
  then 20 deg about z (5.12, pitch pinned at 0), 5 / 15 / 25 deg about x / y / z (5.13); the
  bounds are ours. 5.13 is also run with wide bounds to show that
  the rotation about the sun axis is unobservable from the pattern (see
  :func:`~sims.thesis.attitude_from_pattern`).

Run: ``python sims/reproduce_thesis.py [--quick]`` (about 20 s; ``--quick`` about 5 s).
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as ``python sims/reproduce_thesis.py``: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.camera.inverse import stokes_image
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.geometry import euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky
from polnav.sun import solar_position
import sims.thesis as T

LAT_DEG, LON_DEG = 66.0, 18.0
GMT_OFFSET_H = 1
SKY = RayleighSky(dop_max=1.0, luminance="uniform")
NA = "n/a"


def utc_of_local(hour: int) -> datetime:
    return datetime(2012, 7, 5, hour, tzinfo=UTC) - timedelta(hours=GMT_OFFSET_H)


def sun_at(hour: int):
    pos = solar_position(utc_of_local(hour), LAT_DEG, LON_DEG)
    return float(pos.zenith_deg), float(pos.azimuth_deg), np.asarray(pos.sun_ned, float).reshape(3)


def image(camera, sun_ned, R_nb=None, noise=None, seed=0):
    R_nb = np.eye(3) if R_nb is None else R_nb
    noise = NoiseSpec("none") if noise is None else noise
    return stokes_image(camera, render_frames(camera, Scene(SKY, sun_ned, R_nb), noise, rng=seed).frames)


def solar_fix(camera, img):
    """5.6, then 5.7 and 5.8 with its azimuth: (azimuth from north deg, zenith 5.7, zenith 5.8)."""
    R = camera.R_body_camera  # level vehicle facing north: the body frame is NED
    cap = T.captured_alpha(img, R)
    m = T.solar_azimuth_from_meridian(img, R, captured=cap)
    if not m.valid:
        return np.nan, np.nan, np.nan, m.reason
    z7 = T.solar_zenith_from_contours(img, R, m.sun_azimuth_rad, captured=cap)
    z8 = T.solar_zenith_from_pattern(img, R, m.sun_azimuth_rad, captured=cap)
    return (m.sun_azimuth_deg, z7.sun_zenith_deg if z7.valid else np.nan,
            z8.sun_zenith_deg if z8.valid else np.nan, None)


def az_err(a, b):
    return (a - b + 180.0) % 360.0 - 180.0


def fmt(x, nd=3):
    return "no fix" if not np.isfinite(x) else f"{x:.{nd}f}"


def table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")
    print()


def table_5_1(sizes, hours):
    print("### Table 5.1: solar azimuth (5.6) and zenith (5.7, 5.8), noise-free, lat 66 lon 18, 2012-07-05\n")
    rows = []
    for size in sizes:
        cam = T.thesis_simulation_camera(size)
        for h in hours:
            zen, az, sun = sun_at(h)
            a6, z7, z8, _ = solar_fix(cam, image(cam, sun))
            rows.append((f"{h:02d}:00", f"{size}x{size}", f"{float(T.thesis_azimuth_deg(az)):.2f}",
                         fmt(float(T.thesis_azimuth_deg(a6)), 2), fmt(az_err(a6, az)),
                         f"{zen:.2f}", fmt(z7, 2), fmt(z7 - zen), fmt(z8, 2), fmt(z8 - zen), NA))
    table(["local time", "image", "SPA az (from E)", "5.6 az (from E)", "az err", "SPA zenith", "5.7 zenith",
           "5.7 err", "5.8 zenith", "5.8 err", "thesis"], rows)


def noise_tables(size, hours, levels, seeds):
    cam = T.thesis_simulation_camera(size)
    suns = [sun_at(h) for h in hours]
    for kind, title, vars_ in (("gaussian", "Tables 5.2-5.3: Gaussian noise (mean 0)", levels["gaussian"]),
                               ("speckle", "Tables 5.4-5.5: speckle noise", levels["speckle"])):
        print(f"### {title}, {size}x{size}, {len(hours)} hours x {seeds} seeds; mean / max |error| (deg)\n")
        rows = []
        for var in vars_:
            noise = NoiseSpec(kind, 0.0, var)
            ea, e7, e8, nofix = [], [], [], 0
            for k, (zen, az, sun) in enumerate(suns):
                for s in range(seeds):
                    a6, z7, z8, why = solar_fix(cam, image(cam, sun, noise=noise, seed=1000 * k + s))
                    if why is not None:
                        nofix += 1
                        continue
                    ea.append(abs(az_err(a6, az)))
                    e7.append(abs(z7 - zen))
                    e8.append(abs(z8 - zen))

            def mm(e):
                e = np.asarray(e)
                ok = e[np.isfinite(e)]
                if not len(ok):
                    return "no fix"
                return f"{ok.mean():.2f} / {ok.max():.2f}" + (f" ({len(e) - len(ok)} no fix)" if len(ok) < len(e) else "")

            rows.append((f"{var:g}", mm(ea), mm(e7), mm(e8), nofix, NA))
        table(["variance", "5.6 azimuth", "5.7 zenith", "5.8 zenith", "no azimuth fix", "thesis"], rows)


def attitude_tables(size):
    cam = T.thesis_simulation_camera(size)
    R_bc = cam.R_body_camera
    zen, az, sun = sun_at(12)
    zs, as_ = np.deg2rad(zen), np.deg2rad(az)
    print(f"### Figures 5.9-5.11: attitude from the pattern, {size}x{size}, noise-free, sun of 12:00 local "
          f"(zenith {zen:.2f}, azimuth {az:.2f} deg from north)\n")
    rows = []

    def case(true_deg):
        return image(cam, sun, euler_zyx_to_matrix(*np.deg2rad(true_deg)))

    img = case([0, 0, 25])
    y9 = T.yaw_from_azimuth(img, R_bc, as_)
    y10 = T.yaw_from_pattern(img, R_bc, zs, as_, (0.0, 90.0), pixels="contours")
    y11 = T.yaw_from_pattern(img, R_bc, zs, as_, (0.0, 90.0))
    for name, fix, bounds in (("5.9 yaw from azimuth", y9, "-"),
                              ("5.10 yaw, +-45 deg contours", y10, "yaw [0, 90]"),
                              ("5.11 yaw, DoP > 0.4", y11, "yaw [0, 90]")):
        rows.append(("5.9: yaw 25", name, bounds, "0, 0, 25", f"-, -, {fmt(fix.yaw_deg)}" if fix.valid else fix.reason,
                     fmt(az_err(fix.yaw_deg, 25.0)), NA))
    for fig, true, algo, b in (
            ("5.10: 10 about x, 20 about z", [10, 0, 20], "5.12 roll + yaw, pitch pinned",
             [[0, 20], [0, 0], [0, 40]]),
            ("5.11: 5 / 15 / 25", [5, 15, 25], "5.13 roll, pitch, yaw", [[0, 10], [10, 20], [20, 30]]),
            ("5.11: 5 / 15 / 25", [5, 15, 25], "5.13, wide bounds", [[-20, 20], [-20, 20], [0, 90]]),
            ("5.11: 5 / 15 / 25", [5, 15, 25], "5.13, contours, given bounds", [[0, 10], [10, 20], [20, 30]])):
        img = case(true)
        pix = "contours" if "contours" in algo else "dop"
        fix = T.attitude_from_pattern(img, R_bc, zs, as_, b, pixels=pix)
        err = fix.euler_deg - np.asarray(true, float)
        err[2] = az_err(fix.euler_deg[2], true[2])
        R_true = euler_zyx_to_matrix(*np.deg2rad(true))
        sun_err = np.rad2deg(np.arccos(np.clip(fix.sun_body @ (R_true.T @ sun), -1, 1)))
        bstr = " ".join(f"[{lo:g}, {hi:g}]" for lo, hi in b)
        rows.append((fig, algo, bstr, ", ".join(f"{v:g}" for v in true),
                     ", ".join(fmt(v) for v in fix.euler_deg) if fix.valid else fix.reason,
                     ", ".join(fmt(v) for v in err) + f" (sun in body {sun_err:.3f})", NA))
    table(["figure", "algorithm", "bounds (deg, r p y)", "true r, p, y", "estimated r, p, y", "error", "thesis"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer hours, seeds and sizes (about 5 s)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.quick:
        sizes, hours, seeds = (128,), (6, 12, 18), 1
        levels = {"gaussian": (1e-4, 1e-3, 1e-2), "speckle": (1e-3, 1e-2, 5e-2)}
    else:
        sizes, hours, seeds = (128, 256), tuple(range(6, 19, 2)), 3
        levels = {"gaussian": (1e-5, 1e-4, 1e-3, 1e-2, 5e-2), "speckle": (1e-3, 1e-2, 5e-2, 1e-1)}
    print("## polnav reproduction of Shabayek 2012, chapter 5\n")
    table_5_1(sizes, hours)
    noise_tables(sizes[0], hours, levels, seeds)
    attitude_tables(sizes[0])
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
