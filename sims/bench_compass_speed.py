"""The compass' speed and memory on one core, stage by stage: the Stokes stage, the sun-vector
estimator, the raw frame to the sun vector (the two together) and the whole ``observe_exposure``
(horizon included; the companion's call, with the ephemeris only, and with the tilt given) at
612x512, 1224x1024 and 2448x2048 (the default fisheye DoFP, 8 bit, sensor noise, a clear sky,
frames of :func:`polnav.bench.compass_cases`): per frame the best of ``--repeat`` calls, the median
over the frames; and the peak memory of the raw frame to the sun vector for a 2448x2048 frame
in a fresh process (``tracemalloc``, the first frame with the camera's maps, then a later frame
above them). The Stokes stage is :func:`polnav.camera.inverse.stokes_lattice` at the estimator's
:func:`polnav.compass.sun_vector.sample_step` where the checkout has it, else the full
interpolated :func:`~polnav.camera.inverse.stokes_image` (the code before it). With ``--against
DIR`` the same in another checkout's polnav (``git worktree add /tmp/before <commit>``) on the same
frames, alternating in the same run, and the ratios.

Run: ``python sims/bench_compass_speed.py [--against DIR] [--frames 5] [--rounds 2] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__" and __package__ in (None, ""):  # ``python sims/bench_compass_speed.py``
    sys.path.insert(0, str(ROOT))

__all__ = ["SIZES", "STAGES", "main", "peak_memory", "render_cases", "speed_rows", "stage_times"]

SIZES = ((612, 512), (1224, 1024), (2448, 2048))
#: (key, label) of each timed stage.
STAGES = (("stokes", "Stokes stage"), ("estimator", "estimator"), ("raw_to_sun", "raw frame -> sun vector"),
          ("observe", "observe_exposure, ephemeris only"), ("observe_tilt", "observe_exposure, tilt given"))


def render_cases(path: str | Path, width: int, height: int, n_frames: int) -> None:
    """``n_frames`` raw frames of ``compass_cases(n_frames, 7)`` and their exposures' time, place
    and tilt into ``path`` (``.npz``: ``raw``, ``case``), so that two checkouts time the same frames."""
    from polnav.bench import compass_cases
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.camera.render import NoiseSpec, Scene, render_frames
    from polnav.compass.exposure import Ephemeris
    from polnav.geometry import euler_zyx_to_matrix
    from polnav.sky.rayleigh import RayleighSky

    cam = Camera(default_fisheye_spec(width, height))
    cases = compass_cases(n_frames, 7)
    raw = [render_frames(cam, Scene(RayleighSky(), Ephemeris.at(t, la, lo).sun_ned, euler_zyx_to_matrix(r, p, y)),
                         NoiseSpec("sensor"), rng=k).frames[0] for k, (t, la, lo, r, p, y) in enumerate(cases)]
    np.savez(path, raw=np.array(raw), case=np.array(cases))


def _stages(path: str | Path) -> tuple[list, list, dict[str, Callable]]:
    """The frames of ``path``, their ephemerides and tilts, and each stage as ``fn(k)`` of frame ``k``."""
    from polnav.camera import inverse
    from polnav.camera.camera import Camera
    from polnav.camera.presets import default_fisheye_spec
    from polnav.compass import sun_vector
    from polnav.compass.exposure import Ephemeris, observe_exposure

    data = np.load(path)
    raws, cases = list(data["raw"]), data["case"]
    h, w = raws[0].shape
    cam = Camera(default_fisheye_spec(w, h))
    ephs = [Ephemeris.at(*c[:3]) for c in cases]
    if hasattr(inverse, "stokes_lattice"):
        step = sun_vector.sample_step(h, w, 3)
        stokes = lambda k: inverse.stokes_lattice(cam, [raws[k]], step)  # noqa: E731
    else:  # the code before the lattice
        stokes = lambda k: inverse.stokes_image(cam, [raws[k]], "interpolate")  # noqa: E731
    images = {}  # each frame's Stokes stage, made once for the estimator's timing

    def estimator(k: int):
        if k not in images:
            images[k] = stokes(k)
        return sun_vector.estimate_sun_vector(images[k])

    fns = {"stokes": stokes, "estimator": estimator,
           "raw_to_sun": lambda k: sun_vector.estimate_sun_vector(stokes(k)),
           "observe": lambda k: observe_exposure(cam, [raws[k]], ephemeris=ephs[k]),
           "observe_tilt": lambda k: observe_exposure(cam, [raws[k]], ephemeris=ephs[k], roll_pitch_rad=cases[k][3:5],
                                                      roll_pitch_cov_rad2=np.zeros((2, 2)))}
    return raws, ephs, fns


def stage_times(path: str | Path, repeat: int = 5) -> dict[str, float]:
    """Milliseconds of each of :data:`STAGES` on the frames of ``path``: per frame the best of
    ``repeat`` calls after a warm-up one (the camera's maps made then), the median over frames,
    pinned to one core (:func:`polnav.bench.one_core`)."""
    from polnav.bench import one_core

    raws, _, fns = _stages(path)
    out = {}
    with one_core():
        for key, fn in fns.items():
            per_frame = []
            for k in range(len(raws)):
                fn(k)
                best = float("inf")
                for _ in range(max(1, repeat)):
                    t0 = time.perf_counter()
                    fn(k)
                    best = min(best, time.perf_counter() - t0)
                per_frame.append(best)
            out[key] = 1e3 * float(np.median(per_frame))
    return out


def peak_memory(path: str | Path) -> dict[str, float]:
    """MB of ``tracemalloc`` peak for the raw frame to the sun vector of the first frame of
    ``path`` on a new camera (its maps made), and of a later frame above what stays cached."""
    import tracemalloc

    _, _, fns = _stages(path)
    tracemalloc.start()
    fns["raw_to_sun"](0)
    first = tracemalloc.get_traced_memory()[1]
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    fns["raw_to_sun"](0)
    return {"first_mb": first / 2**20, "later_mb": (tracemalloc.get_traced_memory()[1] - base) / 2**20,
            "cached_mb": base / 2**20}


def _in(checkout: str | Path, fn: str, *args) -> dict:
    """``fn(*args)`` of this file run in a fresh process with ``checkout``'s polnav first on the path."""
    code = ("import json, runpy, sys; sys.path.insert(0, sys.argv[1]); "
            "print(json.dumps(runpy.run_path(sys.argv[2])[sys.argv[3]](*json.loads(sys.argv[4]))))")
    out = subprocess.run([sys.executable, "-c", code, str(Path(checkout).resolve()), __file__, fn, json.dumps(args)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def speed_rows(against: str | Path | None = None, n_frames: int = 5, rounds: int = 2,
               repeat: int = 5) -> Iterator[tuple[str, str]]:
    """``(label, value)`` rows: each stage at each of :data:`SIZES`, the best of ``rounds`` rounds
    of :func:`stage_times` (each in a fresh process), with ``against`` the other checkout's beside
    it, measured in alternation on the same frames, and the ratio; then :func:`peak_memory`."""
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in SIZES:
            path = str(Path(tmp) / f"frames_{w}.npz")
            render_cases(path, w, h, n_frames)
            new, old = [], []
            for _ in range(max(1, rounds)):
                new.append(_in(ROOT, "stage_times", path, repeat))
                if against is not None:
                    old.append(_in(against, "stage_times", path, repeat))
            for key, label in STAGES:
                t = min(r[key] for r in new)
                value = f"{t:.1f} ms"
                if old:
                    t_old = min(r[key] for r in old)
                    value += f"; before {t_old:.1f} ms: {t_old / t:.1f}x"
                yield f"compass {w}x{h}, one core: {label}", value
        w, h = SIZES[-1]
        for name, checkout in (("", ROOT), ("before: ", against)):
            if checkout is not None:
                m = _in(checkout, "peak_memory", str(Path(tmp) / f"frames_{w}.npz"))
                yield (f"{name}raw frame -> sun vector {w}x{h}, tracemalloc peak",
                       f"first frame {m['first_mb']:.0f} MB (the camera's maps made), later {m['later_mb']:.0f} MB "
                       f"above {m['cached_mb']:.0f} MB cached")


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--against", help="another checkout's root, measured in the same run (its polnav)")
    p.add_argument("--frames", type=int, default=5)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    from polnav.bench import report

    report("sims/bench_compass_speed.py", speed_rows(args.against, args.frames, args.rounds, args.repeat), args.repeat)


if __name__ == "__main__":
    main()
