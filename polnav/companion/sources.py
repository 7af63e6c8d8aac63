"""Camera frames for the live companion, behind one interface.

A :class:`FrameSource` is an iterator of ``(t_exposure, frames)``: the exposure time in seconds
on the companion's monotonic clock (the clock the link stamps the autopilot's IMU on, through
the time sync; ``time.monotonic()`` unless the link is given another) and the exposure's raw
frames as the camera file describes them (one DoFP mosaic, or one image per polarizer angle, at
the camera's size and bit depth). It paces itself (a real camera blocks until its next frame)
and ends when :meth:`FrameSource.close` is called or it has no more frames. :func:`open_source`
makes one from the command line's ``--source``:

* ``sim``: the sky rendered (Rayleigh, sensor noise) at the autopilot's UTC and reported
  position along the attitude the autopilot reports (:class:`SimSource`): the
  whole integration on a bench or against a simulator, no camera;
* ``frames:DIR``: recorded frames named by their exposure time (integer microseconds, as
  ``polnav replay --frames`` names them, :func:`polnav.replay.sources.recorded_exposures`),
  played at their recorded rate;
* ``video:PATH_OR_INDEX``: OpenCV's ``VideoCapture`` (a file, or a UVC/V4L2 device by index),
  each frame converted to the camera's raw frame (:func:`video_frame`).

Another driver (GenICam through Aravis or Harvester, a ROS image topic) is a class with the same
two methods: ``__iter__`` yielding ``(t_exposure, frames)`` stamped with
``time.monotonic()`` at the exposure (the driver's hardware timestamp moved onto that clock),
and ``close()``; add its factory to :data:`SOURCE_KINDS` (docs/companion.md, "Running it").
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from polnav.camera.camera import Camera
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.errors import PolnavError
from polnav.estimate import read_exposure
from polnav.replay.sources import recorded_exposures
from polnav.sky.rayleigh import RayleighSky

__all__ = ["SOURCE_KINDS", "FrameSource", "RecordedSource", "SimSource", "VideoSource", "open_source", "video_frame"]

Frames = list[np.ndarray]


class FrameSource(Protocol):
    """``(t_exposure on the companion clock (s), raw frames)`` as they come; ``close`` ends it."""

    def __iter__(self) -> Iterator[tuple[float, Frames]]: ...

    def close(self) -> None: ...


class _Paced:
    """A source's pacing and stop: ``wait(until)`` sleeps to the companion time ``until`` unless
    closed first (then False)."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self._stop = threading.Event()

    def close(self) -> None:
        self._stop.set()

    @property
    def closed(self) -> bool:
        return self._stop.is_set()

    def wait(self, until: float) -> bool:
        return not self._stop.wait(max(0.0, until - self.clock()))


class SimSource(_Paced):
    """Frames rendered along what the autopilot reports (module docstring), ``rate_hz`` a second
    at most (rendering bounds it: about 0.1 s for 306x256, 0.5 s for 612x512 here). Each is
    rendered along the autopilot's latest attitude and stamped with that attitude's time, so the
    frame shows the sky as it was then; an exposure is skipped while the autopilot has reported
    no recent attitude or no position.

    ``attitude(now)``: the latest reported ``(t, q_nb)`` (companion s) or None; ``ephemeris(t)``:
    the sun (:class:`~polnav.compass.exposure.Ephemeris`) there or None."""

    def __init__(self, camera: Camera, attitude: Callable[[float], Any], ephemeris: Callable[[float], Any],
                 rate_hz: float, *, clock: Callable[[], float] = time.monotonic, seed: int = 0) -> None:
        super().__init__(clock)
        self.camera, self.attitude, self.ephemeris, self.period = camera, attitude, ephemeris, 1.0 / rate_hz
        self._rng = np.random.default_rng(seed)
        self._sky = RayleighSky()

    def __iter__(self) -> Iterator[tuple[float, Frames]]:
        due = self.clock()
        while self.wait(due):
            now = self.clock()
            due = max(due + self.period, now)
            att = self.attitude(now)
            eph = None if att is None else self.ephemeris(att[0])
            if eph is None:
                continue
            t, q = att
            R_nb = Rotation.from_quat(q, scalar_first=True).as_matrix()
            yield t, render_frames(self.camera, Scene(self._sky, eph.sun_ned, R_nb), NoiseSpec("sensor"),
                                   rng=self._rng).frames


class RecordedSource(_Paced):
    """Recorded frames in ``folder`` played at their recorded rate from the first one on, each
    stamped with the companion time it is played at (module docstring)."""

    def __init__(self, camera: Camera, folder: str | Path, *, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self.camera = camera
        self.exposures = recorded_exposures(camera, folder)

    def __iter__(self) -> Iterator[tuple[float, Frames]]:
        t0, start = self.exposures[0][0], self.clock()
        for t_rec, path in self.exposures:
            frames = read_exposure(self.camera, path)
            if not self.wait(start + t_rec - t0):
                return
            yield self.clock(), frames


def video_frame(camera: Camera, image: np.ndarray) -> Frames:
    """A video frame (OpenCV's BGR colour or mono, 8 or 16 bit) as the camera's raw DoFP frame:
    colour to luminance (``cv2.COLOR_BGR2GRAY``), then scaled to the camera's bit depth. The size
    must be the camera's; a stack camera (one image per polarizer angle) cannot come from a video."""
    import cv2

    if not camera.is_dofp:
        raise PolnavError("a video gives one image per frame: the camera must be a DoFP (mosaic) one, "
                          "not a stack of polarizer angles")
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.shape != (camera.height, camera.width):
        raise PolnavError(f"the video's frames are {img.shape[1]}x{img.shape[0]}, the camera file says "
                          f"{camera.width}x{camera.height}: a raw mosaic cannot be resized")
    depth = camera.spec.bit_depth
    src = 8 if img.dtype == np.uint8 else 16
    if depth > src:
        return [img.astype(np.uint16) << (depth - src)]
    return [(img >> (src - depth)).astype(np.uint8 if depth <= 8 else np.uint16)]


class VideoSource(_Paced):
    """``cv2.VideoCapture`` on a file or a device index, at ``rate_hz`` at most (None: as fast
    as it gives frames; a file plays at its own frame rate), each frame stamped when it is read.
    A file that ends ends the source; a device that stops giving frames ends it too."""

    def __init__(self, camera: Camera, target: str, rate_hz: float | None = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        import cv2

        super().__init__(clock)
        self.camera = camera
        quiet, level = cv2.utils.logging, cv2.utils.logging.getLogLevel()
        quiet.setLogLevel(quiet.LOG_LEVEL_SILENT)  # a failure is said below, in one line
        try:
            self._cap = cv2.VideoCapture(int(target) if target.isdigit() else target)
        finally:
            quiet.setLogLevel(level)
        if not self._cap.isOpened():
            raise PolnavError(f"video:{target}: OpenCV cannot open it (a video file, or a camera index such as 0)")
        ok, first = self._cap.read()
        if not ok:
            self._cap.release()
            raise PolnavError(f"video:{target}: no frame could be read")
        self._first = video_frame(camera, first)  # a wrong size or camera is said now, not mid-flight
        fps = 0.0 if target.isdigit() else float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        rates = [r for r in (rate_hz, fps) if r]
        self.period = 1.0 / min(rates) if rates else 0.0

    def __iter__(self) -> Iterator[tuple[float, Frames]]:
        frames, due = self._first, self.clock()
        try:
            while frames is not None and self.wait(due):
                yield self.clock(), frames
                due = max(due + self.period, self.clock())
                ok, img = self._cap.read()
                frames = video_frame(self.camera, img) if ok else None
        finally:
            self._cap.release()


def _sim(camera: Camera, arg: str, ctx: dict[str, Any]) -> FrameSource:
    if arg:
        raise PolnavError(f"--source sim takes no argument, got sim:{arg}")
    return SimSource(camera, ctx["attitude"], ctx["ephemeris"], ctx["rate_hz"] or 10.0, clock=ctx["clock"],
                     seed=ctx["seed"])


def _frames(camera: Camera, arg: str, ctx: dict[str, Any]) -> FrameSource:
    if not arg or not Path(arg).is_dir():
        raise PolnavError(f"--source frames:{arg}: needs the folder of recorded frames, named by their exposure time "
                          "in integer microseconds")
    return RecordedSource(camera, arg, clock=ctx["clock"])


def _video(camera: Camera, arg: str, ctx: dict[str, Any]) -> FrameSource:
    if not arg:
        raise PolnavError("--source video:PATH_OR_INDEX needs a video file or a camera index")
    return VideoSource(camera, arg, ctx["rate_hz"], clock=ctx["clock"])


#: ``--source`` kind -> factory ``(camera, argument after the colon, context) -> FrameSource``;
#: the context has ``attitude`` and ``ephemeris`` (functions of the companion time), ``rate_hz``
#: (``--camera-rate`` or None), ``seed`` and ``clock`` (the companion's, s: the one the link
#: stamps the autopilot's data on, to stamp the exposures on)
SOURCE_KINDS: dict[str, Callable[[Camera, str, dict[str, Any]], FrameSource]] = {
    "sim": _sim, "frames": _frames, "video": _video}


def open_source(spec: str, camera: Camera, *, clock: Callable[[], float] = time.monotonic, seed: int = 0,
                **context: Any) -> FrameSource:
    """The source ``spec`` names (``sim``, ``frames:DIR``, ``video:PATH_OR_INDEX``; module
    docstring) on ``clock``, or a one-line :class:`PolnavError`; ``context`` as
    :data:`SOURCE_KINDS` says."""
    kind, _, arg = spec.partition(":")
    if kind not in SOURCE_KINDS:
        raise PolnavError(f"--source {spec!r}: expected sim, frames:DIR or video:PATH_OR_INDEX")
    return SOURCE_KINDS[kind](camera, arg, {**context, "clock": clock, "seed": seed})
