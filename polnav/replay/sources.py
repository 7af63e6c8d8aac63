"""The camera a log never had, along the autopilot's logged attitude at the log's time and place:

* ``model``: the compass' observation model. At each exposure the true body sun
  ``R_nb^T s_ned`` is moved by the compass' own sigma (its Cramer-Rao bound for this camera and
  sky, :func:`polnav.compass.crlb.sun_crlb`, at the log's middle time, level) and given that
  covariance (:func:`polnav.sim.sun_observations_along`), and the polarization horizon's roll and
  pitch by :data:`~polnav.sim.observations.DEFAULT_ROLL_PITCH_SIGMA_DEG` each, as the compass
  gives both from one exposure: fast, no images.
* ``render``: each exposure rendered (Rayleigh sky, sensor noise) and given to the compass,
  which is blind to the attitude (its own polarization horizon gives roll and pitch).
* ``frames``: recorded frames whose file names are their exposure time on the log's boot clock
  (:func:`recorded_exposures`), given to the compass the same way.

An exposure is made only while the sky can be used: the sun above
:data:`~polnav.compass.heading.NIGHT_ELEVATION_DEG` and the camera's axis above the horizon.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_image
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.crlb import sun_crlb
from polnav.compass.exposure import CompassFix, Ephemeris
from polnav.compass.heading import NIGHT_ELEVATION_DEG
from polnav.errors import PolnavError
from polnav.estimate import read_exposure
from polnav.io.frames import FRAME_SUFFIXES
from polnav.geometry import euler_zyx_from_quat
from polnav.observations import Observation, make_observations
from polnav.pipeline import FrameEvent
from polnav.replay.context import AutopilotAttitude, ReplayRefused, TimePlace
from polnav.replay.result import ReplayImage
from polnav.sim.observations import DEFAULT_ROLL_PITCH_SIGMA_DEG, sun_observations_along
from polnav.sky.rayleigh import RayleighSky
from polnav.sun import solar_position

__all__ = ["IMAGE_MAX_WIDTH", "FRAME_NAME", "Exposures", "exposure_times", "model_sigma_deg", "model_observations",
           "pattern_image", "recorded_events", "recorded_exposures", "rendered_exposures"]

#: Kept patterns are thinned to at most this width (pixels) for display.
IMAGE_MAX_WIDTH = 320
#: Recorded frame files: the exposure time in integer microseconds on the log's boot clock
#: (ArduPilot ``TimeUS``, PX4 ``timestamp``), then for a stack camera ``_<angle>deg``.
FRAME_NAME = re.compile(r"^(\d+)(?:_[-+.\d]+deg)?$")


class Exposures:
    """The exposure times of a replay and what the sky and the attitude were at each: ``t``
    (m,) boot s, ``utc``, ``sun_ned`` (m, 3), ``elevation_deg``, ``q_nb`` (m, 4), ``usable``
    (m,) the sky could be used (module docstring)."""

    def __init__(self, t: NDArray, where: TimePlace, attitude: AutopilotAttitude, camera: Camera) -> None:
        self.t = np.asarray(t, dtype=np.float64)
        self.utc = where.utc(self.t)
        lat, lon, alt = where.position(self.t)
        pos = solar_position(self.utc, lat, lon, alt_m=alt)
        self.sun_ned = np.asarray(pos.sun_ned, dtype=np.float64).reshape(-1, 3)
        self.elevation_deg = np.asarray(pos.elevation_deg, dtype=np.float64).reshape(-1)
        self.q_nb = attitude.q_nb(self.t)
        R = _matrices(self.q_nb)
        axis_ned = np.einsum("nij,j->ni", R, camera.R_body_camera @ np.array([0.0, 0.0, 1.0]))
        self.usable = (self.elevation_deg >= NIGHT_ELEVATION_DEG) & np.isfinite(self.q_nb[:, 0]) & (axis_ned[:, 2] < 0)
        self.sun_body = np.einsum("nji,nj->ni", R, self.sun_ned)

    def ephemeris(self, k: int) -> Ephemeris:
        return Ephemeris(self.sun_ned[k], float(np.deg2rad(self.elevation_deg[k])))


def _matrices(q: NDArray) -> NDArray:
    """Body-to-NED matrices of scalar-first quaternions (n, 4); NaN rows stay NaN."""
    w, x, y, z = (q[:, i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def exposure_times(t_start: float, t_end: float, rate_hz: float) -> NDArray[np.float64]:
    """Exposures at ``rate_hz`` from ``t_start`` (s) up to ``t_end``."""
    n = int(np.floor((t_end - t_start) * rate_hz + 1e-9)) + 1
    return t_start + np.arange(n) / rate_hz


def model_sigma_deg(camera: Camera, exposures: Exposures, camera_key: str | None = None) -> float:
    """The compass' sun sigma for ``camera`` (deg, the larger axis of its Cramer-Rao bound)
    under a clear Rayleigh sky, level (the camera up), with the sun at the middle usable
    exposure's elevation rounded to a degree and due north. Kept per ``camera_key`` (a name of
    the camera, e.g. its file; None: not kept) and elevation: a bound takes seconds."""
    k = np.flatnonzero(exposures.usable)
    if k.size == 0:
        raise ReplayRefused("the sky is never usable during the log (night, or the camera never faces the sky)")
    elev = round(float(exposures.elevation_deg[int(k[k.size // 2])]))
    key = None if camera_key is None else (camera_key, elev)
    if key not in _SIGMA_DEG:
        e = np.deg2rad(elev)
        sun_ned = np.array([np.cos(e), 0.0, -np.sin(e)])
        _, info = sun_crlb(camera, Scene(RayleighSky(), sun_ned, np.eye(3)))
        if key is None:
            return float(info["sigma_deg"])
        _SIGMA_DEG[key] = float(info["sigma_deg"])
    return _SIGMA_DEG[key]


_SIGMA_DEG: dict[tuple[str, int], float] = {}


def model_observations(exposures: Exposures, sigma_deg: float, seed: int = 0) -> list[Observation]:
    """The model path's sun and horizon observations at the usable exposures (module docstring)."""
    u = exposures.usable
    if not u.any():
        return []
    t = exposures.t[u]
    sun = sun_observations_along(t, exposures.sun_body[u], exposures.sun_ned[u], sigma_deg, seed=seed)
    s = np.deg2rad(DEFAULT_ROLL_PITCH_SIGMA_DEG)
    rp = np.column_stack(euler_zyx_from_quat(exposures.q_nb[u]))[:, :2]
    rp += np.random.default_rng([seed, 1]).normal(0.0, s, rp.shape)
    horizon = make_observations("roll_pitch", t, rp, np.eye(2) * s * s)
    return [o for pair in zip(sun, horizon) for o in pair]


def rendered_exposures(camera: Camera, exposures: Exposures, seed: int = 0) -> Iterator[FrameEvent]:
    """The render path: a frame per usable exposure (Rayleigh sky, sensor noise)."""
    rng = np.random.default_rng(seed)
    sky = RayleighSky()
    for k in np.flatnonzero(exposures.usable):
        R_nb = _matrices(exposures.q_nb[k:k + 1])[0]
        frames = render_frames(camera, Scene(sky, exposures.sun_ned[k], R_nb), NoiseSpec("sensor"), rng=rng).frames
        yield FrameEvent(float(exposures.t[k]), frames, float(exposures.t[k]))


def recorded_exposures(camera: Camera, folder: str | Path) -> list[tuple[float, Path]]:
    """The exposures in ``folder``: ``(t, path)`` by time, ``t`` boot seconds from the file name
    (:data:`FRAME_NAME`; for a stack camera ``path`` is the ``<t>`` stem's first angle's name
    without the angle, as :func:`polnav.estimate.read_exposure` takes it)."""
    d = Path(folder)
    if not d.is_dir():
        raise PolnavError(f"{d}: --frames takes a folder of frames named by their exposure time (boot microseconds)")
    found: dict[int, Path] = {}
    for p in sorted(d.iterdir()):
        m = FRAME_NAME.match(p.stem)
        if p.suffix.lower() in FRAME_SUFFIXES and m:
            found.setdefault(int(m.group(1)), p.with_name(m.group(1) + p.suffix))
    if not found:
        raise PolnavError(f"{d}: no frames named <boot microseconds>{'' if camera.is_dofp else '_<angle>deg'}"
                          f"{FRAME_SUFFIXES[0]}")
    return [(us * 1e-6, p) for us, p in sorted(found.items())]


def recorded_events(camera: Camera, frames: list[tuple[float, Path]]) -> Iterator[FrameEvent]:
    """Recorded frames as pipeline events (read as they are reached)."""
    for t, p in frames:
        yield FrameEvent(t, read_exposure(camera, p), t)


def pattern_image(camera: Camera, ev: FrameEvent, fix: CompassFix) -> ReplayImage:
    """The exposure's AoP/DoP (superpixel Stokes), thinned for display, with the compass' sun."""
    img = stokes_image(camera, ev.frames)
    step = max(1, int(np.ceil(img.aop.shape[1] / IMAGE_MAX_WIDTH)))
    ok = img.valid
    aop = np.where(ok, img.aop, np.nan)[::step, ::step].astype(np.float32)
    dop = np.where(ok, img.dop, np.nan)[::step, ::step].astype(np.float32)
    sun = None if fix.choice is None else np.asarray(fix.choice.sun_camera, dtype=np.float64)
    uv = None
    if sun is not None:
        px = camera.lens.ray_to_pixel(sun)
        if np.all(np.isfinite(px)):
            # the thinned image's grid: sample (i, j) at raw pixel (u[0, 0] + j du, v[0, 0] + i dv)
            u, v = img.u[::step, ::step], img.v[::step, ::step]
            uv = np.array([(px[0] - u[0, 0]) / (u[0, 1] - u[0, 0]), (px[1] - v[0, 0]) / (v[1, 0] - v[0, 0])])
    return ReplayImage(ev.t, aop, dop, sun, uv)
