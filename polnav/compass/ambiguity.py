"""Sun or anti-sun: the polarization pattern is the same for both, other cues decide.

The E-vectors give the sun's axis, not its sign (:func:`~polnav.compass.sun_vector.
estimate_sun_vector`). In order of strength:

1. a prior direction (the filter's prediction): the sign closer to it;
2. roll/pitch: the sign above the horizon, or, when the ephemeris elevation is known, the sign
   whose elevation matches it; undecided when both candidates are within ``margin`` of the
   horizon (the sun near the horizon);
3. the sky's brightness: the half of the sky around the sun is brighter (circumsolar
   scattering); decided when the mean S0 of the valid samples within ``cone_deg`` of one
   candidate exceeds the other's by ``min_contrast``.

Frames: everything in the camera frame; ``up_camera`` is the local vertical (toward the zenith)
in the camera frame, ``R_body_camera.T @ (Ry(pitch) Rx(roll)).T @ [0, 0, -1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.inverse import StokesImage
from polnav.geometry import euler_zyx_to_matrix

__all__ = ["SunChoice", "brightness_contrast", "resolve_sun", "up_in_camera"]


@dataclass(frozen=True)
class SunChoice:
    """The signed sun direction (camera frame), whether it is still ``ambiguous``, and the cue
    that decided (``"prior"``, ``"ephemeris"``, ``"horizon"``, ``"brightness"``, or None)."""

    sun_camera: NDArray[np.float64]
    ambiguous: bool
    cue: str | None


def up_in_camera(roll_rad: float, pitch_rad: float, R_body_camera: ArrayLike) -> NDArray[np.float64]:
    """The zenith direction in the camera frame for a body at roll and pitch (yaw is irrelevant)."""
    up_body = euler_zyx_to_matrix(roll_rad, pitch_rad, 0.0).T @ np.array([0.0, 0.0, -1.0])
    return np.asarray(R_body_camera, float).T @ up_body


def brightness_contrast(img: StokesImage, s: NDArray, cone_deg: float = 30.0) -> float:
    """``(mean S0 near s) / (mean S0 near -s) - 1`` over the valid samples within ``cone_deg``
    of each; NaN when either cone holds no valid sample."""
    ok = img.valid & np.isfinite(img.rays[..., 0])
    d, s0 = img.rays[ok], img.stokes[ok][:, 0]
    c = np.cos(np.deg2rad(cone_deg))
    near, far = d @ s > c, d @ s < -c
    if not near.any() or not far.any():
        return float("nan")
    return float(s0[near].mean() / s0[far].mean() - 1.0)


def resolve_sun(axis_camera: ArrayLike, img: StokesImage | None = None, *, prior_camera: ArrayLike | None = None,
                up_camera: ArrayLike | None = None, sun_elevation_rad: float | None = None,
                margin_rad: float = np.deg2rad(3.0), cone_deg: float = 30.0,
                min_contrast: float = 0.2) -> SunChoice:
    """Pick the sign of the sun axis from the strongest available cue (module docstring)."""
    s = np.asarray(axis_camera, float)
    s = s / np.linalg.norm(s)
    if prior_camera is not None:
        p = np.asarray(prior_camera, float)
        return SunChoice(s if s @ p >= 0 else -s, False, "prior")
    if up_camera is not None:
        up = np.asarray(up_camera, float)
        h = float(np.arcsin(np.clip(s @ up, -1, 1)))  # elevation of +s; -s has -h
        if sun_elevation_rad is not None:
            if abs(h) > margin_rad or abs(sun_elevation_rad) > margin_rad:
                pick = abs(h - sun_elevation_rad) <= abs(-h - sun_elevation_rad)
                return SunChoice(s if pick else -s, False, "ephemeris")
        elif abs(h) > margin_rad:
            return SunChoice(s if h > 0 else -s, False, "horizon")
    if img is not None:
        k = brightness_contrast(img, s, cone_deg)
        if np.isfinite(k) and abs(k) >= min_contrast:
            return SunChoice(s if k > 0 else -s, False, "brightness")
    return SunChoice(s, True, None)
