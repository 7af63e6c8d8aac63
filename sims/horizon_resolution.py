"""The polarization horizon's roll/pitch error on the full interpolated frame and on lattices of
it (``stokes_lattice``, every ``step``-th row and column, as ``observe_exposure`` reads the frame):
random roll/pitch within 25 deg, sun 20 to 70 deg high, any yaw, Rayleigh sky, sensor noise (the
cases of ``tests/test_horizon.py``). Prints per grid the median and 90th percentile of |roll| and
|pitch| errors, the largest squared Mahalanobis distance under the reported covariance and the
horizon's median time.

Run: ``python sims/horizon_resolution.py [--size 612] [--bits 12] [--cases 24] [--steps 1 2 3]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # ``python sims/horizon_resolution.py``: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image, stokes_lattice
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.horizon import estimate_roll_pitch
from polnav.geometry import direction_ned, euler_zyx_to_matrix
from polnav.sky.rayleigh import RayleighSky


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", type=int, default=612, help="frame width (the IMX250MZR aspect ratio)")
    p.add_argument("--bits", type=int, default=12)
    p.add_argument("--cases", type=int, default=24)
    p.add_argument("--steps", type=int, nargs="+", default=[1, 2, 3], help="lattice steps (1: the full frame)")
    args = p.parse_args(argv)
    cam = Camera(default_fisheye_spec(args.size, args.size * 512 // 612, bit_depth=args.bits))
    rng = np.random.default_rng(11)
    res = {s: [] for s in args.steps}
    for k in range(args.cases):
        r, pt = np.deg2rad(rng.uniform(-25, 25, 2))
        yaw = rng.uniform(0, 2 * np.pi)
        sun = direction_ned(np.deg2rad(rng.uniform(20, 70)), rng.uniform(0, 2 * np.pi))
        frames = render_frames(cam, Scene(RayleighSky(), sun, euler_zyx_to_matrix(r, pt, yaw)), NoiseSpec("sensor"),
                               rng=k).frames
        for s in args.steps:
            img = stokes_image(cam, frames, "interpolate") if s == 1 else stokes_lattice(cam, frames, s)
            t0 = time.perf_counter()
            fix = estimate_roll_pitch(img, cam.R_body_camera)
            dt = time.perf_counter() - t0
            e = np.array([fix.roll_rad - r, fix.pitch_rad - pt])
            res[s].append((*np.rad2deg(np.abs(e)), e @ np.linalg.solve(fix.cov, e) if fix.valid else np.nan, dt))
    print(f"horizon, {args.size}x{args.size * 512 // 612} {args.bits} bit, {args.cases} renders")
    for s, v in res.items():
        a = np.array(v)
        grid = "full frame" if s == 1 else f"lattice, step {s}"
        err = a[:, :2]
        print(f"  {grid:16s} |roll|, |pitch| median {np.nanmedian(err):.3f} p90 {np.nanpercentile(err, 90):.3f} "
              f"deg, max Mahalanobis^2 {np.nanmax(a[:, 2]):.2f}, valid {np.isfinite(a[:, 0]).sum()}, "
              f"{np.median(a[:, 3]) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
