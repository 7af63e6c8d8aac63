"""The catadioptric camera's Stokes calibration (reflected to incident Stokes, the thesis'
section 4.2.2) on a 2048x2048 stack, timed.

Run: ``python sims/bench_calibration.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from polnav.bench import best_time, report

__all__ = ["bench_calibration", "main"]


def bench_calibration(repeat: int) -> list[tuple[str, str]]:
    """The catadioptric camera's maps (once per camera) and its Stokes calibration, timed."""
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed runs, the best reported (default 5)")
    args = ap.parse_args(argv)
    report("sims/bench_calibration.py", bench_calibration(args.repeat), args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
