"""The full path: camera frames rendered along a flight and run through the compass."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.exposure import Ephemeris, observe_exposure
from polnav.errors import PolnavError
from polnav.checks import number
from polnav.sim.flight import Flight
from polnav.sim.records import SimObservations, common_args, frame_times
from polnav.sky.rayleigh import RayleighSky

__all__ = ["rendered_observations"]


def rendered_observations(flight: Flight, camera: Camera, rate_hz: float = 10.0, *, sky: Any = None,
                          noise: Any = None, seed: int = 0, max_frames: int | None = None,
                          latency_s: float = 0.0, t0_s: float = 0.0, outlier_sigmas: float = 5.0,
                          blind: bool = False,
                          progress: Callable[[int, int], None] | None = None) -> SimObservations:
    """Full-path ``sun`` observations: each exposure at ``t0_s + k / rate_hz`` (the first
    ``max_frames``) rendered at the true attitude (:func:`polnav.camera.render.render_frames`,
    ``sky`` default a clear :class:`~polnav.sky.rayleigh.RayleighSky`, ``noise`` default
    ``NoiseSpec("sensor")``) and run through the compass
    (:func:`polnav.compass.exposure.observe_exposure`) with the ephemeris and the true roll/pitch
    (as the attitude filter would supply them), or with ``blind`` its own horizon's.

    Each fix gives its :class:`~polnav.observations.SunObservation` (``sun_body`` with
    ``R_body_camera C_camera R_body_camera^T``, rank 2, and the ephemeris sun). Frames with no
    fix, or whose sun/anti-sun choice stayed ambiguous, are skipped and counted
    (``.skipped``, ``.reasons``). ``.outlier`` marks fixes off by more than ``outlier_sigmas``
    of their own sigma (``sqrt(trace(cov) / 2)``). ``.horizon``: the horizon's roll/pitch
    observations where it was found. ``progress(done, total)`` after each frame.
    """
    if not isinstance(camera, Camera):
        raise PolnavError(f"camera must be a polnav Camera, got {type(camera).__name__}")
    _, _, lat = common_args(1.0, 0.0, latency_s, seed)
    k_out = number(outlier_sigmas, "outlier_sigmas", 0.0, 1e6, lo_open=True)
    t = frame_times(flight, rate_hz, t0_s)
    if max_frames is not None:
        if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
            raise PolnavError(f"max_frames must be a positive integer or None, got {max_frames!r}")
        t = t[:max_frames]
    sky = RayleighSky() if sky is None else sky
    noise = NoiseSpec("sensor") if noise is None else noise
    s_ned, elev = flight.sun_ned_at(t)
    R_all = flight.R_nb_at(t)
    eul = flight.euler_at(t)
    rng = np.random.default_rng(seed)
    obs, truth, err, outl, horizon = [], [], [], [], []
    reasons: dict[str, int] = {}
    for i in range(len(t)):  # one render + compass per frame: the expensive part, not vectorizable
        rendered = render_frames(camera, Scene(sky, s_ned[i], R_all[i]), noise, rng=rng)
        tilt = {} if blind else {"roll_pitch_rad": eul[i, :2], "roll_pitch_cov_rad2": np.zeros((2, 2))}  # exact
        fix = observe_exposure(camera, rendered.frames, ephemeris=Ephemeris(s_ned[i], float(elev[i])), **tilt)
        if progress is not None:
            progress(i + 1, len(t))
        h = fix.roll_pitch_observation(float(t[i]), float(t[i]) + lat)
        if h is not None:
            horizon.append(h)
        o = fix.sun_observation(float(t[i]), float(t[i]) + lat)
        if o is None:
            why = fix.reason or ("ambiguous sun/anti-sun" if fix.valid else "no fix")
            reasons[why] = reasons.get(why, 0) + 1
            continue
        s_true = R_all[i].T @ s_ned[i]
        e = float(np.arccos(np.clip(o.z @ s_true, -1.0, 1.0)))
        sig = float(np.sqrt(max(np.trace(o.cov), 0.0) / 2.0))
        obs.append(o)
        truth.append(s_true)
        err.append(e)
        outl.append(e > k_out * sig)
    return SimObservations(obs, outlier=np.array(outl, dtype=bool), truth=np.array(truth).reshape(-1, 3),
                           error_rad=np.array(err), frames=len(t), skipped=len(t) - len(obs), reasons=reasons,
                           horizon=horizon)
