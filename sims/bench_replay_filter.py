"""The attitude filter's log replay speed: :func:`polnav.pipeline.run_filter` over a simulated
flight as a replay feeds it (400 Hz gyro and accelerometer, sun fixes at 10 Hz, a history row
every 8 samples), in IMU samples per second on one core, for a few cases of the camera's timing
and the gravity rate; with ``--against DIR`` the same in another checkout's polnav (e.g. ``git
worktree add /tmp/before <commit>``), alternating in the same run, and the ratio.

Run: ``python sims/bench_replay_filter.py [--kinds ekf ukf] [--against DIR] [--rounds 3]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__" and __package__ in (None, ""):  # ``python sims/bench_replay_filter.py``
    sys.path.insert(0, str(ROOT))

__all__ = ["REPLAY_CASES", "main", "replay_rows", "replay_speed"]

#: (name, camera latency s, exposure offset from the IMU samples s, gravity updates Hz):
#: exposures on IMU sample times and fused on arrival; between samples, 30 ms late (each a
#: delayed fusion, as a camera's), with gravity at the replay's 50 Hz and at 20 Hz
REPLAY_CASES = (("on samples, on time, gravity 50 Hz", 0.0, 0.0, 50.0),
                ("on samples, on time, gravity 20 Hz", 0.0, 0.0, 20.0),
                ("between samples, 30 ms late, gravity 50 Hz", 0.03, 0.0011, 50.0),
                ("between samples, 30 ms late, gravity 20 Hz", 0.03, 0.0011, 20.0))


def replay_speed(kind: str = "ekf", latency_s: float = 0.0, offset_s: float = 0.0, gravity_rate_hz: float = 50.0,
                 duration_s: float = 60.0, imu_rate_hz: float = 400.0, sun_rate_hz: float = 10.0,
                 record_every: int = 8, repeat: int = 3, seed: int = 1) -> dict:
    """IMU samples per second of ``run_filter(kind=kind, record_every=record_every,
    gravity_rate_hz=gravity_rate_hz)`` over a ``duration_s`` simulated flight
    (:func:`polnav.sim.simulate_flight` at ``imu_rate_hz``) with its sun observations
    (:func:`polnav.sim.sun_observations` at ``sun_rate_hz``, exposures ``offset_s`` after
    the IMU's sample times, arriving ``latency_s`` later): the best of ``repeat`` runs after a
    warm-up one, pinned to one core (:func:`polnav.bench.one_core`). Returns ``samples``,
    ``seconds`` and ``samples_per_s``, and the final ``health``."""
    from polnav.bench import one_core
    from polnav.pipeline import run_filter
    from polnav.sim import simulate_flight, sun_observations

    fl = simulate_flight(duration_s, imu_rate_hz, seed)
    obs = list(sun_observations(fl, sun_rate_hz, latency_s=latency_s, t0_s=offset_s, seed=seed + 1))
    args = (fl.t, fl.gyro_meas, fl.acc_meas, obs)
    kw = dict(kind=kind, record_every=record_every, gravity_rate_hz=gravity_rate_hz)
    n = int(fl.t.size)
    with one_core():
        run_filter(fl.t[: n // 10], fl.gyro_meas[: n // 10], fl.acc_meas[: n // 10], obs[:10], **kw)  # warm-up
        best, hist = float("inf"), None
        for _ in range(max(1, repeat)):
            t0 = time.perf_counter()
            hist = run_filter(*args, **kw)
            best = min(best, time.perf_counter() - t0)
    return {"samples": n, "seconds": best, "samples_per_s": n / best, "health": hist.health}


def _speed_in(checkout: str | Path, **kw) -> dict:
    """:func:`replay_speed` with the polnav of another checkout (a subprocess)."""
    code = ("import json, runpy, sys; sys.path.insert(0, sys.argv[1]); "
            "r = runpy.run_path(sys.argv[2])['replay_speed'](**json.loads(sys.argv[3])); r.pop('health'); "
            "print(json.dumps(r))")  # this file run with the checkout's polnav first on the path
    out = subprocess.run([sys.executable, "-c", code, str(Path(checkout).resolve()), __file__, json.dumps(kw)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def replay_rows(kinds: Sequence[str] = ("ekf", "ukf"), against: str | Path | None = None, rounds: int = 2,
                repeat: int = 3, ukf_duration_s: float = 15.0) -> Iterator[tuple[str, str]]:
    """``(label, value)`` rows: samples per second and times real time for each kind and case of
    :data:`REPLAY_CASES` (the UKF over ``ukf_duration_s``; the old code's UKF is slow), the best
    of ``rounds`` rounds of :func:`replay_speed`; with ``against`` the other checkout's figure
    beside it, measured in alternation with this one's, and the ratio."""
    for kind in kinds:
        duration = 60.0 if kind == "ekf" else ukf_duration_s
        for name, latency, offset, grav in REPLAY_CASES:
            kw = dict(kind=kind, latency_s=latency, offset_s=offset, gravity_rate_hz=grav, duration_s=duration,
                      repeat=repeat)
            new, old = [], []
            for _ in range(max(1, rounds)):
                new.append(replay_speed(**kw)["samples_per_s"])
                if against is not None:
                    old.append(_speed_in(against, **kw)["samples_per_s"])
            rate = max(new)
            value = f"{rate:,.0f} samples/s ({rate / 400.0:.0f}x real time)"
            if old:
                value += f"; before {max(old):,.0f} samples/s: {rate / max(old):.1f}x"
            yield f"replay {kind} {duration:g} s, {name}", value


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kinds", nargs="+", default=["ekf", "ukf"], choices=["ekf", "ukf"])
    p.add_argument("--against", help="another checkout's root, measured in the same run (its polnav)")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    from polnav.bench import report

    report("sims/bench_replay_filter.py", replay_rows(args.kinds, args.against, args.rounds, args.repeat),
           args.repeat)


if __name__ == "__main__":
    main()
