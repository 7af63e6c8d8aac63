"""The compass off the IMU loop: one exposure at a time through a
:class:`~polnav.pipeline.CompassStage` in its own thread.

:meth:`CompassWorker.offer` hands an exposure over without waiting: while the worker is still busy
with the previous one the new exposure is dropped and counted (a live camera's frame is only
worth its freshness). The results, each tagged with what it was offered with (the companion's
filter session), are collected with :meth:`CompassWorker.results`. The compass' numpy work
releases the GIL for most of its time, so the link's loop keeps its pace beside it.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.exposure import CompassFix, Ephemeris, observe_exposure
from polnav.errors import PolnavError
from polnav.observations import Observation
from polnav.pipeline import CompassStage, FrameEvent

__all__ = ["CompassResult", "CompassWorker", "warm_up"]


def warm_up(stage: CompassStage, kind: str) -> None:
    """Build the camera's and the compass' tables (pixel rays, the Stokes inverse) and load what the
    ``kind`` filter loads on its first delayed fusion, once, on a rendered clear sky seen level
    and a second of still IMU, before anything is live: their first use takes up to a second or
    more, which the live loop must not wait through."""
    from polnav.filter import AttitudeFilter
    from polnav.pipeline import Pipeline, imu_samples
    from polnav.sky.rayleigh import RayleighSky

    e = 0.7
    sun = np.array([np.cos(e), 0.0, -np.sin(e)])
    frames = render_frames(stage.camera, Scene(RayleighSky(), sun, np.eye(3)), NoiseSpec("none")).frames
    fix = observe_exposure(stage.camera, frames, ephemeris=Ephemeris(sun, e))
    obs = fix.observations(0.3012, 0.4) + fix.observations(0.6012, 0.7)  # a start, then a delayed fusion
    t = np.arange(200) / 200.0
    imu = imu_samples(t, np.zeros((t.size, 3)), np.tile([0.0, 0.0, -9.80665], (t.size, 1)))
    Pipeline(AttitudeFilter(kind), gravity_every=4).run(imu, obs)


@dataclass(frozen=True)
class CompassResult:
    """One exposure's compass: its exposure time ``t`` (companion s), ``fix`` (None when the
    compass failed, ``error`` says why), the ``observations`` for the filter, ``t_done``, the
    ``tag`` it was offered with and ``extra`` (what ``after`` returned)."""

    t: float
    fix: CompassFix | None
    observations: list[Observation]
    t_done: float
    tag: Any
    error: str | None = None
    extra: Any = None


class CompassWorker:
    """A thread running ``stage`` on each exposure offered while idle. ``after(event, fix)``, if
    given, runs in the worker after each fix (e.g. the recording's images); ``clock`` stamps
    ``t_done``."""

    def __init__(self, stage: CompassStage, *, after: Callable[[FrameEvent, CompassFix], Any] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stage, self.after, self.clock = stage, after, clock
        self._idle = threading.Semaphore(1)
        self._in: queue.SimpleQueue[tuple[FrameEvent, Any] | None] = queue.SimpleQueue()
        self._out: queue.SimpleQueue[CompassResult] = queue.SimpleQueue()
        self.counts = {"offered": 0, "dropped": 0, "done": 0, "errors": 0}
        self._thread = threading.Thread(target=self._run, name="polnav-compass", daemon=True)
        self._thread.start()

    def offer(self, ev: FrameEvent, tag: Any = None) -> bool:
        """Give ``ev`` to the compass if it is idle (True), else drop it (False, counted)."""
        self.counts["offered"] += 1
        if not self._idle.acquire(blocking=False):
            self.counts["dropped"] += 1
            return False
        self._in.put((ev, tag))
        return True

    def results(self) -> list[CompassResult]:
        """The results finished since the last call."""
        out = []
        while True:
            try:
                out.append(self._out.get_nowait())
            except queue.Empty:
                return out

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop after the exposure in hand (waits up to ``timeout_s``)."""
        self._in.put(None)
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while (job := self._in.get()) is not None:
            ev, tag = job
            try:
                obs = self.stage(ev)
                fix = self.stage.fixes.pop()[1]
                self.stage.fixes.clear()
                extra = None if self.after is None else self.after(ev, fix)
                res = CompassResult(ev.t, fix, obs, self.clock(), tag, extra=extra)
                self.counts["done"] += 1
            except (PolnavError, ValueError, FloatingPointError) as e:  # a frame the compass cannot take
                self.counts["errors"] += 1
                res = CompassResult(ev.t, None, [], self.clock(), tag, error=str(e))
            self._out.put(res)
            self._idle.release()
